"""What ``tune`` writes: the controller parameter file, the figures and the report of a search.

ROS-free (numpy, matplotlib, PyYAML). The search is :mod:`unicycle_abc_ros.sim.tune`; the command
line is :mod:`unicycle_abc_ros.cli.tune`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from unicycle_abc_ros.sim.scenario import Scenario
from unicycle_abc_ros.sim.tune import FAIL, PARAMETER_NAMES, EffortLimits, TuneProblem, TuneResult, score

__all__ = [
    'PARAMS_FILE',
    'SearchSettings',
    'accel_over',
    'check_run',
    'describe_limits',
    'params_document',
    'plot_convergence',
    'plot_estimates',
    'write_outputs',
]

PARAMS_FILE = 'controller_params.yaml'


@dataclass(frozen=True)
class SearchSettings:
    """How the search ran, for the summary and the report."""

    seed: int
    budget: int  # candidate evaluations
    popsize: int  # CMA-ES population per generation
    command: str = ''  # the command line, as the user typed it


def params_document(problem: TuneProblem, gains: dict[str, float]) -> dict[str, Any]:
    """The ``/**: ros__parameters:`` mapping of config/controller.yaml with the tuned gains and limits."""
    cfg = problem.config_of(gains)
    block = {
        'law': cfg.law,
        'rate_hz': float(problem.rate_hz),
        'singularity_threshold': float(cfg.singularity_threshold),
        'gains': {k: float(v) for k, v in dataclasses.asdict(cfg.gains).items()},
        'kanayama': {k: float(v) for k, v in dataclasses.asdict(cfg.kanayama).items()},
        'estimator': dataclasses.asdict(cfg.estimator),
        'limits': {k: float(v) for k, v in dataclasses.asdict(cfg.limits).items()},
        'geometry': {k: float(v) for k, v in dataclasses.asdict(cfg.geometry).items()},
    }
    return {'/**': {'ros__parameters': block}}


def _write_params(path: Path, problem: TuneProblem, gains: dict[str, float], command: str) -> None:
    import yaml

    head = (
        f'# Tuned by: {command}\n'
        f'# law {problem.law}, objective {problem.objective} (mean over {len(problem.starts)} starts x '
        f'{len(problem.plants)} plants); see report.md.\n'
        '#   controller --ros-args --params-file controller_params.yaml\n'
        '# Parameters not listed keep their defaults (config/controller.yaml).\n'
    )
    path.write_text(head + yaml.safe_dump(params_document(problem, gains), sort_keys=False, default_flow_style=False))


def plot_convergence(ax, history: np.ndarray, label: str = '') -> None:
    """Best feasible objective (and each generation's best penalised score) vs evaluations."""
    evals, best, gen = history.T
    ok = np.isfinite(best)
    (line,) = ax.plot(evals[ok], best[ok], drawstyle='steps-post', label=f'{label} best feasible'.strip())
    ax.plot(
        evals,
        np.where(gen < FAIL, gen, np.nan),
        '.',
        color=line.get_color(),
        alpha=0.35,
        label=f'{label} generation best (penalised)'.strip(),
    )
    if ok.any():  # penalised scores can be far above: keep the feasible curve readable
        top = float(best[ok].max())
        ax.set_ylim(float(best[ok].min()) - 0.05 * top, 1.5 * top)
    ax.set_xlabel('evaluations')
    ax.set_ylabel('objective')
    ax.grid(True, alpha=0.3)
    ax.legend()


def plot_estimates(ax_v, ax_w, runs: list[tuple[str, Any]], v_r: float, omega_r: float) -> None:
    """v_hat and omega_hat over time for each (label, SimResult), with the true v_r, omega_r dashed."""
    for label, res in runs:
        ax_v.plot(res['t'], res['v_hat'], label=label)
        ax_w.plot(res['t'], res['omega_hat'], label=label)
    ax_v.axhline(v_r, color='k', ls='--', lw=0.8, label='v_r')
    ax_w.axhline(omega_r, color='k', ls='--', lw=0.8, label='omega_r')
    ax_v.set_ylabel('v_hat [m/s]')
    ax_w.set_ylabel('omega_hat [rad/s]')
    ax_w.set_xlabel('t [s]')
    for ax in (ax_v, ax_w):
        ax.grid(True, alpha=0.3)
        ax.legend()


def _save(fig, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _figure(*shape: int, **kw):
    from matplotlib.figure import Figure

    fig = Figure(**kw)
    axes = fig.subplots(*shape, sharex=True) if shape else fig.subplots()
    return fig, axes


def check_run(problem: TuneProblem, scenario: Scenario, gains: dict[str, float]):
    """One :func:`simulate` run of the scenario's start on the base with these gains and the limits."""
    from unicycle_abc_ros.sim.simulator import simulate

    sc = dataclasses.replace(scenario, controller=problem.config_of(gains))
    res = simulate(sc)
    dt = 1.0 / sc.rate_hz
    accel = (float(np.max(np.abs(np.diff(res['v'])))) / dt, float(np.max(np.abs(np.diff(res['omega'])))) / dt)
    return res, accel


def accel_over(limits: EffortLimits, accel: tuple[float, float]) -> list[str]:
    """The checked accelerations (|du1/dt|, |du2/dt|) that are over their limits, as text; empty: none."""
    pairs = (('|du1/dt|', 'm/s^2', accel[0], limits.max_accel_linear),
             ('|du2/dt|', 'rad/s^2', accel[1], limits.max_accel_angular))  # fmt: skip
    return [f'{what} {val:.3g} {unit} > {lim:g}' for what, unit, val, lim in pairs if val > lim]


def _fmt_limit(v: float) -> str:
    return 'none' if math.isinf(v) else f'{v:g}'


_LIMIT_TEXT = {
    'max_linear': ('peak |u1|', 'm/s'), 'max_angular': ('peak |u2|', 'rad/s'), 'max_wheel': ('peak wheel', 'rad/s'),
    'max_accel_linear': ('|du1/dt|', 'm/s^2'), 'max_accel_angular': ('|du2/dt|', 'rad/s^2'),
}  # fmt: skip
_SOURCE_TEXT = {'option': '--max-* option', 'base': 'base profile', 'scenario': "scenario's effort_limits"}


def describe_limits(problem: TuneProblem) -> str:
    """One line: each limit, and where it came from (``peak |u1| <= 0.93 m/s (scenario's effort_limits)``)."""
    parts = []
    for name, (what, unit) in _LIMIT_TEXT.items():
        val = getattr(problem.limits, name)
        if math.isinf(val):
            parts.append(f'{what} none')
            continue
        src = problem.limit_sources.get(name, '')
        parts.append(f'{what} <= {val:g} {unit}' + (f' ({_SOURCE_TEXT[src]})' if src in _SOURCE_TEXT else ''))
    return ', '.join(parts)


def _margins(peaks: np.ndarray, limits: EffortLimits) -> list[str]:
    rows = []
    for name, unit, peak, lim in zip(
        ('peak |u1|', 'peak |u2|', 'peak wheel'), ('m/s', 'rad/s', 'rad/s'), peaks, limits.peaks(), strict=True
    ):
        margin = '' if math.isinf(lim) else f'{lim - peak:+.4f} ({(lim - peak) / lim:+.1%})'
        rows.append(f'| {name} [{unit}] | {peak:.4f} | {_fmt_limit(lim)} | {margin} |')
    return rows


def _report(result: TuneResult, summary: dict, command: str) -> str:
    p, s = result.problem, result.search
    lines = [
        f'# Tuning report: {summary["scenario"]} on base {summary["base"] or "(scenario plant)"}, law {p.law}',
        '',
        f'Command: `{command}`',
        '',
        f'- seed {summary["seed"]}, budget {summary["budget"]} evaluations, population {summary["popsize"]}; '
        f'ran {s.evaluations} evaluations in {s.generations} generations; stop: {s.stop}',
        f'- run time: {summary["wall_s"]:.1f} s in total ({s.wall_s:.1f} s searching), on this machine',
        f'- objective: {p.objective}, **mean** over {len(p.starts)} training starts x {len(p.plants)} plants '
        f'({", ".join(label for label, _ in p.plants)}); constraints: **worst** peak over the same runs',
        '- method: CMA-ES (pycma ask/tell), log10 of the gains within the declared parameter ranges; constraints by '
        'penalty in the search and by rejection in the result (only feasible candidates are returned)',
        f'- limits: {describe_limits(p)}; each from its --max-* option, else the base profile, else the '
        "scenario's effort_limits",
        f"- starts (x_e, y_e, theta_e): the scenario's {tuple(round(float(v), 3) for v in p.starts[0])} and "
        f'{len(p.starts) - 1} seeded draws around it; {len(p.holdout)} held-out starts from a separate seeded draw',
        '',
    ]
    if result.gains is None:
        lines += [
            '**No feasible gains were found**: every candidate broke a limit or diverged. Loosen the limits '
            'or raise --budget.',
            '',
        ]
        return '\n'.join(lines)
    start = dict(zip(p.names, (10.0**v for v in p.x0), strict=True))
    lines += ['## Gains', '', '| gain | start | tuned |', '|---|---|---|']
    lines += [f'| {PARAMETER_NAMES[n]} | {start[n]:.4g} | **{result.gains[n]:.4g}** |' for n in p.names]
    ho, sho = result.holdout, result.start_holdout
    lines += [
        '',
        '## Objective',
        '',
        '| set | start gains | tuned gains |',
        '|---|---|---|',
        f'| training ({len(p.starts)} starts x {len(p.plants)} plants) | {result.start_scores.objective[0]:.4f} '
        f'{"" if result.start_scores.violation[0] == 0 else "(infeasible)"} | **{s.objective:.4f}** |',
    ]
    if ho is not None:
        lines.append(
            f'| held-out ({len(p.holdout)} starts x {len(p.plants)} plants) | {sho.objective[0]:.4f} '
            f'{"" if sho.violation[0] == 0 else "(over a limit)"} | **{ho.objective[0]:.4f}** '
            f'{"" if ho.violation[0] == 0 else "(over a limit)"} |'
        )
    lines.append(
        f'| nominal start, nominal plant: IAE of true position [m s] | {summary["nominal_start_iae"]:.4f} | '
        f'**{summary["nominal_iae"]:.4f}** |'
    )
    npk = summary['nominal_peaks']
    lines.append(
        f'| nominal start, nominal plant: peak \\|u1\\|, \\|u2\\|, wheel | '
        f'{summary["nominal_start_peaks"][0]:.3f}, {summary["nominal_start_peaks"][1]:.3f}, '
        f'{summary["nominal_start_peaks"][2]:.1f} | {npk[0]:.3f}, {npk[1]:.3f}, {npk[2]:.1f} |'
    )
    lines += ['', '## Constraint margins (limit - peak; worst over the training runs)', '',
              '| peak | tuned | limit | margin |', '|---|---|---|---|', *_margins(s.peaks, p.limits)]  # fmt: skip
    if ho is not None:
        lines += [
            '',
            'Held-out starts (not searched on):',
            '',
            '| peak | tuned | limit | margin |',
            '|---|---|---|---|',
            *_margins(ho.peaks[0], p.limits),
        ]
    acc = summary['accel']
    lines += [
        '', '## Accelerations (checked, not searched)', '',
        'The batch reports no accelerations, so they are checked on one `simulate()` run of the scenario\'s start '
        'on the nominal base with the tuned gains and the limits: largest |du/dt| of the command series, '
        'per control step.', '',
        f'- |du1/dt| max {acc[0]:.3g} m/s^2 (limit {_fmt_limit(p.limits.max_accel_linear)})'
        + (' **over the limit**' if acc[0] > p.limits.max_accel_linear else ''),
        f'- |du2/dt| max {acc[1]:.3g} rad/s^2 (limit {_fmt_limit(p.limits.max_accel_angular)})'
        + (' **over the limit**' if acc[1] > p.limits.max_accel_angular else ''),
        '', 'The series starts with the law\'s first command; the step from rest to it is not counted.',
    ]  # fmt: skip
    if summary['accel_over']:
        lines += ['', f'**Rejected**: {", ".join(summary["accel_over"])}: over an acceleration limit, so no '
                  f'`{PARAMS_FILE}` is written. Loosen that limit, or tighten the peak limits (lower gains).']  # fmt: skip
    lines += ['', '## Outputs', '']
    if not summary['accel_over']:
        lines.append(f'- `{PARAMS_FILE}`: `controller --ros-args --params-file {PARAMS_FILE}`')
    lines.append('- `convergence.png`, `history.csv` (evaluations, best feasible, generation best penalised)')
    if p.law == 'adaptive':
        lines.append('- `estimates.png`: v_hat, omega_hat over time, tuned and start gains (simulate(), nominal start)')
    if s.interrupted:
        lines += ['', '**Interrupted (Ctrl-C)**: these are the best gains found before the interruption.']
    return '\n'.join(lines) + '\n'


def write_outputs(
    result: TuneResult, scenario: Scenario, out: Path, settings: SearchSettings, started: float
) -> dict[str, Any]:
    """Write history.csv, convergence.png, the parameter file, estimates.png, report.md and summary.json.

    ``started`` is the ``time.perf_counter()`` of the command's start, for the run time in the report.
    Returns the summary (as written to summary.json).
    """
    problem, s = result.problem, result.search
    out.mkdir(parents=True, exist_ok=True)
    history = np.array(s.history, dtype=float).reshape(-1, 3)
    np.savetxt(
        out / 'history.csv',
        history,
        delimiter=',',
        header='evaluations,best_feasible,generation_best_penalised',
        comments='',
        fmt='%.9g',
    )
    fig, ax = _figure(figsize=(6.4, 4.0))
    if len(history):
        plot_convergence(ax, history, problem.law)
    ax.set_title(f'tune {scenario.name}: {problem.law}, {problem.objective}')
    _save(fig, out / 'convergence.png')
    summary: dict[str, Any] = {
        'scenario': scenario.name, 'base': scenario.base, 'law': problem.law, 'objective': problem.objective,
        'seed': settings.seed, 'budget': settings.budget, 'popsize': settings.popsize, 'command': settings.command,
        'evaluations': s.evaluations, 'generations': s.generations, 'interrupted': s.interrupted, 'stop': s.stop,
        'limits': dataclasses.asdict(problem.limits), 'limit_sources': dict(problem.limit_sources),
        'start_gains': problem.gains_of(problem.x0),
        'start_objective': float(result.start_scores.objective[0]), 'gains': result.gains,
        'objective_value': s.objective if result.gains else None,
        'date': datetime.now(UTC).strftime('%Y-%m-%dT%H:%M:%SZ'),
    }  # fmt: skip
    nominal = dataclasses.replace(problem, plants=problem.plants[:1])
    if result.gains is not None:
        both = np.vstack([problem.x0, s.x])
        iae = score(dataclasses.replace(nominal, objective='iae_position'), both, problem.starts[:1])
        summary['nominal_start_iae'], summary['nominal_iae'] = float(iae.objective[0]), float(iae.objective[1])
        summary['nominal_start_peaks'], summary['nominal_peaks'] = iae.peaks[0].tolist(), iae.peaks[1].tolist()
        summary['holdout_objective'] = float(result.holdout.objective[0]) if result.holdout else None
        summary['peaks'] = s.peaks.tolist()
        res, accel = check_run(problem, scenario, result.gains)
        summary['accel'], summary['accel_over'] = accel, accel_over(problem.limits, accel)
        if not summary['accel_over']:  # gains over a limit are never written as a parameter file
            _write_params(out / PARAMS_FILE, problem, result.gains, settings.command)
        if problem.law == 'adaptive':
            start_res, _ = check_run(problem, scenario, problem.gains_of(problem.x0))
            fig, (ax_v, ax_w) = _figure(2, 1, figsize=(6.4, 5.0))
            plot_estimates(ax_v, ax_w, [('tuned', res), ('start gains', start_res)], problem.v_r, problem.omega_r)
            ax_v.set_title(f'estimates, {scenario.name} start, nominal base')
            _save(fig, out / 'estimates.png')
    summary['wall_s'] = time.perf_counter() - started
    (out / 'report.md').write_text(_report(result, summary, settings.command))
    (out / 'summary.json').write_text(json.dumps(summary, indent=2, default=float) + '\n')
    return summary
