"""A target's geometry_msgs/PoseStamped (``reference_type: pose``) gets the checks that odometry gets.

The controller node turns each PoseStamped into an Odometry without a twist
(``conversions.odometry_from_pose``) and hands it to the one input gate (``controller_inputs.InputGate``):
non-finite fields, a stamp that is not newer, one from the future, and a frame other than the
odometry's are rejected and warned about, naming the fault. No DDS here: the gate is plain Python.
"""

from __future__ import annotations

import math
from collections import Counter

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry

from unicycle_abc_ros.contract import TOPIC_ODOM, TOPIC_REFERENCE
from unicycle_abc_ros.core.timing import InputTiming, TimingConfig
from unicycle_abc_ros.ros.controller_inputs import FaultWarnings, InputChecks, InputGate
from unicycle_abc_ros.ros.conversions import ns_to_time_msg, odometry_from_pose

S = 1_000_000_000


class _Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str) -> None:
        self.lines.append(text)


def _gate(expected_frame_id: str = '') -> tuple[InputGate, InputTiming, _Logger]:
    timing = InputTiming(TimingConfig(input_timeout_s=0.5, max_prediction_s=0.5))
    log = _Logger()
    checks = InputChecks(expected_frame_id, 0.01, 0.25, 0.5)
    return InputGate(timing, FaultWarnings(log, 0.0), checks), timing, log


def _target(t_ns: int, x: float = 1.0, yaw: float = 0.5, frame: str = 'odom') -> Odometry:
    msg = PoseStamped()
    msg.header.stamp = ns_to_time_msg(t_ns)
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y = x, 2.0
    msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return odometry_from_pose(msg)


def _odom(t_ns: int, frame: str = 'odom') -> Odometry:
    msg = Odometry()
    msg.header.stamp = ns_to_time_msg(t_ns)
    msg.header.frame_id = frame
    msg.pose.pose.orientation.w = 1.0
    return msg


def test_a_target_pose_is_taken_with_its_stamp_and_yaw_and_no_twist():
    gate, timing, log = _gate()
    rejected = Counter()
    sample = gate.accept(_target(10 * S), TOPIC_REFERENCE, 10 * S, rejected)
    assert sample is not None and not rejected and not log.lines
    assert sample.stamp_ns == 10 * S
    assert (sample.pose.x, sample.pose.y) == (1.0, 2.0) and math.isclose(sample.pose.theta, 0.5)
    assert tuple(sample.twist) == (0.0, 0.0)
    assert timing.last(TOPIC_REFERENCE) == sample


def test_bad_target_poses_are_rejected_naming_the_fault_as_bad_odometry_is():
    gate, timing, log = _gate()
    rejected = Counter()
    assert gate.accept(_target(10 * S), TOPIC_REFERENCE, 10 * S, rejected) is not None
    nan = _target(11 * S)
    nan.pose.pose.position.y = math.nan
    cases = [
        (nan, 'non-finite position'),
        (_target(10 * S), 'out-of-order or duplicate stamp'),  # a duplicate
        (_target(9 * S), 'out-of-order or duplicate stamp'),  # out of order
        (_target(12 * S), 'stamp in the future'),  # 0.6 s ahead of the node clock at 11.4 s
    ]
    for msg, fault in cases:
        assert gate.accept(msg, TOPIC_REFERENCE, int(11.4 * S), rejected) is None, fault
    assert rejected == Counter(
        {'out-of-order or duplicate stamp': 2, 'non-finite position': 1, 'stamp in the future': 1}
    )
    assert [line.split(':')[1].strip() for line in log.lines] == [
        'non-finite position',
        'out-of-order or duplicate stamp',
        'out-of-order or duplicate stamp',
        'stamp in the future',
    ]
    # A stale stamp is taken, and the step brakes on it: the target is older than the timeout.
    assert gate.accept(_target(int(10.5 * S)), TOPIC_REFERENCE, int(11.4 * S), rejected) is not None
    assert gate.accept(_odom(int(11.4 * S)), TOPIC_ODOM, int(11.4 * S), rejected) is not None
    assert timing.stale_reasons(int(11.4 * S)) == ['reference is delayed (its stamp is 0.90 s old > input_timeout_s)']


def test_a_target_in_another_frame_than_the_odometry_gets_one_line_naming_both():
    gate, _, log = _gate()
    rejected = Counter()
    assert gate.accept(_odom(10 * S, 'odom'), TOPIC_ODOM, 10 * S, rejected) is not None
    assert gate.accept(_target(10 * S, frame='map'), TOPIC_REFERENCE, 10 * S, rejected) is None
    assert rejected == Counter({'frame mismatch': 1})
    assert log.lines == [
        "rejected reference: frame mismatch: frame_id 'map', but odom is in 'odom': both inputs must be in one frame"
    ]
    assert gate.accept(_target(int(10.1 * S), frame='odom'), TOPIC_REFERENCE, int(10.1 * S), rejected) is not None
