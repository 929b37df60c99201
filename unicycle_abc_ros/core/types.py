"""Values with units. Hot-path values are NamedTuples; configuration is frozen dataclasses.

Conventions follow REP 103: SI units, x forward, y left, yaw positive counter-clockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

from unicycle_abc_ros.errors import ConfigError

__all__ = [
    'EstimatorConfig',
    'Gains',
    'KanayamaGains',
    'Limits',
    'Pose2D',
    'TrackingError',
    'Twist2D',
    'WheelGeometry',
    'WheelSpeeds',
]


class Pose2D(NamedTuple):
    """Planar pose in the odom frame."""

    x: float  # [m]
    y: float  # [m]
    theta: float  # [rad], yaw, CCW positive


class Twist2D(NamedTuple):
    """Unicycle body velocity: u1 = v, u2 = omega in the paper."""

    v: float  # [m/s], forward
    omega: float  # [rad/s], CCW positive


class TrackingError(NamedTuple):
    """Kanayama's error in the robot frame (paper Eq. 3)."""

    x_e: float  # [m], reference ahead of the robot
    y_e: float  # [m], reference left of the robot
    theta_e: float  # [rad], wrapped to (-pi, pi]


class WheelSpeeds(NamedTuple):
    """Angular speeds of the two driven wheels."""

    left: float  # [rad/s]
    right: float  # [rad/s]


def _require(cond: bool, msg: str) -> None:
    if not cond:
        raise ConfigError(msg)


def _positive_finite(obj: object, *names: str) -> None:
    for name in names:
        val = getattr(obj, name)
        _require(
            isinstance(val, (int, float)) and math.isfinite(val) and val > 0,
            f'{name} must be a finite number > 0, got {val!r}',
        )


def _positive_or_inf(obj: object, *names: str) -> None:
    for name in names:
        val = getattr(obj, name)
        _require(
            isinstance(val, (int, float)) and not math.isnan(val) and val > 0,
            f'{name} must be > 0 (inf means unlimited), got {val!r}',
        )


@dataclass(frozen=True)
class Gains:
    """Gains of the adaptive backstepping law (paper Eqs. 6, 7, 10, 11).

    The paper uses unit adaptation gains; ``gamma_*`` generalise Eqs. 7 and 11 to
    ``d(omega_hat)/dt = gamma_omega * theta_e`` and ``d(v_hat)/dt = gamma_v * (...)``.
    """

    k1: float = 1.25  # [1/s], orientation gain, Eq. 6
    k2: float = 3.5  # [1/s], backstepping gain, Eq. 10
    gamma_omega: float = 1.0  # [1/s^2], omega_hat adaptation gain, Eq. 7
    gamma_v: float = 1.0  # [1/s^2 per m], v_hat adaptation gain, Eq. 11

    def __post_init__(self) -> None:
        _positive_finite(self, 'k1', 'k2', 'gamma_omega', 'gamma_v')


@dataclass(frozen=True)
class KanayamaGains:
    """Gains of Kanayama et al. (1990). kx [1/s], ky [1/m^2], ktheta [1/m].

    Defaults follow Kanayama's critical-damping rule ``ktheta = 2 sqrt(ky)``.
    """

    kx: float = 1.0
    ky: float = 4.0
    ktheta: float = 4.0

    def __post_init__(self) -> None:
        _positive_finite(self, 'kx', 'ky', 'ktheta')


@dataclass(frozen=True)
class EstimatorConfig:
    """Initial values and optional box bounds of the estimates of v_r and omega_r.

    ``freeze_when_saturated``: while the commanded twist is scaled down by the limits, the
    plant is not driven by the law's u, so the Lyapunov-derived updates lose their meaning
    and would wind up. They are held instead (see README, "Saturation and adaptation").
    """

    v_hat0: float = 0.0  # [m/s]
    omega_hat0: float = 0.0  # [rad/s]
    v_hat_min: float = -math.inf  # [m/s]
    v_hat_max: float = math.inf  # [m/s]
    omega_hat_min: float = -math.inf  # [rad/s]
    omega_hat_max: float = math.inf  # [rad/s]
    freeze_when_saturated: bool = True

    def __post_init__(self) -> None:
        for name in ('v_hat0', 'omega_hat0'):
            val = getattr(self, name)
            _require(math.isfinite(val), f'{name} must be finite, got {val!r}')
        for lo, hi, init in (
            ('v_hat_min', 'v_hat_max', 'v_hat0'),
            ('omega_hat_min', 'omega_hat_max', 'omega_hat0'),
        ):
            a, b, x0 = getattr(self, lo), getattr(self, hi), getattr(self, init)
            _require(not (math.isnan(a) or math.isnan(b)), f'{lo}/{hi} must not be NaN')
            _require(a < b, f'{lo} must be < {hi}, got {a!r} >= {b!r}')
            _require(a <= x0 <= b, f'{init}={x0!r} must lie in [{lo}, {hi}] = [{a!r}, {b!r}]')


@dataclass(frozen=True)
class Limits:
    """Body and per-wheel speed limits. ``inf`` disables a limit."""

    max_linear: float = math.inf  # [m/s]
    max_angular: float = math.inf  # [rad/s]
    max_wheel: float = math.inf  # [rad/s], per wheel

    def __post_init__(self) -> None:
        _positive_or_inf(self, 'max_linear', 'max_angular', 'max_wheel')


@dataclass(frozen=True)
class WheelGeometry:
    """Differential-drive geometry. Defaults are a TurtleBot3 Burger."""

    wheel_radius: float = 0.033  # [m]
    wheel_separation: float = 0.160  # [m], between the wheel contact points

    def __post_init__(self) -> None:
        _positive_finite(self, 'wheel_radius', 'wheel_separation')


def dataclass_field_names(cls: type) -> tuple[str, ...]:
    """Field names of a config dataclass, for generating ROS parameter declarations."""
    return tuple(f.name for f in fields(cls))
