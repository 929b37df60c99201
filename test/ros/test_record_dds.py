"""The recorder over real DDS: byte-exact round trip, clean stop on SIGINT/SIGTERM, SIGKILL + recover, no overwrite."""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import Twist
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from ros_harness import wait_until
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from unicycle_abc_ros.cli import recover as recover_cli

pytestmark = pytest.mark.ros

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _spin(ex, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)


def _wait_subscribed(ex, pubs, recorder, timeout: float = 20.0, count: int = 1) -> None:
    """Until each publisher has ``count`` subscriptions (the recorder's, plus any of the test's own)."""
    ok = wait_until(
        lambda: all(p.get_subscription_count() >= count for p in pubs),
        timeout,
        spin=lambda: ex.spin_once(timeout_sec=0.05),
    )
    assert ok, f'recorder never subscribed:\n{recorder.output()}'


def _odom(k: int) -> Odometry:
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = 100 + k, 7
    m.header.frame_id = 'odom'
    m.child_frame_id = 'base_link'
    m.pose.pose.position.x = float(k)
    m.pose.pose.orientation.w = 1.0
    m.twist.twist.angular.z = 0.25 * k
    return m


def _raw_by_topic(bag: Path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    with AnyReader([bag]) as r:
        for conn, _, raw in r.messages():
            out.setdefault(conn.topic, []).append(bytes(raw))
    return out


def test_recorded_bag_holds_the_published_bytes_for_both_readers(ros, spawn, tmp_path):
    node, ex = ros
    config_pub = node.create_publisher(String, 'controller_config', LATCHED)
    config = String(data=json.dumps({'rate_hz': 100.0}))
    config_pub.publish(config)  # before the recorder exists: it must still get it (transient local)
    odom_pub = node.create_publisher(Odometry, 'odom', 100)
    cmd_pub = node.create_publisher(Twist, 'cmd_vel', 100)
    state_pub = node.create_publisher(JointState, 'controller_state', 100)
    # A raw subscriber of our own sees the bytes on the wire, padding included, as the recorder does.
    wire: dict[str, list[bytes]] = {}
    for topic, cls, qos in (
        ('/odom', Odometry, 100),
        ('/cmd_vel', Twist, 100),
        ('/controller_state', JointState, 100),
        ('/controller_config', String, LATCHED),
    ):
        node.create_subscription(cls, topic, lambda data, t=topic: wire.setdefault(t, []).append(data), qos, raw=True)
    bag = tmp_path / 'bag'
    rec = spawn('recorder', '-o', str(bag))
    _wait_subscribed(ex, [config_pub, odom_pub, cmd_pub, state_pub], rec, count=2)

    odoms = [_odom(k) for k in range(50)]
    cmds = [Twist() for _ in range(50)]
    for k, c in enumerate(cmds):
        c.linear.x, c.angular.z = 0.01 * k, -0.02 * k
    states = []
    for k in range(20):
        s = JointState(name=['x_e', 'y_e'], position=[0.1 * k, -0.1 * k])
        s.header.stamp.sec = k
        states.append(s)
    for k in range(50):
        odom_pub.publish(odoms[k])
        cmd_pub.publish(cmds[k])
        if k < 20:
            state_pub.publish(states[k])
        ex.spin_once(timeout_sec=0.002)
    _spin(ex, 1.0)
    assert rec.stop(signal.SIGINT, timeout=15.0) == 0
    log = rec.log_path.read_text()  # NodeProcess.output() needs the process still running
    assert 'SIGINT: closing the bag' in log
    assert 'closed' in log and '/odom 50' in log and '/cmd_vel 50' in log and '/controller_config 1' in log
    assert 'dropped: none detected' in log

    # rosbags: the stored bytes are those received. Two transport details: CDR alignment padding may
    # differ from a fresh serialize_message (so content is compared by deserialising), and between
    # processes RTPS pads a payload to a multiple of 4 bytes, which our in-process copy lacks.
    raw = _raw_by_topic(bag)
    assert raw.keys() == wire.keys()
    for topic in raw:
        assert raw[topic] == [b + b'\x00' * (-len(b) % 4) for b in wire[topic]], topic
    for topic, cls, sent in (
        ('/odom', Odometry, odoms),
        ('/cmd_vel', Twist, cmds),
        ('/controller_state', JointState, states),
        ('/controller_config', String, [config]),
    ):
        assert [deserialize_message(b, cls) for b in raw[topic]] == sent, topic

    # The mcap reader with the ROS 2 decoder (what Foxglove does): indexed, ros2msg schemas, cdr.
    with (bag / 'bag.mcap').open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == 121
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
        xs = [m.pose.pose.position.x for _, ch, _, m in reader.iter_decoded_messages(topics=['/odom'])]
    assert xs == [float(k) for k in range(50)]

    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap' and meta['message_count'] == 121
    topics = {t['topic_metadata']['name']: t['topic_metadata'] for t in meta['topics_with_message_count']}
    assert topics['/controller_config']['offered_qos_profiles'][0]['durability'] == 'transient_local'
    assert topics['/odom']['offered_qos_profiles'][0]['reliability'] == 'reliable'
    assert topics['/odom']['type'] == 'nav_msgs/msg/Odometry'


def test_sigterm_closes_a_namespaced_zstd_bag_completely(ros, spawn, tmp_path):
    node, ex = ros
    pub = node.create_publisher(Odometry, '/robot1/odom', 100)
    bag = tmp_path / 'bag'
    rec = spawn('recorder', '-o', str(bag), '--compression', 'zstd', '--ros-args', '-r', '__ns:=/robot1')
    _wait_subscribed(ex, [pub], rec)
    for k in range(30):
        pub.publish(_odom(k))
        ex.spin_once(timeout_sec=0.002)
    _spin(ex, 0.8)
    assert rec.stop(signal.SIGTERM, timeout=15.0) == 0
    assert 'SIGTERM: closing the bag' in rec.log_path.read_text()
    got = [deserialize_message(b, Odometry) for b in _raw_by_topic(bag)['/robot1/odom']]
    assert got == [_odom(k) for k in range(30)]
    with (bag / 'bag.mcap').open('rb') as f:
        summary = make_reader(f).get_summary()
    assert {c.compression for c in summary.chunk_indexes} == {'zstd'}


def test_sigkill_then_recover_loses_at_most_the_last_second(ros, spawn, tmp_path, capsys):
    node, ex = ros
    pub = node.create_publisher(Odometry, 'odom', 100)
    bag = tmp_path / 'bag'
    rec = spawn('recorder', '-o', str(bag))
    _wait_subscribed(ex, [pub], rec)
    sent: list[float] = []  # monotonic publish time of message k
    t_end = time.monotonic() + 3.0
    while time.monotonic() < t_end:
        pub.publish(_odom(len(sent)))
        sent.append(time.monotonic())
        ex.spin_once(timeout_sec=0.01)
    killed_at = time.monotonic()
    rec.stop(signal.SIGKILL)
    assert not (bag / 'metadata.yaml').exists()

    assert recover_cli.main([str(bag), '--out', str(tmp_path / 'rec')]) == 0
    assert 'saved' in capsys.readouterr().out
    with AnyReader([tmp_path / 'rec']) as r:
        saved = [r.deserialize(raw, c.msgtype).pose.pose.position.x for c, _, raw in r.messages()]
    saved_k = {int(x) for x in saved}
    assert saved == sorted(saved), 'recovered messages out of order'
    must_have = [k for k, t in enumerate(sent) if t < killed_at - 1.0]
    missing = [k for k in must_have if k not in saved_k]
    assert not missing, f'lost messages older than 1 s before the kill: {missing[:10]}'
    assert len(saved_k) >= len(must_have) > 100
    lost_s = killed_at - sent[max(saved_k)]
    print(f'SIGKILL: {len(sent) - len(saved_k)} of {len(sent)} messages lost, the last {lost_s:.3f} s before the kill')


def test_recorder_refuses_an_existing_output_directory(spawn, tmp_path):
    existing = tmp_path / 'old_run'
    existing.mkdir()
    (existing / 'keep.txt').write_text('previous run')
    rec = spawn('recorder', '-o', str(existing))
    rec.proc.wait(timeout=30)
    out = rec.output()
    assert rec.proc.returncode == 1
    assert 'exists already' in out and 'never overwrites' in out
    assert 'Traceback' not in out
    assert (existing / 'keep.txt').read_text() == 'previous run'


def test_sequence_gaps_count_exactly_the_messages_missing_from_the_bag(ros, spawn, tmp_path):
    # A queue of depth 1 cannot keep up with a burst: the middleware overwrites unread messages.
    # Every one of them must be reported, and recorded + dropped must equal published.
    node, ex = ros
    pub = node.create_publisher(String, 'chatter', 10)
    bag = tmp_path / 'bag'
    rec = spawn('recorder', 'chatter', '-o', str(bag), '--ros-args', '-p', 'queue_depth:=1')
    _wait_subscribed(ex, [pub], rec)
    pub.publish(String(data='first'))  # sets the baseline sequence number
    _spin(ex, 0.5)
    n = 3000
    for i in range(n):
        pub.publish(String(data=f'burst {i}'))
    _spin(ex, 1.0)
    assert rec.stop(signal.SIGINT, timeout=15.0) == 0
    log = rec.log_path.read_text()
    with AnyReader([bag]) as r:
        texts = [r.deserialize(raw, c.msgtype).data for c, _, raw in r.messages()]
    recorded = len(texts)
    assert recorded < n + 1, 'nothing was dropped: the test did not exercise the counter'
    # Messages are numbered 0 ('first') to n ('burst n-1'). A loss is visible only once a later
    # message arrives, so what can be counted is every gap up to the last recorded number L:
    # (L + 1) - recorded. On an idle machine L = n (depth 1 always keeps the newest).
    last = 0 if texts[-1] == 'first' else int(texts[-1].split()[1]) + 1
    assert f'dropped: /chatter {last + 1 - recorded}' in log
    assert 'publication sequence gap' in log


def test_a_stopping_recorder_writes_what_its_subscriptions_still_hold(ros, tmp_path, domain_id):
    # A stop ends the spin between two callbacks. Messages already acknowledged by the recorder's
    # reader (so in its queue) but not yet taken must still reach the bag: the publishers of a loop
    # stopped in order wait for that acknowledgement and then go, so nobody could send them again.
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from unicycle_abc_ros.ros.recorder_node import RecorderNode

    node, ex = ros
    pub = node.create_publisher(String, 'chatter', 100)
    bag = tmp_path / 'bag'
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        rec = RecorderNode(
            context=ctx,
            parameter_overrides=[
                Parameter('topics', Parameter.Type.STRING_ARRAY, ['chatter']),
                Parameter('output', value=str(bag)),
            ],
        )
        rex = SingleThreadedExecutor(context=ctx)
        rex.add_node(rec)
        both = lambda: (ex.spin_once(timeout_sec=0.01), rex.spin_once(timeout_sec=0.01))  # noqa: E731
        assert wait_until(lambda: pub.get_subscription_count() >= 1, 20.0, spin=both), 'recorder never subscribed'
        pub.publish(String(data='first'))
        assert wait_until(lambda: rec.counts.get('/chatter') == 1, 10.0, spin=both)
        for i in range(50):  # the recorder is not spun from here on
            pub.publish(String(data=f'queued {i}'))
        assert pub.wait_for_all_acked(Duration(seconds=10)), 'the recorder never acknowledged the messages'
        rex.remove_node(rec)
        rec.destroy_node()  # what spin_node does after a stop
        rex.shutdown()
    finally:
        rclpy.try_shutdown(context=ctx)
    with AnyReader([bag]) as r:
        texts = [r.deserialize(raw, c.msgtype).data for c, _, raw in r.messages()]
    assert texts == ['first', *(f'queued {i}' for i in range(50))]


def test_a_stopping_node_first_waits_until_every_reliable_subscriber_has_what_it_sent(ros, domain_id):
    # spin_node flushes before destroying the node: a writer that goes with samples in flight takes
    # them along (the demo's recorder lost the last odom or cmd_vel so, 1 run in 7). Once flushed,
    # the samples are in the reader's queue and outlive the writer.
    import rclpy
    from rclpy.node import Node

    from unicycle_abc_ros.ros import flush_publications

    node, ex = ros
    got: list[str] = []
    node.create_subscription(String, 'chatter', lambda m: got.append(m.data), 500)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        talker = Node('talker', context=ctx)
        pub = talker.create_publisher(String, 'chatter', 500)
        assert wait_until(lambda: pub.get_subscription_count() >= 1, 20.0, spin=lambda: ex.spin_once(timeout_sec=0.02))
        for i in range(300):
            pub.publish(String(data=f'm {i}'))
        assert flush_publications(talker, timeout_s=10.0)
        talker.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    assert wait_until(lambda: len(got) >= 300, 10.0, spin=lambda: ex.spin_once(timeout_sec=0.02)), len(got)
    assert got == [f'm {i}' for i in range(300)]
