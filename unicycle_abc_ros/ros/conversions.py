"""The one module that converts ROS messages to and from core types.

Everything else in the package sees :class:`~unicycle_abc_ros.core.Pose2D`,
:class:`~unicycle_abc_ros.core.Twist2D` and friends, never a message. Planar conventions follow
REP 103/105: yaw about +z, ``twist.linear.x`` is v and ``twist.angular.z`` is omega, both in the
child (body) frame.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping, Sequence
from typing import NamedTuple

from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from unicycle_abc_ros.contract import CONTROLLER_STATE_FIELDS, pose_covariance, twist_covariance
from unicycle_abc_ros.core.controller import ControllerConfig, config_to_dict
from unicycle_abc_ros.core.geometry import quaternion_from_yaw, yaw_from_quaternion
from unicycle_abc_ros.core.loop import ControllerState
from unicycle_abc_ros.core.types import Pose2D, Twist2D, WheelSpeeds
from unicycle_abc_ros.faults import OdomRecord

__all__ = [
    'OdometrySample',
    'clock_msg',
    'config_msg',
    'controller_state_from_msg',
    'controller_state_msg',
    'float64_array_msg',
    'ns_to_time_msg',
    'odom_record',
    'odometry_from_pose',
    'odometry_from_record',
    'odometry_msg',
    'odometry_problem',
    'odometry_sample',
    'path_msg',
    'pose_covariance',
    'pose_stamped_msg',
    'quaternion_from_yaw',
    'time_msg_to_ns',
    'time_msg_to_sec',
    'twist_covariance',
    'twist_from_msg',
    'twist_msg',
    'twist_stamped_msg',
    'wheel_joint_state',
    'yaw_from_quaternion',
]

_NS = 1_000_000_000


class OdometrySample(NamedTuple):
    """The planar content of a nav_msgs/Odometry message."""

    pose: Pose2D
    twist: Twist2D  # body frame: (linear.x, angular.z)
    stamp_ns: int  # header stamp [ns]


def time_msg_to_ns(stamp: TimeMsg) -> int:
    return stamp.sec * _NS + stamp.nanosec


def time_msg_to_sec(stamp: TimeMsg) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def ns_to_time_msg(t_ns: int) -> TimeMsg:
    sec, nanosec = divmod(int(t_ns), _NS)
    return TimeMsg(sec=sec, nanosec=nanosec)


def odometry_sample(msg: Odometry) -> OdometrySample | None:
    """Pose, twist and stamp of ``msg``; ``None`` when any field the controller could read is unusable.

    Unusable means a non-finite number anywhere in the pose, orientation or twist (all six axes
    each), or an orientation quaternion of zero length, which has no yaw.
    """
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    lin = msg.twist.twist.linear
    ang = msg.twist.twist.angular
    values = (p.x, p.y, p.z, q.x, q.y, q.z, q.w, lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
    if not all(math.isfinite(v) for v in values):
        return None
    if q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w < 1e-12:
        return None
    pose = Pose2D(p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))
    return OdometrySample(pose, Twist2D(lin.x, ang.z), time_msg_to_ns(msg.header.stamp))


def odometry_from_pose(msg: PoseStamped) -> Odometry:
    """``msg`` as an Odometry with a zero twist: a target's pose goes through the odometry's checks."""
    odom = Odometry()
    odom.header = msg.header
    odom.pose.pose = msg.pose
    return odom


def odometry_problem(msg: Odometry, quaternion_tolerance: float) -> tuple[str, str] | None:
    """Why a controller must not use ``msg``, as ``(fault, detail)``; ``None`` when it is usable.

    The fault names the field family: ``non-finite position``, ``non-finite orientation``,
    ``non-finite twist`` (any of the three, or six, axes), or ``non-unit quaternion`` when
    ``| |q| - 1 |`` exceeds ``quaternion_tolerance``. Within the tolerance the quaternion is
    usable: :func:`yaw_from_quaternion` is homogeneous, so the yaw is that of ``q / |q|``.
    """
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    lin = msg.twist.twist.linear
    ang = msg.twist.twist.angular
    for family, values in (
        ('position', (p.x, p.y, p.z)),
        ('orientation', (q.x, q.y, q.z, q.w)),
        ('twist', (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)),
    ):
        if not all(math.isfinite(v) for v in values):
            return f'non-finite {family}', f'{family} {tuple(values)}'
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if not abs(norm - 1.0) <= quaternion_tolerance:
        return 'non-unit quaternion', f'|q| = {norm:.4g}, beyond quaternion_tolerance = {quaternion_tolerance:g} of 1'
    return None


def odom_record(msg: Odometry) -> OdomRecord:
    """The fields of ``msg`` that :mod:`unicycle_abc_ros.faults` acts on."""
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    return OdomRecord(
        time_msg_to_ns(msg.header.stamp),
        msg.header.frame_id,
        p.x,
        p.y,
        q.x,
        q.y,
        q.z,
        q.w,
        msg.twist.twist.linear.x,
        msg.twist.twist.angular.z,
    )


def odometry_from_record(record: OdomRecord, template: Odometry) -> Odometry:
    """A copy of ``template`` with the fields of ``record``; every other field is kept."""
    msg = copy.deepcopy(template)
    msg.header.stamp = ns_to_time_msg(record.stamp_ns)
    msg.header.frame_id = record.frame_id
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    p.x, p.y = float(record.x), float(record.y)
    q.x, q.y, q.z, q.w = float(record.qx), float(record.qy), float(record.qz), float(record.qw)
    msg.twist.twist.linear.x = float(record.v)
    msg.twist.twist.angular.z = float(record.omega)
    return msg


def odometry_msg(
    pose: Pose2D,
    twist: Twist2D,
    stamp: TimeMsg,
    frame_id: str,
    child_frame_id: str,
    pose_cov: Sequence[float] | None = None,
    twist_cov: Sequence[float] | None = None,
) -> Odometry:
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(pose.x)
    msg.pose.pose.position.y = float(pose.y)
    qx, qy, qz, qw = quaternion_from_yaw(pose.theta)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    msg.twist.twist.linear.x = float(twist.v)
    msg.twist.twist.angular.z = float(twist.omega)
    if pose_cov is not None:
        msg.pose.covariance = [float(c) for c in pose_cov]
    if twist_cov is not None:
        msg.twist.covariance = [float(c) for c in twist_cov]
    return msg


def pose_stamped_msg(t_ns: int, pose: Pose2D, frame_id: str) -> PoseStamped:
    ps = PoseStamped()
    ps.header.stamp = ns_to_time_msg(t_ns)
    ps.header.frame_id = frame_id
    ps.pose.position.x = float(pose.x)
    ps.pose.position.y = float(pose.y)
    o = ps.pose.orientation
    o.x, o.y, o.z, o.w = quaternion_from_yaw(pose.theta)
    return ps


def path_msg(poses: Sequence[tuple[int, Pose2D] | PoseStamped], stamp: TimeMsg, frame_id: str) -> Path:
    """A nav_msgs/Path of ``(stamp [ns], pose)`` pairs (or ready PoseStamped), each pose stamped with its instant."""
    msg = Path()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.poses = [p if isinstance(p, PoseStamped) else pose_stamped_msg(*p, frame_id) for p in poses]
    return msg


def twist_from_msg(msg: Twist) -> Twist2D:
    """(v, omega) of a geometry_msgs/Twist; the caller checks finiteness."""
    return Twist2D(msg.linear.x, msg.angular.z)


def twist_msg(cmd: Twist2D) -> Twist:
    msg = Twist()
    msg.linear.x = float(cmd.v)
    msg.angular.z = float(cmd.omega)
    return msg


def twist_stamped_msg(cmd: Twist2D, stamp: TimeMsg, frame_id: str) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.twist = twist_msg(cmd)
    return msg


def wheel_joint_state(wheels: WheelSpeeds, names: Sequence[str], stamp: TimeMsg) -> JointState:
    """Wheel speeds as JointState velocities [rad/s], in the order (left, right)."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(names)
    msg.velocity = [float(wheels.left), float(wheels.right)]
    return msg


def float64_array_msg(wheels: WheelSpeeds) -> Float64MultiArray:
    """``[left, right]`` [rad/s], the command layout of a JointGroupVelocityController."""
    return Float64MultiArray(data=[float(wheels.left), float(wheels.right)])


def controller_state_msg(values: ControllerState | Mapping[str, float], stamp: TimeMsg) -> JointState:
    """The controller's diagnostics: ``name`` = :data:`CONTROLLER_STATE_FIELDS`, ``position`` = values
    (a :class:`~unicycle_abc_ros.core.loop.ControllerState`, or a mapping with every field)."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(CONTROLLER_STATE_FIELDS)
    if isinstance(values, ControllerState):
        msg.position = [float(v) for v in values]
    else:
        msg.position = [float(values[name]) for name in CONTROLLER_STATE_FIELDS]
    return msg


def controller_state_from_msg(msg: JointState) -> dict[str, float]:
    """Inverse of :func:`controller_state_msg`, looked up by name so that field order cannot mislead."""
    return dict(zip(msg.name, msg.position, strict=False))


def config_msg(config: ControllerConfig, **extra: object) -> String:
    """JSON of :func:`~unicycle_abc_ros.core.config_to_dict` plus shell settings such as ``rate_hz``."""
    data = config_to_dict(config)
    data.update(extra)
    return String(data=json.dumps(data, sort_keys=True))


def clock_msg(t_ns: int) -> Clock:
    return Clock(clock=ns_to_time_msg(t_ns))
