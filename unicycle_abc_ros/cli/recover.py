"""``recover``: rebuild a readable, indexed rosbag2/MCAP bag from one that a crash cut off.

    recover bags/run_20260101_120000 --out bags/run_20260101_120000_recovered
    recover damaged.mcap --out rebuilt/

It saves every complete chunk of the damaged file into a new bag and prints how many messages it
saved; the input is never modified (:mod:`unicycle_abc_ros.analysis.recover`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from unicycle_abc_ros.analysis.recover import recover
from unicycle_abc_ros.errors import UnicycleAbcError

__all__ = ['main', 'parser', 'run']


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='recover', description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument('source', type=Path, metavar='BAG_OR_MCAP', help='a rosbag2 directory or an .mcap file')
    p.add_argument(
        '--out', type=Path, required=True, metavar='NEW_DIR', help='bag directory to create (must not exist)'
    )
    c = p.add_mutually_exclusive_group()
    c.add_argument('--compress', dest='compress', action='store_true', default=None, help='zstd-compress the chunks')
    c.add_argument('--no-compress', dest='compress', action='store_false', help='write uncompressed chunks')
    return p


def run(args: argparse.Namespace) -> int:
    result = recover(args.source, args.out, args.compress)
    for note in result.notes:
        print(f'recover: {note}')
    per_topic = ', '.join(f'{t} {n}' for t, n in sorted(result.counts.items()))
    print(f'recover: saved {result.total} messages ({per_topic}) into {result.out}')
    if result.skipped:
        print(f'recover: {result.skipped} messages skipped: their channel definition was lost')
    return 0


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return run(args)
    except UnicycleAbcError as err:
        print(f'recover: error: {err}', file=sys.stderr)
        return 1
