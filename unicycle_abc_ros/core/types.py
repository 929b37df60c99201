"""Values with units. Hot-path values are NamedTuples; configuration is frozen dataclasses.

Conventions follow REP 103: SI units, x forward, y left, yaw positive counter-clockwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

from unicycle_abc_ros.core.schema import check_ranges, param
from unicycle_abc_ros.errors import ConfigError

__all__ = [
    'ANTI_WINDUP',
    'CompositeGains',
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


@dataclass(frozen=True)
class Gains:
    """Gains of the adaptive backstepping law (paper Eqs. 6, 7, 10, 11).

    The paper uses unit adaptation gains; ``gamma_*`` generalise Eqs. 7 and 11 to
    ``d(omega_hat)/dt = gamma_omega * theta_e`` and ``d(v_hat)/dt = gamma_v * (...)``. The lower
    bound 1e-6 (not 0) is also where the tuner's log10 search starts.
    """

    k1: float = param(
        1.25,
        unit='1/s',
        range='[1e-6, 100]',
        doc='Orientation gain k1 [1/s], Eq. 6. Too low: theta_e decays slowly; too high: large turn rates and '
        'early saturation.',
    )
    k2: float = param(
        3.5,
        unit='1/s',
        range='[1e-6, 100]',
        doc='Backstepping gain k2 [1/s], Eq. 10. Too low: z = x_e - phi decays slowly; too high: large, '
        'noise-sensitive forward commands.',
    )
    gamma_omega: float = param(
        1.0,
        unit='1/s^2',
        range='[1e-6, 100]',
        doc='Adaptation gain of omega_hat [1/s^2], Eq. 7. Too high: omega_hat overshoots and oscillates; too low: '
        'omega_hat converges slowly.',
    )
    gamma_v: float = param(
        1.0,
        unit='1/(s^2 m)',
        range='[1e-6, 100]',
        doc='Adaptation gain of v_hat [1/(s^2 m)], Eq. 11. Too high: v_hat oscillates; too low: v_hat converges '
        'slowly and x_e lingers.',
    )

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class KanayamaGains:
    """Gains of Kanayama et al. (1990). Defaults follow the critical-damping rule ``ktheta = 2 sqrt(ky)``."""

    kx: float = param(
        1.0, unit='1/s', range='[1e-6, 100]', doc='Kanayama kx [1/s]. Too low: x_e decays slowly (law=kanayama only).'
    )
    ky: float = param(
        4.0,
        unit='1/m^2',
        range='[1e-6, 100]',
        doc='Kanayama ky [1/m^2]. Too high: the robot weaves onto the path (law=kanayama only).',
    )
    ktheta: float = param(
        4.0,
        unit='1/m',
        range='[1e-6, 100]',
        doc='Kanayama ktheta [1/m]. Below 2 sqrt(ky): under-damped heading (law=kanayama only).',
    )

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class CompositeGains:
    """Adaptation of the composite law: corrections of the estimated twist from the tracking error."""

    gamma_v: float = param(
        3.0,
        unit='1/s',
        range='[0, 100]',
        doc='Rate [1/s per m] at which the speed correction integrates x_e cos(theta_e) + y_e sin(theta_e) '
        "(law=composite). 0: certainty equivalence on the estimator's twist.",
    )
    gamma_omega: float = param(
        0.3,
        unit='1/s',
        range='[0, 100]',
        doc='Rate [1/s] at which the turn-rate correction integrates sin(theta_e) / ky (law=composite).',
    )
    leak: float = param(
        2.0,
        unit='1/s',
        range='[1e-3, 100]',
        doc='Rate [1/s] at which both corrections decay toward 0, the estimator (law=composite): the term that makes '
        'the equilibrium unique. Smaller: more of a lagging estimate corrected, slower to forget.',
    )

    def __post_init__(self) -> None:
        check_ranges(self)


#: :attr:`EstimatorConfig.anti_windup`'s choices.
ANTI_WINDUP = ('hedge', 'freeze', 'off')


@dataclass(frozen=True)
class EstimatorConfig:
    """Initial values and optional box bounds of the estimates of v_r and omega_r.

    ``anti_windup``: what the estimates do while a limit (the velocity and wheel clip, the speed
    limiter's acceleration and jerk) keeps the law's command from the base. ``hedge`` (default)
    adapts on the errors with the shortfall's own effect taken out, so the Lyapunov argument holds
    whatever the limits (:func:`~unicycle_abc_ros.core.laws.hedge_rates`); ``freeze`` holds them
    while any limit acts; ``off`` lets them wind up, for comparison (see README, "Saturation and
    adaptation").
    """

    v_hat0: float = param(
        0.0,
        unit='m/s',
        range='[-100, 100]',
        note='initial v_hat and the value reset restores',
        doc='Initial estimate of v_r [m/s], also the value the reset service restores. Far off: a larger '
        'transient. Must lie within [v_hat_min, v_hat_max].',
    )
    omega_hat0: float = param(
        0.0,
        unit='rad/s',
        range='[-100, 100]',
        doc='Initial estimate of omega_r [rad/s], also restored by reset. Starting at 0 puts w_bar near zero, '
        'into the singularity band. Must lie within [omega_hat_min, omega_hat_max].',
    )
    v_hat_min: float = param(
        -math.inf,
        unit='m/s',
        range='[-inf, inf]',
        doc='Lower bound of v_hat [m/s]; -.inf = unbounded. Above the true v_r: v_hat can never converge.',
    )
    v_hat_max: float = param(
        math.inf,
        unit='m/s',
        range='[-inf, inf]',
        doc='Upper bound of v_hat [m/s]; .inf = unbounded. Below the true v_r: v_hat can never converge.',
    )
    omega_hat_min: float = param(
        -math.inf,
        unit='rad/s',
        range='[-inf, inf]',
        doc='Lower bound of omega_hat [rad/s]; -.inf = unbounded. Above the true omega_r: no convergence.',
    )
    omega_hat_max: float = param(
        math.inf,
        unit='rad/s',
        range='[-inf, inf]',
        doc='Upper bound of omega_hat [rad/s]; .inf = unbounded. Below the true omega_r: no convergence.',
    )
    anti_windup: str = param(
        'hedge',
        choices=ANTI_WINDUP,
        doc='What the estimates do while a limit (velocity, wheel, acceleration, jerk) keeps the command from the '
        'base. hedge: adapt on the errors minus what the shortfall itself caused (exact Lyapunov decrease at any '
        'limit). freeze: hold the estimates while any limit acts (no learning while limited). off: adapt on the raw '
        'errors; the estimates wind up under limits, for comparison only.',
    )

    def __post_init__(self) -> None:
        check_ranges(self)
        aw = self.anti_windup
        _require(aw in ANTI_WINDUP, f'anti_windup must be one of {", ".join(ANTI_WINDUP)}; got {aw!r}')
        for lo, hi, init in (
            ('v_hat_min', 'v_hat_max', 'v_hat0'),
            ('omega_hat_min', 'omega_hat_max', 'omega_hat0'),
        ):
            a, b, x0 = getattr(self, lo), getattr(self, hi), getattr(self, init)
            _require(a < b, f'{lo} must be < {hi}, got {a!r} >= {b!r}')
            _require(a <= x0 <= b, f'{init}={x0!r} must lie in [{lo}, {hi}] = [{a!r}, {b!r}]')


@dataclass(frozen=True)
class Limits:
    """Body and per-wheel speed limits. ``inf`` disables a limit."""

    max_linear: float = param(
        math.inf,
        unit='m/s',
        range='(0, inf]',
        doc='Body speed limit |v| [m/s]; .inf = unlimited. Too high: the command exceeds what the base can do and '
        'the base clips it, which bends the path. Too low: tracking lags (the estimates do not wind up: estimator.anti_windup).',
    )
    max_angular: float = param(
        math.inf,
        unit='rad/s',
        range='(0, inf]',
        doc='Body turn-rate limit |omega| [rad/s]; .inf = unlimited. Wrong for the same reasons as max_linear; '
        'both wheels are scaled by one factor so the commanded curvature is kept.',
    )
    max_wheel: float = param(
        math.inf,
        unit='rad/s',
        range='(0, inf]',
        note='per wheel',
        doc='Per-wheel speed limit [rad/s]; .inf = unlimited. Too high: a real wheel saturates on its own and the '
        'robot leaves the commanded arc.',
    )

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class WheelGeometry:
    """Differential-drive geometry. Defaults are a TurtleBot3 Burger.

    Any finite positive size is valid: the kinematics are scale-free (the property tests use up to 100 m).
    """

    wheel_radius: float = param(
        0.033,
        unit='m',
        range='(0, inf)',
        doc='Wheel radius [m]. Wrong: wheel_speeds (and the wheel limit) are off by the same factor, so a real '
        'base drives too fast or too slow.',
    )
    wheel_separation: float = param(
        0.160,
        unit='m',
        range='(0, inf)',
        doc='Distance between the wheel contact points [m]. Wrong: every turn is under- or over-steered in '
        'wheel_speeds, and the wheel limit binds at the wrong turn rate.',
    )

    def __post_init__(self) -> None:
        check_ranges(self)


def dataclass_field_names(cls: type) -> tuple[str, ...]:
    """Field names of a config dataclass, for generating ROS parameter declarations."""
    return tuple(f.name for f in fields(cls))
