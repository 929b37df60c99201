"""Reading bags, computing metrics, drawing the paper's figures, replaying and recovering runs.

Never imports rclpy: everything here works on a machine with only Python. :mod:`.bag_reader`
is the one module that reads bags; everything downstream sees core values and numpy arrays.
"""

from unicycle_abc_ros.analysis.bag_reader import (
    ROLES,
    BagSummary,
    CommandRecord,
    ConfigRecord,
    ControllerState,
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
from unicycle_abc_ros.analysis.metrics import AnalysisOptions, RunAnalyzer, RunResult, RunSeries

__all__ = [
    'ROLES',
    'AnalysisOptions',
    'BagSummary',
    'CommandRecord',
    'ConfigRecord',
    'ControllerState',
    'OdomRecord',
    'RawMessage',
    'RunAnalyzer',
    'RunReader',
    'RunResult',
    'RunSeries',
    'StateRecord',
    'TopicNames',
    'WheelRecord',
    'iter_raw_messages',
    'open_run',
    'summarize_bag',
]
