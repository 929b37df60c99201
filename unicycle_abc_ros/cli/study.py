"""``make study``: the velocity-free tracking study (:mod:`unicycle_abc_ros.sim.study`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from unicycle_abc_ros.sim.study import run_study

__all__ = ['main']


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog='study', description="Laws x references x perception, tracking without the reference's velocity."
    )
    p.add_argument('--out', type=Path, default=Path('docs/study'), help='directory for study.md and study.csv')
    p.add_argument('--figure', type=Path, default=Path('docs/figures/study.png'), help='the figure to write')
    p.add_argument(
        '--follow', action='store_true', help='the follow study instead (follow.md, follow.csv; figure follow.png)'
    )
    args = p.parse_args(argv)
    if args.follow:
        from unicycle_abc_ros.sim.follow_study import run_follow_study

        run_follow_study(args.out, args.figure)
        print(f'wrote {args.out / "follow.md"}, {args.out / "follow.csv"}, {args.figure}')
        return 0
    run_study(args.out, args.figure)
    print(f'wrote {args.out / "study.md"}, {args.out / "study.csv"}, {args.figure}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
