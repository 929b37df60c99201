"""Drift and ground truth: true tracking, and how far odometry is from the truth (only from a simulated plant).

``true_errors`` and ``true_settling`` are the tracking metrics of the true pose against the
reference, interpolated to each ground-truth stamp exactly as for odom. ``drift`` is odometry
against the truth at each odom stamp (the truth interpolated there; exact where the stamps
coincide): the distance and the wrapped heading difference, each RMS and max, and the last distance.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from unicycle_abc_ros.analysis.align import StampIndex, interpolate_pose
from unicycle_abc_ros.analysis.metrics.alignment import ReferenceAlignment
from unicycle_abc_ros.analysis.metrics.options import AnalysisOptions
from unicycle_abc_ros.analysis.metrics.stats import PENDING_CAP, Decimator, LoopClock, SignalStats, Unwrap
from unicycle_abc_ros.analysis.metrics.tracking import TrackingStats
from unicycle_abc_ros.bags import OdomRecord
from unicycle_abc_ros.core.geometry import tracking_error, wrap_angle
from unicycle_abc_ros.core.types import Pose2D, Twist2D

__all__ = ['TRUTH_COLUMNS', 'Drift', 'GroundTruthStats', 'RmsMax']

#: Columns of :attr:`RunSeries.truth`: time [s], the true pose (theta unwrapped) and the true error.
TRUTH_COLUMNS = ('t', 'x', 'y', 'theta', 'x_e', 'y_e', 'theta_e')


@dataclass(frozen=True)
class RmsMax:
    """RMS and max |d| of a difference ``d`` in unit U (None without samples)."""

    rms: float | None  # [U]
    max_abs: float | None  # [U]


@dataclass(frozen=True)
class Drift:
    """Odometry against the truth at each odom stamp that the truth brackets."""

    position_m: RmsMax  # [m], distance from odom to the truth
    heading_rad: RmsMax  # [rad], wrapped heading difference odom - truth
    final_m: float | None  # [m], the last distance
    samples: int  # odom samples compared
    odom_unmatched: int  # odom samples outside the truth's time span


class GroundTruthStats:
    """True tracking (the truth aligned with the reference like odom) and the odometry's drift.

    Active from the start when ``expected`` > 0, otherwise from the first ground-truth record on:
    only then are odom samples kept until the truth brackets them.
    """

    def __init__(self, clock: LoopClock, opt: AnalysisOptions, align: ReferenceAlignment, expected: int) -> None:
        self._t = clock
        self._align = align
        self.active = expected > 0
        self.count = 0
        self.aligned = 0
        self.unaligned = 0
        self.true = TrackingStats(opt)
        self._truth = StampIndex[Pose2D]()
        self._pending_truth: deque[OdomRecord] = deque()  # waiting for the reference to bracket them
        self._pending_drift: deque[OdomRecord] = deque()  # odom waiting for the truth to bracket it
        self._pos = SignalStats()  # [m]
        self._head = SignalStats()  # [rad]
        self._final: float | None = None
        self._unmatched = 0
        self._unwrap = Unwrap()
        self._track = Decimator(len(TRUTH_COLUMNS), expected, opt.max_points)

    def add_truth(self, rec: OdomRecord) -> None:
        self.active = True
        self.count += 1
        self._truth.add(rec.stamp_ns, rec.pose)
        self._pending_truth.append(rec)
        self.drain_truth(final=False)
        self.drain_drift(final=False)

    def add_odom(self, rec: OdomRecord) -> None:
        if self.active:
            self._pending_drift.append(rec)
            self.drain_drift(final=False)

    def drain_truth(self, final: bool) -> None:
        self.unaligned += self._align.align(self._pending_truth, final, self._truth_sample)

    def _truth_sample(self, rec: OdomRecord, ref_pose: Pose2D, ref_twist: Twist2D) -> None:
        e = tracking_error(rec.pose, ref_pose)
        t = self._t(rec.stamp_ns)
        self.true.add(t, e)
        self.aligned += 1
        p = rec.pose
        self._track.add((t, p.x, p.y, self._unwrap(p.theta), e.x_e, e.y_e, e.theta_e))

    def drain_drift(self, final: bool) -> None:
        """Odometry against the truth at each odom stamp (the truth interpolated there, if it brackets it)."""
        pending = self._pending_drift
        while pending:
            rec = pending[0]
            latest = self._truth.latest_key
            if latest is None or rec.stamp_ns > latest:
                if not (final or len(pending) > PENDING_CAP):
                    return
                pending.popleft()
                self._unmatched += 1
                continue
            pending.popleft()
            br = self._truth.bracket(rec.stamp_ns)
            if br is None:  # before the first ground-truth sample
                self._unmatched += 1
                continue
            truth = interpolate_pose(*br, rec.stamp_ns)
            t = self._t(rec.stamp_ns)
            d = math.hypot(rec.pose.x - truth.x, rec.pose.y - truth.y)
            self._pos.add(t, d)
            self._head.add(t, wrap_angle(rec.pose.theta - truth.theta))
            self._final = d

    def drift(self) -> Drift:
        pos, head = self._pos.result(), self._head.result()
        return Drift(
            RmsMax(pos.rms, pos.max_abs), RmsMax(head.rms, head.max_abs), self._final, self._pos.n, self._unmatched
        )

    def series(self) -> np.ndarray:
        return self._track.array()
