"""The controller's input checks: which odometry messages it rejects, which jumps it warns about, and the throttle.

:class:`InputGate` takes one ``odom`` or ``reference`` message: it rejects a malformed one (a
non-finite field, a non-unit quaternion, a wrong ``header.frame_id``) and one that the timing model
refuses (out of order, duplicate, from the future), counting and warning each; it warns when an
accepted message lies far from where the previous one and its twist predict, and uses it. The
thresholds are :class:`InputChecks`, read from the node's parameters. :class:`FaultWarnings` throttles
the warnings per fault. :mod:`.controller_node` describes what each fault does to the robot.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass

from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy

from unicycle_abc_ros.contract import TOPIC_ODOM, TOPIC_REFERENCE
from unicycle_abc_ros.core.kinematics import motion_residual
from unicycle_abc_ros.core.timing import InputSample, InputTiming
from unicycle_abc_ros.ros.conversions import odometry_problem, odometry_sample

__all__ = ['INPUT_QOS', 'FaultWarnings', 'InputChecks', 'InputGate', 'seconds_to_ns']

#: Subscriptions are best effort so that they match reliable and best-effort publishers alike
#: (a best-effort reader accepts both; a reliable one refuses best-effort writers).
INPUT_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)


def seconds_to_ns(seconds: float) -> int:
    return int(round(float(seconds) * 1e9))


class FaultWarnings:
    """Warnings throttled per fault, so that one fault cannot hide another; each says how often it recurred."""

    def __init__(self, logger, period_s: float) -> None:
        self._logger = logger
        self.period_s = period_s
        self._last: dict[str, float] = {}  # fault -> monotonic time of its last warning [s]
        self._held: Counter = Counter()  # fault -> occurrences since its last warning

    def warn(self, fault: str, text: str) -> None:
        self._held[fault] += 1
        now = time.monotonic()
        if now - self._last.get(fault, -math.inf) < self.period_s:
            return
        n, self._held[fault] = self._held[fault], 0
        self._last[fault] = now
        self._logger.warning(text if n == 1 else f'{text} [{n} times since the last warning]')


@dataclass(frozen=True)
class InputChecks:
    """The thresholds of the checks, from the node's parameters of the same names."""

    expected_frame_id: str  # the inputs' header.frame_id; '' accepts any
    quaternion_tolerance: float  # the largest | |q| - 1 | used (normalised) [-]
    jump_warn_distance_m: float  # [m], beyond the twist's prediction
    jump_warn_angle_rad: float  # [rad], beyond the twist's prediction

    @classmethod
    def from_values(cls, values: dict[str, object]) -> InputChecks:
        return cls(
            str(values['expected_frame_id']),
            float(values['quaternion_tolerance']),
            float(values['jump_warn_distance_m']),
            float(values['jump_warn_angle_rad']),
        )


class InputGate:
    """Accepts or rejects each input message against :class:`InputChecks` and the timing model."""

    def __init__(self, timing: InputTiming, warnings: FaultWarnings, checks: InputChecks) -> None:
        self._timing = timing
        self._warnings = warnings
        self.checks = checks  # replaced whole when the parameters change
        self._odom_frame = ''  # header.frame_id of the last accepted odom: the reference must be in it

    def accept(self, msg: Odometry, topic: str, now_ns: int, rejected: Counter) -> InputSample | None:
        """The sample that the timing model now holds for ``topic``, or ``None``: counted in ``rejected``, warned."""
        problem = odometry_problem(msg, self.checks.quaternion_tolerance)
        frame_id = self.checks.expected_frame_id
        if problem is None and frame_id and msg.header.frame_id != frame_id:
            problem = 'wrong frame', f'frame_id {msg.header.frame_id!r}, expected {frame_id!r}'
        odom_frame = self._odom_frame if topic == TOPIC_REFERENCE else ''
        if problem is None and odom_frame and msg.header.frame_id and msg.header.frame_id != odom_frame:
            # Without expected_frame_id too: a target in another frame than the robot's would be tracked as if in it.
            problem = (
                'frame mismatch',
                (f'frame_id {msg.header.frame_id!r}, but odom is in {odom_frame!r}: both inputs must be in one frame'),
            )
        last = self._timing.last(topic)
        sample = None
        if problem is None:
            sample = InputSample(*odometry_sample(msg))
            problem = self._timing.accept(topic, sample, now_ns)
        if problem is not None:
            fault, detail = problem
            rejected[fault] += 1
            self._warnings.warn(f'{topic}: {fault}', f'rejected {topic}: {fault}: {detail}')
            return None
        if topic == TOPIC_ODOM and msg.header.frame_id:
            self._odom_frame = msg.header.frame_id
        if last is not None and sample.stamp_ns - last.stamp_ns <= seconds_to_ns(self._timing.config.input_timeout_s):
            # Between consecutive fresh messages only: after a gap the robot may have done anything.
            dt_s = (sample.stamp_ns - last.stamp_ns) * 1e-9
            distance, angle = motion_residual(last.pose, last.twist, dt_s, sample.pose)
            if distance > self.checks.jump_warn_distance_m or angle > self.checks.jump_warn_angle_rad:
                self._warnings.warn(
                    f'{topic} jumped',
                    f'{topic} jumped by {distance:.3f} m and {angle:.3f} rad in {dt_s:.3f} s beyond what its '
                    'twist explains (a teleport or relocalisation?); using it',
                )
        return sample
