"""Salvaging the complete chunks of an MCAP file that a crash cut off (``recover`` writes them out again)."""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

from rosbags.interfaces import Qos

from unicycle_abc_ros.errors import BagError

__all__ = ['McapSalvage', 'SalvagedChannel']


class SalvagedChannel(NamedTuple):
    """A channel found in a damaged MCAP file, with what a writer needs to re-create it."""

    topic: str
    msgtype: str
    msgdef: str  # the schema text
    schema_encoding: str  # 'ros2msg' or 'ros2idl'
    message_encoding: str  # 'cdr'
    qos: tuple[Qos, ...]  # parsed from the channel's offered_qos_profiles metadata, if any


class McapSalvage:
    """Stream-reads the complete records of MCAP files that a crash cut off.

    MCAP writes schemas, channels and messages inside chunks, each followed by its message
    index; only the summary and footer at the end are missing after a kill. This reads records
    in file order (mcap's stream reader, which is what ``iter_messages(log_time_order=False)``
    does on a non-seekable stream) and stops cleanly at the first incomplete record.

    After iterating :meth:`messages`, ``stop_reason`` says where and why each file ended, and
    ``compressed`` whether any chunk was compressed.
    """

    def __init__(self, path: Path | str) -> None:
        path = Path(path)
        if not path.exists():
            msg = f'{path}: no such file or directory'
            raise BagError(msg)
        files = sorted(path.glob('*.mcap')) if path.is_dir() else [path]
        if not files:
            msg = f'{path}: no .mcap file in this directory'
            raise BagError(msg)
        self.path = path
        self.files = files
        self.channels: dict[tuple[int, int], SalvagedChannel] = {}  # (file index, channel id) -> channel
        self.stop_reason: list[str] = []
        self.compressed = False
        self.skipped = 0  # messages whose channel or schema never appeared

    def messages(self) -> Iterator[tuple[SalvagedChannel, int, bytes]]:
        """Yield ``(channel, log_time_ns, data)`` for every message in a complete chunk."""
        from mcap.exceptions import EndOfFile, McapError
        from mcap.records import Channel, Chunk, Footer, Message, Schema
        from mcap.stream_reader import StreamReader, breakup_chunk

        for fi, file in enumerate(self.files):
            schemas: dict[int, Schema] = {}
            ended = 'ended in the middle of a record (the recording was cut off)'
            with file.open('rb') as f:
                reader = StreamReader(f, emit_chunks=True, record_size_limit=1 << 31)
                records = reader.records
                while True:
                    try:
                        record = next(records)
                        inner = breakup_chunk(record) if isinstance(record, Chunk) else [record]
                    except StopIteration:
                        ended = 'is complete (footer found)'
                        break
                    except (EndOfFile, EOFError, struct.error):
                        break  # torn off in the middle of a record: the normal end of a killed recording
                    except (McapError, ValueError, MemoryError) as err:
                        ended = f'has a damaged record ({type(err).__name__}: {err}); reading stopped there'
                        break
                    except Exception as err:  # noqa: BLE001 - a decompressor's own error on a torn chunk
                        ended = f'has a damaged chunk ({type(err).__name__}: {err}); reading stopped there'
                        break
                    if isinstance(record, Chunk) and record.compression:
                        self.compressed = True
                    for rec in inner:
                        if isinstance(rec, Schema):
                            schemas[rec.id] = rec
                        elif isinstance(rec, Channel):
                            self._add_channel(fi, rec, schemas)
                        elif isinstance(rec, Message):
                            ch = self.channels.get((fi, rec.channel_id))
                            if ch is None:
                                self.skipped += 1
                                continue
                            yield ch, rec.log_time, rec.data
                    if isinstance(record, Footer):
                        ended = 'is complete (footer found)'
                        break
            self.stop_reason.append(f'{file.name} {ended}')

    def _add_channel(self, fi: int, rec, schemas: dict) -> None:
        from rosbags.rosbag2.metadata import parse_qos

        schema = schemas.get(rec.schema_id)
        if schema is None:
            return
        qos: tuple[Qos, ...] = ()
        text = rec.metadata.get('offered_qos_profiles', '')
        if text:
            try:
                qos = tuple(parse_qos(text))
            except Exception:  # noqa: BLE001 - unparsable QoS metadata is dropped, not fatal
                qos = ()
        self.channels[(fi, rec.id)] = SalvagedChannel(
            rec.topic, schema.name, schema.data.decode(), schema.encoding, rec.message_encoding, qos
        )
