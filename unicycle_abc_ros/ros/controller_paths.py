"""The controller's paths for RViz and Foxglove: the contract's nav_msgs/Path topics (VISUALISATION_TOPIC_TYPES).

The input callbacks fill a bounded :class:`PathHistory` per input; each tracking step keeps a
:class:`LastStep`, a reference to what it computed anyway; :func:`path_messages` turns both into
the messages that the node's path timer publishes at ``path_rate_hz``.
"""

from __future__ import annotations

from collections import deque
from typing import NamedTuple

from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path

from unicycle_abc_ros.contract import (
    ODOM_FRAME,
    PATH_FUTURE_S,
    PATH_HISTORY_S,
    PATH_SPACING_S,
    TOPIC_PREDICTED_REFERENCE,
    TOPIC_PREDICTED_ROBOT,
    TOPIC_REFERENCE_FUTURE,
    TOPIC_REFERENCE_PATH,
    TOPIC_ROBOT_PATH,
)
from unicycle_abc_ros.core.kinematics import integrate_unicycle
from unicycle_abc_ros.core.timing import InputSample, Prediction
from unicycle_abc_ros.core.types import Pose2D, Twist2D
from unicycle_abc_ros.ros.controller_inputs import seconds_to_ns
from unicycle_abc_ros.ros.conversions import path_msg, pose_stamped_msg

__all__ = ['LastStep', 'PathHistory', 'path_messages']


class PathHistory:
    """Poses of one input for a nav_msgs/Path: one per PATH_SPACING_S of stamps, the last PATH_HISTORY_S.

    Bounded, and O(1) per message: a kept pose is converted to its PoseStamped once, when kept (10
    a second), so that publishing a path costs the executor about a millisecond, not one conversion
    per pose. The newest pose is kept apart and ends the path, so that it does not lag by up to one
    spacing.
    """

    def __init__(self, history_s: float = PATH_HISTORY_S, spacing_s: float = PATH_SPACING_S) -> None:
        self._spacing_ns = seconds_to_ns(spacing_s)
        self._kept: deque[tuple[int, Pose2D]] = deque(maxlen=int(round(history_s / spacing_s)))
        self._msgs: deque[PoseStamped] = deque(maxlen=self._kept.maxlen)
        self._frame = ''
        self._newest: tuple[int, Pose2D] | None = None

    def add(self, stamp_ns: int, pose: Pose2D, frame_id: str = ODOM_FRAME) -> None:
        if (self._newest is not None and stamp_ns < self._newest[0]) or frame_id != self._frame:
            self.clear()  # a clock jumped back (the old time line would draw a false segment), or a new frame
            self._frame = frame_id
        self._newest = (stamp_ns, pose)
        if not self._kept or stamp_ns - self._kept[-1][0] >= self._spacing_ns:
            self._kept.append(self._newest)
            self._msgs.append(pose_stamped_msg(stamp_ns, pose, frame_id))

    def clear(self) -> None:
        self._kept.clear()
        self._msgs.clear()
        self._newest = None

    def poses(self) -> list[tuple[int, Pose2D]]:
        out = list(self._kept)
        if self._newest is not None and (not out or out[-1] is not self._newest):
            out.append(self._newest)
        return out

    def messages(self) -> list[PoseStamped]:
        out = list(self._msgs)
        if self._newest is not None and (not self._kept or self._kept[-1] is not self._newest):
            out.append(pose_stamped_msg(*self._newest, self._frame))
        return out


class LastStep(NamedTuple):
    """What the last tracking step computed, for the predicted paths."""

    t_ns: int  # [ns], the step's instant
    odom: InputSample  # the odometry it used
    prediction: Prediction  # both inputs carried to t_ns
    reference: InputSample  # the reference it used
    carry: Twist2D  # the twist that carried the reference: its own, or the estimates


def path_messages(
    robot: PathHistory, reference: PathHistory, last: LastStep | None, stamp: TimeMsg, frame_id: str
) -> dict[str, Path]:
    """robot_path, reference_path, reference_future and the last step's prediction, as nav_msgs/Path."""
    predicted_robot, predicted_reference, future = [], [], []
    if last is not None:
        t_ns, pred = last.t_ns, last.prediction
        predicted_robot = [(last.odom.stamp_ns, last.odom.pose), (t_ns, pred.robot)]
        predicted_reference = [(last.reference.stamp_ns, last.reference.pose), (t_ns, pred.reference)]
        n = int(round(PATH_FUTURE_S / PATH_SPACING_S))
        future = [
            (
                t_ns + seconds_to_ns(k * PATH_SPACING_S),
                integrate_unicycle(pred.reference, last.carry, k * PATH_SPACING_S),
            )
            for k in range(n + 1)
        ]
    paths = {
        TOPIC_ROBOT_PATH: robot.messages(),
        TOPIC_REFERENCE_PATH: reference.messages(),
        TOPIC_REFERENCE_FUTURE: future,
        TOPIC_PREDICTED_ROBOT: predicted_robot,
        TOPIC_PREDICTED_REFERENCE: predicted_reference,
    }
    return {topic: path_msg(poses, stamp, frame_id) for topic, poses in paths.items()}
