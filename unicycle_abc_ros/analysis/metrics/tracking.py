"""Tracking errors and settling of one pose stream against the reference, and the odometry's plot rows.

The error is Kanayama's (Eq. 3), taken with :func:`~unicycle_abc_ros.core.tracking_error` at each
sample's stamp against the reference interpolated there (see :mod:`.alignment`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from unicycle_abc_ros.analysis.metrics.options import AnalysisOptions
from unicycle_abc_ros.analysis.metrics.stats import (
    Decimator,
    LoopClock,
    SettlingTracker,
    SignalMetrics,
    SignalStats,
    Unwrap,
)
from unicycle_abc_ros.bags import OdomRecord
from unicycle_abc_ros.core.geometry import tracking_error
from unicycle_abc_ros.core.types import Pose2D, TrackingError, Twist2D

__all__ = ['TRACK_COLUMNS', 'OdomTracking', 'Settling', 'TrackingErrors', 'TrackingStats']

#: Columns of :attr:`RunSeries.track`: time [s], robot pose, reference pose (angles unwrapped
#: for plotting), the independently computed errors, and the reference twist.
TRACK_COLUMNS = ('t', 'x', 'y', 'theta', 'x_r', 'y_r', 'theta_r', 'x_e', 'y_e', 'theta_e', 'v_r', 'omega_r')


@dataclass(frozen=True)
class TrackingErrors:
    """The error metrics of one pose stream: per component, the distance, and the steady state."""

    x_e_m: SignalMetrics  # [m]; IAE [m s], ISE [m^2 s]
    y_e_m: SignalMetrics  # [m]
    theta_e_rad: SignalMetrics  # [rad]; IAE [rad s], ISE [rad^2 s]
    position_m: SignalMetrics  # [m], the distance sqrt(x_e^2 + y_e^2)
    steady_window_s: float  # [s], the last part of the run that steady_position_rms_m covers
    steady_position_rms_m: float | None  # [m], RMS position error over that window


@dataclass(frozen=True)
class Settling:
    """Settling times into the bands: from the first error sample to the first after the last one outside."""

    band_position_m: float  # [m]
    band_heading_rad: float  # [rad]
    position_s: float | None  # [s], 0 if never outside, None if the run ends outside
    heading_s: float | None  # [s]


class TrackingStats:
    """:class:`TrackingErrors` and :class:`Settling` of one pose stream, from running sums."""

    def __init__(self, opt: AnalysisOptions) -> None:
        self._window_s = opt.steady_window_s
        self._x, self._y, self._theta, self._pos = SignalStats(), SignalStats(), SignalStats(), SignalStats()
        self._recent_pos: deque[tuple[float, float]] = deque()  # (t, position error^2) over the steady window
        self._settle_pos = SettlingTracker(opt.band_position_m)
        self._settle_head = SettlingTracker(opt.band_heading_rad)
        self._bands = (opt.band_position_m, opt.band_heading_rad)

    def add(self, t: float, e: TrackingError) -> None:
        pos = math.hypot(e.x_e, e.y_e)
        self._x.add(t, e.x_e)
        self._y.add(t, e.y_e)
        self._theta.add(t, e.theta_e)
        self._pos.add(t, pos)
        recent = self._recent_pos
        recent.append((t, pos * pos))
        while recent and recent[0][0] < t - self._window_s:
            recent.popleft()
        self._settle_pos.add(t, pos)
        self._settle_head.add(t, e.theta_e)

    def errors(self) -> TrackingErrors:
        recent = self._recent_pos
        steady = math.sqrt(sum(e for _, e in recent) / len(recent)) if recent else None
        return TrackingErrors(
            self._x.result(), self._y.result(), self._theta.result(), self._pos.result(), self._window_s, steady
        )

    def settling(self) -> Settling:
        return Settling(self._bands[0], self._bands[1], self._settle_pos.result(), self._settle_head.result())


class OdomTracking:
    """Tracking as odometry sees it: each odom sample that the reference brackets, and the figure rows."""

    def __init__(self, clock: LoopClock, opt: AnalysisOptions, expected: int) -> None:
        self._t = clock
        self.stats = TrackingStats(opt)
        self.aligned = 0  # odom samples with a reference to compare against
        self._unwrap_robot = Unwrap()
        self._unwrap_ref = Unwrap()
        self._track = Decimator(len(TRACK_COLUMNS), expected, opt.max_points)

    def sample(self, rec: OdomRecord, ref_pose: Pose2D, ref_twist: Twist2D) -> None:
        e = tracking_error(rec.pose, ref_pose)
        t = self._t(rec.stamp_ns)
        self.stats.add(t, e)
        self.aligned += 1
        self._track.add(
            (
                t,
                rec.pose.x,
                rec.pose.y,
                self._unwrap_robot(rec.pose.theta),
                ref_pose.x,
                ref_pose.y,
                self._unwrap_ref(ref_pose.theta),
                e.x_e,
                e.y_e,
                e.theta_e,
                ref_twist.v,
                ref_twist.omega,
            )
        )

    def series(self) -> np.ndarray:
        return self._track.array()
