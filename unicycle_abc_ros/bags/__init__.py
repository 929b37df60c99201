"""Bags in and out, without rclpy: reading runs as core values, writing runs of core values.

:mod:`.reader` is the one module that reads bags (records defined in :mod:`.records`);
:mod:`.writer` writes the contract topics as ``simulate`` records them; :mod:`.salvage` reads
the complete chunks of an MCAP file that a crash cut off. Nothing downstream sees a message.
"""

from unicycle_abc_ros.bags.reader import (
    RunReader,
    iter_raw_messages,
    open_run,
    read_configs,
    resolve_topic,
    summarize_bag,
)
from unicycle_abc_ros.bags.records import (
    ROLES,
    BagSummary,
    CommandRecord,
    ConfigRecord,
    OdomRecord,
    RawMessage,
    StateRecord,
    TopicNames,
    TopicSummary,
    WheelRecord,
    parse_config,
)
from unicycle_abc_ros.bags.salvage import McapSalvage, SalvagedChannel
from unicycle_abc_ros.bags.writer import TYPESTORE, RunBagWriter, qos_profile

__all__ = [
    'ROLES',
    'TYPESTORE',
    'BagSummary',
    'CommandRecord',
    'ConfigRecord',
    'McapSalvage',
    'OdomRecord',
    'RawMessage',
    'RunBagWriter',
    'RunReader',
    'SalvagedChannel',
    'StateRecord',
    'TopicNames',
    'TopicSummary',
    'WheelRecord',
    'iter_raw_messages',
    'open_run',
    'parse_config',
    'qos_profile',
    'read_configs',
    'resolve_topic',
    'summarize_bag',
]
