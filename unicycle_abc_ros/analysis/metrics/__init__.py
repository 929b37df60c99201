r"""Metrics of one run, computed in one streaming pass with running sums, one module per concern.

:class:`RunAnalyzer` (:mod:`.analyzer`) consumes the records of :mod:`unicycle_abc_ros.bags` in
log-time order and composes one typed :class:`RunMetrics` (:mod:`.run`) from the results of:

- :mod:`.tracking`: tracking errors and settling (:class:`TrackingErrors`, :class:`Settling`);
- :mod:`.alignment`: samples and their alignment with the reference (:class:`Samples`);
- :mod:`.commands`: control effort, wheel peaks, saturation and braking (:class:`Effort`, :class:`Wheels`);
- :mod:`.timing`: cmd_vel periods and jitter, the two clocks, latency (:class:`Timing`);
- :mod:`.estimates`: the estimates against the reference twist (:class:`Estimates`);
- :mod:`.diagnostics`: the controller's diagnostics checked (:class:`Diagnostics`);
- :mod:`.ground_truth`: true tracking and the odometry's drift (:class:`Drift`).

``metrics.json`` is written from :class:`RunMetrics` and read back into it (:class:`MetricsFile`,
:func:`read_metrics`); a field's name is its key there.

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

from unicycle_abc_ros.analysis.metrics.alignment import Samples
from unicycle_abc_ros.analysis.metrics.analyzer import RunAnalyzer, analyze_bag
from unicycle_abc_ros.analysis.metrics.commands import Effort, Wheels
from unicycle_abc_ros.analysis.metrics.diagnostics import Diagnostics, ErrorBound
from unicycle_abc_ros.analysis.metrics.estimates import Estimates
from unicycle_abc_ros.analysis.metrics.ground_truth import TRUTH_COLUMNS, Drift, RmsMax
from unicycle_abc_ros.analysis.metrics.options import AnalysisOptions
from unicycle_abc_ros.analysis.metrics.run import (
    MetricsFile,
    RunMetrics,
    RunResult,
    RunSeries,
    flatten,
    json_safe,
    read_metrics,
)
from unicycle_abc_ros.analysis.metrics.stats import (
    Decimator,
    Moments,
    SettlingTracker,
    SignalMetrics,
    SignalStats,
    Spread,
)
from unicycle_abc_ros.analysis.metrics.timing import Timing
from unicycle_abc_ros.analysis.metrics.tracking import TRACK_COLUMNS, Settling, TrackingErrors, TrackingStats

__all__ = [
    'TRACK_COLUMNS',
    'TRUTH_COLUMNS',
    'AnalysisOptions',
    'Decimator',
    'Diagnostics',
    'Drift',
    'Effort',
    'ErrorBound',
    'Estimates',
    'MetricsFile',
    'Moments',
    'RmsMax',
    'RunAnalyzer',
    'analyze_bag',
    'RunMetrics',
    'RunResult',
    'RunSeries',
    'Samples',
    'Settling',
    'SettlingTracker',
    'SignalMetrics',
    'SignalStats',
    'Spread',
    'Timing',
    'TrackingErrors',
    'TrackingStats',
    'Wheels',
    'flatten',
    'json_safe',
    'read_metrics',
]
