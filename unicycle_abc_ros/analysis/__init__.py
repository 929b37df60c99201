"""Computing metrics, drawing the paper's figures, writing the report, replaying and recovering runs.

Never imports rclpy: everything here works on a machine with only Python. Bags are read through
:mod:`unicycle_abc_ros.bags` (the one reader), so everything here sees core values and numpy
arrays. :mod:`.metrics` computes one typed :class:`RunMetrics` per run, one module per concern,
and writes and reads ``metrics.json`` from it. The bag names below are re-exported for callers
of the analysis.
"""

from unicycle_abc_ros.analysis.metrics import (
    AnalysisOptions,
    MetricsFile,
    RunAnalyzer,
    RunMetrics,
    RunResult,
    RunSeries,
    analyze_bag,
    read_metrics,
)
from unicycle_abc_ros.bags import (
    ROLES,
    BagSummary,
    CommandRecord,
    ConfigRecord,
    OdomRecord,
    RawMessage,
    RunReader,
    StateRecord,
    TopicNames,
    WheelRecord,
    iter_raw_messages,
    open_run,
    summarize_bag,
)
from unicycle_abc_ros.core.loop import ControllerState

__all__ = [
    'ROLES',
    'AnalysisOptions',
    'BagSummary',
    'CommandRecord',
    'ConfigRecord',
    'ControllerState',
    'MetricsFile',
    'OdomRecord',
    'RawMessage',
    'RunAnalyzer',
    'RunMetrics',
    'RunReader',
    'RunResult',
    'RunSeries',
    'StateRecord',
    'TopicNames',
    'WheelRecord',
    'analyze_bag',
    'iter_raw_messages',
    'open_run',
    'read_metrics',
    'summarize_bag',
]
