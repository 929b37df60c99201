"""Writing runs of core values into rosbag2 directories with MCAP storage, without rclpy.

The simulator writes the same topics and types as a live run (see :mod:`contract`), so one
analysis serves both, and :mod:`.reader` reads back exactly what this writes. Messages are built
and serialised with rosbags' Jazzy typestore.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from unicycle_abc_ros import contract
from unicycle_abc_ros.core.types import Pose2D, Twist2D, WheelSpeeds
from unicycle_abc_ros.errors import BagError

__all__ = ['TYPESTORE', 'RunBagWriter', 'qos_profile']

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_T = TYPESTORE.types
_INFINITE = QosTime(0x7FFFFFFF, 0xFFFFFFFF)  # rmw's "infinite" duration, as rosbag2 writes it


def qos_profile(*, reliable: bool = True, transient_local: bool = False, depth: int = 10) -> Qos:
    """An offered QoS profile for ``metadata.yaml``, as rosbag2 records it."""
    return Qos(
        QosHistory.KEEP_LAST,
        depth,
        QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        _INFINITE,
        _INFINITE,
        QosLiveliness.AUTOMATIC,
        _INFINITE,
        False,
    )


def _stamp(t_ns: int):
    return _T['builtin_interfaces/msg/Time'](sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def _header(t_ns: int, frame_id: str):
    return _T['std_msgs/msg/Header'](stamp=_stamp(t_ns), frame_id=frame_id)


# As the plant node reports them (contract): the truth and the applied twist are known exactly.
_COV_EXACT_POSE = np.array(contract.pose_covariance(0.0, 0.0))
_COV_TWIST = np.array(contract.twist_covariance(0.0, 0.0))
_COV_NONE = np.zeros(36)  # the reference node reports none


class RunBagWriter:
    """Writes one closed-loop run: odom, reference, cmd_vel, wheel_speeds, controller_state, controller_config
    and, from a simulated plant, ground_truth.

    Use as ``w = RunBagWriter(path); ...; w.close()``. The directory must not exist: runs
    are never overwritten.
    """

    def __init__(
        self,
        path: Path | str,
        *,
        compress: bool = False,
        wheel_joints=contract.WHEEL_JOINTS,
        odom_noise: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        # odom_noise: the base's odometry noise (position [m], heading [rad] std), for odom's covariance.
        self.path = Path(path)
        self._odom_cov = np.array(contract.pose_covariance(*odom_noise))
        if self.path.exists():
            msg = f'refusing to overwrite existing bag {self.path}'
            raise BagError(msg)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compress:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()
        self._joints = list(wheel_joints)
        self._conn = {}
        for topic, msgtype in contract.TOPIC_TYPES.items():
            latched = topic == contract.TOPIC_CONTROLLER_CONFIG
            # Recorded names are absolute, as `ros2 bag record` writes them for a root-namespace robot.
            self._conn[topic] = self._writer.add_connection(
                '/' + topic,
                msgtype,
                typestore=TYPESTORE,
                offered_qos_profiles=[qos_profile(transient_local=latched, depth=1 if latched else 10)],
            )
        self.counts = dict.fromkeys(contract.TOPIC_TYPES, 0)

    def _write(self, topic: str, t_ns: int, msg, msgtype: str) -> None:
        self._writer.write(self._conn[topic], t_ns, TYPESTORE.serialize_cdr(msg, msgtype))
        self.counts[topic] += 1

    def _odometry(self, t_ns: int, pose: Pose2D, twist: Twist2D, child: str, pose_cov, twist_cov):
        geo = 'geometry_msgs/msg/'
        half = 0.5 * pose.theta
        return _T['nav_msgs/msg/Odometry'](
            header=_header(t_ns, contract.ODOM_FRAME),
            child_frame_id=child,
            pose=_T[geo + 'PoseWithCovariance'](
                pose=_T[geo + 'Pose'](
                    position=_T[geo + 'Point'](x=pose.x, y=pose.y, z=0.0),
                    orientation=_T[geo + 'Quaternion'](x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)),
                ),
                covariance=pose_cov,
            ),
            twist=_T[geo + 'TwistWithCovariance'](
                twist=_T[geo + 'Twist'](
                    linear=_T[geo + 'Vector3'](x=twist.v, y=0.0, z=0.0),
                    angular=_T[geo + 'Vector3'](x=0.0, y=0.0, z=twist.omega),
                ),
                covariance=twist_cov,
            ),
        )

    def odom(self, t_ns: int, pose: Pose2D, twist: Twist2D, log_ns: int | None = None) -> None:
        """Odometry stamped ``t_ns``, logged at ``log_ns`` (its arrival; default: the stamp)."""
        msg = self._odometry(t_ns, pose, twist, contract.CHILD_FRAME, self._odom_cov, _COV_TWIST)
        self._write(contract.TOPIC_ODOM, t_ns if log_ns is None else log_ns, msg, 'nav_msgs/msg/Odometry')

    def ground_truth(self, t_ns: int, pose: Pose2D, twist: Twist2D, log_ns: int | None = None) -> None:
        """The true pose and body twist stamped ``t_ns`` (the odom layout, child ``base_link``)."""
        msg = self._odometry(t_ns, pose, twist, contract.CHILD_FRAME, _COV_EXACT_POSE, _COV_TWIST)
        self._write(contract.TOPIC_GROUND_TRUTH, t_ns if log_ns is None else log_ns, msg, 'nav_msgs/msg/Odometry')

    def reference(self, t_ns: int, pose: Pose2D, twist: Twist2D, log_ns: int | None = None) -> None:
        msg = self._odometry(t_ns, pose, twist, contract.REFERENCE_CHILD_FRAME, _COV_NONE, _COV_NONE)
        self._write(contract.TOPIC_REFERENCE, t_ns if log_ns is None else log_ns, msg, 'nav_msgs/msg/Odometry')

    def cmd_vel(self, t_ns: int, twist: Twist2D) -> None:
        geo = 'geometry_msgs/msg/'
        msg = _T[geo + 'Twist'](
            linear=_T[geo + 'Vector3'](x=twist.v, y=0.0, z=0.0),
            angular=_T[geo + 'Vector3'](x=0.0, y=0.0, z=twist.omega),
        )
        self._write(contract.TOPIC_CMD_VEL, t_ns, msg, geo + 'Twist')

    def _joint_state(self, t_ns: int, names, position, velocity):
        return _T['sensor_msgs/msg/JointState'](
            header=_header(t_ns, ''),
            name=list(names),
            position=np.asarray(position, dtype=np.float64),
            velocity=np.asarray(velocity, dtype=np.float64),
            effort=np.empty(0, dtype=np.float64),
        )

    def wheel_speeds(self, t_ns: int, wheels: WheelSpeeds) -> None:
        msg = self._joint_state(t_ns, self._joints, [], [wheels.left, wheels.right])
        self._write(contract.TOPIC_WHEEL_SPEEDS, t_ns, msg, 'sensor_msgs/msg/JointState')

    def controller_state(self, t_ns: int, values) -> None:
        """``values`` in the order of :data:`contract.CONTROLLER_STATE_FIELDS`."""
        msg = self._joint_state(t_ns, contract.CONTROLLER_STATE_FIELDS, values, [])
        self._write(contract.TOPIC_CONTROLLER_STATE, t_ns, msg, 'sensor_msgs/msg/JointState')

    def controller_config(self, t_ns: int, config: dict) -> None:
        msg = _T['std_msgs/msg/String'](data=json.dumps(config, sort_keys=True))
        self._write(contract.TOPIC_CONTROLLER_CONFIG, t_ns, msg, 'std_msgs/msg/String')

    def close(self) -> None:
        self._writer.close()
