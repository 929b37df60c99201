"""Robustness study: what each effect of a real base does to the adaptive law and to the baseline.

Each effect of :class:`~unicycle_abc_ros.sim.plant.PlantConfig` (odometry noise, latency, rate, the
speed limiter's acceleration limit, the motor lag, a wheel-radius calibration error) is swept over a
range of magnitudes on an otherwise ideal base, with the batched simulator
(:func:`~unicycle_abc_ros.sim.batch.simulate_batch`, which runs the controller's timing model), for
both the adaptive law (the paper's gains) and the Kanayama baseline (its defaults), from several
seeded initial errors per magnitude. Every figure comes from the **true** pose.

The baseline run is the paper's circle (``v_r = 0.5 m/s``, ``omega_r = 0.6 rad/s``, ``k1 = 1.25``,
``k2 = 3.5``) with the estimates starting from 0 as in the paper: the estimates are what the adaptive
law adds over the baseline, and an effect that biases them must show. The run lasts 40 s instead of
30 s, so that the last 10 s (the steady-state window) lie well after the transient (the ideal
steady-state RMS is then 0.02-0.4 mm).

A magnitude **breaks** the law when, for any start: a value is not finite; the robot braked on
stale odometry at any step after its first odometry arrived; the steady-state RMS true position error
exceeds ``ERROR_BAND_M``; it grew by more than ``GROWTH_FACTOR`` from the window before (and is over
``GROWTH_FLOOR_M``); or an estimate moved by more than ``DRIFT_LIMIT`` over the last window. The
magnitude where the adaptive law starts to break is bracketed on the grid, then bisected.

Command line: :mod:`unicycle_abc_ros.cli.robustness` (``robustness``, or ``make robustness``).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from unicycle_abc_ros.core.limiter import SpeedLimits
from unicycle_abc_ros.sim.batch import BatchSpec, simulate_batch
from unicycle_abc_ros.sim.plant import CalibrationError, PlantConfig

__all__ = [
    'DRIFT_LIMIT',
    'EFFECTS',
    'ERROR_BAND_M',
    'GROWTH_FACTOR',
    'GROWTH_FLOOR_M',
    'ROBUSTNESS_COLUMNS',
    'Effect',
    'plot_effect',
    'run_study',
]


ERROR_BAND_M = 0.02  # [m], steady-state RMS true position error above this: broken (the batch's settle band)
GROWTH_FACTOR = 1.25  # [1], last window's RMS over the window before's (a linear drift from 0 gives 35/25 = 1.4)
GROWTH_FLOOR_M = 0.005  # [m], growth below this RMS is not counted (noise of 20 mm gives up to 4.4 mm, and fluctuates)
DRIFT_LIMIT = 0.01  # [m/s and rad/s], an estimate moving more than this over the last window: drifting

V_R, OMEGA_R = 0.5, 0.6  # [m/s], [rad/s]: the paper's circle
PAPER_ERROR = (0.5, 0.4, 0.5)  # [m, m, rad]
START_BOX = (0.5, 0.4, 0.5)  # [m, m, rad], further starts are drawn uniformly in +- this box
LAWS = ('adaptive', 'kanayama')


def _noise_position(p: PlantConfig, m: float) -> PlantConfig:
    return dataclasses.replace(p, noise_position_std=m)


def _noise_heading(p: PlantConfig, m: float) -> PlantConfig:
    return dataclasses.replace(p, noise_heading_std=m)


def _latency(p: PlantConfig, m: float) -> PlantConfig:
    return dataclasses.replace(p, odometry=dataclasses.replace(p.odometry, latency=m))


def _rate(p: PlantConfig, m: float) -> PlantConfig:
    return dataclasses.replace(p, odometry=dataclasses.replace(p.odometry, rate_hz=m))


def _acceleration(p: PlantConfig, m: float) -> PlantConfig:
    # The same figure for v [m/s^2] and omega [rad/s^2], both directions.
    lim = SpeedLimits(max_acceleration=m, min_acceleration=-m)
    return dataclasses.replace(p, linear_limiter=lim, angular_limiter=lim)


def _jerk(p: PlantConfig, m: float) -> PlantConfig:
    # Jerk alone, the same figure for v [m/s^3] and omega [rad/s^3].
    lim = SpeedLimits(max_jerk=m, min_jerk=-m)
    return dataclasses.replace(p, linear_limiter=lim, angular_limiter=lim)


def _motor_tau(p: PlantConfig, m: float) -> PlantConfig:
    return dataclasses.replace(p, motor_time_constant=m)


def _radius(p: PlantConfig, m: float) -> PlantConfig:
    # Both wheels: a scale error (tyre wear, pressure), the one odometry cannot see at all.
    return dataclasses.replace(p, calibration_error=CalibrationError(left_radius=m, right_radius=m))


@dataclass(frozen=True)
class Effect:
    """One effect of the base and the magnitudes it is swept over (SI units)."""

    name: str
    label: str  # for the figure and the table
    unit: str  # of ``scale * magnitude``, for display
    scale: float  # SI -> display unit
    values: tuple[float, ...]  # [SI], the sweep grid
    apply: Callable[[PlantConfig, float], PlantConfig]
    worse: str = 'up'  # up: larger is worse; down: smaller is worse; both: larger |m| is worse
    compensation: bool = True  # the controller's latency_compensation
    log_x: bool = False

    def severity(self, m: float) -> float:
        return {'up': m, 'down': -m, 'both': abs(m)}[self.worse]


EFFECTS = (
    Effect('noise_position', 'odometry position noise sigma', 'mm', 1e3,
           (0.0, 0.002, 0.005, 0.01, 0.015, 0.02), _noise_position),
    Effect('noise_heading', 'odometry heading noise sigma', 'mrad', 1e3,
           (0.0, 0.002, 0.005, 0.01, 0.015, 0.02), _noise_heading),
    Effect('latency', 'odometry latency (compensated)', 'ms', 1e3,
           (0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.55), _latency),
    Effect('latency_uncompensated', 'odometry latency, compensation off', 'ms', 1e3,
           (0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3), _latency, compensation=False),
    Effect('odometry_rate', 'odometry rate', 'Hz', 1.0, (1.0, 1.5, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0), _rate,
           worse='down', log_x=True),
    Effect('acceleration_limit', 'acceleration limit (m/s^2 and rad/s^2)', 'm/s^2', 1.0,
           (0.1, 0.2, 0.5, 1.0, 2.0, 5.0), _acceleration, worse='down', log_x=True),
    Effect('jerk_limit', 'jerk limit (m/s^3 and rad/s^3)', 'm/s^3', 1.0,
           (1.0, 5.0, 20.0, 50.0, 100.0, 200.0, 500.0), _jerk, worse='down', log_x=True),
    Effect('motor_tau', 'motor time constant', 'ms', 1e3, (0.0, 0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5),
           _motor_tau),
    Effect('radius_error', 'wheel radius error (both wheels)', '%', 100.0,
           (-0.02, -0.01, -0.005, -0.002, 0.0, 0.002, 0.005, 0.01, 0.02), _radius, worse='both'),
)  # fmt: skip

#: Columns of ``robustness.csv``: one row per effect, magnitude [SI], law and stage (``grid`` or
#: ``bisect``). Figures over the starts: ``steady_rms_true_m`` the worst RMS true position error over
#: the last 10 s; ``iae_true_m_s`` the mean IAE of the true position error; ``peak_wheel_rad_s`` the
#: largest true wheel speed; ``v_hat_bias_m_s`` / ``omega_hat_bias_rad_s`` the mean of the final
#: estimate minus the truth (adaptive only, else empty); ``estimate_drift`` the largest change of an
#: estimate over the last window; ``braked_s`` the longest braking (in all) after the first odometry arrived; ``broken`` 1 if any start
#: broke, ``reason`` why (``;``-separated).
ROBUSTNESS_COLUMNS = (
    'effect', 'magnitude', 'unit_si', 'law', 'stage', 'starts', 'steady_rms_true_m', 'iae_true_m_s',
    'peak_wheel_rad_s', 'v_hat_bias_m_s', 'omega_hat_bias_rad_s', 'estimate_drift', 'braked_s', 'broken', 'reason',
)  # fmt: skip
_SI_UNIT = {'mm': 'm', 'mrad': 'rad', 'ms': 's', 'Hz': 'Hz', 'm/s^2': 'm/s^2', 'm/s^3': 'm/s^3', '%': '1'}


@dataclass(frozen=True)
class _Job:
    effect: Effect
    magnitude: float
    stage: str


class _Progress:
    """A text progress bar on a stream (stderr), in robot-steps."""

    def __init__(self, total: int, stream: TextIO, width: int = 30) -> None:
        self.total, self.done, self.stream, self.width = max(total, 1), 0, stream, width
        self.t0 = time.monotonic()
        self.label = ''
        self._shown = -1.0  # [s] since t0, of the last redraw

    def grow(self, extra: int) -> None:
        self.total += extra

    def show(self, done: int) -> None:
        frac = min(done / self.total, 1.0)
        fill = int(round(frac * self.width))
        elapsed = time.monotonic() - self.t0
        if elapsed - self._shown < 0.25 and frac < 1.0:  # redraw at most 4 times a second
            return
        self._shown = elapsed
        eta = elapsed / frac - elapsed if frac > 0 else float('nan')
        bar = '#' * fill + '.' * (self.width - fill)
        self.stream.write(f'\r[{bar}] {100 * frac:5.1f}% {elapsed:5.0f} s (eta {eta:4.0f} s) {self.label:<28}')
        self.stream.flush()

    def close(self) -> None:
        self.stream.write('\n')
        self.stream.flush()


def _starts(count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    box = np.array(START_BOX)
    return np.vstack([PAPER_ERROR, rng.uniform(-box, box, (max(count - 1, 0), 3))])[:count]


def _run_jobs(jobs: Sequence[_Job], law: str, starts: np.ndarray, duration_s: float, bar: _Progress) -> list[dict]:
    """One batch per compensation setting: every job x every start. Returns one row per job."""
    rows = []
    for comp in (True, False):
        group = [j for j in jobs if j.effect.compensation == comp]
        if not group:
            continue
        ns = len(starts)
        plants = []
        for j, job in enumerate(group):
            for i in range(ns):
                p = job.effect.apply(PlantConfig(noise_seed=1000 * j + i), job.magnitude)
                plants.append(p)
        n = len(plants)
        spec = BatchSpec(
            np.full(n, 1.25),
            np.full(n, 3.5),
            np.tile(starts, (len(group), 1)),
            np.full(n, V_R),
            np.full(n, OMEGA_R),
            law=law,
            duration_s=duration_s,
            plant=plants,
            # The controller knows its base's limiter (as a scenario's controller inherits its base's).
            linear_limiter=[p.linear_limiter for p in plants],
            angular_limiter=[p.angular_limiter for p in plants],
            latency_compensation=comp,
        )
        base = bar.done
        bar.label = f'{law}, {len(group)} magnitudes'
        res = simulate_batch(spec, progress=lambda k, _steps, base=base, n=n: bar.show(base + k * n))
        bar.done = base + res.steps * n
        for j, job in enumerate(group):
            sl = slice(j * ns, (j + 1) * ns)
            rows.append(_row(job, law, res, sl, 1.0 / spec.rate_hz))
    return rows


def _row(job: _Job, law: str, res: Any, sl: slice, dt: float) -> dict:
    rms, prev = res.true_steady_rms_position[sl], res.true_previous_rms_position[sl]
    est, est0 = res.final_estimates[sl], res.estimates_at_window_start[sl]
    drift = np.max(np.abs(est - est0), axis=1)
    # Before the first reading arrives (stamped 0, delivered at the latency) every controller brakes.
    latency_ns = round(job.effect.apply(PlantConfig(), job.magnitude).odometry.latency * 1e9)
    startup = min(math.ceil(latency_ns / round(dt * 1e9)), res.steps)
    braked_s = (res.braked_steps[sl] - startup) * dt
    reasons = []
    if not res.finite[sl].all() or not np.isfinite(rms).all():
        reasons.append('non-finite')
    if (braked_s > 0.0).any():
        reasons.append('brakes on stale odometry')
    if (rms > ERROR_BAND_M).any():
        reasons.append(f'steady error > {ERROR_BAND_M * 1e3:g} mm')
    if ((rms > GROWTH_FLOOR_M) & (rms > GROWTH_FACTOR * prev)).any():
        reasons.append('error growing')
    if law != 'kanayama' and (drift > DRIFT_LIMIT).any():
        reasons.append('estimates drifting')
    adaptive = law != 'kanayama'
    return {
        'effect': job.effect.name, 'magnitude': job.magnitude, 'unit_si': _SI_UNIT[job.effect.unit], 'law': law,
        'stage': job.stage, 'starts': sl.stop - sl.start, 'steady_rms_true_m': float(np.max(rms)),
        'iae_true_m_s': float(np.mean(res.iae_true_position[sl])),
        'peak_wheel_rad_s': float(np.max(res.peak_abs_wheel[sl])),
        'v_hat_bias_m_s': float(np.mean(est[:, 0] - V_R)) if adaptive else float('nan'),
        'omega_hat_bias_rad_s': float(np.mean(est[:, 1] - OMEGA_R)) if adaptive else float('nan'),
        'estimate_drift': float(np.max(drift)) if adaptive else float('nan'),
        'braked_s': float(np.max(braked_s)), 'broken': int(bool(reasons)), 'reason': '; '.join(reasons),
    }  # fmt: skip


def _bracket(effect: Effect, rows: Sequence[dict]) -> tuple[float, float] | None:
    """(last fine, first broken) magnitudes in order of severity, or None if nothing broke.

    The first broken one is the least severe broken magnitude; the fine one the most severe fine
    magnitude below it (None as its first element if even the mildest broke).
    """
    mine = sorted((r for r in rows if r['effect'] == effect.name), key=lambda r: effect.severity(r['magnitude']))
    for i, r in enumerate(mine):
        if r['broken']:
            below = [q for q in mine[:i] if not q['broken']]
            return (below[-1]['magnitude'] if below else None, r['magnitude'])
    return None


def _midpoint(effect: Effect, lo: float, hi: float) -> float:
    if effect.log_x and lo > 0 and hi > 0:
        return math.sqrt(lo * hi)
    return 0.5 * (lo + hi)


def run_study(
    effects: Sequence[Effect] = EFFECTS,
    *,
    starts: int = 4,
    duration_s: float = 40.0,
    bisect: int = 4,
    points: int | None = None,
    seed: int = 1,
    stream: TextIO | None = None,
) -> tuple[list[dict], dict[str, dict]]:
    """Sweep ``effects``; returns the rows (``ROBUSTNESS_COLUMNS``) and, per effect, its breakdown.

    ``stream`` gets the progress bar (default: stderr). ``points`` keeps that many magnitudes of each grid (evenly spread, ends kept). The breakdown of
    effect ``e`` is ``{'fine': m or None, 'broken': m or None, 'reason': str, 'kanayama': m or None}``:
    after ``bisect`` halvings the adaptive law is fine at ``fine`` and broken at ``broken``.
    """
    e0 = _starts(starts, seed)
    steps = int(round(duration_s * 100.0)) + 1
    grids = {}
    for e in effects:
        vals = e.values
        if points is not None and points < len(vals):
            vals = tuple(vals[i] for i in sorted({int(round(x)) for x in np.linspace(0, len(vals) - 1, points)}))
        grids[e.name] = vals
    jobs = [_Job(e, m, 'grid') for e in effects for m in grids[e.name]]
    bar = _Progress(len(jobs) * len(e0) * steps * len(LAWS), sys.stderr if stream is None else stream)
    rows = []
    for law in LAWS:
        rows += _run_jobs(jobs, law, e0, duration_s, bar)
    adaptive = [r for r in rows if r['law'] == 'adaptive']
    brackets = {e.name: _bracket(e, adaptive) for e in effects}
    todo = {name: b for name, b in brackets.items() if b is not None and b[0] is not None}
    bar.grow(bisect * len(todo) * len(e0) * steps)
    by_name = {e.name: e for e in effects}
    for _ in range(bisect):
        if not todo:
            break
        mids = {name: _midpoint(by_name[name], *b) for name, b in todo.items()}
        new = _run_jobs([_Job(by_name[n], m, 'bisect') for n, m in mids.items()], 'adaptive', e0, duration_s, bar)
        for r in new:
            lo, hi = todo[r['effect']]
            todo[r['effect']] = (lo, r['magnitude']) if r['broken'] else (r['magnitude'], hi)
            brackets[r['effect']] = todo[r['effect']]
        rows += new
    bar.close()
    out = {}
    for e in effects:
        b = brackets[e.name]
        mine = [r for r in rows if r['effect'] == e.name and r['law'] == 'adaptive']
        first = next((r for r in mine if b is not None and r['magnitude'] == b[1]), None)
        kan = _bracket(e, [r for r in rows if r['law'] == 'kanayama'])
        out[e.name] = {
            'fine': None if b is None else b[0], 'broken': None if b is None else b[1],
            'reason': first['reason'] if first else '', 'kanayama': None if kan is None else kan[1],
        }  # fmt: skip
    return rows, out


# --- outputs ---------------------------------------------------------------------------------------


def plot_effect(ax: Any, effect: Effect, rows: Sequence[dict], breakdown: dict | None = None) -> None:
    """Steady-state RMS true position error [mm] against the magnitude, both laws, on ``ax``."""
    for law, style in (('adaptive', 'o-'), ('kanayama', 's--')):
        mine = sorted((r for r in rows if r['effect'] == effect.name and r['law'] == law), key=lambda r: r['magnitude'])
        if not mine:
            continue
        x = np.array([r['magnitude'] * effect.scale for r in mine])
        y = np.array([max(r['steady_rms_true_m'] * 1e3, 1e-3) for r in mine])  # floor: 1 um
        broken = np.array([bool(r['broken']) for r in mine])
        (line,) = ax.plot(x, y, style, ms=4, label=law)
        ax.plot(x[broken], y[broken], 'x', color=line.get_color(), ms=9, mew=2)
    ax.axhline(ERROR_BAND_M * 1e3, color='grey', lw=0.8, ls=':')
    if breakdown and breakdown.get('broken') is not None:
        ax.axvline(breakdown['broken'] * effect.scale, color='red', lw=0.8, alpha=0.6)
    ax.set_yscale('log')
    if effect.log_x:
        ax.set_xscale('log')
    ax.set_xlabel(f'{effect.label} [{effect.unit}]', fontsize=8)
    ax.set_ylabel('steady RMS true error [mm]', fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, which='major', alpha=0.3)


def write_figure(path: Path, effects: Sequence[Effect], rows: Sequence[dict], breakdowns: dict) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    cols = 4 if len(effects) > 3 else len(effects)
    nrows = math.ceil(len(effects) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(3.6 * cols, 3.0 * nrows), squeeze=False)
    for ax, e in zip(axes.flat, effects):
        plot_effect(ax, e, rows, breakdowns.get(e.name))
    for ax in list(axes.flat)[len(effects) :]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(
        'Paper circle, last 10 s of 40 s; x: broken (adaptive breakdown: red line; dotted: 20 mm band)', fontsize=9
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_csv(path: Path, rows: Sequence[dict]) -> None:
    with path.open('w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=ROBUSTNESS_COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f'{v:.6g}' if isinstance(v, float) else v) for k, v in r.items()})


def _fmt(v: float, digits: int = 3) -> str:
    return '–' if v is None or (isinstance(v, float) and math.isnan(v)) else f'{v:.{digits}g}'


def markdown(effects: Sequence[Effect], rows: Sequence[dict], breakdowns: dict, runtime_s: float | None) -> str:
    lines = ['# Robustness study', '']
    lines.append(
        'Generated by `make robustness` (`unicycle_abc_ros/sim/robustness.py`); see its docstring for the '
        'set-up and the breakdown criteria.' + (f' Run time: {runtime_s:.0f} s.' if runtime_s else '')
    )
    lines += ['', '## Where the adaptive law breaks down', '',
              '| effect | fine at | broken at | why (criterion) | Kanayama broken at (grid) |', '|---|---|---|---|---|']  # fmt: skip
    for e in effects:
        b = breakdowns[e.name]
        s = e.scale
        fine = '–' if b['fine'] is None else f'{b["fine"] * s:.4g} {e.unit}'
        broken = 'not in range' if b['broken'] is None else f'{b["broken"] * s:.4g} {e.unit}'
        kan = 'not in range' if b['kanayama'] is None else f'{b["kanayama"] * s:.4g} {e.unit}'
        lines.append(f'| {e.label} | {fine} | {broken} | {b["reason"] or "–"} | {kan} |')
    lines += [
        '',
        '## Every magnitude (grid)',
        '',
        '| effect | magnitude | law | steady RMS true error [mm] | IAE true [m s] | peak wheel [rad/s] | '
        'v̂ − v_r [m/s] | ω̂ − ω_r [rad/s] | broken |',
        '|---|---|---|---|---|---|---|---|---|',
    ]
    by_name = {e.name: e for e in effects}
    for r in rows:
        if r['stage'] != 'grid':
            continue
        e = by_name[r['effect']]
        lines.append(
            f'| {r["effect"]} | {r["magnitude"] * e.scale:.4g} {e.unit} | {r["law"]} | {_fmt(r["steady_rms_true_m"] * 1e3)} '
            f'| {_fmt(r["iae_true_m_s"])} | {_fmt(r["peak_wheel_rad_s"])} | {_fmt(r["v_hat_bias_m_s"], 2)} '
            f'| {_fmt(r["omega_hat_bias_rad_s"], 2)} | {r["reason"] if r["broken"] else ""} |'
        )
    return '\n'.join(lines) + '\n'
