"""Loss accounting per publisher over real DDS: the recorder on /chatter, with publishers that come and go.

The tests start their publishers as processes of this file (``python test_record_publishers.py
publish ...``), all with the node name ``controller``, the case the issue reported: a second
``controller`` that came and went made the recorder report ten times more losses than were sent.
test_record_loss_accounting.py tests the counter itself.
"""

from __future__ import annotations

import os
import re
import signal
import sys
import time
from pathlib import Path

import pytest

from unicycle_abc_ros.processes import ChildProcess

# --- over DDS -------------------------------------------------------------------------------------
# Each test below: its own domain (the `spawn`/`ros` fixtures), a recorder on /chatter, publishers
# that are processes named `controller` and say how many messages they sent; the bag is the truth.

_SENT = re.compile(r'^sent (\w+) (\d+)$', re.M)
_STREAM = re.compile(r'(\S+) \[#\d+, gid [0-9a-f]+\] received (\d+), lost (\d+) of (\d+)')


class _Publisher(ChildProcess):
    """A publisher process of this file, ended by PID (SIGINT, SIGKILL after a bound)."""

    def __init__(self, domain_id: int, log_dir: Path, tag: str, *args: str) -> None:
        from ros_harness import ros_env

        log_path = log_dir / f'publisher-{tag}-{time.monotonic_ns()}.log'
        super().__init__(
            f'publisher-{tag}', [sys.executable, __file__, 'publish', tag, *args], ros_env(domain_id), log_path
        )

    def wait_subscribers(self, n: int, timeout: float = 30.0) -> None:
        """Until its writer has matched ``n`` readers (the recorder's among them): discovery takes up to seconds."""
        from ros_harness import wait_until

        ok = wait_until(lambda: f'subscribers {n}' in self.log_path.read_text(), timeout)
        assert ok, f'the publisher never matched {n} readers:\n{self.log_path.read_text()}'

    def sent(self) -> int:
        """How many it published, as it said on its way out (after SIGINT)."""
        found = _SENT.findall(self.log_path.read_text())
        assert found, f'the publisher said nothing:\n{self.log_path.read_text()}'
        return int(found[-1][1])


@pytest.fixture
def publishers(tmp_path, domain_id):
    started: list[_Publisher] = []

    def start(tag: str, *args: str) -> _Publisher:
        pub = _Publisher(domain_id, tmp_path, tag, *args)
        started.append(pub)
        return pub

    yield start
    for pub in started:
        pub.stop()


class _Seen:
    """The test's own subscriber: what each tag has delivered to a second reader."""

    def __init__(self, node, ex) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String

        self.ex = ex
        self.node = node
        self.counts: dict[str, int] = {}
        self.last: dict[str, int] = {}  # newest index per tag
        # Best effort matches every publisher; what this reader misses does not matter, it only paces the test.
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        node.create_subscription(String, 'chatter', self._on, qos)

    def _on(self, msg) -> None:
        tag = msg.data.split()[0]
        self.counts[tag] = self.counts.get(tag, 0) + 1
        self.last[tag] = int(msg.data.split()[1])

    def wait(self, pred, what: str, timeout: float = 30.0) -> None:
        from ros_harness import wait_until

        ok = wait_until(pred, timeout, spin=lambda: self.ex.spin_once(timeout_sec=0.05))
        assert ok, f'timed out waiting for {what}; seen {self.counts}'

    def more(self, tag: str, n: int) -> None:
        """Wait until ``n`` more messages of ``tag`` than now have arrived."""
        goal = self.counts.get(tag, 0) + n
        self.wait(lambda: self.counts.get(tag, 0) >= goal, f'{n} more messages of {tag}')

    def recorder_subscribed(self) -> None:
        self.wait(
            lambda: any(i.node_name == 'recorder' for i in self.node.get_subscriptions_info_by_topic('/chatter')),
            'the recorder to subscribe /chatter',
        )


def _bag_indices(bag: Path) -> dict[str, list[int]]:
    from rosbags.highlevel import AnyReader

    out: dict[str, list[int]] = {}
    with AnyReader([bag]) as r:
        for conn, _, raw in r.messages():
            tag, k = r.deserialize(raw, conn.msgtype).data.split()
            out.setdefault(tag, []).append(int(k))
    return out


def _stop_recorder(rec) -> str:
    assert rec.stop(signal.SIGINT, timeout=20.0) == 0
    return rec.log_path.read_text()


@pytest.mark.ros
def test_restart_second_at_once_and_one_that_comes_and_goes_report_no_loss(ros, spawn, publishers, tmp_path):
    node, ex = ros
    seen = _Seen(node, ex)
    bag = tmp_path / 'bag'
    a = publishers('A', '--rate', '100')
    seen.more('A', 20)
    rec = spawn('recorder', 'chatter', '-o', str(bag))
    seen.recorder_subscribed()
    a.wait_subscribers(2)  # the test's reader and the recorder's
    seen.more('A', 100)
    a.stop()  # restart under the same node name
    b = publishers('B', '--rate', '100')
    b.wait_subscribers(2)
    seen.more('B', 100)
    c = publishers('C', '--rate', '100')  # a second one at once, for a while
    c.wait_subscribers(2)
    seen.more('C', 100)
    seen.more('B', 50)
    c.stop()
    seen.more('B', 100)  # after it went
    b.stop()
    log = _stop_recorder(rec)
    assert 'dropped: none detected' in log, log
    assert 'messages lost' not in log
    got = _bag_indices(bag)
    # What a publisher sent before its writer matched the recorder's reader never reached it (volatile);
    # from the first message the recorder got to the last one sent, the bag holds every one.
    for tag, pub in (('A', a), ('B', b), ('C', c)):
        assert tag in got and got[tag] == list(range(got[tag][0], pub.sent())), (tag, log)
    streams = _STREAM.findall(log)
    # One stream per publisher, each with every message of it, none lost, named by the graph.
    assert sorted(int(r) for _, r, _, _ in streams) == sorted(len(v) for v in got.values()), log
    assert all(lost == '0' for *_, lost, _ in streams) and 'controller' in {name for name, *_ in streams}, log


@pytest.mark.ros
def test_messages_dropped_on_purpose_are_counted_exactly_against_their_publisher(ros, spawn, publishers, tmp_path):
    # Best effort into a recorder queue of depth 100: a burst of 3000 from A overwrites unread
    # messages of A and of B, and nothing else can (50 Hz each would need a 1 s stall). The bag says
    # which numbers are missing; each publisher's count must equal them.
    node, ex = ros
    seen = _Seen(node, ex)
    bag = tmp_path / 'bag'
    # A's numbers start 1000 above B's (published before anyone listens), so that no loss of one
    # can read as a continuation of the other's numbers.
    a = publishers('A', '--rate', '50', '--best-effort', '--pre', '1000')
    seen.more('A', 10)
    rec = spawn('recorder', 'chatter', '-o', str(bag), '--ros-args', '-p', 'queue_depth:=100')
    seen.recorder_subscribed()
    a.wait_subscribers(2)
    # B sends only once the recorder's graph shows it: a loss among a publisher's first messages,
    # before its endpoint is in the graph, is ambiguous and not counted (see the pure tests).
    b = publishers('B', '--rate', '50', '--best-effort', '--hold', '2')
    b.wait_subscribers(2)
    seen.more('B', 20)
    os.kill(a.proc.pid, signal.SIGUSR1)  # A: a burst of 3000 back to back
    seen.wait(lambda: seen.last.get('A', 0) > 1000 + 3000, 'the burst')
    seen.more('A', 20)
    seen.more('B', 20)
    a.stop()
    b.stop()
    log = _stop_recorder(rec)
    got = _bag_indices(bag)
    # A loss shows only once a later message arrives: what is missing between each tag's first
    # and last recorded index (message k carries index k, sequence number k + 1).
    missing = {tag: ks[-1] - ks[0] + 1 - len(ks) for tag, ks in got.items()}
    assert missing['A'] > 0, 'nothing was dropped: the test did not exercise the counter'
    total = sum(missing.values())
    assert f'dropped: /chatter {total} (sequence gaps {total},' in log, log[-3000:]
    streams = [(int(r), int(lost)) for _, r, lost, _ in _STREAM.findall(log)]
    assert sorted(streams) == sorted((len(ks), missing[tag]) for tag, ks in got.items()), log[-3000:]


# --- the publisher process ---------------------------------------------------------------------------


def _publish(argv: list[str]) -> int:
    import argparse

    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    p = argparse.ArgumentParser()
    p.add_argument('tag')
    p.add_argument('--rate', type=float, default=100.0)
    p.add_argument('--best-effort', action='store_true')
    p.add_argument('--pre', type=int, default=0, help='publish this many at once first, before anyone listens')
    p.add_argument('--burst', type=int, default=3000, help='messages back to back on SIGUSR1')
    p.add_argument('--hold', type=int, default=0, help='publish only once this many readers matched, 1 s later')
    args = p.parse_args(argv)
    stop, burst = [], []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGUSR1, lambda *_: burst.append(1))
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node('controller')
    reliability = ReliabilityPolicy.BEST_EFFORT if args.best_effort else ReliabilityPolicy.RELIABLE
    pub = node.create_publisher(String, 'chatter', QoSProfile(depth=1000, reliability=reliability))
    k = 0

    def send(n: int) -> None:
        nonlocal k
        for _ in range(n):
            pub.publish(String(data=f'{args.tag} {k}'))
            k += 1

    send(args.pre)  # unmatched: numbered, never delivered
    while args.hold and pub.get_subscription_count() < args.hold and not stop:
        time.sleep(0.01)
    if args.hold:
        time.sleep(1.0)  # so that every reader's graph shows us before our first message
    period = 1.0 / args.rate
    next_t = time.monotonic()
    matched = 0
    while not stop:
        if pub.get_subscription_count() != matched:
            matched = pub.get_subscription_count()
            print(f'subscribers {matched}', flush=True)
        if burst:
            burst.clear()
            send(args.burst)
        send(1)
        next_t += period
        time.sleep(max(0.0, next_t - time.monotonic()))
    if not args.best_effort:
        pub.wait_for_all_acked(Duration(seconds=5))
    print(f'sent {args.tag} {k - args.pre}', flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__' and sys.argv[1:2] == ['publish']:
    raise SystemExit(_publish(sys.argv[2:]))
