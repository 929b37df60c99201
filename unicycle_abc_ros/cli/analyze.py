"""``analyze``: metrics, the paper's Figures 2-6 and a report for one or several bags.

    analyze bags/reference_sim --out /tmp/report
    analyze bags/adaptive bags/kanayama --label adaptive --label kanayama --out /tmp/compare
    analyze robot_run/ --odom-topic /odom --reference-topic /plan_odom --out /tmp/robot

Writes metrics.json, metrics.csv, fig2..fig6 PNGs and report.md into --out, and prints the
summary table. With several bags, the table compares them and the figures overlay them.
Errors are recomputed from odom and reference; the controller's diagnostics are only checked.
A two-robot bag of ``demo --scenario follow`` (/leader/ground_truth and /follower/ground_truth) gets
the follow analysis instead: the path error, the gap in time and distance, the estimates against
the leader's true twist (follow.json, follow.md, fig_follow.png).
A bag with ground_truth (a simulated plant's true pose) also gets true tracking and the
odometry's drift; the default topic may be absent, one named with --ground-truth-topic must be there.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict
from pathlib import Path

from unicycle_abc_ros.analysis.figures import write_paper_figures
from unicycle_abc_ros.analysis.metrics import AnalysisOptions, analyze_bag
from unicycle_abc_ros.analysis.report import summary_table, write_csv, write_json, write_report
from unicycle_abc_ros.bags import TopicNames
from unicycle_abc_ros.errors import ConfigError, UnicycleAbcError

__all__ = ['Progress', 'add_topic_arguments', 'main', 'parser', 'run', 'topic_names']


def add_topic_arguments(p: argparse.ArgumentParser) -> None:
    """``--odom-topic`` and friends, shared with ``replay``."""
    g = p.add_argument_group('topics (relative names also match a namespaced recording)')
    for role, default in TopicNames().items():
        g.add_argument(
            f'--{role.replace("_", "-")}-topic',
            dest=f'{role}_topic',
            default=default,
            metavar='NAME',
            help=f'topic of {role} (default: {default})',
        )


def topic_names(args: argparse.Namespace) -> TopicNames:
    return TopicNames(**{role: getattr(args, f'{role}_topic') for role, _ in TopicNames().items()})


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='analyze', description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument('bags', nargs='+', type=Path, metavar='BAG', help='rosbag2 directories')
    p.add_argument('--out', type=Path, required=True, metavar='DIR', help='output directory (created if needed)')
    p.add_argument('--label', action='append', default=[], help='name of each bag in tables and legends (repeat)')
    p.add_argument(
        '--band-position', type=float, default=0.02, metavar='M', help='settling band of the position error [m]'
    )
    p.add_argument('--band-heading', type=float, default=0.02, metavar='RAD', help='settling band of |theta_e| [rad]')
    p.add_argument('--max-points', type=int, default=4000, help='points kept per plotted series')
    p.add_argument('--no-figures', action='store_true', help='write metrics and report only')
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    add_topic_arguments(p)
    return p


class Progress:
    """A plain progress bar on stderr: redrawn in place on a terminal, a line every 10 % otherwise."""

    def __init__(self, name: str, enabled: bool = True) -> None:
        self.name = name
        self.enabled = enabled
        self._tty = sys.stderr.isatty()
        self._last_decile = -1
        self._t0 = time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        frac = min(1.0, done / total)
        if self._tty:
            bar = '#' * int(30 * frac)
            sys.stderr.write(f'\r{self.name}: [{bar:<30}] {100 * frac:5.1f}% {done}/{total}')
            if done >= total:
                sys.stderr.write(f'  {time.monotonic() - self._t0:.1f} s\n')
            sys.stderr.flush()
            return
        decile = int(10 * frac)
        if decile != self._last_decile:
            self._last_decile = decile
            print(f'{self.name}: {100 * frac:3.0f}% ({done}/{total} messages)', file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    options = AnalysisOptions(args.band_position, args.band_heading, args.max_points)
    labels = list(args.label)
    if labels and len(labels) != len(args.bags):
        msg = f'got {len(labels)} --label for {len(args.bags)} bags; give one per bag or none'
        raise ConfigError(msg)
    if not labels:
        labels = _default_labels(args.bags)
    if len(args.bags) == 1 and _is_follow_bag(args.bags[0]):
        return _run_follow(args)
    names = topic_names(args)
    results = []
    for path, label in zip(args.bags, labels):
        results.append(analyze_bag(path, label, names, options, Progress(f'analyze {label}', not args.quiet)))
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    figures = [] if args.no_figures else write_paper_figures(results, out)
    write_json(results, out / 'metrics.json', asdict(options))
    write_csv(results, out / 'metrics.csv')
    report = write_report(results, out, figures)
    print(summary_table(results))
    print(f'\nreport: {report}')
    return 0


def _is_follow_bag(path: Path) -> bool:
    from unicycle_abc_ros.analysis.follow import is_follow_bag
    from unicycle_abc_ros.bags import summarize_bag

    return is_follow_bag(summarize_bag(path))


def _run_follow(args: argparse.Namespace) -> int:
    """A two-robot bag (``demo --scenario follow``): the follower against the leader's path."""
    from unicycle_abc_ros.analysis.follow import (
        follow_metrics,
        follow_tracks_from_bag,
        write_follow_figure,
        write_follow_report,
    )

    bag = args.bags[0]
    if not args.quiet:
        print(
            f'analyze: {bag} is a follow bag (/leader and /follower): the follower against the leader', file=sys.stderr
        )
    tracks = follow_tracks_from_bag(bag)
    metrics = follow_metrics(tracks)
    out = args.out
    if not args.no_figures:
        write_follow_figure(tracks, out / 'fig_follow.png')
    _, report = write_follow_report(metrics, out, f'Follow: {bag.resolve().name}')
    print('\n'.join(metrics.lines()))
    print(f'\nreport: {report}')
    return 0


def _default_labels(paths: list[Path]) -> list[str]:
    labels = [p.resolve().name or str(p) for p in paths]
    if len(set(labels)) < len(labels):
        labels = [f'{i + 1}:{label}' for i, label in enumerate(labels)]
    return labels


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return run(args)
    except UnicycleAbcError as err:
        print(f'analyze: error: {err}', file=sys.stderr)
        return 1
