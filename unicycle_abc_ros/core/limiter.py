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

from unicycle_abc_ros.core.schema import check_ranges, param

__all__ = [
    'CONTROLLER_LIMITER',
    'PLANT_LIMITER',
    'SpeedLimits',
    'limit_acceleration',
    'limit_jerk',
    'limit_speed',
    'limit_velocity',
]


_EFFECT = {
    'velocity': 'the base never exceeds it, so the law sees a smaller twist than it asked',
    'acceleration': 'the base answers a step in the command over several steps',
    'jerk': 'the acceleration itself ramps (as diff_drive_controller: the per-step bound is 2 dt^2 jerk)',
}


def _limit(side: str, kind: str, unit: str, rule: str) -> Any:
    """One bound of one axis; ``{u}`` (m or rad) and ``{what}`` (v or omega) are the axis's, ``{wrong}``
    what a wrong value does where the group is used (the simulated base, the controller)."""
    upper = side == 'max'
    closed = kind == 'velocity'  # a velocity bound may be 0 (the base stands still), the others not
    return param(
        math.inf if upper else -math.inf,
        unit=unit,
        range=('[0, inf]' if closed else '(0, inf]') if upper else ('[-inf, 0]' if closed else '[-inf, 0)'),
        note=rule,
        doc=f"{side.capitalize()} {kind} of {{what}} [{{unit}}] in the base's speed limiter, applied to {{what}} "
        f'alone (the curvature changes when only one axis is limited); {"" if upper else "-"}.inf = no limit. '
        f'Set: {_EFFECT[kind]}. Wrong: {{wrong}}.',
    )


#: The ``subs`` of a SpeedLimits group, per axis, in the plant and in the controller.
PLANT_LIMITER = {
    axis: {'u': u, 'what': what, 'wrong': 'the simulated base is more or less agile than the real one'}
    for axis, u, what in (('linear', 'm', 'v'), ('angular', 'rad', 'omega'))
}
CONTROLLER_LIMITER = {
    axis: {
        'u': u,
        'what': what,
        'wrong': "the command published is not what the base does; set it to the base's own (its profile)",
    }
    for axis, u, what in (('linear', 'm', 'v'), ('angular', 'rad', 'omega'))
}

_STAND = 'min_velocity <= 0 <= max_velocity: the base can stand still'
_START = 'min_acceleration < 0 < max_acceleration: the base can start and stop'
_RAMP = 'min_jerk < 0 < max_jerk: the base can start and stop'


@dataclass(frozen=True)
class SpeedLimits:
    """Limits of one axis (linear x or angular z); ``+-inf`` = no limit.

    Units: velocity [m/s] or [rad/s], acceleration [m/s^2] or [rad/s^2], jerk [m/s^3] or
    [rad/s^3]. ``min_velocity <= 0 <= max_velocity`` (the base must be able to stand still),
    ``min_* < 0 < max_*`` for acceleration and jerk (it must be able to start and stop): the
    declared ranges say so, one bound at a time.
    """

    max_velocity: float = _limit('max', 'velocity', '{u}/s', _STAND)
    min_velocity: float = _limit('min', 'velocity', '{u}/s', _STAND)
    max_acceleration: float = _limit('max', 'acceleration', '{u}/s^2', _START)
    min_acceleration: float = _limit('min', 'acceleration', '{u}/s^2', _START)
    max_jerk: float = _limit('max', 'jerk', '{u}/s^3', _RAMP)
    min_jerk: float = _limit('min', 'jerk', '{u}/s^3', _RAMP)

    def __post_init__(self) -> None:
        check_ranges(self)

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
