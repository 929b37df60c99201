"""The simulated base's configuration (PlantConfig and its parts), validated; ROS-free.

:mod:`unicycle_abc_ros.sim.plant` runs it (scalar and batched); the plant node and the scenarios
build it from parameters and YAML.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from unicycle_abc_ros.core.limiter import SpeedLimits
from unicycle_abc_ros.core.types import Limits, Pose2D, WheelGeometry
from unicycle_abc_ros.errors import ConfigError

__all__ = [
    'CalibrationError',
    'OdometryConfig',
    'PlantConfig',
    'ideal_base',
    'is_exact_base',
    'plant_config_from_mapping',
    'stamps_fall_on_ticks',
]


def _number(name: str, val: Any, *, lo: float = 0.0, hi: float = math.inf, lo_open: bool = False) -> None:
    ok = isinstance(val, (int, float)) and not isinstance(val, bool) and math.isfinite(val)
    ok = ok and (val > lo if lo_open else val >= lo) and val <= hi
    if not ok:
        bound = f'{"> " if lo_open else ">= "}{lo:g}' + (f' and <= {hi:g}' if math.isfinite(hi) else '')
        msg = f'{name} must be a finite number {bound}, got {val!r}'
        raise ConfigError(msg)


def _integer(name: str, val: Any, lo: int, hi: int) -> None:
    if not (isinstance(val, int) and not isinstance(val, bool) and lo <= val <= hi):
        msg = f'{name} must be an integer in [{lo}, {hi}], got {val!r}'
        raise ConfigError(msg)


@dataclass(frozen=True)
class CalibrationError:
    """How far the true wheels differ from the nominal ``geometry``: ``true = nominal (1 + error)``.

    Dimensionless fractions, e.g. ``left_radius = 0.01``: the true left wheel is 1 % larger than
    the base's kinematics and odometry assume. The base commands and integrates odometry with the
    nominal geometry; the robot moves with the true one, so odometry drifts from the truth.
    """

    left_radius: float = 0.0  # [1]
    right_radius: float = 0.0  # [1]
    separation: float = 0.0  # [1]

    def __post_init__(self) -> None:
        for name in ('left_radius', 'right_radius', 'separation'):
            _number(f'calibration_error.{name}', getattr(self, name), lo=-0.5, hi=0.5)

    @property
    def zero(self) -> bool:
        return self.left_radius == 0.0 and self.right_radius == 0.0 and self.separation == 0.0


@dataclass(frozen=True)
class OdometryConfig:
    """The base's wheel odometry: encoders, publication rate and latency."""

    ticks_per_rev: int = 0  # [1/rev], encoder resolution per wheel revolution; 0 = continuous
    rate_hz: float = 0.0  # [Hz], odometry publication rate; 0 = every plant step
    latency: float = 0.0  # [s], a reading is delivered this long after its stamp

    def __post_init__(self) -> None:
        _integer('odometry.ticks_per_rev', self.ticks_per_rev, 0, 2**31 - 1)
        _number('odometry.rate_hz', self.rate_hz, hi=1e4)
        _number('odometry.latency', self.latency, hi=10.0)


@dataclass(frozen=True)
class PlantConfig:
    """Everything that makes the simulated base differ from an ideal unicycle; defaults are ideal."""

    initial_pose: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    command_timeout: float = 0.5  # [s], the robot stops when the last command is older
    limits: Limits = field(default_factory=Limits)
    geometry: WheelGeometry = field(default_factory=WheelGeometry)  # nominal: what the base assumes
    command_delay: float = 0.0  # [s], commands take effect this late
    noise_position_std: float = 0.0  # [m], Gaussian noise on reported x and y
    noise_heading_std: float = 0.0  # [rad], Gaussian noise on reported yaw
    noise_seed: int = 0
    linear_limiter: SpeedLimits = field(default_factory=SpeedLimits)  # v: [m/s], [m/s^2], [m/s^3]
    angular_limiter: SpeedLimits = field(default_factory=SpeedLimits)  # omega: [rad/s], [rad/s^2], [rad/s^3]
    motor_time_constant: float = 0.0  # [s], first-order lag of each wheel; 0 = ideal
    motor_substeps: int = 4  # [1], arcs per step while the wheel speeds change (motor lag only)
    calibration_error: CalibrationError = field(default_factory=CalibrationError)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)

    def __post_init__(self) -> None:
        for name in ('command_timeout', 'command_delay', 'noise_position_std', 'noise_heading_std'):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0.0):
                msg = f'{name} must be a finite number >= 0, got {val!r}'
                raise ConfigError(msg)
        if not self.command_timeout > 0.0:
            msg = f'command_timeout must be > 0, got {self.command_timeout!r}'
            raise ConfigError(msg)
        if not all(math.isfinite(v) for v in self.initial_pose):
            msg = f'initial_pose must be finite, got {self.initial_pose!r}'
            raise ConfigError(msg)
        _number('motor_time_constant', self.motor_time_constant, hi=10.0)
        _integer('motor_substeps', self.motor_substeps, 1, 1000)
        _integer('noise_seed', self.noise_seed, 0, 2**63 - 1)


def plant_config_from_mapping(
    data: Mapping[str, Any], base: PlantConfig | None = None, where: str = 'plant'
) -> PlantConfig:
    """A :class:`PlantConfig` from a nested mapping (a YAML ``plant:`` block or ``ros__parameters``).

    Keys are the dataclass fields, nested as in the parameter names (``odometry: {rate_hz: 30.0}``
    is the parameter ``odometry.rate_hz``). Fields not given keep their value in ``base`` (default:
    the ideal plant). An unknown key or an invalid value raises :class:`ConfigError`.
    """
    return _replace_from_mapping(base if base is not None else PlantConfig(), data, where)


def _replace_from_mapping(obj: Any, data: Any, where: str) -> Any:
    if not isinstance(data, Mapping):
        msg = f'{where}: expected a mapping, got {data!r}'
        raise ConfigError(msg)
    names = [f.name for f in dataclasses.fields(obj)] if dataclasses.is_dataclass(obj) else list(obj._fields)
    unknown = sorted(set(data) - set(names))
    if unknown:
        msg = f'{where}: unknown keys {unknown}; allowed: {sorted(names)}'
        raise ConfigError(msg)
    changes = {}
    for key, val in data.items():
        old = getattr(obj, key)
        name = f'{where}.{key}'
        if dataclasses.is_dataclass(old) or hasattr(old, '_fields'):
            changes[key] = _replace_from_mapping(old, val, name)
        elif isinstance(old, float) and isinstance(val, int) and not isinstance(val, bool):
            changes[key] = float(val)  # YAML 1 for a float field
        else:
            changes[key] = val
    try:
        if dataclasses.is_dataclass(obj):
            return dataclasses.replace(obj, **changes)
        return obj._replace(**changes)
    except TypeError as err:
        msg = f'{where}: {err}'
        raise ConfigError(msg) from err


def ideal_base(c: PlantConfig) -> bool:
    # No effect of a real base beyond the timeout, the clip, the delay, noise and latency.
    return (
        not c.linear_limiter.active
        and not c.angular_limiter.active
        and c.motor_time_constant == 0.0
        and c.calibration_error.zero
        and c.odometry.ticks_per_rev == 0
        and c.odometry.rate_hz == 0.0
    )


def is_exact_base(c: PlantConfig) -> bool:
    """Whether the base reports its true pose at once: ideal, and no command delay, latency or noise.

    A controller stepped at the plant's rate then always holds a reading stamped at its own tick
    (see :func:`stamps_fall_on_ticks`), so every prediction of its timing model is the identity
    and nothing is ever stale; the simulator and the batch skip that machinery (their fast path).
    """
    return (
        ideal_base(c)
        and c.command_delay == 0.0
        and c.odometry.latency == 0.0
        and c.noise_position_std == 0.0
        and c.noise_heading_std == 0.0
    )


def stamps_fall_on_ticks(rate_hz: float, steps: int) -> bool:
    """Whether each reading, stamped ``t_k + dt`` by the step that starts at ``t_k = k dt``, rounds
    to the same nanosecond as the next tick ``t_(k+1)``, for every step of a run.

    True for any sane rate (the two differ by ulps); where it fails, a reading would arrive one
    tick late and a fast path that assumes otherwise must not run. Same arithmetic as the loops
    (``int(round(s * 1e9))`` is ``np.rint`` of the same double).
    """
    dt = 1.0 / rate_hz
    k = np.arange(max(steps - 1, 0), dtype=np.float64)
    return bool(np.array_equal(np.rint((k * dt + dt) * 1e9), np.rint((k + 1.0) * dt * 1e9)))
