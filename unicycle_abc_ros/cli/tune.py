"""``tune``: find a law's gains for a scenario and a base, within effort limits.

    tune --scenario paper                                  # adaptive law, the paper's own peaks as limits
    tune --scenario paper --law kanayama --max-linear 0.93 --max-angular 1.0 --max-wheel 30
    tune --scenario turtlebot3_burger_paper --base turtlebot3_burger --budget 300 --out tb3

CMA-ES (pycma) searches log10 of the gains inside the controller's parameter ranges; each
generation is one batched simulation of population x starts x plant variations robots
(unicycle_abc_ros.sim.tune explains the method, the aggregate and the constraint handling).
Each limit comes from the first that gives it: its --max-* option; the base profile (limits,
speed limiter, wheel limit from geometry); the scenario's effort_limits (what a scenario on the
ideal base states; the paper's are its own peaks). Where none limits |u1|, |u2| or wheel speed,
tune refuses (exit 1, one line): unlimited, the optimum runs to the edge of the parameter ranges.
Returned gains keep every training run within every finite peak limit; gains over an
acceleration limit (checked on one run, not searched) are rejected (exit 1). Writes to --out:
controller_params.yaml (for `controller --ros-args --params-file`), convergence.png,
estimates.png (adaptive law), history.csv, summary.json and report.md. Ctrl-C stops the search
and still writes the best result so far.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from unicycle_abc_ros.errors import ConfigError, UnicycleAbcError
from unicycle_abc_ros.sim.scenario import Scenario, base_names, load_scenario, on_base, scenario_names
from unicycle_abc_ros.sim.tune import (
    LAW_GAINS,
    OBJECTIVES,
    EffortLimits,
    Search,
    TuneProblem,
    bounds_of,
    draw_starts,
    effort_limits_of_base,
    plant_variations,
    resolve_limits,
    start_gains,
    tune,
)
from unicycle_abc_ros.sim.tune_report import SearchSettings, describe_limits, write_outputs

__all__ = ['build_problem', 'main', 'parser', 'run']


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
    c = p.add_argument_group(
        "effort limits (default: the base profile's, else the scenario's effort_limits; inf: none)"
    )
    for field, flags, text in _LIMIT_OPTIONS:
        c.add_argument(*flags, dest=field, type=_positive, help=text)
    return p


#: The --max-* options: the EffortLimits field (= the scenario's effort_limits key) each one sets.
_LIMIT_OPTIONS = (
    ('max_linear', ('--max-linear',), 'peak |u1| [m/s]'),
    ('max_angular', ('--max-angular',), 'peak |u2| [rad/s]'),
    ('max_wheel', ('--max-wheel',), 'peak wheel speed [rad/s]'),
    ('max_accel_linear', ('--max-accel-linear', '--max-accel'), '|du1/dt| [m/s^2]: checked, not searched'),
    ('max_accel_angular', ('--max-accel-angular', '--max-angular-accel'), '|du2/dt| [rad/s^2]: checked, not searched'),
)


def _limits(args: argparse.Namespace, scenario: Scenario) -> tuple[EffortLimits, dict[str, str]]:
    """The limits of the options, the base and the scenario (resolve_limits); ConfigError where none limits a peak."""
    options = {field: getattr(args, field) for field, _, _ in _LIMIT_OPTIONS}
    limits, sources = resolve_limits(options, effort_limits_of_base(scenario.plant), scenario.effort_limits)
    if not limits.limits_a_peak():
        where = f'base {scenario.base!r}' if scenario.base else 'the ideal base'
        msg = (
            f'scenario {scenario.name!r} runs on {where}, which has no limits on |u1|, |u2| or wheel speed, and no '
            '--max-* option or effort_limits gives one: give --base, --max-linear/--max-angular/--max-wheel, '
            'or effort_limits in the scenario'
        )
        raise ConfigError(msg)
    return limits, sources


def build_problem(args: argparse.Namespace) -> tuple[TuneProblem, Scenario]:
    """The tuning problem that the options describe (ConfigError for a bad combination)."""
    scenario = load_scenario(args.scenario)
    if args.duration is not None:
        scenario = dataclasses.replace(scenario, duration_s=args.duration)
    if args.base:
        scenario = on_base(scenario, args.base)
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
    limits, sources = _limits(args, scenario)
    lo, hi = bounds_of(names)
    controller = dataclasses.replace(scenario.controller, law=law, geometry=scenario.plant.geometry)
    x0 = np.clip(start_gains(controller, names), lo, hi)
    train_seq, hold_seq = np.random.SeedSequence(args.seed).spawn(2)
    nominal = tuple(scenario.initial_error)
    problem = TuneProblem(
        law=law,
        names=names,
        x0=x0,
        lower=lo,
        upper=hi,
        controller=controller,
        v_r=float(ref.get('v_r', 0.5)),
        omega_r=0.0 if kind == 'line' else float(ref.get('omega_r', 0.6)),
        starts=draw_starts(nominal, args.starts, args.start_spread, np.random.default_rng(train_seq)),
        holdout=draw_starts(
            nominal, args.holdout, args.start_spread, np.random.default_rng(hold_seq), include_nominal=False
        ),
        plants=tuple(plant_variations(scenario.plant, args.radius_error, args.latency)),
        limits=limits,
        limit_sources=sources,
        objective=args.objective,
        rate_hz=scenario.rate_hz,
        duration_s=scenario.duration_s,
    )
    return problem, scenario


def _progress(search: Search, gen_best: float, sigma: float) -> None:
    best = f'{search.objective:.5f}' if math.isfinite(search.objective) else 'none feasible'
    print(
        f'tune: gen {search.generations:3d}  evals {search.evaluations:5d}  best {best}  gen-best {gen_best:.5f}'
        f'  sigma {sigma:.3g}',
        file=sys.stderr,
        flush=True,
    )


def run(args: argparse.Namespace, command: str = '') -> int:
    t0 = time.perf_counter()
    problem, scenario = build_problem(args)
    out = args.out or Path(f'tune_{scenario.name}_{problem.law}')
    print(
        f'tune: {problem.law} on {scenario.name!r}: {len(problem.names)} gains ({", ".join(problem.names)}), '
        f'{args.popsize} x {len(problem.starts)} starts x {len(problem.plants)} plants = '
        f'{args.popsize * len(problem.starts) * len(problem.plants)} robots per generation',
        file=sys.stderr,
    )
    print(f'tune: limits {describe_limits(problem)}', file=sys.stderr)
    result = tune(
        problem, budget=args.budget, popsize=args.popsize, seed=args.seed, sigma0=args.sigma0, progress=_progress
    )
    settings = SearchSettings(seed=args.seed, budget=args.budget, popsize=args.popsize, command=command)
    summary = write_outputs(result, scenario, out, settings, t0)
    s = result.search
    if result.gains is None:
        print(f'tune: no feasible gains found; report in {out}', file=sys.stderr)
        return 1
    if summary['accel_over']:  # checked on the result, not searched: the best gains break a limit
        print(f'tune: best gains rejected, {", ".join(summary["accel_over"])}; report in {out}', file=sys.stderr)
        return 1
    gains = ', '.join(f'{k}={v:.4g}' for k, v in result.gains.items())
    print(
        f'tune: {gains}; objective {s.objective:.4f} (start {result.start_scores.objective[0]:.4f})'
        + (f', held-out {result.holdout.objective[0]:.4f}' if result.holdout else '')
        + f'; {summary["wall_s"]:.1f} s; outputs in {out}'
        + (' (interrupted)' if s.interrupted else '')
    )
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
