"""``simulate``: run a scenario headless and write a rosbag2/MCAP bag of it.

    simulate --scenario paper            # the paper's Simulation Studies, 30 s at 100 Hz
    simulate --scenario paper --law kanayama --out bags/kanayama
    simulate --scenario paper --batch 10000 --k1 0.5:3 --k2 0.5:6 --csv sweep.csv

With --batch N it runs N closed loops at once (numpy), each with gains drawn uniformly from
the --k1/--k2 ranges and initial errors spread uniformly by --error-spread around the
scenario's, and writes one CSV row per robot (columns: see unicycle_abc_ros.sim.batch).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from unicycle_abc_ros.core.laws import LAW_NAMES
from unicycle_abc_ros.errors import ConfigError, UnicycleAbcError
from unicycle_abc_ros.sim.scenario import load_scenario, scenario_names
from unicycle_abc_ros.sim.simulator import simulate, summarize, write_bag

__all__ = ['main', 'parser', 'run']


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='simulate', description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument('--scenario', default='paper', help=f'scenario name ({", ".join(scenario_names())}) or a YAML path')
    p.add_argument('--law', choices=LAW_NAMES, help="override the scenario's law")
    p.add_argument('--duration', type=float, help='override the duration [s]')
    p.add_argument('--rate', type=float, help='override the controller rate [Hz]')
    p.add_argument('--out', type=Path, help='bag directory to create (default: bags/sim_<scenario>_<time>)')
    p.add_argument('--no-bag', action='store_true', help='do not write a bag')
    p.add_argument('--compress', action='store_true', help='zstd-compress the MCAP chunks')
    p.add_argument('--settle-from', type=float, default=8.0, help='start of the window for the max-error figure [s]')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    b = p.add_argument_group('batched mode (gain sweeps, Monte Carlo)')
    b.add_argument('--batch', type=int, metavar='N', help='simulate N robots at once, vectorised; writes no bag')
    b.add_argument('--k1', type=_range, metavar='LO:HI', help='draw k1 uniformly from [LO, HI] (default: scenario k1)')
    b.add_argument('--k2', type=_range, metavar='LO:HI', help='draw k2 uniformly from [LO, HI] (default: scenario k2)')
    b.add_argument(
        '--error-spread',
        type=float,
        nargs=3,
        metavar=('DX', 'DY', 'DTH'),
        default=(0.0, 0.0, 0.0),
        help='spread initial errors uniformly by +-DX m, +-DY m, +-DTH rad',
    )
    b.add_argument('--seed', type=int, default=0, help='seed of numpy.random.default_rng')
    b.add_argument('--csv', type=Path, help='write one row per robot to this CSV')
    return p


def _range(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(':'))
    except ValueError as err:
        msg = f'expected LO:HI, got {text!r}'
        raise argparse.ArgumentTypeError(msg) from err
    if not 0 < lo <= hi:
        msg = f'need 0 < LO <= HI, got {text!r}'
        raise argparse.ArgumentTypeError(msg)
    return lo, hi


def run_batch(args: argparse.Namespace, scenario) -> int:
    import numpy as np

    from unicycle_abc_ros.sim.batch import BATCH_COLUMNS, scenario_batch, simulate_batch

    n = args.batch
    if n < 1:
        msg = f'--batch must be >= 1, got {n}'
        raise ConfigError(msg)
    rng = np.random.default_rng(args.seed)
    cfg = scenario.controller

    def draw(rng_range, default):
        return rng.uniform(*rng_range, n) if rng_range else np.full(n, default)

    k1 = draw(args.k1, cfg.gains.k1)
    k2 = draw(args.k2, cfg.gains.k2)
    spread = np.asarray(args.error_spread)
    if cfg.follow.enabled:  # followers of one leader, from the scenario's start pose
        spec = scenario_batch(scenario, n, k1=k1, k2=k2, settle_from_s=args.settle_from)
    else:
        if scenario.initial_error is None or scenario.initial_pose is not None:
            msg = 'batched mode needs a circle or line reference and an initial_error scenario, or a leader to follow'
            raise ConfigError(msg)
        e0 = np.asarray(scenario.initial_error) + rng.uniform(-1, 1, (n, 3)) * spread
        # The scenario's base and timing settings too: one function builds every scenario's batch.
        spec = scenario_batch(scenario, n, k1=k1, k2=k2, initial_error=e0, settle_from_s=args.settle_from)
    t0 = time.perf_counter()
    res = simulate_batch(spec)
    wall = time.perf_counter() - t0
    conv = res.converged
    print(
        f'batch of {n} x {scenario.name!r} ({cfg.law}), {res.steps} steps each, in {wall:.2f} s '
        f'({n * res.steps / wall:,.0f} robot-steps/s)'
    )
    print(
        f'  converged (errors < {spec.settle_band} from {spec.settle_from_s:g} s): {conv.sum()} of {n}'
        f'; non-finite: {(~res.finite).sum()}'
    )
    worst = int(np.argmax(np.where(res.finite, res.max_pos_error_after, np.inf)))
    print(
        f'  worst robot #{worst}: k1={k1[worst]:.3f} k2={k2[worst]:.3f} '
        f'max position error after settle {res.max_pos_error_after[worst]:.4f} m'
    )
    rms = res.true_steady_rms_position
    print(
        f'  true steady-state RMS position error (last 10 s): median {np.median(rms) * 1e3:.3f} mm, worst {rms.max() * 1e3:.3f} mm'
    )
    if args.csv:
        args.csv.parent.mkdir(parents=True, exist_ok=True)
        np.savetxt(args.csv, res.table(), delimiter=',', header=','.join(BATCH_COLUMNS), comments='', fmt='%.9g')
        print(f'  csv: {args.csv}')
    return 0


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    changes = {}
    if args.law:
        changes['controller'] = dataclasses.replace(scenario.controller, law=args.law)
    if args.duration is not None:
        changes['duration_s'] = args.duration
    if args.rate is not None:
        changes['rate_hz'] = args.rate
    if changes:
        scenario = dataclasses.replace(scenario, **changes)
    if args.batch is not None:
        return run_batch(args, scenario)
    t0 = time.perf_counter()
    result = simulate(scenario)
    wall = time.perf_counter() - t0
    summary = summarize(result, args.settle_from)
    bag = None
    if not args.no_bag:
        stamp = datetime.now(UTC).strftime('%Y%m%dT%H%M%SZ')
        bag = args.out or Path('bags') / f'sim_{scenario.name}_{scenario.controller.law}_{stamp}'
        bag.parent.mkdir(parents=True, exist_ok=True)
        write_bag(result, bag, compress=args.compress)
    if args.json:
        doc = dataclasses.asdict(summary) | {'bag': str(bag) if bag else None, 'wall_s': wall}
        print(json.dumps(doc, indent=2))
    else:
        print(f'scenario {scenario.name!r}, law {scenario.controller.law!r}, {scenario.rate_hz:g} Hz')
        for line in summary.lines():
            print('  ' + line)
        print(f'  simulated in {wall * 1e3:.1f} ms ({summary.duration_s / wall:.0f}x real time)')
        if bag:
            print(f'  bag: {bag}')
    return 2 if result.stopped else 0


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return run(args)
    except UnicycleAbcError as err:
        print(f'simulate: error: {err}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
