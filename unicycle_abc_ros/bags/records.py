"""What the bag reader returns: the records of a run's signals, and summaries of a bag. No I/O here.

Every record carries its log (receive) time and, where the message has a header, its stamp, both
in integer ns; the payload is a core value. :func:`parse_config` turns a controller_config
document into a :class:`ConfigRecord`, and is shared by the reader and ``replay``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import NamedTuple

from rosbags.interfaces import Qos

from unicycle_abc_ros import contract
from unicycle_abc_ros.core.controller import ControllerConfig, config_from_dict
from unicycle_abc_ros.core.loop import ControllerState
from unicycle_abc_ros.core.types import Pose2D, Twist2D, WheelSpeeds
from unicycle_abc_ros.errors import BagError, UnicycleAbcError

__all__ = [
    'ROLES',
    'BagSummary',
    'CommandRecord',
    'ConfigRecord',
    'OdomRecord',
    'RawMessage',
    'StateRecord',
    'TopicNames',
    'TopicSummary',
    'WheelRecord',
    'parse_config',
]

ODOMETRY = 'nav_msgs/msg/Odometry'
TWIST = 'geometry_msgs/msg/Twist'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'
JOINT_STATE = 'sensor_msgs/msg/JointState'
STRING = 'std_msgs/msg/String'

#: The signals a run is made of, and the message types each may have.
ROLES = {
    'odom': (ODOMETRY,),
    'reference': (ODOMETRY,),
    'cmd_vel': (TWIST, TWIST_STAMPED),
    'wheel_speeds': (JOINT_STATE,),
    'controller_state': (JOINT_STATE,),
    'controller_config': (STRING,),
    'ground_truth': (ODOMETRY,),
}


@dataclass(frozen=True)
class TopicNames:
    """Which bag topic holds which signal.

    A name with a leading ``/`` must match exactly. A relative name matches ``/name`` (or
    ``name`` stored without the slash), or else the one topic that ends in ``/name`` (a
    namespaced recording), and fails if several do.
    """

    odom: str = contract.TOPIC_ODOM
    reference: str = contract.TOPIC_REFERENCE
    cmd_vel: str = contract.TOPIC_CMD_VEL
    wheel_speeds: str = contract.TOPIC_WHEEL_SPEEDS
    controller_state: str = contract.TOPIC_CONTROLLER_STATE
    controller_config: str = contract.TOPIC_CONTROLLER_CONFIG
    ground_truth: str = contract.TOPIC_GROUND_TRUTH  # optional: only a simulated plant publishes it

    def items(self) -> list[tuple[str, str]]:
        return [(f.name, getattr(self, f.name)) for f in fields(self)]


class OdomRecord(NamedTuple):
    """A nav_msgs/Odometry sample: the robot as odometry sees it (role ``odom``), the reference
    (``reference``), or the robot's true pose and twist (``ground_truth``)."""

    log_ns: int  # [ns], bag timestamp (receive time)
    stamp_ns: int  # [ns], header stamp
    pose: Pose2D
    twist: Twist2D  # body frame (linear.x, angular.z)


class CommandRecord(NamedTuple):
    """A velocity command, from geometry_msgs/Twist or TwistStamped."""

    log_ns: int  # [ns]
    stamp_ns: int | None  # [ns], header stamp of a TwistStamped, None for a Twist
    command: Twist2D


class WheelRecord(NamedTuple):
    """Wheel speeds from a sensor_msgs/JointState (velocity [rad/s])."""

    log_ns: int  # [ns]
    stamp_ns: int  # [ns]
    wheels: WheelSpeeds


class StateRecord(NamedTuple):
    """One controller_state diagnostics message."""

    log_ns: int  # [ns]
    stamp_ns: int  # [ns]
    state: ControllerState


class ConfigRecord(NamedTuple):
    """One controller_config message: the controller's parameters as core values."""

    log_ns: int  # [ns]
    config: ControllerConfig
    rate_hz: float  # [Hz], control rate; the law's dt is 1 / rate_hz
    extra: dict  # the JSON keys that are neither a ControllerConfig field nor rate_hz


class RawMessage(NamedTuple):
    """A message as stored: for re-publishing it byte for byte."""

    topic: str
    msgtype: str
    log_ns: int  # [ns]
    data: bytes  # CDR, as recorded


class TopicSummary(NamedTuple):
    msgtype: str
    count: int
    qos: tuple[Qos, ...]  # offered QoS profiles recorded with the topic


class BagSummary(NamedTuple):
    path: Path
    start_ns: int  # [ns], first log time
    end_ns: int  # [ns], last log time
    message_count: int
    topics: dict[str, TopicSummary]

    @property
    def duration_s(self) -> float:
        return max(0, self.end_ns - self.start_ns) * 1e-9


_CONFIG_FIELDS = tuple(f.name for f in fields(ControllerConfig))


def parse_config(text: str, log_ns: int, path: Path | str = '') -> ConfigRecord:
    """A controller_config JSON document as a :class:`ConfigRecord`."""
    try:
        data = json.loads(text)
        if not isinstance(data, dict):
            msg = 'not a JSON object'
            raise ValueError(msg)  # noqa: TRY301 - turned into a BagError below
        rate_hz = float(data.get('rate_hz', math.nan))
        config = config_from_dict({k: v for k, v in data.items() if k in _CONFIG_FIELDS})
    except (ValueError, TypeError, UnicycleAbcError) as err:
        msg = f'{path}: controller_config is not a valid controller configuration ({err})'
        raise BagError(msg) from err
    extra = {k: v for k, v in data.items() if k not in _CONFIG_FIELDS and k != 'rate_hz'}
    return ConfigRecord(log_ns, config, rate_hz, extra)
