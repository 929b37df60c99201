"""Scenarios: YAML files in ``config/`` (``scenario_<name>.yaml``) that define a closed-loop run."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from unicycle_abc_ros.core.controller import ControllerConfig, config_from_dict
from unicycle_abc_ros.core.geometry import robot_pose_from_error
from unicycle_abc_ros.core.reference import make_reference
from unicycle_abc_ros.core.timing import TimingConfig
from unicycle_abc_ros.core.types import Pose2D, TrackingError
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.paths import config_dir

__all__ = ['Scenario', 'ScenarioTiming', 'load_scenario', 'scenario_names']

_KNOWN_KEYS = {
    'name', 'description', 'duration_s', 'rate_hz', 'reference', 'initial_error',
    'initial_pose', 'controller', 'timing',
}  # fmt: skip


@dataclass(frozen=True)
class ScenarioTiming:
    """The controller's timing settings and the link delays injected between the robot and it.

    The delays are what ``fault_injector`` adds live: a message stamped ``t`` reaches the controller
    at ``t + delay``. The controller runs the node's timing model (:mod:`unicycle_abc_ros.core.timing`).
    """

    latency_compensation: bool = True
    max_prediction_s: float = 0.5  # [s]
    input_timeout_s: float = 0.5  # [s]
    odom_delay_s: float = 0.0  # [s], odometry arrives this long after its stamp
    reference_delay_s: float = 0.0  # [s]

    def __post_init__(self) -> None:
        for name in ('odom_delay_s', 'reference_delay_s'):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0.0):
                msg = f'timing.{name} must be a finite number >= 0, got {val!r}'
                raise ConfigError(msg)
        self.config(0.01)  # validates the rest

    def config(self, step_s: float) -> TimingConfig:
        return TimingConfig(
            step_s=step_s,
            input_timeout_s=self.input_timeout_s,
            latency_compensation=self.latency_compensation,
            max_prediction_s=self.max_prediction_s,
        )


@dataclass(frozen=True)
class Scenario:
    """A closed-loop run: reference, robot start, controller and timing."""

    name: str
    duration_s: float = 30.0  # [s]
    rate_hz: float = 100.0  # [Hz], controller rate; the plant holds each command (ZOH)
    reference: dict = field(default_factory=lambda: {'kind': 'circle', 'v_r': 0.5, 'omega_r': 0.6})
    initial_error: TrackingError | None = TrackingError(0.5, 0.4, 0.5)
    initial_pose: Pose2D | None = None  # overrides initial_error when given
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    timing: ScenarioTiming = field(default_factory=ScenarioTiming)
    description: str = ''

    def __post_init__(self) -> None:
        for name in ('duration_s', 'rate_hz'):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                msg = f'{name} must be a finite number > 0, got {val!r}'
                raise ConfigError(msg)
        self.make_reference()  # validates the reference block

    def make_reference(self):
        params = dict(self.reference)
        kind = params.pop('kind', 'circle')
        return make_reference(kind, **params)

    def robot_start(self) -> Pose2D:
        """The robot's start pose: given, or derived from the error definition (Eq. 3) at t = 0."""
        if self.initial_pose is not None:
            return self.initial_pose
        ref0 = self.make_reference().sample(0.0).pose
        return robot_pose_from_error(ref0, self.initial_error or TrackingError(0.0, 0.0, 0.0))


def scenario_names() -> list[str]:
    return sorted(p.stem.removeprefix('scenario_') for p in config_dir().glob('scenario_*.yaml'))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load ``config/scenario_<name>.yaml``, or a YAML file given by path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = config_dir() / f'scenario_{name_or_path}.yaml'
    if not path.is_file():
        msg = f'no scenario {name_or_path!r}: {path} does not exist (known: {", ".join(scenario_names())})'
        raise ConfigError(msg)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        msg = f'{path}: invalid YAML: {err}'
        raise ConfigError(msg) from err
    unknown = set(data) - _KNOWN_KEYS
    if unknown:
        msg = f'{path}: unknown keys {sorted(unknown)}; allowed: {sorted(_KNOWN_KEYS)}'
        raise ConfigError(msg)
    kwargs = {k: data[k] for k in ('name', 'description', 'duration_s', 'rate_hz', 'reference') if k in data}
    kwargs.setdefault('name', path.stem.removeprefix('scenario_'))
    if 'initial_error' in data:
        kwargs['initial_error'] = TrackingError(*map(float, data['initial_error']))
    if 'initial_pose' in data:
        kwargs['initial_pose'] = Pose2D(*map(float, data['initial_pose']))
    if 'controller' in data:
        kwargs['controller'] = config_from_dict(data['controller'])
    if 'timing' in data:
        try:
            kwargs['timing'] = ScenarioTiming(**data['timing'])
        except TypeError as err:
            msg = f'{path}: invalid timing section: {err}'
            raise ConfigError(msg) from err
    return Scenario(**kwargs)
