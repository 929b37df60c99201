r"""Metrics of one run, computed in one streaming pass with running sums.

:class:`RunAnalyzer` consumes the records of :mod:`.bag_reader` in log-time order and keeps
only running sums, a few bounded look-up buffers and decimated plot series, so its memory does
not grow with the length of the bag.

**Errors** are computed here, independently of the controller: at each odom header stamp the
reference pose is interpolated linearly between the two reference samples around it, and
Kanayama's error (Eq. 3) is taken with :func:`~unicycle_abc_ros.core.tracking_error`. The
controller's own diagnostics are only compared against this (``diagnostics``).

Definitions, for a signal ``e`` sampled at times ``t_0 < ... < t_{N-1}``:

- ``rms = sqrt(sum e_k^2 / N)`` (per sample), ``max_abs = max |e_k|``;
- ``iae = int |e| dt`` and ``ise = int e^2 dt`` by the trapezoid rule between samples
  (units: m s and m^2 s for positions, rad s and rad^2 s for the heading);
- ``position`` is the distance ``sqrt(x_e^2 + y_e^2)``;
- settling time: from the first error sample to the first sample after the last one outside
  the band (0 if never outside, ``None`` if the run ends outside);
- control effort: ``int u1^2 dt`` [m^2/s] and ``int u2^2 dt`` [rad^2/s] with each command held
  until the next one (zero-order hold, as the robot applies it), on the loop clock (below);
- saturated fraction: the share of controller steps with fresh inputs whose
  ``saturation_scale < 1``; braking fraction: the share of steps with stale inputs;
- cmd_vel period: differences of consecutive log (receive) times; its standard deviation is
  the jitter. ``late_periods`` counts periods over 1.5 nominal periods (1 / rate_hz), only when
  the recorder's clock runs at the loop's rate (``loop_to_receive_clock_rate`` about 1);
- ``duration_s`` is the odom span on the loop clock, ``recording_duration_s`` the bag's span;
- latency: controller_state stamp (the controller's clock when it computed the step) minus the
  ``odom_stamp`` the step used: the age of the odometry each command was computed from;
- steady state: ``steady_position_rms_m`` is the RMS of the position error over the last
  ``steady_window_s`` (10 s) of the run;
- ground truth (only when the bag has ``ground_truth``, from a simulated plant): ``errors`` and
  ``settling`` are tracking *as odometry sees it*; ``true_errors`` and ``true_settling`` are the same
  metrics of the true pose against the reference, interpolated to each ground-truth stamp exactly
  as for odom; ``drift`` is how far odometry is from the truth at each odom stamp (the truth
  interpolated there; exact where the stamps coincide): ``position_m`` the distance,
  ``heading_rad`` the wrapped heading difference, each RMS and max, and ``final_m`` the last
  distance. A bag without ground truth has none of these three blocks;
- diagnostics: the controller's reported error is compared (``time_aligned``) with the error
  rebuilt here at the step's own instant (its stamp: robot and reference interpolated there), and,
  for steps that predicted nothing (``odom_prediction = reference_prediction = 0``), with the error
  of the very messages it used (``same_inputs``). ``replay`` checks the prediction itself.

**Two clocks.** Header stamps are on the loop's clock (simulated time in a lockstep run); bag
log times are the recorder's receive times, possibly on another clock (a wall-clock recorder
of a simulated loop). Everything is timed on the loop clock: stamped messages by their stamps,
a plain Twist by interpolating its receive time through the odom (receive time -> stamp)
relation. Only the cmd_vel jitter uses receive times, because it describes reception. Figure
times are seconds from the first stamp.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from unicycle_abc_ros.analysis.align import StampIndex, interpolate_pose, interpolate_twist, seconds_to_ns
from unicycle_abc_ros.analysis.bag_reader import (
    CommandRecord,
    ConfigRecord,
    OdomRecord,
    StateRecord,
    WheelRecord,
)
from unicycle_abc_ros.core.controller import config_to_dict
from unicycle_abc_ros.core.geometry import tracking_error, wrap_angle
from unicycle_abc_ros.core.types import Pose2D, TrackingError, Twist2D
from unicycle_abc_ros.errors import BagError, ConfigError

__all__ = [
    'TRACK_COLUMNS',
    'TRUTH_COLUMNS',
    'AnalysisOptions',
    'Decimator',
    'Moments',
    'RunAnalyzer',
    'RunResult',
    'RunSeries',
    'SettlingTracker',
    'SignalStats',
    'TrackingStats',
    'flatten',
]

#: Columns of :attr:`RunSeries.track`: time [s], robot pose, reference pose (angles unwrapped
#: for plotting), the independently computed errors, and the reference twist.
TRACK_COLUMNS = ('t', 'x', 'y', 'theta', 'x_r', 'y_r', 'theta_r', 'x_e', 'y_e', 'theta_e', 'v_r', 'omega_r')
#: Columns of :attr:`RunSeries.truth`: time [s], the true pose (theta unwrapped) and the true error.
TRUTH_COLUMNS = ('t', 'x', 'y', 'theta', 'x_e', 'y_e', 'theta_e')

_NS = 1e-9


@dataclass(frozen=True)
class AnalysisOptions:
    """Settings of one analysis. Bands define settling; ``max_points`` bounds each plotted series."""

    band_position_m: float = 0.02  # [m], settling band of sqrt(x_e^2 + y_e^2)
    band_heading_rad: float = 0.02  # [rad], settling band of |theta_e|
    max_points: int = 4000  # rows kept per plotted series (decimated by stride)
    stamp_tolerance_s: float = 5e-6  # [s], match of controller_state odom/reference stamps to messages
    hold_reference_s: float = 0.05  # [s], how far past the last reference sample odom may still be aligned
    steady_window_s: float = 10.0  # [s], the last part of a run that the steady-state figure covers

    def __post_init__(self) -> None:
        for name in ('band_position_m', 'band_heading_rad', 'stamp_tolerance_s', 'hold_reference_s', 'steady_window_s'):
            val = getattr(self, name)
            if not (math.isfinite(val) and val > 0):
                msg = f'{name} must be a finite number > 0, got {val!r}'
                raise ConfigError(msg)
        if self.max_points < 2:
            msg = f'max_points must be >= 2, got {self.max_points!r}'
            raise ConfigError(msg)


class SignalStats:
    """RMS, max |e|, IAE and ISE of one signal, from running sums (see the module docstring)."""

    def __init__(self) -> None:
        self.n = 0
        self._sum_sq = 0.0
        self._max_abs = 0.0
        self._iae = 0.0
        self._ise = 0.0
        self._t: float | None = None
        self._v = 0.0

    def add(self, t: float, v: float) -> None:
        self.n += 1
        a = abs(v)
        self._sum_sq += v * v
        self._max_abs = max(self._max_abs, a)
        if self._t is not None and t > self._t:
            dt = t - self._t
            self._iae += 0.5 * (abs(self._v) + a) * dt
            self._ise += 0.5 * (self._v * self._v + v * v) * dt
        self._t, self._v = t, v

    def result(self) -> dict[str, float | None]:
        if self.n == 0:
            return {'rms': None, 'max_abs': None, 'iae': None, 'ise': None}
        return {'rms': math.sqrt(self._sum_sq / self.n), 'max_abs': self._max_abs, 'iae': self._iae, 'ise': self._ise}


class SettlingTracker:
    """Settling time of |e| into ``band``, measured from the first sample."""

    def __init__(self, band: float) -> None:
        self.band = band
        self._t0: float | None = None
        self._ever_out = False
        self._out = False  # the latest sample was outside the band
        self._settled_at: float | None = None

    def add(self, t: float, v: float) -> None:
        if self._t0 is None:
            self._t0 = t
        if abs(v) > self.band:
            self._ever_out = True
            self._out = True
            self._settled_at = None
        elif self._out:
            self._out = False
            self._settled_at = t

    def result(self) -> float | None:
        if self._t0 is None or self._out:
            return None
        if not self._ever_out:
            return 0.0
        return self._settled_at - self._t0


class TrackingStats:
    """The error metrics of one pose stream against the reference: per-signal stats, settling, steady state."""

    def __init__(self, opt: AnalysisOptions) -> None:
        self._window_s = opt.steady_window_s
        self._stats = {k: SignalStats() for k in ('x_e_m', 'y_e_m', 'theta_e_rad', 'position_m')}
        self._recent_pos: deque[tuple[float, float]] = deque()  # (t, position error^2) over the steady window
        self._settle_pos = SettlingTracker(opt.band_position_m)
        self._settle_head = SettlingTracker(opt.band_heading_rad)
        self._bands = (opt.band_position_m, opt.band_heading_rad)

    def add(self, t: float, e: TrackingError) -> None:
        pos = math.hypot(e.x_e, e.y_e)
        st = self._stats
        st['x_e_m'].add(t, e.x_e)
        st['y_e_m'].add(t, e.y_e)
        st['theta_e_rad'].add(t, e.theta_e)
        st['position_m'].add(t, pos)
        recent = self._recent_pos
        recent.append((t, pos * pos))
        while recent and recent[0][0] < t - self._window_s:
            recent.popleft()
        self._settle_pos.add(t, pos)
        self._settle_head.add(t, e.theta_e)

    def errors(self) -> dict:
        recent = self._recent_pos
        return {
            **{k: v.result() for k, v in self._stats.items()},
            'steady_window_s': self._window_s,
            'steady_position_rms_m': math.sqrt(sum(e for _, e in recent) / len(recent)) if recent else None,
        }

    def settling(self) -> dict:
        return {
            'band_position_m': self._bands[0],
            'band_heading_rad': self._bands[1],
            'position_s': self._settle_pos.result(),
            'heading_s': self._settle_head.result(),
        }


class Moments:
    """Running mean, population standard deviation, min and max (Welford)."""

    def __init__(self) -> None:
        self.n = 0
        self._mean = 0.0
        self._m2 = 0.0
        self.min = math.inf
        self.max = -math.inf

    def add(self, v: float) -> None:
        self.n += 1
        d = v - self._mean
        self._mean += d / self.n
        self._m2 += d * (v - self._mean)
        self.min = min(self.min, v)
        self.max = max(self.max, v)

    def result(self, scale: float = 1.0) -> dict[str, float | None]:
        if self.n == 0:
            return {'mean': None, 'std': None, 'min': None, 'max': None}
        return {
            'mean': self._mean * scale,
            'std': math.sqrt(self._m2 / self.n) * scale,
            'min': self.min * scale,
            'max': self.max * scale,
        }


class Decimator:
    """Keeps every ``stride``-th row (and the last), so a series of ``expected`` rows fits ``max_points``."""

    def __init__(self, width: int, expected: int, max_points: int) -> None:
        self.width = width
        self.stride = max(1, math.ceil(expected / max(1, max_points - 1)))
        self._rows: list[tuple[float, ...]] = []
        self._i = 0
        self._last: tuple[float, ...] | None = None

    def add(self, row: tuple[float, ...]) -> None:
        if self._i % self.stride == 0:
            self._rows.append(row)
            self._last = None
        else:
            self._last = row
        self._i += 1

    def array(self) -> np.ndarray:
        rows = self._rows + ([self._last] if self._last is not None else [])
        return np.array(rows, dtype=np.float64).reshape(-1, self.width)


class RunSeries(NamedTuple):
    """Decimated time series for the figures. Times [s] are loop-clock seconds from the first stamp."""

    track: np.ndarray  # columns TRACK_COLUMNS
    commands: np.ndarray  # t [s], u1 [m/s], u2 [rad/s], on the loop clock
    estimates: np.ndarray  # t [s], v_hat [m/s], omega_hat [rad/s]
    wheels: np.ndarray  # t [s], left [rad/s], right [rad/s]
    truth: np.ndarray = np.empty((0, len(TRUTH_COLUMNS)))  # columns TRUTH_COLUMNS; no rows without ground truth


class RunResult(NamedTuple):
    label: str
    metrics: dict  # nested, JSON-ready; see the module docstring
    series: RunSeries


class _Unwrap:
    """Continuous angle from wrapped samples, for plotting."""

    def __init__(self) -> None:
        self._prev: float | None = None
        self._acc = 0.0

    def __call__(self, theta: float) -> float:
        if self._prev is None:
            self._acc = theta
        else:
            self._acc += wrap_angle(theta - self._prev)
        self._prev = theta
        return self._acc


class _PendingState(NamedTuple):
    rec: StateRecord
    odom_ns: int | None
    reference_ns: int | None


_PENDING_CAP = 20_000  # samples that may wait for their partner stream before they are given up


class RunAnalyzer:
    """Streaming analysis of one run. Feed ``(role, record)`` pairs in log-time order, then :meth:`finish`.

    ``expected`` holds the message count of each role (it sizes the decimated series); a
    ``ground_truth`` count above 0 also has odom messages kept for the drift until the truth
    brackets them (from the first ground-truth record on, otherwise).
    """

    def __init__(
        self,
        label: str,
        *,
        expected: dict[str, int],
        configs: list[ConfigRecord] = (),
        options: AnalysisOptions | None = None,
    ) -> None:
        self.label = label
        self.opt = options or AnalysisOptions()
        self._t0: int | None = None  # [ns], loop clock: the first header stamp seen
        self._configs = list(configs)
        cfg = self._configs[0] if self._configs else None
        self._nominal_period_s = 1.0 / cfg.rate_hz if cfg and math.isfinite(cfg.rate_hz) and cfg.rate_hz > 0 else None
        self._tol_ns = round(self.opt.stamp_tolerance_s * 1e9)
        mp = self.opt.max_points

        self._odom = StampIndex[Pose2D]()
        self._ref = StampIndex[tuple[Pose2D, Twist2D]]()
        self._err = StampIndex[TrackingError]()
        self._pending_odom: deque[OdomRecord] = deque()
        self._pending_state: deque[_PendingState] = deque()

        self.counts = dict.fromkeys(('odom', 'reference', 'cmd_vel', 'wheel_speeds', 'controller_state'), 0)
        self._aligned = 0
        self._unaligned = 0
        self._nonmonotonic_odom = 0
        self._last_odom_stamp: int | None = None
        self._seen = TrackingStats(self.opt)  # tracking as odometry sees it
        self._unwrap_robot = _Unwrap()
        self._unwrap_ref = _Unwrap()
        self._track = Decimator(len(TRACK_COLUMNS), expected.get('odom', 0), mp)

        self._cmd_prev: tuple[float, Twist2D] | None = None  # (loop time [s], command)
        self._cmd_log_prev: int | None = None  # [ns], log time of the previous command
        self._cmd_pending: deque[CommandRecord] = deque()  # Twists waiting for the next odom, to be timed
        self._odom_clock: tuple[int, int] | None = None  # (log_ns, stamp_ns) of the latest odom
        self._odom_first: tuple[int, int] | None = None
        self._odom_last: tuple[int, int] | None = None
        self._effort = [0.0, 0.0]
        self._peak_u = [0.0, 0.0]
        self._period = Moments()
        self._late = 0
        self._commands = Decimator(3, expected.get('cmd_vel', 0), mp)

        self._peak_wheel = [0.0, 0.0]
        self._wheels = Decimator(3, expected.get('wheel_speeds', 0), mp)

        self._steps_fresh = 0
        self._steps_stale = 0
        self._steps_saturated = 0
        self._latency = Moments()
        self._estimates = Decimator(3, expected.get('controller_state', 0), mp)
        self._final_estimates: tuple[float, float] | None = None
        self._ref_twist_last: Twist2D | None = None
        self._ref_twist_known = False
        self._checked = 0
        self._predicted = 0
        self._unmatched = 0
        self._same = [0.0, 0.0, 0.0]
        self._aligned_diff = [0.0, 0.0, 0.0]
        self._aligned_checked = 0

        # Ground truth, when the bag has it: true tracking, and the odometry's drift from the truth.
        self._has_truth = expected.get('ground_truth', 0) > 0
        self._truth_count = 0
        self._truth_aligned = 0
        self._truth_unaligned = 0
        self._true = TrackingStats(self.opt)
        self._truth = StampIndex[Pose2D]()
        self._pending_truth: deque[OdomRecord] = deque()  # waiting for the reference to bracket them
        self._pending_drift: deque[OdomRecord] = deque()  # odom waiting for the truth to bracket it
        self._drift_pos = SignalStats()
        self._drift_head = SignalStats()
        self._drift_final: float | None = None
        self._drift_unmatched = 0
        self._unwrap_truth = _Unwrap()
        self._truth_track = Decimator(len(TRUTH_COLUMNS), expected.get('ground_truth', 0), mp)

    # -- feeding ---------------------------------------------------------------------------

    def feed(self, role: str, rec) -> None:
        if role == 'odom':
            self._on_odom(rec)
        elif role == 'reference':
            self._on_reference(rec)
        elif role == 'cmd_vel':
            self._on_command(rec)
        elif role == 'wheel_speeds':
            self._on_wheels(rec)
        elif role == 'controller_state':
            self._on_state(rec)
        elif role == 'ground_truth':
            self._on_truth(rec)
        # controller_config was read up front (``configs``)

    def _t(self, ns: int) -> float:
        """Loop time [s] from a header stamp [ns], relative to the first stamp seen."""
        if self._t0 is None:
            self._t0 = ns
        return (ns - self._t0) * _NS

    def _on_odom(self, rec: OdomRecord) -> None:
        self.counts['odom'] += 1
        if self._last_odom_stamp is not None and rec.stamp_ns <= self._last_odom_stamp:
            self._nonmonotonic_odom += 1
        self._last_odom_stamp = rec.stamp_ns
        self._odom.add(rec.stamp_ns, rec.pose)
        self._time_commands(rec)
        if self._odom_first is None:
            self._odom_first = (rec.log_ns, rec.stamp_ns)
        self._odom_last = (rec.log_ns, rec.stamp_ns)
        self._pending_odom.append(rec)
        self._drain_odom(final=False)
        self._drain_states(final=False)
        if self._has_truth:
            self._pending_drift.append(rec)
            self._drain_drift(final=False)

    def _on_reference(self, rec: OdomRecord) -> None:
        self.counts['reference'] += 1
        self._ref.add(rec.stamp_ns, (rec.pose, rec.twist))
        self._ref_twist_last = rec.twist
        if rec.twist.v != 0.0 or rec.twist.omega != 0.0:
            self._ref_twist_known = True
        self._drain_odom(final=False)
        self._drain_states(final=False)
        self._drain_truth(final=False)

    def _drain_odom(self, final: bool) -> None:
        self._unaligned += self._align_with_reference(self._pending_odom, final, self._error_sample)

    def _drain_truth(self, final: bool) -> None:
        self._truth_unaligned += self._align_with_reference(self._pending_truth, final, self._truth_sample)

    def _align_with_reference(self, pending: deque[OdomRecord], final: bool, sample) -> int:
        """Call ``sample(rec, ref_pose, ref_twist)`` for each pending record the reference now brackets.

        Returns how many records were given up (outside the reference's time span).
        """
        hold_ns = round(self.opt.hold_reference_s * 1e9)
        lost = 0
        while pending:
            rec = pending[0]
            s = rec.stamp_ns
            latest = self._ref.latest
            if latest is None or s > latest[0]:
                overflow = len(pending) > _PENDING_CAP
                if not (final or overflow):
                    return lost
                pending.popleft()
                if latest is not None and s - latest[0] <= hold_ns:
                    sample(rec, *latest[1])  # hold the last reference briefly (ZOH)
                else:
                    lost += 1
                continue
            pending.popleft()
            br = self._ref.bracket(s)
            if br is None:  # before the first reference sample
                lost += 1
                continue
            k0, (p0, w0), k1, (p1, w1) = br
            sample(rec, interpolate_pose(k0, p0, k1, p1, s), interpolate_twist(k0, w0, k1, w1, s))
        return lost

    def _error_sample(self, rec: OdomRecord, ref_pose: Pose2D, ref_twist: Twist2D) -> None:
        e = tracking_error(rec.pose, ref_pose)
        t = self._t(rec.stamp_ns)
        self._seen.add(t, e)
        self._err.add(rec.stamp_ns, e)
        self._aligned += 1
        self._track.add((
            t, rec.pose.x, rec.pose.y, self._unwrap_robot(rec.pose.theta),
            ref_pose.x, ref_pose.y, self._unwrap_ref(ref_pose.theta),
            e.x_e, e.y_e, e.theta_e, ref_twist.v, ref_twist.omega,
        ))  # fmt: skip

    def _on_truth(self, rec: OdomRecord) -> None:
        self._has_truth = True
        self._truth_count += 1
        self._truth.add(rec.stamp_ns, rec.pose)
        self._pending_truth.append(rec)
        self._drain_truth(final=False)
        self._drain_drift(final=False)

    def _truth_sample(self, rec: OdomRecord, ref_pose: Pose2D, ref_twist: Twist2D) -> None:
        e = tracking_error(rec.pose, ref_pose)
        t = self._t(rec.stamp_ns)
        self._true.add(t, e)
        self._truth_aligned += 1
        p = rec.pose
        self._truth_track.add((t, p.x, p.y, self._unwrap_truth(p.theta), e.x_e, e.y_e, e.theta_e))

    def _drain_drift(self, final: bool) -> None:
        """Odometry against the truth at each odom stamp (the truth interpolated there, if it brackets it)."""
        pending = self._pending_drift
        while pending:
            rec = pending[0]
            latest = self._truth.latest_key
            if latest is None or rec.stamp_ns > latest:
                if not (final or len(pending) > _PENDING_CAP):
                    return
                pending.popleft()
                self._drift_unmatched += 1
                continue
            pending.popleft()
            br = self._truth.bracket(rec.stamp_ns)
            if br is None:  # before the first ground-truth sample
                self._drift_unmatched += 1
                continue
            truth = interpolate_pose(*br, rec.stamp_ns)
            t = self._t(rec.stamp_ns)
            d = math.hypot(rec.pose.x - truth.x, rec.pose.y - truth.y)
            self._drift_pos.add(t, d)
            self._drift_head.add(t, wrap_angle(rec.pose.theta - truth.theta))
            self._drift_final = d

    def _on_command(self, rec: CommandRecord) -> None:
        self.counts['cmd_vel'] += 1
        # Jitter is a property of reception: periods of the log (receive) times.
        if self._cmd_log_prev is not None:
            period = (rec.log_ns - self._cmd_log_prev) * _NS
            self._period.add(period)
            if self._nominal_period_s is not None and period > 1.5 * self._nominal_period_s:
                self._late += 1
        self._cmd_log_prev = rec.log_ns
        if rec.stamp_ns is not None:
            self._command_at(rec.stamp_ns, rec.command)
        else:
            self._cmd_pending.append(rec)
            if len(self._cmd_pending) > _PENDING_CAP:
                self._time_commands(None)

    def _time_commands(self, odom: OdomRecord | None) -> None:
        """Put unstamped commands on the loop clock, by interpolating the odom (log -> stamp) relation.

        A Twist has only its receive time, in the recorder's clock, which need not be the loop's
        (a wall-clock recorder of a simulated-time loop). Odometry is received all along with its
        stamp, so the loop time of a command is interpolated between the odom received just before
        and just after it (extrapolated at the ends with the nearest one's offset).
        """
        prev = self._odom_clock
        nxt = (odom.log_ns, odom.stamp_ns) if odom is not None else None
        while self._cmd_pending:
            rec = self._cmd_pending[0]
            if nxt is not None and rec.log_ns > nxt[0]:
                break
            self._cmd_pending.popleft()
            if prev is not None and nxt is not None and nxt[0] > prev[0]:
                a = (rec.log_ns - prev[0]) / (nxt[0] - prev[0])
                stamp = round(prev[1] + a * (nxt[1] - prev[1]))
            else:
                ref = nxt or prev
                stamp = rec.log_ns if ref is None else ref[1] + (rec.log_ns - ref[0])
            self._command_at(stamp, rec.command)
        if nxt is not None:
            self._odom_clock = nxt

    def _command_at(self, stamp_ns: int, u: Twist2D) -> None:
        t = self._t(stamp_ns)
        if self._cmd_prev is not None:
            t_prev, u_prev = self._cmd_prev
            dt = t - t_prev
            if dt > 0:
                self._effort[0] += u_prev.v * u_prev.v * dt
                self._effort[1] += u_prev.omega * u_prev.omega * dt
        self._cmd_prev = (t, u)
        self._peak_u[0] = max(self._peak_u[0], abs(u.v))
        self._peak_u[1] = max(self._peak_u[1], abs(u.omega))
        self._commands.add((t, u.v, u.omega))

    def _on_wheels(self, rec: WheelRecord) -> None:
        self.counts['wheel_speeds'] += 1
        w = rec.wheels
        self._peak_wheel[0] = max(self._peak_wheel[0], abs(w.left))
        self._peak_wheel[1] = max(self._peak_wheel[1], abs(w.right))
        self._wheels.add((self._t(rec.stamp_ns), w.left, w.right))

    def _on_state(self, rec: StateRecord) -> None:
        self.counts['controller_state'] += 1
        s = rec.state
        if s.inputs_fresh == 1.0:
            self._steps_fresh += 1
            if s.saturation_scale < 1.0 - 1e-12:
                self._steps_saturated += 1
        else:
            self._steps_stale += 1
        odom_ns = seconds_to_ns(s.odom_stamp)
        if odom_ns is not None and s.inputs_fresh == 1.0:
            self._latency.add((rec.stamp_ns - odom_ns) * _NS)  # both on the loop clock
        if math.isfinite(s.v_hat) and math.isfinite(s.omega_hat):
            self._final_estimates = (s.v_hat, s.omega_hat)
            self._estimates.add((self._t(rec.stamp_ns), s.v_hat, s.omega_hat))
        if s.inputs_fresh == 1.0:
            self._pending_state.append(_PendingState(rec, odom_ns, seconds_to_ns(s.reference_stamp)))
            self._drain_states(final=False)

    def _drain_states(self, final: bool) -> None:
        """Compare diagnostics with errors rebuilt from the very messages each step used, and at its instant."""
        while self._pending_state:
            p = self._pending_state[0]
            t_ns = p.rec.stamp_ns  # the step's instant
            ready = _reached(self._odom.latest_key, max(t_ns, p.odom_ns or 0)) and _reached(
                self._ref.latest_key, max(t_ns, p.reference_ns or 0)
            )
            if not (ready or final or len(self._pending_state) > _PENDING_CAP):
                return
            self._pending_state.popleft()
            s = p.rec.state
            got = (s.x_e, s.y_e, s.theta_e)
            predicted = (s.odom_prediction > 0.0) or (s.reference_prediction > 0.0)  # NaN (old bags): no
            if predicted:
                self._predicted += 1
            elif p.odom_ns is not None and p.reference_ns is not None:
                pose = self._odom.nearest(p.odom_ns, self._tol_ns)
                ref = self._ref.nearest(p.reference_ns, self._tol_ns)
                if pose is None or ref is None:
                    self._unmatched += 1
                else:
                    self._checked += 1
                    e = tracking_error(pose, ref[0])
                    for i, d in enumerate(_diff(e, got)):
                        self._same[i] = max(self._same[i], d)
            e_al = self._error_at(t_ns)
            if e_al is not None:
                self._aligned_checked += 1
                for i, d in enumerate(_diff(e_al, got)):
                    self._aligned_diff[i] = max(self._aligned_diff[i], d)

    def _error_at(self, t_ns: int) -> TrackingError | None:
        """The error at ``t_ns``: robot and reference interpolated there, if both bracket it."""
        rb, fb = self._odom.bracket(t_ns), self._ref.bracket(t_ns)
        if rb is None or fb is None:
            return None
        k0, p0, k1, p1 = rb
        j0, (r0, _), j1, (r1, _) = fb
        return tracking_error(interpolate_pose(k0, p0, k1, p1, t_ns), interpolate_pose(j0, r0, j1, r1, t_ns))

    # -- result ----------------------------------------------------------------------------

    def finish(self, bag: str = '', duration_s: float | None = None) -> RunResult:
        self._time_commands(None)
        self._drain_odom(final=True)
        self._drain_states(final=True)
        self._drain_truth(final=True)
        self._drain_drift(final=True)
        if self._aligned == 0:
            msg = (
                f'{bag or self.label}: no odom sample could be aligned with a reference sample '
                f'({self.counts["odom"]} odom, {self.counts["reference"]} reference): are their header stamps '
                f'in the same clock?'
            )
            raise BagError(msg)
        cfg = self._configs[-1] if self._configs else None
        steps = self._steps_fresh + self._steps_stale
        est = self._final_estimates
        v_r = self._ref_twist_last.v if self._ref_twist_known else None
        w_r = self._ref_twist_last.omega if self._ref_twist_known else None

        def rel(a, b):
            return None if a is None or b is None or b == 0.0 else (a - b) / b

        (l0, s0), (l1, s1) = self._odom_first, self._odom_last
        loop_s = (s1 - s0) * _NS
        # How fast the loop clock ran against the recorder's: 1 unless a wall-clock recorder
        # recorded a simulated-time loop. Receive periods are only compared with the nominal
        # control period when both clocks agree.
        rate = (s1 - s0) / (l1 - l0) if l1 > l0 and s1 > s0 else None
        same_clock = rate is not None and abs(rate - 1.0) < 0.05
        metrics = {
            'label': self.label,
            'bag': bag,
            'duration_s': loop_s,
            'recording_duration_s': duration_s,
            'law': cfg.config.law if cfg else None,
            'rate_hz': cfg.rate_hz if cfg else None,
            'config': (config_to_dict(cfg.config) | {'rate_hz': cfg.rate_hz}) if cfg else None,
            'config_changes': max(0, len(self._configs) - 1),
            'samples': {
                **self.counts,
                'aligned': self._aligned,
                'odom_unaligned': self._unaligned,
                'odom_stamps_not_increasing': self._nonmonotonic_odom,
            },
            'errors': self._seen.errors(),
            'settling': self._seen.settling(),
            'effort': {
                'u1_sq_integral': self._effort[0] if self.counts['cmd_vel'] else None,
                'u2_sq_integral': self._effort[1] if self.counts['cmd_vel'] else None,
                'u1_peak': self._peak_u[0] if self.counts['cmd_vel'] else None,
                'u2_peak': self._peak_u[1] if self.counts['cmd_vel'] else None,
            },
            'wheels': {
                'left_peak': self._peak_wheel[0] if self.counts['wheel_speeds'] else None,
                'right_peak': self._peak_wheel[1] if self.counts['wheel_speeds'] else None,
                'saturated_fraction': self._steps_saturated / self._steps_fresh if self._steps_fresh else None,
                'braking_fraction': self._steps_stale / steps if steps else None,
            },
            'estimates': {
                'v_hat_final': est[0] if est else None,
                'omega_hat_final': est[1] if est else None,
                'v_r': v_r,
                'omega_r': w_r,
                'v_hat_rel_error': rel(est[0] if est else None, v_r),
                'omega_hat_rel_error': rel(est[1] if est else None, w_r),
            },
            'timing': {
                **{f'cmd_period_{k}_ms': v for k, v in self._period.result(1e3).items()},
                'nominal_period_ms': self._nominal_period_s * 1e3 if self._nominal_period_s else None,
                'late_periods': self._late if self._nominal_period_s and same_clock else None,
                'loop_to_receive_clock_rate': rate,
                **{f'latency_{k}_ms': v for k, v in self._latency.result(1e3).items()},
            },
            'diagnostics': {
                'checked_steps': self._checked,
                'predicted_steps': self._predicted,
                'unmatched_steps': self._unmatched,
                'same_inputs_max_abs': dict(zip(('x_e_m', 'y_e_m', 'theta_e_rad'), self._same))
                if self._checked
                else None,
                'time_aligned_steps': self._aligned_checked,
                'time_aligned_max_abs': dict(zip(('x_e_m', 'y_e_m', 'theta_e_rad'), self._aligned_diff))
                if self._aligned_checked
                else None,
            },
        }
        if self._truth_count:
            metrics['samples'] |= {'ground_truth': self._truth_count, 'ground_truth_aligned': self._truth_aligned,
                                   'ground_truth_unaligned': self._truth_unaligned}  # fmt: skip
            metrics['true_errors'] = self._true.errors()
            metrics['true_settling'] = self._true.settling()
            metrics['drift'] = self._drift_metrics()
        series = RunSeries(
            self._track.array(), self._commands.array(), self._estimates.array(), self._wheels.array(),
            self._truth_track.array(),
        )  # fmt: skip
        return RunResult(self.label, metrics, series)

    def _drift_metrics(self) -> dict:
        pos, head = self._drift_pos.result(), self._drift_head.result()
        return {
            'position_m': {'rms': pos['rms'], 'max_abs': pos['max_abs']},
            'heading_rad': {'rms': head['rms'], 'max_abs': head['max_abs']},
            'final_m': self._drift_final,
            'samples': self._drift_pos.n,
            'odom_unmatched': self._drift_unmatched,
        }


def _reached(latest: int | None, key: int) -> bool:
    return latest is not None and latest >= key


def _diff(e: TrackingError, got: tuple[float, float, float]) -> tuple[float, float, float]:
    return abs(e.x_e - got[0]), abs(e.y_e - got[1]), abs(wrap_angle(e.theta_e - got[2]))


def flatten(metrics: dict, prefix: str = '') -> dict[str, object]:
    """``{'a': {'b': 1}}`` -> ``{'a.b': 1}``, for CSV columns. The ``config`` block is left out."""
    out: dict[str, object] = {}
    for key, val in metrics.items():
        if key == 'config' and not prefix:
            continue
        name = f'{prefix}{key}'
        if isinstance(val, dict):
            out.update(flatten(val, name + '.'))
        else:
            out[name] = val
    return out
