"""``replay``: run the recorded inputs through the core law offline and compare with what the node sent.

    replay bags/reference_live
    replay run/ --tolerance 1e-6 --json replay.json

The exit code is 1 when the largest deviation exceeds ``--tolerance``, or when a step's input or
command is missing from the middle of the bag. How the steps are rebuilt:
:mod:`unicycle_abc_ros.analysis.replay`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from unicycle_abc_ros.analysis.replay import replay_bag
from unicycle_abc_ros.cli.analyze import add_topic_arguments, topic_names
from unicycle_abc_ros.errors import UnicycleAbcError

__all__ = ['main', 'parser', 'run']


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='replay', description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        'bag',
        type=Path,
        metavar='BAG',
        help='rosbag2 directory with odom, reference, cmd_vel, controller_state, controller_config',
    )
    p.add_argument(
        '--tolerance', type=float, default=1e-9, help='largest deviation accepted [m/s, rad/s] (default 1e-9)'
    )
    p.add_argument('--json', type=Path, metavar='FILE', help='also write the result as JSON')
    add_topic_arguments(p)
    return p


def run(args: argparse.Namespace) -> int:
    result = replay_bag(args.bag, topic_names(args))
    for line in result.lines(args.tolerance):
        print(line)
    if args.json:
        doc = result._asdict() | {'max_deviation': result.max_deviation, 'tolerance': args.tolerance}
        args.json.write_text(json.dumps(doc, indent=2, default=lambda v: None) + '\n')
    return 0 if result.ok(args.tolerance) else 1


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return run(args)
    except UnicycleAbcError as err:
        print(f'replay: error: {err}', file=sys.stderr)
        return 1
