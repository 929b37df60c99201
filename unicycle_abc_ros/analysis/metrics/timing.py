"""Timing and latency: cmd_vel receive periods and jitter, the two clocks, and the odom-to-command latency.

The cmd_vel period is the difference of consecutive log (receive) times; its standard deviation
is the jitter. ``late_periods`` counts periods over 1.5 nominal periods (1 / rate_hz), only when
the recorder's clock runs at the loop's rate (``loop_to_receive_clock_rate`` about 1). The
latency is the controller_state stamp (the controller's clock when it computed the step) minus the
``odom_stamp`` the step used: the age of the odometry each command was computed from.
"""

from __future__ import annotations

from dataclasses import dataclass

from unicycle_abc_ros.analysis.align import seconds_to_ns
from unicycle_abc_ros.analysis.metrics.stats import NS, Moments
from unicycle_abc_ros.bags import CommandRecord, OdomRecord, StateRecord

__all__ = ['Timing', 'TimingStats']


@dataclass(frozen=True)
class Timing:
    """Reception periods of cmd_vel, the clocks' rate, and the latency (None where there was no sample)."""

    cmd_period_mean_ms: float | None  # [ms], receive period of cmd_vel
    cmd_period_std_ms: float | None  # [ms], its jitter (population standard deviation)
    cmd_period_min_ms: float | None  # [ms]
    cmd_period_max_ms: float | None  # [ms]
    nominal_period_ms: float | None  # [ms], 1 / rate_hz of the first controller_config
    late_periods: int | None  # periods over 1.5 nominal; None unless both clocks run at the same rate
    loop_to_receive_clock_rate: float | None  # [1], odom stamp span / odom receive span
    latency_mean_ms: float | None  # [ms], controller_state stamp - odom_stamp, fresh steps
    latency_std_ms: float | None  # [ms]
    latency_min_ms: float | None  # [ms]
    latency_max_ms: float | None  # [ms]


class TimingStats:
    """Receive periods, the odom (receive -> stamp) span, and the latency of the controller's steps."""

    def __init__(self, nominal_period_s: float | None) -> None:
        self._nominal_period_s = nominal_period_s  # [s], None if the run has no usable rate_hz
        self._period = Moments()  # [s]
        self._late = 0
        self._log_prev: int | None = None  # [ns], log time of the previous command
        self._latency = Moments()  # [s]
        self._odom_first: tuple[int, int] | None = None  # (log_ns, stamp_ns)
        self._odom_last: tuple[int, int] | None = None

    def add_command(self, rec: CommandRecord) -> None:
        # Jitter is a property of reception: periods of the log (receive) times.
        if self._log_prev is not None:
            period = (rec.log_ns - self._log_prev) * NS
            self._period.add(period)
            if self._nominal_period_s is not None and period > 1.5 * self._nominal_period_s:
                self._late += 1
        self._log_prev = rec.log_ns

    def add_odom(self, rec: OdomRecord) -> None:
        if self._odom_first is None:
            self._odom_first = (rec.log_ns, rec.stamp_ns)
        self._odom_last = (rec.log_ns, rec.stamp_ns)

    def add_state(self, rec: StateRecord) -> None:
        odom_ns = seconds_to_ns(rec.state.odom_stamp)
        if odom_ns is not None and rec.state.inputs_fresh == 1.0:
            self._latency.add((rec.stamp_ns - odom_ns) * NS)  # both on the loop clock

    @property
    def duration_s(self) -> float:
        """[s], the odom span on the loop clock (needs at least one odom sample)."""
        (_, s0), (_, s1) = self._odom_first, self._odom_last
        return (s1 - s0) * NS

    def clock_rate(self) -> float | None:
        """How fast the loop clock ran against the recorder's: 1 unless a wall-clock recorder
        recorded a simulated-time loop (None with fewer than two odom samples)."""
        (l0, s0), (l1, s1) = self._odom_first, self._odom_last
        return (s1 - s0) / (l1 - l0) if l1 > l0 and s1 > s0 else None

    def result(self) -> Timing:
        rate = self.clock_rate()
        # Receive periods are only compared with the nominal control period when both clocks agree.
        same_clock = rate is not None and abs(rate - 1.0) < 0.05
        period = self._period.result(1e3)
        latency = self._latency.result(1e3)
        nominal = self._nominal_period_s
        return Timing(
            *period,
            nominal * 1e3 if nominal else None,
            self._late if nominal and same_clock else None,
            rate,
            *latency,
        )
