"""Differential-drive kinematics, exact unicycle integration and curvature-preserving saturation.

:func:`wheel_speeds`, :func:`twist_from_wheels`, :func:`saturate` and :func:`integrate_unicycle`
take floats or numpy arrays (twists and poses whose fields are (N,) arrays, limits and geometry
holding per-robot arrays, as the batched simulator and plant pass them) and run, element by element,
the float form's arithmetic: one formula for the scalar and the batched paths
(test/core/test_core_array_forms.py checks the two forms element by element). The first two are
operators only; the other two dispatch once, testing ``type(x) is not float`` before ``isinstance``
(the scalar loop's floats skip the slower call), and their float branch calls float code only.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from unicycle_abc_ros.core.geometry import _wrap_float, wrap_angle
from unicycle_abc_ros.core.types import Limits, Pose2D, Twist2D, WheelGeometry, WheelSpeeds

__all__ = ['SaturatedTwist', 'integrate_unicycle', 'motion_residual', 'saturate', 'twist_from_wheels', 'wheel_speeds']

_TAYLOR_BELOW = 1e-4  # [rad], |a| below which sinc(a) is 1 - a^2/6


def wheel_speeds(twist: Twist2D, geometry: WheelGeometry) -> WheelSpeeds:
    """Wheel angular speeds [rad/s] that realise ``twist``."""
    half = 0.5 * geometry.wheel_separation * twist.omega
    r = geometry.wheel_radius
    return WheelSpeeds((twist.v - half) / r, (twist.v + half) / r)


def twist_from_wheels(wheels: WheelSpeeds, geometry: WheelGeometry) -> Twist2D:
    """Body twist from wheel angular speeds [rad/s]; the inverse of :func:`wheel_speeds`."""
    r = geometry.wheel_radius
    return Twist2D(
        0.5 * r * (wheels.right + wheels.left),
        r * (wheels.right - wheels.left) / geometry.wheel_separation,
    )


class SaturatedTwist(NamedTuple):
    """A twist after limiting, with the common scale factor applied to it."""

    twist: Twist2D
    wheels: WheelSpeeds
    scale: float  # in [0, 1]; 1 means untouched (arrays: one per element)
    saturated: bool


def saturate(twist: Twist2D, limits: Limits, geometry: WheelGeometry) -> SaturatedTwist:
    """Scale v and omega by one factor so that every body and wheel limit holds.

    One common factor keeps the curvature omega/v, and hence the path the robot drives, and
    the ratio of the two wheel speeds. A non-finite twist becomes zero: stopping is the only
    safe reading of a command that has no value.

    With ``twist.v`` a numpy array, each element takes the steps below (each ``if`` a select);
    ``limits`` and ``geometry`` may then be any objects with the same attributes holding per-robot
    arrays. Its quotients by zero land only in discarded branches: the caller decides, with
    ``np.errstate``, whether numpy warns of them.
    """
    v, omega = twist
    if type(v) is not float and isinstance(v, np.ndarray):
        ok = np.isfinite(v) & np.isfinite(omega)
        wheels = wheel_speeds(twist, geometry)
        av, aw = np.abs(v), np.abs(omega)
        s = np.where(av > limits.max_linear, limits.max_linear / av, 1.0)
        s = np.where(aw * s > limits.max_angular, limits.max_angular / aw, s)
        aq = np.maximum(np.abs(wheels.left), np.abs(wheels.right))
        s = np.where(aq * s > limits.max_wheel, limits.max_wheel / aq, s)
        out = [v * s, omega * s, wheels.left * s, wheels.right * s]  # x * 1.0 is x: untouched elements keep their bits
        if not ok.all():
            s = np.where(ok, s, 0.0)
            out = list(np.where(ok, out, 0.0))  # not a comprehension: its closure would cost the float path
        return SaturatedTwist(Twist2D(out[0], out[1]), WheelSpeeds(out[2], out[3]), s, s != 1.0)
    if not (math.isfinite(v) and math.isfinite(omega)):
        return SaturatedTwist(Twist2D(0.0, 0.0), WheelSpeeds(0.0, 0.0), 0.0, True)
    wheels = wheel_speeds(twist, geometry)
    scale = 1.0
    av = abs(v)
    if av > limits.max_linear:
        scale = limits.max_linear / av
    aw = abs(omega)
    if aw * scale > limits.max_angular:
        scale = limits.max_angular / aw
    al, ar = abs(wheels.left), abs(wheels.right)
    aq = ar if ar > al else al  # max(al, ar) without the builtin call (every step runs it)
    if aq * scale > limits.max_wheel:
        scale = limits.max_wheel / aq
    if scale == 1.0:
        return SaturatedTwist(twist, wheels, 1.0, False)
    return SaturatedTwist(
        Twist2D(v * scale, omega * scale),
        WheelSpeeds(wheels.left * scale, wheels.right * scale),
        scale,
        True,
    )


def _sinc(a: float) -> float:
    # sin(a)/a, with the Taylor series where the quotient loses precision.
    if abs(a) < _TAYLOR_BELOW:
        return 1.0 - a * a / 6.0
    return math.sin(a) / a


def _sinc_array(a: Any) -> Any:
    # _sinc of each element: the same two branches, selected.
    small = np.abs(a) < _TAYLOR_BELOW
    if not small.any():  # the usual case: a turning robot's half-angle per step is far above it
        return np.sin(a) / a
    return np.where(small, 1.0 - a * a / 6.0, np.sin(a) / np.where(small, 1.0, a))


def integrate_unicycle(pose: Pose2D, twist: Twist2D, dt: float) -> Pose2D:
    """Exact solution of the unicycle (Eq. 1) for a twist held constant over ``dt`` [s].

    The robot drives a circular arc; its chord has length ``v dt sinc(omega dt / 2)`` and
    points along the mid-arc heading. The form is exact and stays accurate as omega -> 0. The
    fields of ``pose`` and ``twist``, and ``dt``, may be numpy arrays (broadcast together): each
    element's arc.
    """
    half = 0.5 * twist.omega * dt
    mid = pose.theta + half  # an array if the heading or the half-angle is
    if type(mid) is not float and isinstance(mid, np.ndarray):
        chord = twist.v * dt * _sinc_array(half)
        c, s = np.cos(mid), np.sin(mid)
        return Pose2D(pose.x + chord * c, pose.y + chord * s, wrap_angle(pose.theta + 2.0 * half))
    chord = twist.v * dt * _sinc(half)
    return Pose2D(pose.x + chord * math.cos(mid), pose.y + chord * math.sin(mid), _wrap_float(pose.theta + 2.0 * half))


def motion_residual(previous: Pose2D, twist: Twist2D, dt: float, current: Pose2D) -> tuple[float, float]:
    """How far ``current`` lies from where ``previous`` would be after driving ``twist`` for ``dt`` [s].

    Returns ``(distance [m], heading [rad])``, the heading difference wrapped to ``[0, pi]``. For
    consecutive samples of a unicycle that reports the twist it drove, both are zero (exactly, for
    a twist held over ``dt``); a sample that jumped (a teleport, a relocalisation, a corrupted pose)
    shows the size of the jump however fast the robot was moving.
    """
    predicted = integrate_unicycle(previous, twist, dt)
    distance = math.hypot(current.x - predicted.x, current.y - predicted.y)
    return distance, abs(wrap_angle(current.theta - predicted.theta))
