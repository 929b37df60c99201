"""The streaming analysis of one run: records in, one :class:`~.run.RunMetrics` out.

:class:`RunAnalyzer` routes each record of :mod:`unicycle_abc_ros.bags` to the concerns that use
it, in log-time order, and composes their typed results in :meth:`RunAnalyzer.finish`. The
concerns keep only running sums, bounded look-up buffers and decimated series, so memory does not
grow with the length of the bag. The order of the calls below is the order in which loop time is
first read (:class:`~.stats.LoopClock`), so it fixes the figures' time origin: keep it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from unicycle_abc_ros.analysis.metrics.alignment import ReferenceAlignment, Samples
from unicycle_abc_ros.analysis.metrics.commands import CommandStats, StepStats, WheelStats
from unicycle_abc_ros.analysis.metrics.diagnostics import DiagnosticsCheck
from unicycle_abc_ros.analysis.metrics.estimates import EstimateStats
from unicycle_abc_ros.analysis.metrics.ground_truth import GroundTruthStats
from unicycle_abc_ros.analysis.metrics.options import AnalysisOptions
from unicycle_abc_ros.analysis.metrics.run import RunMetrics, RunResult, RunSeries
from unicycle_abc_ros.analysis.metrics.stats import LoopClock
from unicycle_abc_ros.analysis.metrics.timing import TimingStats
from unicycle_abc_ros.analysis.metrics.tracking import OdomTracking
from unicycle_abc_ros.bags import (
    CommandRecord,
    ConfigRecord,
    OdomRecord,
    StateRecord,
    TopicNames,
    open_run,
    read_configs,
)
from unicycle_abc_ros.errors import BagError

__all__ = ['RunAnalyzer', 'analyze_bag']

_COUNTED = ('odom', 'reference', 'cmd_vel', 'wheel_speeds', 'controller_state')


class RunAnalyzer:
    """Streaming analysis of one run. Feed ``(role, record)`` pairs in log-time order, then :meth:`finish`.

    ``expected`` holds the message count of each role (it sizes the decimated series); a
    ``ground_truth`` count above 0 also has odom messages kept for the drift until the truth
    brackets them (from the first ground-truth record on, otherwise).
    """

    def __init__(
        self,
        label: str,
        *,
        expected: dict[str, int],
        configs: Sequence[ConfigRecord] = (),
        options: AnalysisOptions | None = None,
    ) -> None:
        self.label = label
        self.opt = options or AnalysisOptions()
        self._configs = list(configs)
        first = self._configs[0] if self._configs else None
        rate = first.rate_hz if first else math.nan
        mp = self.opt.max_points
        clock = LoopClock()  # loop time, from the first header stamp any concern reads
        self.counts = dict.fromkeys(_COUNTED, 0)
        self._tracking = OdomTracking(clock, self.opt, expected.get('odom', 0))
        self._align = ReferenceAlignment(self.opt.hold_reference_s, self._tracking.sample)
        self._commands = CommandStats(clock, expected.get('cmd_vel', 0), mp)
        self._wheels = WheelStats(clock, expected.get('wheel_speeds', 0), mp)
        self._steps = StepStats()
        self._timing = TimingStats(1.0 / rate if math.isfinite(rate) and rate > 0 else None)
        self._estimates = EstimateStats(clock, expected.get('controller_state', 0), mp)
        self._diagnostics = DiagnosticsCheck(self._align, round(self.opt.stamp_tolerance_s * 1e9))
        self._truth = GroundTruthStats(clock, self.opt, self._align, expected.get('ground_truth', 0))

    def feed(self, role: str, rec) -> None:
        if role == 'odom':
            self._on_odom(rec)
        elif role == 'reference':
            self._on_reference(rec)
        elif role == 'cmd_vel':
            self._on_command(rec)
        elif role == 'wheel_speeds':
            self.counts['wheel_speeds'] += 1
            self._wheels.add(rec)
        elif role == 'controller_state':
            self._on_state(rec)
        elif role == 'ground_truth':
            self._truth.add_truth(rec)
        # controller_config was read up front (``configs``)

    def _on_odom(self, rec: OdomRecord) -> None:
        self.counts['odom'] += 1
        self._align.add_odom(rec)
        self._timing.add_odom(rec)
        self._commands.time_pending(rec)  # the commands received before this odom
        self._align.drain_odom(final=False)
        self._diagnostics.drain(final=False)
        self._truth.add_odom(rec)

    def _on_reference(self, rec: OdomRecord) -> None:
        self.counts['reference'] += 1
        self._align.add_reference(rec)
        self._estimates.add_reference(rec)
        self._align.drain_odom(final=False)
        self._diagnostics.drain(final=False)
        self._truth.drain_truth(final=False)

    def _on_command(self, rec: CommandRecord) -> None:
        self.counts['cmd_vel'] += 1
        self._timing.add_command(rec)
        self._commands.add(rec)

    def _on_state(self, rec: StateRecord) -> None:
        self.counts['controller_state'] += 1
        self._steps.add(rec.state)
        self._timing.add_state(rec)
        self._estimates.add_state(rec)
        self._diagnostics.add_state(rec)

    def finish(self, bag: str = '', duration_s: float | None = None) -> RunResult:
        """Drain every buffer and compose the run's metrics; ``duration_s`` is the bag's span [s]."""
        self._commands.time_pending(None)
        self._align.drain_odom(final=True)
        self._diagnostics.drain(final=True)
        self._truth.drain_truth(final=True)
        self._truth.drain_drift(final=True)
        if self._tracking.aligned == 0:
            msg = (
                f'{bag or self.label}: no odom sample could be aligned with a reference sample '
                f'({self.counts["odom"]} odom, {self.counts["reference"]} reference): are their header stamps '
                f'in the same clock?'
            )
            raise BagError(msg)
        cfg = self._configs[-1] if self._configs else None
        truth = self._truth if self._truth.count else None
        truth_counts: dict[str, int] = {}
        if truth is not None:
            truth_counts = {
                'ground_truth': truth.count,
                'ground_truth_aligned': truth.aligned,
                'ground_truth_unaligned': truth.unaligned,
            }
        samples = Samples(
            **self.counts,
            aligned=self._tracking.aligned,
            odom_unaligned=self._align.unaligned,
            odom_stamps_not_increasing=self._align.stamps_not_increasing,
            **truth_counts,
        )
        metrics = RunMetrics(
            label=self.label,
            bag=bag,
            duration_s=self._timing.duration_s,
            recording_duration_s=duration_s,
            law=cfg.config.law if cfg else None,
            rate_hz=cfg.rate_hz if cfg else None,
            config=cfg.config if cfg else None,
            config_changes=max(0, len(self._configs) - 1),
            samples=samples,
            errors=self._tracking.stats.errors(),
            settling=self._tracking.stats.settling(),
            effort=self._commands.result(),
            wheels=self._wheels.result(self._steps),
            estimates=self._estimates.result(),
            timing=self._timing.result(),
            diagnostics=self._diagnostics.result(),
            true_errors=truth.true.errors() if truth else None,
            true_settling=truth.true.settling() if truth else None,
            drift=truth.drift() if truth else None,
        )
        series = RunSeries(
            self._tracking.series(),
            self._commands.series(),
            self._estimates.series(),
            self._wheels.series(),
            self._truth.series(),
        )
        return RunResult(self.label, metrics, series)


def analyze_bag(path: Path, label: str, names: TopicNames, options: AnalysisOptions, progress=None) -> RunResult:
    """Open, stream and analyse one bag; ``progress(done, total)`` is called as messages are read."""
    require = ['odom', 'reference']
    if names.ground_truth != TopicNames().ground_truth:  # named on purpose: then it must be there
        require.append('ground_truth')
    with open_run(path, names, require) as run:
        configs = read_configs(run) if 'controller_config' in run.topics else []
        roles = [
            r
            for r in ('odom', 'reference', 'cmd_vel', 'wheel_speeds', 'controller_state', 'ground_truth')
            if r in run.topics
        ]
        expected = {r: run.count([r]) for r in roles}
        analyzer = RunAnalyzer(label, expected=expected, configs=configs, options=options)
        for role, rec in run.records(roles, progress=progress):
            analyzer.feed(role, rec)
        return analyzer.finish(bag=str(path), duration_s=run.summary.duration_s)
