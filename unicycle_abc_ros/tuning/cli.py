"""``tune``: find a law's gains for a scenario and a base, under the base's effort limits.

    tune --scenario paper                                  # adaptive law, the scenario's base
    tune --scenario paper --law kanayama --max-linear 0.93 --max-angular 1.0 --max-wheel 30
    tune --scenario turtlebot3_burger_paper --base turtlebot3_burger --budget 300 --out tb3

CMA-ES (pycma) searches log10 of the gains inside the controller's parameter ranges; each
generation is one batched simulation of population x starts x plant variations robots
(unicycle_abc_ros.sim.tune explains the method, the aggregate and the constraint handling).
Limits default to the base profile's (limits, speed limiter, wheel limit from geometry); a
--max-* option overrides one. Writes to --out: controller_params.yaml (for
`controller --ros-args --params-file`), convergence.png, estimates.png (adaptive law),
history.csv, summary.json and report.md. Ctrl-C stops the search and still writes the best
result so far.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shlex
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from unicycle_abc_ros.errors import ConfigError, UnicycleAbcError
from unicycle_abc_ros.sim.scenario import Scenario, base_names, load_base, load_scenario, scenario_names
from unicycle_abc_ros.sim.tune import (
    FAIL,
    LAW_GAINS,
    OBJECTIVES,
    PARAMETER_NAMES,
    EffortLimits,
    Search,
    TuneProblem,
    TuneResult,
    draw_starts,
    effort_limits_of_base,
    plant_variations,
    score,
    start_gains,
    tune,
)

__all__ = [
    'bounds_of',
    'build_problem',
    'main',
    'params_document',
    'parser',
    'plot_convergence',
    'plot_estimates',
    'run',
]

PARAMS_FILE = 'controller_params.yaml'


class _OptionError(UnicycleAbcError, ValueError):
    """A bad command-line option (argparse's own errors are turned into this)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line and exit 1 (main), not usage and exit 2
        raise _OptionError(message)


def _option(convert, kind: str, ok, rule: str):
    """An argparse type: ``convert`` the text (else 'expected <kind>'), then check ``ok`` (else ``rule``)."""

    def parse(text: str):
        try:
            val = convert(text)
        except ValueError as err:
            msg = f'expected {kind}, got {text!r}'
            raise argparse.ArgumentTypeError(msg) from err
        if not ok(val):
            msg = f'must be {rule}, got {text!r}'
            raise argparse.ArgumentTypeError(msg)
        return val

    return parse


_positive = _option(float, 'a number', lambda v: v > 0 and not math.isnan(v), '> 0 (inf: no limit)')
_count = _option(int, 'an integer', lambda v: v >= 1, '>= 1')
_fraction = _option(float, 'a number', lambda v: 0.0 <= v < 0.5, 'in [0, 0.5)')


def parser() -> argparse.ArgumentParser:
    p = _Parser(prog='tune', description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', required=True, help=f'scenario ({", ".join(scenario_names())}) or a YAML path')
    p.add_argument('--base', help=f"base profile ({', '.join(base_names())}) or a YAML path; default: the scenario's")
    p.add_argument('--law', choices=tuple(LAW_GAINS), help="law to tune (default: the scenario's, else adaptive)")
    p.add_argument(
        '--objective',
        choices=tuple(OBJECTIVES),
        default='iae_position',
        help='per-robot figure, averaged over starts x plants (default iae_position [m s])',
    )
    p.add_argument('--budget', type=_count, default=600, help='candidate evaluations (default 600)')
    p.add_argument('--popsize', type=_count, default=12, help='CMA-ES population per generation (default 12)')
    p.add_argument('--sigma0', type=_positive, default=0.3, help='initial step in log10 of the gains (default 0.3)')
    p.add_argument('--out', type=Path, help='output directory (default: tune_<scenario>_<law>)')
    p.add_argument('--seed', type=int, default=0, help='seed of the starts and of CMA-ES (default 0)')
    p.add_argument('--duration', type=_positive, help="override the scenario's duration [s]")
    p.add_argument('--tune-threshold', action='store_true', help='also search singularity_threshold (adaptive)')
    r = p.add_argument_group('robustness')
    r.add_argument(
        '--starts', type=_count, default=6, help="training starts: the scenario's and draws around it (default 6)"
    )
    r.add_argument('--holdout', type=int, default=16, help='held-out starts, scored at the end (default 16; 0: none)')
    r.add_argument(
        '--start-spread',
        type=float,
        nargs=3,
        metavar=('DX', 'DY', 'DTH'),
        default=(0.1, 0.1, 0.2),
        help='draw starts uniformly in the scenario error +- DX m, DY m, DTH rad (default 0.1 0.1 0.2)',
    )
    r.add_argument(
        '--radius-error',
        type=_fraction,
        default=0.01,
        help='plant copies with both wheel radii +- this fraction (default 0.01; 0: none)',
    )
    r.add_argument(
        '--latency',
        type=float,
        default=0.02,
        help='plant copy with this much more odometry latency [s] (default 0.02; 0: none)',
    )
    c = p.add_argument_group("effort limits (default: the base profile's)")
    c.add_argument('--max-linear', type=_positive, help='peak |u1| [m/s]')
    c.add_argument('--max-angular', type=_positive, help='peak |u2| [rad/s]')
    c.add_argument('--max-wheel', type=_positive, help='peak wheel speed [rad/s]')
    c.add_argument('--max-accel', type=_positive, help='|du1/dt| [m/s^2]: checked on the result, not searched')
    c.add_argument('--max-angular-accel', type=_positive, help='|du2/dt| [rad/s^2]: checked on the result')
    return p


def bounds_of(names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """log10 bounds of the gains: the ranges the controller node declares (parameters.py)."""
    from unicycle_abc_ros import parameters as params

    ranges = {s.name: s.range for s in params.controller_specs()}
    lo = np.array([math.log10(ranges[PARAMETER_NAMES[n]][0]) for n in names])
    hi = np.array([math.log10(ranges[PARAMETER_NAMES[n]][1]) for n in names])
    return lo, hi


def build_problem(args: argparse.Namespace) -> tuple[TuneProblem, Scenario]:
    """The tuning problem that the options describe (ConfigError for a bad combination)."""
    scenario = load_scenario(args.scenario)
    if args.duration is not None:
        scenario = dataclasses.replace(scenario, duration_s=args.duration)
    if args.base:
        scenario = dataclasses.replace(scenario, plant=load_base(args.base), base=str(args.base))
    ref = dict(scenario.reference)
    kind = ref.get('kind', 'circle')
    if kind not in ('circle', 'line') or scenario.initial_pose is not None:
        msg = f'tune needs a circle or line reference and an initial_error scenario; {scenario.name!r} has {kind!r}'
        raise ConfigError(msg)
    law = args.law or (scenario.controller.law if scenario.controller.law in LAW_GAINS else 'adaptive')
    names = LAW_GAINS[law] + (('singularity_threshold',) if args.tune_threshold and law == 'adaptive' else ())
    if args.holdout < 0:
        msg = f'--holdout must be >= 0, got {args.holdout}'
        raise ConfigError(msg)
    if args.latency < 0 or any(s < 0 for s in args.start_spread):
        msg = '--latency and --start-spread must be >= 0'
        raise ConfigError(msg)
    limits = effort_limits_of_base(scenario.plant)
    override = {
        'max_linear': args.max_linear, 'max_angular': args.max_angular, 'max_wheel': args.max_wheel,
        'max_accel_linear': args.max_accel, 'max_accel_angular': args.max_angular_accel,
    }  # fmt: skip
    limits = dataclasses.replace(limits, **{k: v for k, v in override.items() if v is not None})
    lo, hi = bounds_of(names)
    controller = dataclasses.replace(scenario.controller, law=law, geometry=scenario.plant.geometry)
    x0 = np.clip(start_gains(controller, names), lo, hi)
    train_seq, hold_seq = np.random.SeedSequence(args.seed).spawn(2)
    nominal = tuple(scenario.initial_error)
    problem = TuneProblem(
        law=law, names=names, x0=x0, lower=lo, upper=hi, controller=controller,
        v_r=float(ref.get('v_r', 0.5)), omega_r=0.0 if kind == 'line' else float(ref.get('omega_r', 0.6)),
        starts=draw_starts(nominal, args.starts, args.start_spread, np.random.default_rng(train_seq)),
        holdout=draw_starts(nominal, args.holdout, args.start_spread, np.random.default_rng(hold_seq), include_nominal=False),
        plants=tuple(plant_variations(scenario.plant, args.radius_error, args.latency)), limits=limits,
        objective=args.objective, rate_hz=scenario.rate_hz, duration_s=scenario.duration_s,
    )  # fmt: skip
    return problem, scenario


# --- outputs --------------------------------------------------------------------------------------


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


def _fmt_limit(v: float) -> str:
    return 'none' if math.isinf(v) else f'{v:g}'


def _margins(peaks: np.ndarray, limits: EffortLimits) -> list[str]:
    rows = []
    for name, unit, peak, lim in zip(('peak |u1|', 'peak |u2|', 'peak wheel'), ('m/s', 'rad/s', 'rad/s'), peaks,
                                     limits.peaks(), strict=True):  # fmt: skip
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
        '- method: CMA-ES (pycma ask/tell), log10 of the gains within the parameters.py ranges; constraints by '
        'penalty in the search and by rejection in the result (only feasible candidates are returned)',
        f"- starts (x_e, y_e, theta_e): the scenario's {tuple(round(float(v), 3) for v in p.starts[0])} and "
        f'{len(p.starts) - 1} seeded draws around it; {len(p.holdout)} held-out starts from a separate seeded draw',
        '',
    ]
    if result.gains is None:
        lines += ['**No feasible gains were found**: every candidate broke a limit or diverged. Loosen the limits '
                  'or raise --budget.', '']  # fmt: skip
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
        lines.append(f'| held-out ({len(p.holdout)} starts x {len(p.plants)} plants) | {sho.objective[0]:.4f} '
                     f'{"" if sho.violation[0] == 0 else "(over a limit)"} | **{ho.objective[0]:.4f}** '
                     f'{"" if ho.violation[0] == 0 else "(over a limit)"} |')  # fmt: skip
    lines.append(f'| nominal start, nominal plant: IAE of true position [m s] | {summary["nominal_start_iae"]:.4f} | '
                 f'**{summary["nominal_iae"]:.4f}** |')  # fmt: skip
    npk = summary['nominal_peaks']
    lines.append(
        f'| nominal start, nominal plant: peak \\|u1\\|, \\|u2\\|, wheel | '
        f'{summary["nominal_start_peaks"][0]:.3f}, {summary["nominal_start_peaks"][1]:.3f}, '
        f'{summary["nominal_start_peaks"][2]:.1f} | {npk[0]:.3f}, {npk[1]:.3f}, {npk[2]:.1f} |'
    )
    lines += ['', '## Constraint margins (limit - peak; worst over the training runs)', '',
              '| peak | tuned | limit | margin |', '|---|---|---|---|', *_margins(s.peaks, p.limits)]  # fmt: skip
    if ho is not None:
        lines += ['', 'Held-out starts (not searched on):', '', '| peak | tuned | limit | margin |', '|---|---|---|---|',
                  *_margins(ho.peaks[0], p.limits)]  # fmt: skip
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
        '', '## Outputs', '', f'- `{PARAMS_FILE}`: `controller --ros-args --params-file {PARAMS_FILE}`',
        '- `convergence.png`, `history.csv` (evaluations, best feasible, generation best penalised)',
    ]  # fmt: skip
    if p.law == 'adaptive':
        lines.append('- `estimates.png`: v_hat, omega_hat over time, tuned and start gains (simulate(), nominal start)')
    if s.interrupted:
        lines += ['', '**Interrupted (Ctrl-C)**: these are the best gains found before the interruption.']
    return '\n'.join(lines) + '\n'


def _progress(search: Search, gen_best: float, sigma: float) -> None:
    best = f'{search.objective:.5f}' if math.isfinite(search.objective) else 'none feasible'
    print(f'tune: gen {search.generations:3d}  evals {search.evaluations:5d}  best {best}  gen-best {gen_best:.5f}'
          f'  sigma {sigma:.3g}', file=sys.stderr, flush=True)  # fmt: skip


def run(args: argparse.Namespace, command: str = '') -> int:
    t0 = time.perf_counter()
    problem, scenario = build_problem(args)
    out = args.out or Path(f'tune_{scenario.name}_{problem.law}')
    out.mkdir(parents=True, exist_ok=True)
    print(f'tune: {problem.law} on {scenario.name!r}: {len(problem.names)} gains ({", ".join(problem.names)}), '
          f'{args.popsize} x {len(problem.starts)} starts x {len(problem.plants)} plants = '
          f'{args.popsize * len(problem.starts) * len(problem.plants)} robots per generation', file=sys.stderr)  # fmt: skip
    result = tune(problem, budget=args.budget, popsize=args.popsize, seed=args.seed, sigma0=args.sigma0,
                  progress=_progress)  # fmt: skip
    s = result.search
    history = np.array(s.history, dtype=float).reshape(-1, 3)
    np.savetxt(out / 'history.csv', history, delimiter=',', header='evaluations,best_feasible,generation_best_penalised',
               comments='', fmt='%.9g')  # fmt: skip
    fig, ax = _figure(figsize=(6.4, 4.0))
    if len(history):
        plot_convergence(ax, history, problem.law)
    ax.set_title(f'tune {scenario.name}: {problem.law}, {problem.objective}')
    _save(fig, out / 'convergence.png')
    summary: dict[str, Any] = {
        'scenario': scenario.name, 'base': scenario.base, 'law': problem.law, 'objective': problem.objective,
        'seed': args.seed, 'budget': args.budget, 'popsize': args.popsize, 'command': command,
        'evaluations': s.evaluations, 'generations': s.generations, 'interrupted': s.interrupted, 'stop': s.stop,
        'limits': dataclasses.asdict(problem.limits), 'start_gains': problem.gains_of(problem.x0),
        'start_objective': float(result.start_scores.objective[0]), 'gains': result.gains,
        'objective_value': s.objective if result.gains else None,
        'date': datetime.now(UTC).strftime('%Y-%m-%dT%H:%M:%SZ'),
    }  # fmt: skip
    nominal = dataclasses.replace(problem, plants=problem.plants[:1])
    if result.gains is not None:
        _write_params(out / PARAMS_FILE, problem, result.gains, command)
        both = np.vstack([problem.x0, s.x])
        iae = score(dataclasses.replace(nominal, objective='iae_position'), both, problem.starts[:1])
        summary['nominal_start_iae'], summary['nominal_iae'] = float(iae.objective[0]), float(iae.objective[1])
        summary['nominal_start_peaks'], summary['nominal_peaks'] = iae.peaks[0].tolist(), iae.peaks[1].tolist()
        summary['holdout_objective'] = float(result.holdout.objective[0]) if result.holdout else None
        summary['peaks'] = s.peaks.tolist()
        res, accel = check_run(problem, scenario, result.gains)
        summary['accel'] = accel
        if problem.law == 'adaptive':
            start_res, _ = check_run(problem, scenario, problem.gains_of(problem.x0))
            fig, (ax_v, ax_w) = _figure(2, 1, figsize=(6.4, 5.0))
            plot_estimates(ax_v, ax_w, [('tuned', res), ('start gains', start_res)], problem.v_r, problem.omega_r)
            ax_v.set_title(f'estimates, {scenario.name} start, nominal base')
            _save(fig, out / 'estimates.png')
    summary['wall_s'] = time.perf_counter() - t0
    (out / 'report.md').write_text(_report(result, summary, command))
    (out / 'summary.json').write_text(json.dumps(summary, indent=2, default=float) + '\n')
    if result.gains is None:
        print(f'tune: no feasible gains found; report in {out}', file=sys.stderr)
        return 1
    gains = ', '.join(f'{k}={v:.4g}' for k, v in result.gains.items())
    print(f'tune: {gains}; objective {s.objective:.4f} (start {result.start_scores.objective[0]:.4f})'
          + (f', held-out {result.holdout.objective[0]:.4f}' if result.holdout else '')
          + f'; {summary["wall_s"]:.1f} s; outputs in {out}' + (' (interrupted)' if s.interrupted else ''))  # fmt: skip
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    command = shlex.join(['tune', *argv])
    try:
        args = parser().parse_args(argv)
        return run(args, command)
    except UnicycleAbcError as err:
        print(f'tune: error: {err}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
