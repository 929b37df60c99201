"""The recorder's bag writer flushes by time, so a kill leaves complete chunks that recover rebuilds."""

from __future__ import annotations

import shutil
from datetime import datetime
from pathlib import Path

import pytest
import yaml
from analysis_bags import TS, qos
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer

from unicycle_abc_ros.analysis import recover
from unicycle_abc_ros.cli import recover as recover_cli
from unicycle_abc_ros.errors import BagError
from unicycle_abc_ros.ros.recorder_node import BagWriter, SequenceGapCounter, new_bag_path

STRING = 'std_msgs/msg/String'


def _msg(i: int) -> bytes:
    return TS.serialize_cdr(TS.types[STRING](data=f'message {i}'), STRING)


def _snapshot(bag: Path, dest: Path) -> Path:
    """What a SIGKILL leaves: the bag directory as it is on disk right now, metadata.yaml and all missing."""
    shutil.copytree(bag, dest)
    return dest


def _open_writer(path: Path, cls=BagWriter):
    w = cls(path) if cls is BagWriter else cls(path, version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    conn = w.add_connection('/chatter', STRING, typestore=TS, offered_qos_profiles=[qos(latched=True)])
    return w, conn


def test_flushed_chunks_survive_a_kill_and_recover_saves_them(tmp_path, capsys):
    w, conn = _open_writer(tmp_path / 'live')
    for i in range(100):
        w.write(conn, 1_000 + i, _msg(i))
    assert w.flush(fsync=True)
    for i in range(100, 150):  # still in the open chunk when the process dies
        w.write(conn, 1_000 + i, _msg(i))
    killed = _snapshot(tmp_path / 'live', tmp_path / 'killed')
    w.close()
    assert not (killed / 'metadata.yaml').exists()

    assert recover_cli.main([str(killed), '--out', str(tmp_path / 'rec')]) == 0
    out = capsys.readouterr().out
    assert 'saved 100 messages (/chatter 100)' in out
    with AnyReader([tmp_path / 'rec']) as r:
        got = [bytes(raw) for _, _, raw in r.messages()]
    assert got == [_msg(i) for i in range(100)]


def test_without_the_time_flush_a_kill_loses_the_whole_open_chunk(tmp_path, capsys):
    # rosbags' own writer keeps up to 1 MiB in memory: this is what flush-by-time prevents.
    w, conn = _open_writer(tmp_path / 'plain', cls=Writer)
    for i in range(100):
        w.write(conn, 1_000 + i, _msg(i))
    killed = _snapshot(tmp_path / 'plain', tmp_path / 'killed')
    w.close()
    assert recover_cli.main([str(killed), '--out', str(tmp_path / 'rec')]) == 1
    assert 'nothing to recover' in capsys.readouterr().err


def test_flush_without_new_messages_writes_no_empty_chunk(tmp_path):
    w, conn = _open_writer(tmp_path / 'bag')
    w.write(conn, 1, _msg(1))
    assert w.flush(fsync=False)
    assert not w.flush(fsync=False)
    w.close()


def test_recovered_bag_keeps_definitions_and_offered_qos(tmp_path):
    w, conn = _open_writer(tmp_path / 'live')
    w.write(conn, 5, _msg(0))
    w.flush()
    killed = _snapshot(tmp_path / 'live', tmp_path / 'killed')
    w.close()
    res = recover.recover(killed, tmp_path / 'rec')
    assert res.total == 1
    meta = yaml.safe_load((tmp_path / 'rec' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    topic = meta['topics_with_message_count'][0]['topic_metadata']
    assert topic['offered_qos_profiles'][0]['durability'] == 'transient_local'
    assert topic['type_description_hash'] == TS.hash_rihs01(STRING)


def test_recover_of_an_intact_bag_copies_everything(tmp_path, capsys):
    w, conn = _open_writer(tmp_path / 'ok')
    for i in range(10):
        w.write(conn, i, _msg(i))
    w.close()
    assert recover_cli.main([str(tmp_path / 'ok' / 'ok.mcap'), '--out', str(tmp_path / 'copy')]) == 0
    out = capsys.readouterr().out
    assert 'complete (footer found)' in out and 'saved 10 messages' in out


def test_recover_never_overwrites_and_reports_missing_input(tmp_path, capsys):
    (tmp_path / 'exists').mkdir()
    assert recover_cli.main([str(tmp_path / 'nope'), '--out', str(tmp_path / 'new')]) == 1
    assert 'no such file or directory' in capsys.readouterr().err
    w, conn = _open_writer(tmp_path / 'src')
    w.write(conn, 1, _msg(1))
    w.close()
    assert recover_cli.main([str(tmp_path / 'src'), '--out', str(tmp_path / 'exists')]) == 1
    err = capsys.readouterr().err
    assert 'exists already' in err and 'Traceback' not in err


def test_new_bag_path_is_timestamped_and_never_reuses_a_directory(tmp_path):
    now = datetime(2026, 1, 2, 3, 4, 5)
    first = new_bag_path('', str(tmp_path), now)
    assert first == tmp_path / 'run_20260102_030405'
    first.mkdir()
    assert new_bag_path('', str(tmp_path), now) == tmp_path / 'run_20260102_030405_1'


def test_new_bag_path_refuses_an_existing_output(tmp_path):
    with pytest.raises(BagError, match='never overwrites'):
        new_bag_path(str(tmp_path), 'bags', datetime.now())


def test_sequence_gaps_count_lost_messages_of_a_single_publisher():
    c = SequenceGapCounter()
    # 1, 2, then 5: messages 3 and 4 were lost.
    assert [c.observe(s, True) for s in (1, 2, 5, 6)] == [0, 0, 2, 0]
    # A restarted publisher starts again at 1: a new baseline, not a loss.
    assert c.observe(1, True) == 0
    # With two publishers interleaving, numbers are not comparable: nothing is counted.
    assert c.observe(9, False) == 0
    assert c.lost == 2
