"""``recorder``: record topics, byte for byte, into a rosbag2 directory with MCAP storage.

    ros2 run unicycle_abc_ros recorder                       # contract topics -> bags/run_<time>/
    ros2 run unicycle_abc_ros recorder -o /tmp/run1 --compression zstd
    ros2 run unicycle_abc_ros recorder odom cmd_vel --ros-args -r __ns:=/robot1

It subscribes **raw** (serialized), so bytes go into the bag exactly as received, with no
re-serialization. Each topic is subscribed once a publisher appears in the graph; its type and
the QoS offered by its publishers come from the graph (the QoS is written as
``offered_qos_profiles``), its message definition from rosbags' Jazzy typestore. Topic names are
relative, so a namespace moves them. The bag is what ``ros2 bag record -s mcap`` writes:
``metadata.yaml`` version 9 and an MCAP file whose schemas are ``ros2msg`` definitions and
whose messages are ``cdr``, so ``ros2 bag info``/``play`` and Foxglove open it.

**Never overwrites**: each run gets a new timestamped directory under ``output_root``, or the
exact ``output`` directory, which must not exist.

**Crash safety.** rosbags' MCAP writer keeps the open chunk in memory until it reaches 1 MiB; here
it is closed, flushed and (with ``fsync``) synced every ``flush_interval_s`` (0.5 s by default), so a
SIGKILL or a power cut loses at most that much; ``recover`` rebuilds an indexed bag from the disk.

**Clean stop.** SIGINT and SIGTERM only set a flag, so the spin loop stops between callbacks; the
queued messages are written, the bag is closed explicitly (footer, summary, ``metadata.yaml``: rosbags'
``Writer`` context manager would abort instead on an exception) and the counts are logged.

**Drops** are counted per publisher and summarised at the end (``dropped: <topic> N (...)``, then
``publishers: <topic>: <node> [#k, gid ...] received R, lost L of M; ...``), two ways: gaps in the
publication sequence numbers, and the middleware's ``message_lost`` QoS event (which Fast DDS
raises for only some losses); ``dropped`` is the larger of the two per topic. Jazzy's rclpy gives
no publisher id with a message, so the numbers are sorted into one stream per publisher with the
help of the graph (each endpoint's GID and node name); see :class:`PublisherStreams` for the rule.

Guarantee: with no message lost, no loss is reported, however publishers come, go, restart or
share a node name. A run of N lost messages of one publisher is reported as exactly N, against
that publisher, when no publisher left between its last message before the loss and the next
one, and every publisher in the graph (one that appeared meanwhile included) had sent by
``grace_s`` (0.5 s) after it. A publisher's count never exceeds what it numbered while recorded.
Limits: a loss while a publisher leaves, or while one in the graph sends nothing, is not counted
(an undercount, never a false loss); a loss before a publisher's first or after its last recorded
message cannot be seen.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import os
import sys
import time
from datetime import datetime
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_typestore

from unicycle_abc_ros.contract import DEFAULT_RECORD_TOPICS
from unicycle_abc_ros.errors import BagError, ConfigError
from unicycle_abc_ros.recording import PublisherStreams, SequenceGapCounter, SequenceStream
from unicycle_abc_ros.ros import params, spin_node

__all__ = [
    'BagWriter',
    'FlushingMcapWriter',
    'PublisherStreams',
    'RecorderNode',
    'SequenceGapCounter',
    'SequenceStream',
    'main',
    'message_class',
    'new_bag_path',
    'qos_from_rclpy',
    'qos_to_rclpy',
    'recorder_specs',
    'subscription_qos',
]

_DISCOVERY_PERIOD_S = 0.1  # how often the graph is polled for publishers of unsubscribed topics [s]
_WAIT_WARNING_S = 5.0  # after this long without a publisher, a topic is named in a warning [s]
_WARN_PERIOD_S = 2.0


# --- bag writing (no rclpy) ---------------------------------------------------------------------


class FlushingMcapWriter(McapWriter):
    """rosbags' MCAP storage, plus :meth:`flush`: close the open chunk and push it to the disk.

    Every closed chunk is written out of Python's buffer at once, so what a kill leaves on disk
    is a sequence of complete chunks (plus at most one torn record), which ``recover`` reads.
    """

    def close_chunk(self) -> None:
        super().close_chunk()
        self.bio.flush()

    def flush(self, fsync: bool = True) -> bool:
        """Close the open chunk if it holds messages; return whether it did."""
        if not self.chunk.msgs:
            return False
        self.close_chunk()
        if fsync:
            os.fsync(self.bio.fileno())
        return True


class BagWriter(Writer):
    """rosbags' rosbag2 writer whose MCAP storage can be flushed by time (see :meth:`flush`)."""

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: FlushingMcapWriter}

    def __init__(self, path: Path | str) -> None:
        super().__init__(path, version=9, storage_plugin=StoragePlugin.MCAP)

    def flush(self, fsync: bool = True) -> bool:
        storage = self.storage
        return storage.flush(fsync) if isinstance(storage, FlushingMcapWriter) else False


def new_bag_path(output: str, output_root: str, now: datetime) -> Path:
    """The directory to record into: ``output`` exactly, or a new ``run_<time>`` under ``output_root``.

    Raises BagError if ``output`` exists: a bag is never overwritten.
    """
    if output:
        path = Path(output)
        if path.exists():
            msg = f'{path} exists already; the recorder never overwrites a bag, choose a new output'
            raise BagError(msg)
        return path
    base = Path(output_root) / f'run_{now:%Y%m%d_%H%M%S}'
    path, n = base, 1
    while path.exists():
        path = base.with_name(f'{base.name}_{n}')
        n += 1
    return path


def _qos_time(duration) -> QosTime:
    ns = int(duration.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def qos_from_rclpy(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile (as the graph reports a publisher's) as a rosbags ``Qos``."""
    return Qos(
        QosHistory[profile.history.name],
        int(profile.depth),
        QosReliability[profile.reliability.name],
        QosDurability[profile.durability.name],
        _qos_time(profile.deadline),
        _qos_time(profile.lifespan),
        QosLiveliness[profile.liveliness.name],
        _qos_time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


def subscription_qos(offered: list[Qos], depth: int) -> QoSProfile:
    """A profile that matches every offer: reliable/transient-local only if all offers are (as rosbag2)."""
    reliable = bool(offered) and all(q.reliability == QosReliability.RELIABLE for q in offered)
    latched = bool(offered) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def qos_to_rclpy(offered: list[Qos], depth: int = 10) -> QoSProfile:
    """A publisher profile that re-offers what was recorded (reliable and volatile if unknown)."""
    reliable = not offered or all(q.reliability != QosReliability.BEST_EFFORT for q in offered)
    latched = bool(offered) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def message_class(msgtype: str):
    """The generated Python class of ``pkg/msg/Name``."""
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


# --- the node ---------------------------------------------------------------------------------------


def recorder_specs() -> list[params.ParamSpec]:
    return [
        params.ParamSpec(
            'topics', list(DEFAULT_RECORD_TOPICS),
            'Topics to record; relative names resolve in the node namespace. A topic missing here is '
            'simply not in the bag, and analyze or replay then refuse it for lack of that signal.',
            read_only=True,
        ),
        params.ParamSpec(
            'output', '',
            'Bag directory to create. Empty: a new run_<time> directory under output_root. An existing '
            'path is refused, so a previous run is never overwritten.',
            read_only=True,
        ),
        params.ParamSpec(
            'output_root', 'bags',
            'Parent directory of the automatic run_<time> bags (relative to the working directory).',
            read_only=True,
        ),
        params.ParamSpec(
            'compression', 'none',
            'MCAP chunk compression: none or zstd. zstd makes bags several times smaller at some CPU '
            'cost; every MCAP reader (ros2 bag, Foxglove, rosbags) reads both.',
            read_only=True, constraints='one of: none, zstd',
        ),
        params.ParamSpec(
            'flush_interval_s', 0.5,
            'Close, flush and sync the open MCAP chunk this often [s]. It bounds what a SIGKILL or power '
            'cut loses; very small values make many tiny chunks and more disk syncs.',
            (0.02, 1.0), read_only=True,
        ),
        params.ParamSpec(
            'fsync', True,
            'fsync after every flush, so a power cut (not only a kill) loses at most flush_interval_s. '
            'False trusts the OS page cache.',
            read_only=True,
        ),
        params.ParamSpec(
            'queue_depth', 1000,
            'Subscription queue per topic (KEEP_LAST). Too small: bursts overflow while the disk syncs '
            'and messages are lost (counted as sequence gaps).',
            (1, 100000), read_only=True,
        ),
    ]  # fmt: skip


class RecorderNode(Node):
    """Records raw messages of the configured topics into a new bag; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder', **kwargs)
        values = params.declare(self, recorder_specs())
        compression = values['compression']
        if compression not in ('none', 'zstd'):
            msg = f"compression must be 'none' or 'zstd', got {compression!r}"
            raise ConfigError(msg)
        self._fsync = bool(values['fsync'])
        self._depth = int(values['queue_depth'])
        self._use_sim_time = bool(self.get_parameter('use_sim_time').value)
        try:
            self._wanted = list(dict.fromkeys(self.resolve_topic_name(t) for t in values['topics']))
        except Exception as err:  # noqa: BLE001 - rclpy's invalid-name errors have no common base
            msg = f'invalid topic name in {values["topics"]!r}: {err}'
            raise ConfigError(msg) from err
        self.path = new_bag_path(values['output'], values['output_root'], datetime.now())
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._writer = BagWriter(self.path)
        if compression == 'zstd':
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.set_custom_data('recorder', 'unicycle_abc_ros recorder')
        try:
            self._writer.open()
        except (WriterError, OSError) as err:
            msg = f'cannot create bag {self.path}: {err}'
            raise BagError(msg) from err
        self._closed = False

        self._subs: dict[str, object] = {}
        self._conns: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self.streams: dict[str, PublisherStreams] = {}
        self.lost_events: dict[str, int] = {}
        self._skipped: set[str] = set()
        self._started_ns = time.monotonic_ns()
        self._warned_waiting = False

        # Discovery and flushing run on the wall clock: with use_sim_time a paused /clock (a lockstep
        # loop waiting for its subscribers, the recorder among them) must not stop either.
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(_DISCOVERY_PERIOD_S, self._discover, clock=self._steady)
        self.create_timer(float(values['flush_interval_s']), self._flush, clock=self._steady)
        self.get_logger().info(f'recording {", ".join(self._wanted)} into {self.path}')
        self._discover()

    # --- discovery ---------------------------------------------------------------------------

    def _discover(self) -> None:
        for topic in self._wanted:
            if topic in self._subs or topic in self._skipped:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if infos:
                self._subscribe(topic, infos)
        for topic in self._subs:
            self._graph(topic, self.get_publishers_info_by_topic(topic))
        waiting = [t for t in self._wanted if t not in self._subs and t not in self._skipped]
        if waiting and not self._warned_waiting and self._elapsed_s() > _WAIT_WARNING_S:
            self._warned_waiting = True
            self.get_logger().warning(f'no publisher yet on {", ".join(waiting)}; still waiting')

    def _elapsed_s(self) -> float:
        return (time.monotonic_ns() - self._started_ns) * 1e-9

    def _subscribe(self, topic: str, infos) -> None:
        types = sorted({i.topic_type for i in infos})
        msgtype = types[0]
        if len(types) > 1:
            self.get_logger().warning(f'{topic} is published with several types {types}; recording {msgtype}')
        try:
            cls = message_class(msgtype)
            self._typestore.generate_msgdef(msgtype, ros_version=2)
        except Exception as err:  # noqa: BLE001 - no Python class or no definition: skip the topic, say why
            self._skipped.add(topic)
            self.get_logger().error(f'not recording {topic}: no message definition for {msgtype} ({err})')
            return
        offered = [qos_from_rclpy(i.qos_profile) for i in infos if i.topic_type == msgtype]
        self._conns[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self._typestore, offered_qos_profiles=offered
        )
        self.counts[topic] = 0
        self.lost_events[topic] = 0
        self.streams[topic] = PublisherStreams()
        self._graph(topic, infos)
        qos = subscription_qos(offered, self._depth)
        callback = functools.partial(self._on_message, topic)
        events = self._event_callbacks(topic)
        try:
            sub = self.create_subscription(cls, topic, callback, qos, raw=True, event_callbacks=events)
        except Exception:  # noqa: BLE001 - an rmw without the message_lost event: record without it
            sub = self.create_subscription(cls, topic, callback, qos, raw=True)
        self._subs[topic] = sub
        self.get_logger().info(
            f'subscribed {topic} [{msgtype}] ({qos.reliability.name.lower()}, {qos.durability.name.lower()})'
        )

    def _event_callbacks(self, topic: str):
        from rclpy.event_handler import SubscriptionEventCallbacks

        def lost(info) -> None:
            n = int(info.total_count_change)
            self.lost_events[topic] += n
            self.get_logger().warning(
                f'{topic}: the middleware reports {n} lost messages', throttle_duration_sec=_WARN_PERIOD_S
            )

        return SubscriptionEventCallbacks(message_lost=lost)

    # --- writing ------------------------------------------------------------------------------

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        if self._closed:
            return
        if self._use_sim_time:
            log_ns = self.get_clock().now().nanoseconds
        else:
            log_ns = int(info.get('received_timestamp') or self.get_clock().now().nanoseconds)
        self._writer.write(self._conns[topic], log_ns, data)
        self.counts[topic] += 1
        self.streams[topic].observe(info.get('publication_sequence_number'), time.monotonic())

    def _graph(self, topic: str, infos) -> None:
        endpoints = {bytes(i.endpoint_gid): _node_name(i) for i in infos}
        self._warn_gaps(topic, self.streams[topic].graph(endpoints, time.monotonic()))

    def _warn_gaps(self, topic: str, gaps) -> None:
        for stream, gap in gaps:
            self.get_logger().warning(
                f'{topic}: {gap} messages lost (publication sequence gap) from {stream.label()}',
                throttle_duration_sec=_WARN_PERIOD_S,
            )

    def _flush(self) -> None:
        if not self._closed:
            self._writer.flush(self._fsync)

    @property
    def dropped(self) -> dict[str, int]:
        """Messages known to be lost per topic.

        Sequence gaps and the middleware's message_lost events see the same losses from two sides
        (the event fires for only some of them), so the larger of the two is a lower bound, not
        their sum.
        """
        return {t: max(self.streams[t].lost, self.lost_events[t]) for t in self._subs}

    def _drain(self) -> int:
        """Write every message already received but not yet taken; return how many.

        A stop request ends the spin between two callbacks, with messages still queued in the
        subscriptions; the loop's publishers acknowledged them (they are in this node's queues), so
        a bag closed without taking them would miss the last ones its publishers sent.
        """
        taken = 0
        for topic, sub in self._subs.items():
            for _ in range(self._depth):  # at most a full queue: a live publisher cannot keep this going
                try:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, sub.raw)
                except Exception:  # noqa: BLE001 - a context already shut down: nothing more to take
                    break
                if got is None:
                    break
                self._on_message(topic, *got)
                taken += 1
        return taken

    def close(self) -> None:
        """Write the summary, footer and metadata.yaml, and log what was recorded. Idempotent."""
        if self._closed:
            return
        self._drain()
        self._closed = True
        self._writer.close()
        for topic, streams in self.streams.items():  # the last provisional streams, with the graph of now
            try:
                self._graph(topic, self.get_publishers_info_by_topic(topic))
            except Exception:  # noqa: BLE001 - a context already shut down: decide with the last graph seen
                pass
            self._warn_gaps(topic, streams.close(time.monotonic()))
        total = sum(self.counts.values())
        per_topic = ', '.join(f'{t} {n}' for t, n in self.counts.items()) or 'no topics'
        dropped = {t: n for t, n in self.dropped.items() if n}
        self.get_logger().info(f'closed {self.path}: {total} messages ({per_topic})')
        if dropped:
            self.get_logger().warning(
                'dropped: '
                + ', '.join(
                    f'{t} {n} (sequence gaps {self.streams[t].lost}, message_lost events {self.lost_events[t]})'
                    for t, n in dropped.items()
                )
            )
        else:
            self.get_logger().info('dropped: none detected')
        self.get_logger().info(
            'publishers: '
            + '; '.join(
                f'{t}: '
                + ', '.join(
                    f'{s.label()} received {s.received}, lost {s.lost} of {s.numbered}' for s in streams.streams
                )
                for t, streams in self.streams.items()
                if streams.streams
            )
        )
        never = [t for t in self._wanted if t not in self._subs]
        if never:
            self.get_logger().warning(f'never recorded (no publisher): {", ".join(never)}')

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def _node_name(info) -> str:
    ns = info.node_namespace.rstrip('/')
    return f'{ns}/{info.node_name}' if ns else info.node_name


# --- command line ---------------------------------------------------------------------------------


def _cli_overrides(argv: list[str]) -> list[Parameter]:
    """``recorder [TOPIC...] [-o DIR] [--output-root DIR] [--compression zstd]`` as parameter overrides."""
    p = argparse.ArgumentParser(prog='recorder', description='Record topics into a rosbag2/MCAP bag.')
    p.add_argument('topics', nargs='*', help='topics to record (default: the contract topics)')
    p.add_argument('-o', '--output', help='bag directory to create (must not exist)')
    p.add_argument('--output-root', help='parent of the automatic run_<time> directory (default: bags)')
    p.add_argument('--compression', choices=('none', 'zstd'), help='MCAP chunk compression')
    args = p.parse_args(argv)
    out = []
    if args.topics:
        out.append(Parameter('topics', Parameter.Type.STRING_ARRAY, args.topics))
    for name in ('output', 'output_root', 'compression'):
        val = getattr(args, name)
        if val is not None:
            out.append(Parameter(name, Parameter.Type.STRING, val))
    return out


def main(args: list[str] | None = None) -> int:
    from rclpy.utilities import remove_ros_args

    argv = sys.argv if args is None else ['recorder', *args]
    try:
        overrides = _cli_overrides(remove_ros_args(argv)[1:])
    except SystemExit as exc:  # argparse: --help or a usage error
        return int(exc.code or 0)
    return spin_node(lambda: RecorderNode(parameter_overrides=overrides), argv, on_stop='closing the bag')


if __name__ == '__main__':
    raise SystemExit(main())
