"""The simulated base's configuration (PlantConfig and its parts), validated; ROS-free.

:mod:`unicycle_abc_ros.sim.plant` runs it (scalar and batched); the plant node and the scenarios
build it from parameters and YAML.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from unicycle_abc_ros.core.limiter import PLANT_LIMITER, SpeedLimits
from unicycle_abc_ros.core.schema import check_ranges, group, param, part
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


def _fraction(doc: str) -> Any:
    return param(0.0, unit='1', range='[-0.5, 0.5]', doc=doc)


@dataclass(frozen=True)
class CalibrationError:
    """How far the true wheels differ from the nominal ``geometry``: ``true = nominal (1 + error)``.

    Dimensionless fractions, e.g. ``left_radius = 0.01``: the true left wheel is 1 % larger than
    the base's kinematics and odometry assume. The base commands and integrates odometry with the
    nominal geometry; the robot moves with the true one, so odometry drifts from the truth.
    """

    left_radius: float = _fraction(
        'Relative error of the nominal left wheel radius: the true radius is geometry.wheel_radius * (1 + this). '
        'Nonzero: the base drives a different speed and arc than commanded and its odometry drifts from the truth '
        '(ground_truth shows by how much).',
    )
    right_radius: float = _fraction(
        'Relative error of the nominal right wheel radius (as left_radius). Unequal left and right errors: a '
        'straight command drives an arc while odometry reports a line.',
    )
    separation: float = _fraction(
        'Relative error of the nominal wheel separation: the true one is geometry.wheel_separation * (1 + this). '
        'Nonzero: the base turns slower (> 0) or faster (< 0) than commanded and odometry heading drifts.',
    )

    def __post_init__(self) -> None:
        check_ranges(self, 'calibration_error.')  # the name PlantConfig gives it

    @property
    def zero(self) -> bool:
        return self.left_radius == 0.0 and self.right_radius == 0.0 and self.separation == 0.0


@dataclass(frozen=True)
class OdometryConfig:
    """The base's wheel odometry: encoders, publication rate and latency."""

    ticks_per_rev: int = param(
        0,
        unit='1/rev',
        range='[0, 2147483647]',
        note='encoder ticks per wheel revolution, 0 = continuous',
        doc='Encoder ticks per wheel revolution; 0 = continuous. Odometry integrates whole ticks, so the pose is '
        'off by up to one tick of wheel travel and the twist estimate is noisy at low speed; too high a value '
        'hides the quantisation a real base has.',
    )
    rate_hz: float = param(
        0.0,
        unit='Hz',
        range='[0, 1e4]',
        note='publication rate, 0 = every plant step',
        doc='Odometry publication rate [Hz] (diff_drive_controller publish_rate); 0 = every plant step. Below the '
        'controller rate the controller reuses old poses, as on a real base.',
    )
    latency: float = param(
        0.0,
        unit='s',
        range='[0, 10]',
        note='odom is published this long after its stamp',
        doc='Odometry reaches the controller this long after the instant it describes [s]. Large: the loop acts '
        'on old poses and may oscillate; keep it well below input_timeout_s.',
    )

    def __post_init__(self) -> None:
        check_ranges(self, 'odometry.')  # the name PlantConfig gives it


@dataclass(frozen=True)
class PlantConfig:
    """Everything that makes the simulated base differ from an ideal unicycle; defaults are ideal."""

    initial_pose: Pose2D = group(
        Pose2D(0.0, 0.0, 0.0),
        doc='in odom',
        x=part(0.0, unit='m', range='[-1e6, 1e6]', doc='Start x of the simulated robot in odom [m].'),
        y=part(0.0, unit='m', range='[-1e6, 1e6]', doc='Start y of the simulated robot in odom [m].'),
        theta=part(0.0, unit='rad', range='[-pi, pi]', doc='Start yaw of the simulated robot [rad].'),
    )
    command_timeout: float = param(
        0.5,
        unit='s',
        range='(0, 60]',
        note='the robot stops when the last command is older',
        doc='The robot stops when the last command is older than this [s]. Too short: the robot stutters on a '
        'late command; too long: it drives on blind after the controller dies.',
    )
    limits: Limits = group(Limits, doc='what the simulated base can do; it clips beyond them, keeping the curvature')
    geometry: WheelGeometry = group(WheelGeometry, doc="nominal: what the base's kinematics and odometry assume")
    command_delay: float = param(
        0.0,
        unit='s',
        range='[0, 10]',
        note='commands take effect this late',
        doc='Commands take effect this late [s], to model a slow base. Large delays can destabilise the loop; keep '
        'it below command_timeout.',
    )
    noise_position_std: float = param(
        0.0,
        unit='m',
        range='[0, 10]',
        note='Gaussian noise on reported x, y (sets the pose covariance)',
        doc='Gaussian noise on the reported x and y [m] (the true pose is integrated without it). It also sets the '
        'reported pose covariance.',
    )
    noise_heading_std: float = param(
        0.0,
        unit='rad',
        range='[0, 3.2]',
        note='Gaussian noise on reported yaw',
        doc='Gaussian noise on the reported yaw [rad]; sets the yaw covariance.',
    )
    noise_seed: int = param(
        0,
        range='[0, 2147483647]',
        doc='Seed of the noise generator; the same seed gives the same noise sequence.',
    )
    linear_limiter: SpeedLimits = group(SpeedLimits, subs=PLANT_LIMITER['linear'])
    angular_limiter: SpeedLimits = group(SpeedLimits, subs=PLANT_LIMITER['angular'])
    motor_time_constant: float = param(
        0.0,
        unit='s',
        range='[0, 10]',
        note='first-order lag per wheel, 0 = ideal',
        doc='First-order lag of each wheel motor [s] (63 % of a speed step after one time constant); 0 = the '
        'wheels follow at once. Too small: the simulated base answers faster than the real one and the loop looks '
        'better damped than it is; too large: lag the real base does not have.',
    )
    motor_substeps: int = param(
        4,
        range='[1, 1000]',
        note='arcs per step while the wheel speeds change',
        doc='Arcs per plant step while a motor lag changes the wheel speeds. Too few: the true pose drifts by up '
        'to (|dv/dt| |omega| + |v| |domega/dt|) h^3 / 12 per arc of length h; more costs time.',
    )
    calibration_error: CalibrationError = group(
        CalibrationError, doc='true = nominal * (1 + error); the odometry uses the nominal geometry'
    )
    odometry: OdometryConfig = group(OdometryConfig)

    def __post_init__(self) -> None:
        check_ranges(self)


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
