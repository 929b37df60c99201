"""``simulate``: run a scenario headless and write a rosbag2/MCAP bag of it.

    simulate --scenario paper            # the paper's Simulation Studies, 30 s at 100 Hz
    simulate --scenario paper --law kanayama --out bags/kanayama
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from unicycle_abc_ros.core.laws import LAW_NAMES
from unicycle_abc_ros.errors import UnicycleAbcError
from unicycle_abc_ros.sim.scenario import load_scenario, scenario_names
from unicycle_abc_ros.sim.simulator import simulate, summarize, write_bag

__all__ = ['main', 'parser', 'run']


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='simulate', description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', default='paper', help=f'scenario name ({", ".join(scenario_names())}) or a YAML path')
    p.add_argument('--law', choices=LAW_NAMES, help='override the scenario\'s law')
    p.add_argument('--duration', type=float, help='override the duration [s]')
    p.add_argument('--rate', type=float, help='override the controller rate [Hz]')
    p.add_argument('--out', type=Path, help='bag directory to create (default: bags/sim_<scenario>_<time>)')
    p.add_argument('--no-bag', action='store_true', help='do not write a bag')
    p.add_argument('--compress', action='store_true', help='zstd-compress the MCAP chunks')
    p.add_argument('--settle-from', type=float, default=8.0, help='start of the window for the max-error figure [s]')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    return p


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
    t0 = time.perf_counter()
    result = simulate(scenario)
    wall = time.perf_counter() - t0
    summary = summarize(result, args.settle_from)
    bag = None
    if not args.no_bag:
        stamp = datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')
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
