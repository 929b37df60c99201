"""Scenarios: YAML files in ``config/`` (``scenario_<name>.yaml``) that define a closed-loop run.

A scenario's simulated base is ``plant`` (default: the ideal unicycle). ``base: <name>`` starts it
from the base profile ``config/base_<name>.yaml``, the same file the plant node takes as
``--params-file`` (so a profile has one source of truth); a ``plant:`` section then overrides single
fields, nested as in the parameter names (``odometry: {rate_hz: 30.0}``). The robot's start pose
comes from ``initial_error`` / ``initial_pose``, never from the plant section.

``effort_limits`` (optional) states the limits that ``tune`` keeps the closed loop's peaks within
when the base has none (the ideal base): a :class:`~unicycle_abc_ros.sim.tune.EffortLimits`, with
its field names as the keys; ``.inf`` or an absent key means no limit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from unicycle_abc_ros.core.controller import ControllerConfig, config_from_dict
from unicycle_abc_ros.core.geometry import robot_pose_from_error, wrap_angle
from unicycle_abc_ros.core.reference import make_reference
from unicycle_abc_ros.core.timing import TimingConfig
from unicycle_abc_ros.core.types import Pose2D, TrackingError
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.paths import config_dir
from unicycle_abc_ros.sim.plant import PlantConfig, plant_config_from_mapping
from unicycle_abc_ros.sim.tune import EffortLimits

__all__ = [
    'Perception',
    'Scenario',
    'ScenarioTiming',
    'base_names',
    'load_base',
    'load_scenario',
    'on_base',
    'scenario_names',
]

_KNOWN_KEYS = {
    'name', 'description', 'duration_s', 'rate_hz', 'reference', 'initial_error',
    'initial_pose', 'controller', 'base', 'plant', 'timing', 'effort_limits', 'perception',
}  # fmt: skip


@dataclass(frozen=True)
class ScenarioTiming:
    """The controller's timing settings and the link delays injected between the robot and it.

    The delays are what ``fault_injector`` adds live: a message stamped ``t`` reaches the controller
    at ``t + delay``. The controller runs the node's timing model (:mod:`unicycle_abc_ros.core.timing`).
    """

    # The controller's defaults (core.timing.TimingConfig), not restated.
    latency_compensation: bool = TimingConfig.latency_compensation
    max_prediction_s: float = TimingConfig.max_prediction_s  # [s]
    input_timeout_s: float = TimingConfig.input_timeout_s  # [s]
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
class Perception:
    """How the controller sees the reference: a sensor's rate, noise and dropouts (``perception:``).

    The default is the reference node's stream: a sample every control step, exact. Otherwise the
    reference is sampled at ``rate_hz`` (stamped at the instant it shows), its pose disturbed by
    Gaussian noise and each sample lost with probability ``dropout``, drawn from ``seed``, and none
    during ``outages`` (a lost target); its latency is ``timing.reference_delay_s``. The true reference stays the error's yardstick.
    """

    rate_hz: float = 0.0  # [Hz], 0: one sample per control step
    position_noise: float = 0.0  # [m], 1-sigma, per axis
    heading_noise: float = 0.0  # [rad], 1-sigma
    dropout: float = 0.0  # probability that a sample is lost
    seed: int = 0
    outages: tuple[tuple[float, float], ...] = ()  # [s], (start, end): no sample at start <= t < end (a lost target)

    def __post_init__(self) -> None:
        for name in ('rate_hz', 'position_noise', 'heading_noise'):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0.0):
                msg = f'perception.{name} must be a finite number >= 0, got {val!r}'
                raise ConfigError(msg)
        if not (isinstance(self.dropout, (int, float)) and 0.0 <= self.dropout < 1.0):
            msg = f'perception.dropout must be a probability in [0, 1), got {self.dropout!r}'
            raise ConfigError(msg)
        try:
            outages = tuple((float(a), float(b)) for a, b in self.outages)
        except (TypeError, ValueError):
            outages = None
        if outages is None or not all(math.isfinite(a) and math.isfinite(b) and 0.0 <= a < b for a, b in outages):
            msg = f'perception.outages must be a list of [start, end] with 0 <= start < end [s], got {self.outages!r}'
            raise ConfigError(msg)
        object.__setattr__(self, 'outages', outages)
        if not isinstance(self.seed, int):
            msg = f'perception.seed must be an integer, got {self.seed!r}'
            raise ConfigError(msg)

    @property
    def ideal(self) -> bool:
        return self == Perception()

    def observe(self, rng, t: float, pose: Pose2D) -> Pose2D | None:
        """The pose the sensor reports for the true ``pose`` at ``t`` [s], or None (dropped, or in an outage).

        ``rng`` (a numpy Generator from ``seed``) is drawn from the same way for every sample, reported
        or not, so a seed gives one noise sequence. ``simulate`` and the ``target_sensor`` node use this.
        """
        noise = rng.normal(0.0, 1.0, 3) * (self.position_noise, self.position_noise, self.heading_noise)
        lost = self.dropout > 0.0 and rng.random() < self.dropout
        if lost or any(a <= t < b for a, b in self.outages):
            return None
        return Pose2D(pose.x + noise[0], pose.y + noise[1], wrap_angle(pose.theta + noise[2]))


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
    plant: PlantConfig = field(default_factory=PlantConfig)  # the simulated base; default ideal
    base: str = ''  # the base profile the plant started from ('' = none)
    effort_limits: EffortLimits = field(default_factory=EffortLimits)  # for tune, where the base has none
    perception: Perception = field(default_factory=Perception)  # how the controller sees the reference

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
        if kind == 'leader':
            from unicycle_abc_ros.sim.leader import make_leader  # it builds on the plant

            return make_leader(params, self.plant)
        return make_reference(kind, **params)

    def robot_start(self) -> Pose2D:
        """The robot's start pose: given, or derived from the error definition (Eq. 3) at t = 0."""
        if self.initial_pose is not None:
            return self.initial_pose
        ref0 = self.make_reference().sample(0.0).pose
        return robot_pose_from_error(ref0, self.initial_error or TrackingError(0.0, 0.0, 0.0))


def _effort_limits(path: Path, section) -> EffortLimits:
    """The ``effort_limits`` section: known keys only, each a number > 0 (``.inf``: none)."""
    where = f'{path}: effort_limits'
    if not isinstance(section, dict):
        msg = f'{where} must be a mapping of limits, got {section!r}'
        raise ConfigError(msg)
    allowed = [f.name for f in dataclasses.fields(EffortLimits)]
    unknown = set(section) - set(allowed)
    if unknown:
        msg = f'{where}: unknown keys {sorted(unknown)}; allowed: {allowed}'
        raise ConfigError(msg)
    try:  # a YAML integer (max_wheel: 30) is a float limit
        return EffortLimits(**{k: float(v) if type(v) is int else v for k, v in section.items()})
    except ConfigError as err:
        msg = f'{where}.{err}'
        raise ConfigError(msg) from err


_LIMITERS = ('linear_limiter', 'angular_limiter')


def _knowing(controller: ControllerConfig, plant: PlantConfig, keep: tuple[str, ...], where: str) -> ControllerConfig:
    try:
        return dataclasses.replace(controller, **{k: getattr(plant, k) for k in _LIMITERS if k not in keep})
    except ConfigError as err:
        msg = f"{where}: the controller with the base's speed limiter: {err}"
        raise ConfigError(msg) from err


def on_base(scenario: Scenario, base: str | Path) -> Scenario:
    """``scenario`` on base profile ``base``: its plant, and the controller shaping with its limiter."""
    plant = load_base(base)
    controller = _knowing(scenario.controller, plant, (), f'base {base}')
    return dataclasses.replace(scenario, plant=plant, base=str(base), controller=controller)


def base_names() -> list[str]:
    return sorted(p.stem.removeprefix('base_') for p in config_dir().glob('base_*.yaml'))


def _read_yaml(path: Path) -> dict:
    try:
        return yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        msg = f'{path}: invalid YAML: {err}'
        raise ConfigError(msg) from err


def _config_path(what: str, prefix: str, name_or_path: str | Path, known) -> Path:
    """``config/<prefix>_<name>.yaml`` for a name, the path itself for a file; ConfigError naming the known ones."""
    path = Path(name_or_path)
    if not path.suffix:
        path = config_dir() / f'{prefix}_{name_or_path}.yaml'
    if not path.is_file():
        msg = f'no {what} {name_or_path!r}: {path} does not exist (known: {", ".join(known())})'
        raise ConfigError(msg)
    return path


def load_base(name_or_path: str | Path) -> PlantConfig:
    """The plant of base profile ``config/base_<name>.yaml`` (or a file by path): ``/**: ros__parameters:``."""
    path = _config_path('base profile', 'base', name_or_path, base_names)
    data = _read_yaml(path)
    try:
        block = data['/**']['ros__parameters']
    except (KeyError, TypeError) as err:
        msg = f'{path}: a base profile is a parameter file: /**: ros__parameters: {{...}}'
        raise ConfigError(msg) from err
    if 'initial_pose' in block:
        msg = f'{path}: a base profile must not set initial_pose'
        raise ConfigError(msg)
    return plant_config_from_mapping(block, where=path.name)


def scenario_names() -> list[str]:
    return sorted(p.stem.removeprefix('scenario_') for p in config_dir().glob('scenario_*.yaml'))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load ``config/scenario_<name>.yaml``, or a YAML file given by path."""
    path = _config_path('scenario', 'scenario', name_or_path, scenario_names)
    data = _read_yaml(path)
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
    plant = PlantConfig()
    if 'base' in data:
        kwargs['base'] = str(data['base'])
        plant = load_base(kwargs['base'])
    if 'plant' in data:
        section = data['plant'] or {}
        if isinstance(section, dict) and 'initial_pose' in section:
            msg = f'{path}: plant.initial_pose is not allowed; the start is initial_error or initial_pose'
            raise ConfigError(msg)
        plant = plant_config_from_mapping(section, plant, where=f'{path.name}: plant')
    kwargs['plant'] = plant
    # The controller shapes its command with the base's limiter: the profile's, unless it says otherwise.
    given = data.get('controller') or {}
    keep = tuple(k for k in _LIMITERS if k in given)
    kwargs['controller'] = _knowing(kwargs.get('controller', ControllerConfig()), plant, keep, str(path))
    if 'effort_limits' in data:
        kwargs['effort_limits'] = _effort_limits(path, data['effort_limits'])
    if 'perception' in data:
        try:
            kwargs['perception'] = Perception(**(data['perception'] or {}))
        except TypeError as err:
            msg = f'{path}: invalid perception section: {err}'
            raise ConfigError(msg) from err
    return Scenario(**kwargs)
