"""``robustness``: what each effect of a real base does to the adaptive law and to the baseline.

    robustness                                   # every effect; docs/robustness, docs/figures/robustness.png
    robustness --effects latency rate --points 3 --bisect 0 --out /tmp/r

The study is :mod:`unicycle_abc_ros.sim.robustness` (its docstring: the method and the criteria).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from unicycle_abc_ros.errors import UnicycleAbcError
from unicycle_abc_ros.sim.robustness import EFFECTS, markdown, run_study, write_csv, write_figure

__all__ = ['main', 'parser', 'run']

LOG = logging.getLogger(__name__)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='robustness', description=__doc__.split('\n\n')[0].strip('`'))
    p.add_argument('--out', type=Path, default=Path('docs/robustness'), help='directory for robustness.csv and .md')
    p.add_argument('--figure', type=Path, default=Path('docs/figures/robustness.png'), help='the figure (PNG)')
    p.add_argument('--effects', nargs='+', choices=[e.name for e in EFFECTS], help='only these effects')
    p.add_argument('--starts', type=int, default=4, help="initial errors per magnitude (the paper's, then seeded)")
    p.add_argument('--duration', type=float, default=40.0, help='[s] per run (the steady window is the last 10 s)')
    p.add_argument('--points', type=int, default=None, help='keep this many magnitudes of each grid')
    p.add_argument('--bisect', type=int, default=4, help='halvings of the breakdown bracket (0: the grid only)')
    p.add_argument('--seed', type=int, default=1, help='seed of the initial errors')
    return p


def run(args: argparse.Namespace) -> int:
    if args.starts < 1 or args.duration <= 0 or args.bisect < 0 or (args.points is not None and args.points < 1):
        LOG.error('--starts and --points must be >= 1, --duration > 0, --bisect >= 0')
        return 1
    effects = [e for e in EFFECTS if args.effects is None or e.name in args.effects]
    t0 = time.monotonic()
    try:
        rows, breakdowns = run_study(
            effects,
            starts=args.starts,
            duration_s=args.duration,
            bisect=args.bisect,
            points=args.points,
            seed=args.seed,
        )
    except UnicycleAbcError as err:
        LOG.error('%s', err)
        return 1
    runtime = time.monotonic() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(args.out / 'robustness.csv', rows)
    (args.out / 'robustness.md').write_text(markdown(effects, rows, breakdowns, runtime))
    write_figure(args.figure, effects, rows, breakdowns)
    for e in effects:
        b = breakdowns[e.name]
        where = (
            'fine over the range'
            if b['broken'] is None
            else f'breaks at {b["broken"] * e.scale:.4g} {e.unit} ({b["reason"]})'
        )
        print(f'{e.name}: {where}')
    print(f'wrote {args.out / "robustness.csv"}, {args.out / "robustness.md"}, {args.figure} in {runtime:.0f} s')
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format='%(levelname)s: %(message)s')
    return run(parser().parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
