"""Samples and alignment: which odom (or ground-truth) samples the reference brackets, and what was counted.

Odometry and the reference are indexed by header stamp. A pose sample waits until the reference
brackets its stamp, then gets the reference interpolated there; past the reference's last sample
it is still compared with it for up to ``hold_reference_s`` (zero-order hold), and given up
(``odom_unaligned``) after that.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from unicycle_abc_ros.analysis.align import StampIndex, interpolate_pose, interpolate_twist
from unicycle_abc_ros.analysis.metrics.codec import OMIT_IF_NONE
from unicycle_abc_ros.analysis.metrics.stats import PENDING_CAP
from unicycle_abc_ros.bags import OdomRecord
from unicycle_abc_ros.core.geometry import tracking_error
from unicycle_abc_ros.core.types import Pose2D, TrackingError, Twist2D

__all__ = ['ReferenceAlignment', 'Samples']

#: Called with each aligned pose record and the reference pose and twist at its stamp.
Sink = Callable[[OdomRecord, Pose2D, Twist2D], None]


@dataclass(frozen=True)
class Samples:
    """Message counts per role, and how many pose samples could be aligned with the reference."""

    odom: int
    reference: int
    cmd_vel: int
    wheel_speeds: int
    controller_state: int
    aligned: int  # odom samples compared with the reference
    odom_unaligned: int  # odom samples outside the reference's time span
    odom_stamps_not_increasing: int  # odom header stamps not above the previous one
    # Only for a bag with ground truth:
    ground_truth: int | None = field(default=None, metadata=OMIT_IF_NONE)
    ground_truth_aligned: int | None = field(default=None, metadata=OMIT_IF_NONE)
    ground_truth_unaligned: int | None = field(default=None, metadata=OMIT_IF_NONE)


class ReferenceAlignment:
    """The odom and reference streams by stamp, and the alignment of pose samples with the reference."""

    def __init__(self, hold_reference_s: float, sample: Sink) -> None:
        self.odom = StampIndex[Pose2D]()
        self.reference = StampIndex[tuple[Pose2D, Twist2D]]()
        self._hold_ns = round(hold_reference_s * 1e9)
        self._sample = sample
        self._pending: deque[OdomRecord] = deque()
        self.unaligned = 0
        self.stamps_not_increasing = 0
        self._last_stamp: int | None = None

    def add_odom(self, rec: OdomRecord) -> None:
        if self._last_stamp is not None and rec.stamp_ns <= self._last_stamp:
            self.stamps_not_increasing += 1
        self._last_stamp = rec.stamp_ns
        self.odom.add(rec.stamp_ns, rec.pose)
        self._pending.append(rec)

    def add_reference(self, rec: OdomRecord) -> None:
        self.reference.add(rec.stamp_ns, (rec.pose, rec.twist))

    def drain_odom(self, final: bool) -> None:
        """Align every waiting odom sample that the reference now brackets (all of them if ``final``)."""
        self.unaligned += self.align(self._pending, final, self._sample)

    def align(self, pending: deque[OdomRecord], final: bool, sample: Sink) -> int:
        """Call ``sample(rec, ref_pose, ref_twist)`` for each pending record the reference now brackets.

        Returns how many records were given up (outside the reference's time span).
        """
        lost = 0
        while pending:
            rec = pending[0]
            s = rec.stamp_ns
            latest = self.reference.latest
            if latest is None or s > latest[0]:
                overflow = len(pending) > PENDING_CAP
                if not (final or overflow):
                    return lost
                pending.popleft()
                if latest is not None and s - latest[0] <= self._hold_ns:
                    sample(rec, *latest[1])  # hold the last reference briefly (ZOH)
                else:
                    lost += 1
                continue
            pending.popleft()
            br = self.reference.bracket(s)
            if br is None:  # before the first reference sample
                lost += 1
                continue
            k0, (p0, w0), k1, (p1, w1) = br
            sample(rec, interpolate_pose(k0, p0, k1, p1, s), interpolate_twist(k0, w0, k1, w1, s))
        return lost

    def error_at(self, t_ns: int) -> TrackingError | None:
        """The error at ``t_ns``: robot and reference interpolated there, if both bracket it."""
        rb, fb = self.odom.bracket(t_ns), self.reference.bracket(t_ns)
        if rb is None or fb is None:
            return None
        k0, p0, k1, p1 = rb
        j0, (r0, _), j1, (r1, _) = fb
        return tracking_error(interpolate_pose(k0, p0, k1, p1, t_ns), interpolate_pose(j0, r0, j1, r1, t_ns))
