"""The one module that reads bags. It returns core values and plain records, never messages.

It reads rosbag2 directories (``metadata.yaml`` plus MCAP or SQLite storage) through rosbags'
:class:`~rosbags.highlevel.AnyReader`: what ``recorder`` and ``simulate`` write, and what
``ros2 bag record -s mcap`` writes on a real robot. Every reader failure becomes a
:class:`~unicycle_abc_ros.errors.BagError` whose message says what is wrong and what to do.

Records are streamed in log-time order, one at a time, so memory does not grow with the bag.
The records themselves are defined in :mod:`.records`.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Qos
from rosbags.rosbag2 import ReaderError
from rosbags.typesys import Stores, get_typestore

from unicycle_abc_ros import contract
from unicycle_abc_ros.bags.records import (
    ROLES,
    TWIST_STAMPED,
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
from unicycle_abc_ros.core.geometry import yaw_from_quaternion
from unicycle_abc_ros.core.loop import ControllerState
from unicycle_abc_ros.core.types import Pose2D, Twist2D, WheelSpeeds
from unicycle_abc_ros.errors import BagError

__all__ = ['RunReader', 'iter_raw_messages', 'open_run', 'read_configs', 'resolve_topic', 'summarize_bag']


def _stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _bag_dir(path: Path | str) -> Path:
    path = Path(path)
    if not path.exists():
        msg = f'{path}: no such file or directory'
        raise BagError(msg)
    if path.is_file():
        if path.name == 'metadata.yaml' or (
            path.suffix in ('.mcap', '.db3') and (path.parent / 'metadata.yaml').exists()
        ):
            return path.parent
        if path.suffix == '.mcap':
            msg = (
                f'{path}: a bare .mcap file without a rosbag2 metadata.yaml next to it; '
                f'run `recover {path} --out NEW_DIR` to turn it into a rosbag2 bag'
            )
            raise BagError(msg)
        msg = f'{path}: not a rosbag2 bag (expected a directory with metadata.yaml)'
        raise BagError(msg)
    if not (path / 'metadata.yaml').exists():
        if any(path.glob('*.mcap')):
            msg = (
                f'{path}: has an .mcap file but no metadata.yaml, so the recording was not closed '
                f'cleanly (killed or crashed?); run `recover {path} --out NEW_DIR` to rebuild it'
            )
        else:
            msg = f'{path}: not a rosbag2 bag (no metadata.yaml)'
        raise BagError(msg)
    return path


class _Bag:
    """An open AnyReader whose every failure is a BagError."""

    def __init__(self, path: Path | str) -> None:
        self.path = _bag_dir(path)
        # The Jazzy store resolves types a bag does not define itself (rare: rosbag2 always does).
        self.reader = AnyReader([self.path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        try:
            self.reader.open()
        except (AnyReaderError, ReaderError, OSError, ValueError, KeyError, struct.error) as err:
            msg = _open_error_message(self.path, err)
            raise BagError(msg) from err

    def close(self) -> None:
        self.reader.close()

    def summary(self) -> BagSummary:
        r = self.reader
        topics: dict[str, TopicSummary] = {}
        for name, info in r.topics.items():
            qos: list[Qos] = []
            for conn in info.connections:
                qos.extend(getattr(conn.ext, 'offered_qos_profiles', []) or [])
            topics[name] = TopicSummary(info.msgtype or '', info.msgcount, tuple(qos))
        count = sum(t.count for t in topics.values())
        # rosbags' end_time is exclusive (one past the last message); ours is the last log time.
        return BagSummary(self.path, r.start_time if count else 0, r.end_time - 1 if count else 0, count, topics)

    def messages(self, connections) -> Iterator[tuple[object, int, bytes]]:
        try:
            yield from self.reader.messages(connections=connections)
        except (AnyReaderError, ReaderError, OSError, ValueError, KeyError, struct.error, EOFError) as err:
            msg = f'{self.path}: the bag is truncated or corrupt ({err}); `recover` can save its complete chunks'
            raise BagError(msg) from err

    def deserialize(self, data: bytes, msgtype: str):
        try:
            return self.reader.deserialize(data, msgtype)
        except Exception as err:  # noqa: BLE001 - any decoder failure means a corrupt message
            msg = f'{self.path}: cannot decode a {msgtype} message ({err})'
            raise BagError(msg) from err


def _open_error_message(path: Path, err: Exception) -> str:
    text = str(err)
    if 'magic' in text.lower() or 'truncat' in text.lower() or isinstance(err, (struct.error, EOFError)):
        return (
            f'{path}: the MCAP file is truncated or corrupt ({text}); '
            f'run `recover {path} --out NEW_DIR` to save its complete chunks'
        )
    return f'{path}: cannot open bag ({text})'


def resolve_topic(name: str, available: Sequence[str]) -> str | None:
    """The bag topic that ``name`` means (see :class:`TopicNames`), or None if there is none."""
    if name.startswith('/'):
        return name if name in available else None
    for exact in ('/' + name, name):  # rosbag2 stores absolute names; accept a relative one too
        if exact in available:
            return exact
    hits = sorted(t for t in available if t.endswith('/' + name))
    if len(hits) > 1:
        msg = f'topic {name!r} is ambiguous in this bag: {", ".join(hits)}; give the full name'
        raise BagError(msg)
    return hits[0] if hits else None


def summarize_bag(path: Path | str) -> BagSummary:
    """Topics, types, counts and time span of a bag, from its metadata."""
    bag = _Bag(path)
    try:
        return bag.summary()
    finally:
        bag.close()


class RunReader:
    """A bag opened as a run: which topic plays which role, and the records of each.

    Use :func:`open_run`. ``topics`` maps each role found to its bag topic.
    """

    def __init__(self, path: Path | str, names: TopicNames, require: Sequence[str]) -> None:
        self._bag = _Bag(path)
        try:
            self.summary = self._bag.summary()
            self.topics = self._resolve(names, require)
        except BaseException:
            self._bag.close()
            raise
        self._state_index: dict[tuple[str, ...], tuple[int | None, ...]] = {}
        self._wheel_index: dict[tuple[str, ...], tuple[int, int]] = {}

    @property
    def path(self) -> Path:
        return self._bag.path

    def _resolve(self, names: TopicNames, require: Sequence[str]) -> dict[str, str]:
        s = self.summary
        if s.message_count == 0:
            msg = f'{self.path}: the bag is empty (0 messages)'
            raise BagError(msg)
        available = sorted(s.topics)
        found: dict[str, str] = {}
        for role, name in names.items():
            topic = resolve_topic(name, available)
            if topic is None or s.topics[topic].count == 0:
                if role in require:
                    have = ', '.join(f'{t} ({s.topics[t].msgtype}, {s.topics[t].count})' for t in available)
                    why = 'has no messages' if topic else 'is not in the bag'
                    msg = (
                        f'{self.path}: topic {name!r} for {role} {why}; the bag has: {have}. '
                        f'Name the right one with --{role.replace("_", "-")}-topic'
                    )
                    raise BagError(msg)
                continue
            msgtype = s.topics[topic].msgtype
            if msgtype not in ROLES[role]:
                msg = f'{self.path}: topic {topic} for {role} has type {msgtype}; expected {" or ".join(ROLES[role])}'
                raise BagError(msg)
            found[role] = topic
        return found

    def __enter__(self) -> RunReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._bag.close()

    def count(self, roles: Sequence[str] | None = None) -> int:
        """How many messages :meth:`records` will yield for ``roles`` (all found roles if None)."""
        roles = self.topics if roles is None else roles
        return sum(self.summary.topics[self.topics[r]].count for r in roles if r in self.topics)

    def records(
        self,
        roles: Sequence[str] | None = None,
        progress: Callable[[int, int], None] | None = None,
    ) -> Iterator[tuple[str, OdomRecord | CommandRecord | WheelRecord | StateRecord | ConfigRecord]]:
        """Yield ``(role, record)`` in log-time order for ``roles`` (all found roles if None).

        ``progress(done, total)`` is called every few thousand messages and at the end.
        """
        roles = [r for r in (self.topics if roles is None else roles) if r in self.topics]
        by_topic = {self.topics[r]: r for r in roles}
        conns = [c for c in self._bag.reader.connections if c.topic in by_topic]
        total = self.count(roles)
        done = 0
        decode = {
            'odom': self._odom,
            'reference': self._odom,
            'cmd_vel': self._command,
            'wheel_speeds': self._wheels,
            'controller_state': self._state,
            'controller_config': self._config,
            'ground_truth': self._odom,
        }
        for conn, log_ns, data in self._bag.messages(conns):
            role = by_topic[conn.topic]
            msg = self._bag.deserialize(data, conn.msgtype)
            rec = decode[role](msg, log_ns, conn.msgtype)
            done += 1
            if progress is not None and done % 4096 == 0:
                progress(done, total)
            if rec is not None:
                yield role, rec
        if progress is not None:
            progress(done, total)

    @staticmethod
    def _odom(msg, log_ns: int, msgtype: str) -> OdomRecord:
        p = msg.pose.pose.position
        q = msg.pose.pose.orientation
        tw = msg.twist.twist
        pose = Pose2D(p.x, p.y, yaw_from_quaternion(q.x, q.y, q.z, q.w))
        return OdomRecord(log_ns, _stamp_ns(msg.header), pose, Twist2D(tw.linear.x, tw.angular.z))

    @staticmethod
    def _command(msg, log_ns: int, msgtype: str) -> CommandRecord:
        if msgtype == TWIST_STAMPED:
            tw = msg.twist
            return CommandRecord(log_ns, _stamp_ns(msg.header), Twist2D(tw.linear.x, tw.angular.z))
        return CommandRecord(log_ns, None, Twist2D(msg.linear.x, msg.angular.z))

    def _wheels(self, msg, log_ns: int, msgtype: str) -> WheelRecord | None:
        names = tuple(msg.name)
        idx = self._wheel_index.get(names)
        if idx is None:
            left, right = contract.WHEEL_JOINTS
            # The contract's joint names if present, else the first two joints in order.
            idx = (names.index(left), names.index(right)) if left in names and right in names else (0, 1)
            self._wheel_index[names] = idx
        vel = msg.velocity
        if len(vel) <= max(idx):
            return None
        return WheelRecord(log_ns, _stamp_ns(msg.header), WheelSpeeds(float(vel[idx[0]]), float(vel[idx[1]])))

    def _state(self, msg, log_ns: int, msgtype: str) -> StateRecord:
        names = tuple(msg.name)
        idx = self._state_index.get(names)
        if idx is None:
            pos = {n: i for i, n in enumerate(names)}
            idx = tuple(pos.get(f) for f in contract.CONTROLLER_STATE_FIELDS)
            self._state_index[names] = idx
        values = msg.position
        n = len(values)
        state = ControllerState(*(float(values[i]) if i is not None and i < n else math.nan for i in idx))
        return StateRecord(log_ns, _stamp_ns(msg.header), state)

    def _config(self, msg, log_ns: int, msgtype: str) -> ConfigRecord:
        return parse_config(msg.data, log_ns, self.path)


def open_run(
    path: Path | str, names: TopicNames | None = None, require: Sequence[str] = ('odom', 'reference')
) -> RunReader:
    """Open ``path`` as a run. Raises BagError if it is missing, empty, truncated or lacks a required role."""
    return RunReader(path, names or TopicNames(), require)


def read_configs(run: RunReader) -> list[ConfigRecord]:
    """Every controller_config record of ``run``, in log-time order (a cheap pre-pass)."""
    return [rec for _, rec in run.records(['controller_config'])]


def iter_raw_messages(path: Path | str, topics: Sequence[str] | None = None) -> tuple[BagSummary, Iterator[RawMessage]]:
    """The summary of a bag and an iterator over its stored messages (all, or ``topics``), in log-time order.

    With ``topics``, the summary lists only those (its time span stays the whole bag's). The
    iterator closes the bag when it is exhausted or closed.
    """
    bag = _Bag(path)
    try:
        summary = bag.summary()
        if summary.message_count == 0:
            msg = f'{bag.path}: the bag is empty (0 messages)'
            raise BagError(msg)
        wanted = None
        if topics:
            wanted = set()
            for name in topics:
                topic = resolve_topic(name, sorted(summary.topics))
                if topic is None:
                    msg = f'{bag.path}: no topic {name!r}; the bag has {", ".join(sorted(summary.topics))}'
                    raise BagError(msg)
                wanted.add(topic)
    except BaseException:
        bag.close()
        raise
    conns = [c for c in bag.reader.connections if wanted is None or c.topic in wanted]
    if wanted is not None:
        summary = summary._replace(topics={t: i for t, i in summary.topics.items() if t in wanted})

    def gen() -> Iterator[RawMessage]:
        try:
            for conn, log_ns, data in bag.messages(conns):
                yield RawMessage(conn.topic, conn.msgtype, log_ns, bytes(data))
        finally:
            bag.close()

    return summary, gen()
