"""Angle wrapping, Kanayama's error transform (paper Eq. 3) and its error dynamics.

:func:`wrap_angle`, :func:`tracking_error` and :func:`robot_pose_from_error` take floats or numpy
arrays (the batched simulator passes poses whose fields are (N,) arrays) and run, element by
element, the float form's arithmetic: one formula for the scalar and the batched paths, equal to the
bit where numpy's sin and cos round as ``math``'s do (test/core/test_core_array_forms.py). Each
dispatches once, testing ``type(x) is not float`` before ``isinstance`` (the scalar loop's floats
skip the slower call), and its float branch calls float code only.
"""

from __future__ import annotations

import math
from typing import Any, overload

import numpy as np

from unicycle_abc_ros.core.types import Pose2D, TrackingError, Twist2D

__all__ = [
    'error_dynamics',
    'quaternion_from_yaw',
    'robot_pose_from_error',
    'tracking_error',
    'wrap_angle',
    'yaw_from_quaternion',
]

_TWO_PI = 2.0 * math.pi


@overload
def wrap_angle(angle: float) -> float: ...
@overload
def wrap_angle(angle: np.ndarray) -> np.ndarray: ...
def wrap_angle(angle: Any) -> Any:
    """Wrap an angle [rad] to (-pi, pi]: a float, or each element of a numpy array.

    The float form is the IEEE remainder. The array form computes the same value exactly: ``fmod``
    is exact, and moving its result (in (-2 pi, 2 pi)) by one period into (-pi, pi] is exact too
    (Sterbenz), where ``pi - mod(pi - a, 2 pi)`` would round twice. A non-finite angle raises
    ValueError as a float and gives NaN in an array.
    """
    if type(angle) is not float and isinstance(angle, np.ndarray):
        r = np.fmod(angle, _TWO_PI)
        r = np.where(r > math.pi, r - _TWO_PI, r)
        return np.where(r <= -math.pi, r + _TWO_PI, r)
    return _wrap_float(angle)


def _wrap_float(angle: float) -> float:
    # wrap_angle's float form, which core's float branches call without dispatching again.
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

    ``[x_e, y_e] = R(theta)^T [x_r - x, y_r - y]`` and ``theta_e = wrap(theta_r - theta)``. The
    poses' fields may be numpy arrays (broadcast together): the error of each element.
    """
    dx = reference.x - robot.x
    dy = reference.y - robot.y
    theta = robot.theta
    dtheta = reference.theta - theta  # an array if either heading is
    c: Any
    s: Any
    theta_e: Any
    if type(dtheta) is not float and isinstance(dtheta, np.ndarray):
        c, s, theta_e = np.cos(theta), np.sin(theta), wrap_angle(dtheta)
    else:
        c, s, theta_e = math.cos(theta), math.sin(theta), _wrap_float(dtheta)
    return TrackingError(c * dx + s * dy, -s * dx + c * dy, theta_e)


def robot_pose_from_error(reference: Pose2D, error: TrackingError) -> Pose2D:
    """Invert :func:`tracking_error`: the robot pose that has ``error`` to ``reference`` (arrays: each)."""
    theta = wrap_angle(reference.theta - error.theta_e)
    c: Any
    s: Any
    if type(theta) is not float and isinstance(theta, np.ndarray):
        c, s = np.cos(theta), np.sin(theta)
    else:
        c, s = math.cos(theta), math.sin(theta)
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
