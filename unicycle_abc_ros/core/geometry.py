"""Angle wrapping, Kanayama's error transform (paper Eq. 3) and its error dynamics."""

from __future__ import annotations

import math

from unicycle_abc_ros.core.types import Pose2D, TrackingError, Twist2D

__all__ = [
    'error_dynamics', 'quaternion_from_yaw', 'robot_pose_from_error', 'tracking_error', 'wrap_angle',
    'yaw_from_quaternion',
]  # fmt: skip

_TWO_PI = 2.0 * math.pi


def wrap_angle(angle: float) -> float:
    """Wrap an angle [rad] to (-pi, pi]."""
    wrapped = math.remainder(angle, _TWO_PI)
    return math.pi if wrapped == -math.pi else wrapped


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw [rad] about +z of a quaternion, not necessarily normalised (REP 103)."""
    # Homogeneous form of atan2(2(wz + xy), 1 - 2(y^2 + z^2)): the common scale of q cancels.
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def quaternion_from_yaw(theta: float) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of a rotation by ``theta`` [rad] about +z."""
    return 0.0, 0.0, math.sin(0.5 * theta), math.cos(0.5 * theta)


def tracking_error(robot: Pose2D, reference: Pose2D) -> TrackingError:
    """Kanayama's error: the reference pose seen from the robot frame (Eq. 3).

    ``[x_e, y_e] = R(theta)^T [x_r - x, y_r - y]`` and ``theta_e = wrap(theta_r - theta)``.
    """
    dx = reference.x - robot.x
    dy = reference.y - robot.y
    c = math.cos(robot.theta)
    s = math.sin(robot.theta)
    return TrackingError(c * dx + s * dy, -s * dx + c * dy, wrap_angle(reference.theta - robot.theta))


def robot_pose_from_error(reference: Pose2D, error: TrackingError) -> Pose2D:
    """Invert :func:`tracking_error`: the robot pose that has ``error`` to ``reference``."""
    theta = wrap_angle(reference.theta - error.theta_e)
    c = math.cos(theta)
    s = math.sin(theta)
    return Pose2D(
        reference.x - (c * error.x_e - s * error.y_e),
        reference.y - (s * error.x_e + c * error.y_e),
        theta,
    )


def error_dynamics(error: TrackingError, command: Twist2D, reference: Twist2D) -> TrackingError:
    """Time derivative of the error (Eqs. 3a-3c) for the robot twist ``command``."""
    x_e, y_e, theta_e = error
    v, omega = command
    return TrackingError(
        omega * y_e - v + reference.v * math.cos(theta_e),
        -omega * x_e + reference.v * math.sin(theta_e),
        reference.omega - omega,
    )
