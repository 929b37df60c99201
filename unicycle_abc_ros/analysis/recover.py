"""Recover: rebuild a readable, indexed rosbag2/MCAP bag from one that a crash cut off.

The command line is :mod:`unicycle_abc_ros.cli.recover`.

A recorder killed by SIGKILL or a power cut leaves an MCAP file without its summary and footer,
and no metadata.yaml. Every chunk that reached the disk is complete and self-describing
(schemas and channels precede the messages), so this stream-reads the complete chunks, writes
their messages into a new bag with rosbags' writer (index, summary, footer, metadata.yaml
version 9 with the recorded QoS profiles) and prints how many messages it saved. The input is
never modified.
"""

from __future__ import annotations

import itertools
from collections import Counter
from pathlib import Path

from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.rosbag2.errors import WriterError
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from unicycle_abc_ros.bags import McapSalvage, SalvagedChannel
from unicycle_abc_ros.errors import BagError

__all__ = ['RecoverResult', 'recover']


class RecoverResult:
    def __init__(self, out: Path, counts: Counter, notes: list[str], skipped: int) -> None:
        self.out = out
        self.counts = counts  # topic -> messages saved
        self.notes = notes  # per input file: where and why it ended
        self.skipped = skipped  # messages whose channel definition was lost

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def _type_hash(channel: SalvagedChannel) -> str:
    """RIHS01 hash of the channel's type, from its own definition (the Jazzy store as a fallback)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        if channel.schema_encoding == 'ros2idl':
            store.register(get_types_from_idl(channel.msgdef))
        else:
            store.register(get_types_from_msg(channel.msgdef, channel.msgtype))
    except Exception:  # noqa: BLE001 - a definition rosbags cannot parse: rely on the store
        if channel.msgtype not in store.types:
            msg = f'cannot parse the definition of {channel.msgtype} on {channel.topic}'
            raise BagError(msg) from None
    return store.hash_rihs01(channel.msgtype)


def recover(source: Path | str, out: Path | str, compress: bool | None = None) -> RecoverResult:
    """Copy every message of ``source``'s complete chunks into a new bag at ``out``."""
    out = Path(out)
    if out.exists():
        msg = f'{out} exists already; recover never overwrites, choose a new --out'
        raise BagError(msg)
    salvage = McapSalvage(source)
    writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
    conns: dict[SalvagedChannel, object] = {}
    counts: Counter = Counter()
    messages = salvage.messages()
    first = next(messages, None)
    if first is None:
        msg = f'{source}: no complete chunk with messages ({"; ".join(salvage.stop_reason)}); nothing to recover'
        raise BagError(msg)
    try:
        if compress if compress is not None else salvage.compressed:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        writer.open()
        for ch, log_ns, data in itertools.chain([first], messages):
            conn = conns.get(ch)
            if conn is None:
                conn = writer.add_connection(
                    ch.topic,
                    ch.msgtype,
                    msgdef=ch.msgdef,
                    rihs01=_type_hash(ch),
                    serialization_format=ch.message_encoding or 'cdr',
                    offered_qos_profiles=list(ch.qos),
                )
                conns[ch] = conn
            writer.write(conn, log_ns, data)
            counts[ch.topic] += 1
        writer.close()
    except BaseException as err:
        if writer.storage is not None:
            writer.abort()
        if isinstance(err, WriterError):
            msg = f'cannot write {out}: {err}'
            raise BagError(msg) from err
        raise
    return RecoverResult(out, counts, salvage.stop_reason, salvage.skipped)
