"""Angle wrapping, Kanayama's error transform (paper Eq. 3) and its error dynamics."""

from __future__ import annotations

import math

from unicycle_abc_ros.core.types import Pose2D, TrackingError, Twist2D

__all__ = ['error_dynamics', 'robot_pose_from_error', 'tracking_error', 'wrap_angle']

_TWO_PI = 2.0 * math.pi


def wrap_angle(angle: float) -> float:
    """Wrap an angle [rad] to (-pi, pi]."""
    wrapped = math.remainder(angle, _TWO_PI)
    return math.pi if wrapped == -math.pi else wrapped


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
