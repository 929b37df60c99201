"""Velocity, acceleration and jerk limiting, as ros2_controllers' diff_drive_controller applies it.

A port of ``diff_drive_controller::SpeedLimiter`` (``diff_drive_controller/src/speed_limiter.cpp``
and ``include/diff_drive_controller/speed_limiter.hpp``, the Humble/Jazzy-era version) and of the
way ``DiffDriveController::update`` calls it. In every update the controller limits the linear and
the angular command **separately**, each against the two previous *limited* commands, which it
keeps in a two-element queue initialised with zeros::

    limiter_linear_.limit(linear_command, last.linear.x, second_to_last.linear.x, period);
    limiter_angular_.limit(angular_command, last.angular.z, second_to_last.angular.z, period);
    previous_commands_.pop(); previous_commands_.emplace(command);   // the limited command

``limit(v, v0, v1, dt)`` applies, in this order,

1. jerk: ``dv = v - v0``, ``dv0 = v0 - v1``, ``v = v0 + dv0 + clamp(dv - dv0, 2 dt^2 min_jerk,
   2 dt^2 max_jerk)`` (the factor 2 is the C++ code's ``dt2 = 2. * dt * dt``: the bound on the
   change of the per-step acceleration is twice ``max_jerk * dt``);
2. acceleration: ``v = v0 + clamp(v - v0, min_acceleration dt, max_acceleration dt)``;
3. velocity: ``v = clamp(v, min_velocity, max_velocity)``.

A limit is active when it is finite (the C++ ``has_*_limits`` flags); ``inf`` / ``-inf`` switch it
off, as everywhere in this package. The C++ constructor defaults a missing ``min_*`` to ``-max_*``;
here both bounds are given explicitly.

**Limiting v and omega separately changes the curvature** ``omega / v``: when only one of them hits
its limit (e.g. the speed is accelerating but the turn rate is already where it was asked), the
base drives a tighter or wider arc than commanded, unlike :func:`~unicycle_abc_ros.core.kinematics.
saturate`, which scales both by one factor. The tracking law sees that as a disturbance.

Every function works on floats and on numpy arrays alike (one robot or a batch), so the scalar
plant and the batched plant run the same arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from unicycle_abc_ros.errors import ConfigError

__all__ = ['SpeedLimits', 'limit_acceleration', 'limit_jerk', 'limit_speed', 'limit_velocity']


@dataclass(frozen=True)
class SpeedLimits:
    """Limits of one axis (linear x [m/s...] or angular z [rad/s...]); ``+-inf`` = no limit.

    Units: velocity [m/s] or [rad/s], acceleration [m/s^2] or [rad/s^2], jerk [m/s^3] or
    [rad/s^3]. ``min_velocity <= 0 <= max_velocity`` (the base must be able to stand still),
    ``min_* < 0 < max_*`` for acceleration and jerk (it must be able to start and stop).
    """

    max_velocity: float = math.inf
    min_velocity: float = -math.inf
    max_acceleration: float = math.inf
    min_acceleration: float = -math.inf
    max_jerk: float = math.inf
    min_jerk: float = -math.inf

    def __post_init__(self) -> None:
        for name in ('max_velocity', 'min_velocity', 'max_acceleration', 'min_acceleration', 'max_jerk', 'min_jerk'):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and not isinstance(val, bool) and not math.isnan(val)):
                msg = f'{name} must be a number (inf: no limit), got {val!r}'
                raise ConfigError(msg)
        if not self.min_velocity <= 0.0 <= self.max_velocity:
            msg = f'need min_velocity <= 0 <= max_velocity, got {self.min_velocity!r}, {self.max_velocity!r}'
            raise ConfigError(msg)
        for kind in ('acceleration', 'jerk'):
            lo, hi = getattr(self, f'min_{kind}'), getattr(self, f'max_{kind}')
            if not lo < 0.0 < hi:
                msg = f'need min_{kind} < 0 < max_{kind}, got {lo!r}, {hi!r}'
                raise ConfigError(msg)

    @property
    def active(self) -> bool:
        """Whether any limit is finite (otherwise :func:`limit_speed` returns its input unchanged)."""
        return not all(math.isinf(getattr(self, f)) for f in self.__dataclass_fields__)


def _clamp(x: Any, lo: Any, hi: Any) -> Any:
    # std::clamp(x, lo, hi) for lo <= hi; elementwise for arrays. Infinite bounds leave x exact.
    return np.minimum(np.maximum(x, lo), hi)


def limit_velocity(v: Any, min_velocity: Any, max_velocity: Any) -> Any:
    """``SpeedLimiter::limit_velocity``: clamp ``v`` to ``[min_velocity, max_velocity]``."""
    return _clamp(v, min_velocity, max_velocity)


def limit_acceleration(v: Any, v0: Any, dt: float, min_acceleration: Any, max_acceleration: Any) -> Any:
    """``SpeedLimiter::limit_acceleration``: ``v0 + clamp(v - v0, min_acc dt, max_acc dt)``.

    An infinite bound is skipped rather than multiplied (``inf * dt`` is fine, but ``v0 + (v - v0)``
    need not equal ``v`` bit for bit, so an inactive limit must not touch ``v``).
    """
    limited = v0 + _clamp(v - v0, min_acceleration * dt, max_acceleration * dt)
    active = np.isfinite(min_acceleration) | np.isfinite(max_acceleration)
    return np.where(active, limited, v)


def limit_jerk(v: Any, v0: Any, v1: Any, dt: float, min_jerk: Any, max_jerk: Any) -> Any:
    """``SpeedLimiter::limit_jerk``: ``v0 + dv0 + clamp(dv - dv0, 2 dt^2 min_jerk, 2 dt^2 max_jerk)``.

    ``dv = v - v0`` is the velocity change this step, ``dv0 = v0 - v1`` the previous step's; the
    factor 2 in ``dt2 = 2 dt^2`` is the C++ code's, kept so that the port limits as the base does.
    """
    dv0 = v0 - v1
    dt2 = 2.0 * dt * dt
    limited = v0 + dv0 + _clamp((v - v0) - dv0, min_jerk * dt2, max_jerk * dt2)
    active = np.isfinite(min_jerk) | np.isfinite(max_jerk)
    return np.where(active, limited, v)


def limit_speed(v: Any, v0: Any, v1: Any, dt: float, limits: Any) -> Any:
    """``SpeedLimiter::limit(v, v0, v1, dt)``: jerk, then acceleration, then velocity.

    ``v0`` is the previous limited command, ``v1`` the one before it, ``dt`` [s] the update period.
    ``limits`` is a :class:`SpeedLimits` or any object with the same attributes holding per-robot
    arrays. Returns the limited command (a float for float inputs).
    """
    out = limit_jerk(v, v0, v1, dt, limits.min_jerk, limits.max_jerk)
    out = limit_acceleration(out, v0, dt, limits.min_acceleration, limits.max_acceleration)
    out = limit_velocity(out, limits.min_velocity, limits.max_velocity)
    return float(out) if np.ndim(out) == 0 else out
