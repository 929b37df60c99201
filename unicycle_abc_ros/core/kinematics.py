"""Differential-drive kinematics, exact unicycle integration and curvature-preserving saturation."""

from __future__ import annotations

import math
from typing import NamedTuple

from unicycle_abc_ros.core.geometry import wrap_angle
from unicycle_abc_ros.core.types import Limits, Pose2D, Twist2D, WheelGeometry, WheelSpeeds

__all__ = ['SaturatedTwist', 'integrate_unicycle', 'motion_residual', 'saturate', 'twist_from_wheels', 'wheel_speeds']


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
    scale: float  # in [0, 1]; 1 means untouched
    saturated: bool


def saturate(twist: Twist2D, limits: Limits, geometry: WheelGeometry) -> SaturatedTwist:
    """Scale v and omega by one factor so that every body and wheel limit holds.

    One common factor keeps the curvature omega/v, and hence the path the robot drives, and
    the ratio of the two wheel speeds. A non-finite twist becomes zero: stopping is the only
    safe reading of a command that has no value.
    """
    v, omega = twist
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
    aq = max(abs(wheels.left), abs(wheels.right))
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
    if abs(a) < 1e-4:
        return 1.0 - a * a / 6.0
    return math.sin(a) / a


def integrate_unicycle(pose: Pose2D, twist: Twist2D, dt: float) -> Pose2D:
    """Exact solution of the unicycle (Eq. 1) for a twist held constant over ``dt`` [s].

    The robot drives a circular arc; its chord has length ``v dt sinc(omega dt / 2)`` and
    points along the mid-arc heading. The form is exact and stays accurate as omega -> 0.
    """
    half = 0.5 * twist.omega * dt
    chord = twist.v * dt * _sinc(half)
    mid = pose.theta + half
    return Pose2D(
        pose.x + chord * math.cos(mid),
        pose.y + chord * math.sin(mid),
        wrap_angle(pose.theta + 2.0 * half),
    )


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
