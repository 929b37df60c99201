"""Writing the results: ``metrics.json``, ``metrics.csv`` and a Markdown report that embeds the figures."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path

from unicycle_abc_ros.analysis.figures import FIGURES
from unicycle_abc_ros.analysis.metrics import AnalysisOptions, MetricsFile, RunMetrics, RunResult, flatten

__all__ = ['KEY_METRICS', 'summary_table', 'write_csv', 'write_json', 'write_report']

#: The rows of the summary and comparison tables: (title, dotted metric path, format).
KEY_METRICS = (
    ('law', 'law', 's'),
    ('duration, loop clock [s]', 'duration_s', '.2f'),
    ('RMS position error [m]', 'errors.position_m.rms', '.4g'),
    ('max position error [m]', 'errors.position_m.max_abs', '.4g'),
    ('steady-state RMS position error, last 10 s [m]', 'errors.steady_position_rms_m', '.3g'),
    ('RMS heading error [rad]', 'errors.theta_e_rad.rms', '.4g'),
    ('max heading error [rad]', 'errors.theta_e_rad.max_abs', '.4g'),
    ('IAE position [m s]', 'errors.position_m.iae', '.4g'),
    ('ISE position [m^2 s]', 'errors.position_m.ise', '.4g'),
    ('IAE heading [rad s]', 'errors.theta_e_rad.iae', '.4g'),
    ('ISE heading [rad^2 s]', 'errors.theta_e_rad.ise', '.4g'),
    ('settling, position [s]', 'settling.position_s', '.2f'),
    ('settling, heading [s]', 'settling.heading_s', '.2f'),
    ('true RMS position error [m]', 'true_errors.position_m.rms', '.4g'),
    ('true max position error [m]', 'true_errors.position_m.max_abs', '.4g'),
    ('true steady-state RMS position error, last 10 s [m]', 'true_errors.steady_position_rms_m', '.3g'),
    ('true RMS heading error [rad]', 'true_errors.theta_e_rad.rms', '.4g'),
    ('true max heading error [rad]', 'true_errors.theta_e_rad.max_abs', '.4g'),
    ('true IAE position [m s]', 'true_errors.position_m.iae', '.4g'),
    ('true ISE position [m^2 s]', 'true_errors.position_m.ise', '.4g'),
    ('true settling, position [s]', 'true_settling.position_s', '.2f'),
    ('true settling, heading [s]', 'true_settling.heading_s', '.2f'),
    ('odometry drift from the truth, RMS [m]', 'drift.position_m.rms', '.4g'),
    ('odometry drift from the truth, max [m]', 'drift.position_m.max_abs', '.4g'),
    ('odometry heading drift, max [rad]', 'drift.heading_rad.max_abs', '.4g'),
    ('effort int u1^2 dt [m^2/s]', 'effort.u1_sq_integral', '.4g'),
    ('effort int u2^2 dt [rad^2/s]', 'effort.u2_sq_integral', '.4g'),
    ('peak |u1| [m/s]', 'effort.u1_peak', '.4g'),
    ('peak |u2| [rad/s]', 'effort.u2_peak', '.4g'),
    ('peak |wheel left| [rad/s]', 'wheels.left_peak', '.4g'),
    ('peak |wheel right| [rad/s]', 'wheels.right_peak', '.4g'),
    ('time saturated [fraction]', 'wheels.saturated_fraction', '.3f'),
    ('time braking on stale input [fraction]', 'wheels.braking_fraction', '.3f'),
    ('final v_hat [m/s]', 'estimates.v_hat_final', '.4f'),
    ('true v_r [m/s]', 'estimates.v_r', '.4g'),
    ('final omega_hat [rad/s]', 'estimates.omega_hat_final', '.4f'),
    ('true omega_r [rad/s]', 'estimates.omega_r', '.4g'),
    ('cmd_vel period mean [ms]', 'timing.cmd_period_mean_ms', '.3f'),
    ('cmd_vel period jitter (std) [ms]', 'timing.cmd_period_std_ms', '.3f'),
    ('cmd_vel period max [ms]', 'timing.cmd_period_max_ms', '.3f'),
    ('late cmd_vel periods (> 1.5 nominal)', 'timing.late_periods', 'd'),
    ('odom-to-command latency mean [ms]', 'timing.latency_mean_ms', '.3f'),
    ('odom-to-command latency max [ms]', 'timing.latency_max_ms', '.3f'),
    ('diagnostics vs recomputed, max |dx_e| [m]', 'diagnostics.same_inputs_max_abs.x_e_m', '.2e'),
    ('diagnostics vs recomputed, max |dy_e| [m]', 'diagnostics.same_inputs_max_abs.y_e_m', '.2e'),
    ('diagnostics vs recomputed, max |dtheta_e| [rad]', 'diagnostics.same_inputs_max_abs.theta_e_rad', '.2e'),
    ('diagnostics vs error at the step instant, max |dx_e| [m]', 'diagnostics.time_aligned_max_abs.x_e_m', '.2e'),
    ('diagnostics vs error at the step instant, max |dy_e| [m]', 'diagnostics.time_aligned_max_abs.y_e_m', '.2e'),
)


def _get(metrics: RunMetrics, path: str):
    """The metric at a dotted path (field names, as in metrics.json); None where a block is absent."""
    val = metrics
    for part in path.split('.'):
        val = getattr(val, part, None)
        if val is None:
            return None
    return val


def _fmt(val, fmt: str) -> str:
    if val is None:
        return '-'
    if isinstance(val, float) and not math.isfinite(val):
        return str(val)
    try:
        return format(val, fmt)
    except (TypeError, ValueError):
        return str(val)


def summary_table(results: Sequence[RunResult], markdown: bool = False) -> str:
    """The key metrics, one column per run."""
    header = ['metric', *(r.label for r in results)]
    rows = [[title, *(_fmt(_get(r.metrics, path), fmt) for r in results)] for title, path, fmt in KEY_METRICS]
    if markdown:

        def cells(row):  # a literal '|' (as in 'peak |u1|') would split a Markdown cell
            return '| ' + ' | '.join(c.replace('|', '\\|') for c in row) + ' |'

        lines = [cells(header), '|' + '---|' * len(header)]
        lines += [cells(row) for row in rows]
        return '\n'.join(lines)
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    return '\n'.join('  '.join(c.ljust(w) for c, w in zip(row, widths)).rstrip() for row in [header, *rows])


def write_json(results: Sequence[RunResult], path: Path, options: AnalysisOptions | dict) -> None:
    """``metrics.json``: the options and each run's metrics (see :class:`MetricsFile`)."""
    opt = options if isinstance(options, AnalysisOptions) else AnalysisOptions(**options)
    MetricsFile(opt, tuple(r.metrics for r in results)).write(path)


def write_csv(results: Sequence[RunResult], path: Path) -> None:
    """One row per run; columns are the dotted metric paths."""
    rows = [flatten(r.metrics.to_dict()) for r in results]
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    with path.open('w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        for row in rows:
            w.writerow({k: ('' if v is None else v) for k, v in row.items()})


def write_report(results: Sequence[RunResult], out_dir: Path, figures: Sequence[Path]) -> Path:
    """``report.md``: the summary (or comparison) table, the checks, and the embedded figures."""
    several = len(results) > 1
    lines = ['# Run analysis', '']
    lines += ['Bags analysed:', '']
    lines += [f'- **{r.label}**: `{r.metrics.bag}`' for r in results]
    lines += ['', '## Comparison' if several else '## Summary', '', summary_table(results, markdown=True), '']
    lines += [
        'Errors are recomputed from `odom` and `reference` (reference interpolated to each odom stamp), '
        'not taken from the controller: this is tracking as odometry sees it. Where a bag has '
        "`ground_truth` (a simulated plant's true pose), the rows marked *true* are the same metrics of "
        'the true pose against the reference (interpolated to each ground-truth stamp): the true '
        'tracking; the odometry drift is the distance from odom to the truth at the odom stamps. '
        "They read '-' for a bag without ground truth. Definitions: "
        '`unicycle_abc_ros/analysis/metrics/`. Every metric is in `metrics.json` and `metrics.csv`.',
        '',
    ]
    lines += ['## Checks', '']
    for r in results:
        lines += _checks(r)
    lines += ['## Figures', '']
    names = {p.name for p in figures}
    for name, caption in FIGURES.items():
        if name in names:
            lines += [f'### {caption}', '', f'![{caption}]({name})', '']
    path = out_dir / 'report.md'
    path.write_text('\n'.join(lines))
    return path


def _checks(r: RunResult) -> list[str]:
    m = r.metrics
    d = m.diagnostics
    s = m.samples
    out = [f'**{r.label}**', '']
    if d.checked_steps:
        worst = d.same_inputs_max_abs.largest
        verdict = 'agree' if worst < 1e-9 else 'DISAGREE'
        out.append(
            f'- Controller diagnostics {verdict} with errors recomputed from the very odom and reference '
            f'messages each step used: max difference {worst:.2e} over {d.checked_steps} steps'
            + (f' ({d.unmatched_steps} steps whose inputs were not in the bag)' if d.unmatched_steps else '')
            + '.'
        )
    elif d.predicted_steps:
        out.append(
            f'- All {d.predicted_steps} checked steps carried their inputs to the step instant (latency '
            'compensation); `replay` checks that prediction exactly.'
        )
    else:
        out.append('- No controller_state with input stamps: the controller diagnostics could not be checked.')
    if d.time_aligned_max_abs is not None:
        worst = d.time_aligned_max_abs.largest
        out.append(
            f"- Against the error rebuilt at each step's own instant (robot and reference interpolated to the "
            f'step stamp), the diagnostics differ by at most {worst:.2e} over {d.time_aligned_steps} steps: '
            "what the controller could not know of the inputs' age (0 when it compensates exactly)."
        )
    out.append(
        f'- Samples: {s.odom} odom, {s.reference} reference, {s.aligned} aligned'
        f' ({s.odom_unaligned} odom outside the reference time span), {s.cmd_vel} cmd_vel,'
        f' {s.controller_state} controller_state.'
    )
    if m.drift is not None and m.true_errors is not None:
        seen, true, drift = m.errors, m.true_errors, m.drift
        out.append(
            f'- Ground truth: {s.ground_truth} samples. Position error RMS {_fmt(seen.position_m.rms, ".4g")} m '
            f'as odometry sees it, {_fmt(true.position_m.rms, ".4g")} m true; steady state (last '
            f'{seen.steady_window_s:g} s) {_fmt(seen.steady_position_rms_m, ".3g")} m as odometry sees it, '
            f'{_fmt(true.steady_position_rms_m, ".3g")} m true. Odometry drift from the truth: '
            f'RMS {_fmt(drift.position_m.rms, ".3g")} m, max {_fmt(drift.position_m.max_abs, ".3g")} m, '
            f'heading max {_fmt(drift.heading_rad.max_abs, ".3g")} rad.'
        )
    if s.odom_stamps_not_increasing:
        out.append(f'- {s.odom_stamps_not_increasing} odom header stamps did not increase.')
    rate = m.timing.loop_to_receive_clock_rate
    if rate is not None and abs(rate - 1.0) >= 0.05:
        out.append(
            f"- The loop clock ran {rate:.2f}x the recorder's clock (a simulated-time loop recorded on the "
            f'wall clock): everything is timed on the loop clock except the cmd_vel receive periods.'
        )
    late = m.timing.late_periods
    if late:
        out.append(f'- {late} cmd_vel periods exceeded 1.5 nominal periods (missed or late control steps).')
    out.append('')
    return out
