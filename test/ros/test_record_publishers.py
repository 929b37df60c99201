"""Loss accounting per publisher: the pure stream counter, then the recorder over real DDS, then the soak driver.

The DDS tests start their publishers as processes of this file (``python test_record_publishers.py
publish ...``), all with the node name ``controller``, the case the issue reported: a second
``controller`` that came and went made the recorder report ten times more losses than were sent.
"""

from __future__ import annotations

import os
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from unicycle_abc_ros.processes import ChildProcess
from unicycle_abc_ros.recording import PublisherStreams

GID_A, GID_B, GID_C = b'A' * 16, b'B' * 16, b'C' * 16


def _feed(counter: PublisherStreams, seqs, t0: float = 0.0, dt: float = 0.01) -> float:
    t = t0
    for seq in seqs:
        counter.observe(seq, t)
        t += dt
    return t


# --- the pure counter ---------------------------------------------------------------------------


def test_a_gap_in_one_publisher_is_counted_exactly_once_the_grace_has_passed():
    c = PublisherStreams(grace_s=0.5)
    c.graph({GID_A: 'controller'}, 0.0)
    t = _feed(c, [1, 2, 3, 7, 8])  # 4, 5, 6 lost
    assert c.lost == 0  # still provisional: it might have been a new publisher
    assert c.graph({GID_A: 'controller'}, t + 0.6) == [(c.live[0], 3)]
    assert c.lost == 3
    (s,) = c.streams
    # 1..8 numbered, 5 received, 3 lost; labelled with the only endpoint.
    assert (s.received, s.lost, s.numbered, s.node, s.gid) == (5, 3, 8, 'controller', GID_A)


def test_a_restarted_publisher_under_the_same_name_is_a_new_stream_not_a_loss():
    c = PublisherStreams()
    c.graph({GID_A: 'controller'}, 0.0)
    t = _feed(c, range(1, 3501))
    c.graph({}, t)  # the old process left the graph ...
    c.graph({GID_B: 'controller'}, t + 0.1)  # ... and its successor appeared
    t = _feed(c, range(1, 301), t + 0.2)
    c.graph({GID_B: 'controller'}, t + 5.0)
    c.close(t + 5.0)
    assert c.lost == 0
    assert [(s.received, s.gid, s.retired) for s in c.streams] == [(3500, GID_A, True), (300, GID_B, False)]


def test_a_restart_the_graph_has_not_seen_yet_is_still_no_loss():
    # The killed publisher stays in the graph (no lease expiry yet), the new one is not in it yet:
    # its numbers start below the old stream's last, so they can only be a new publisher.
    c = PublisherStreams()
    c.graph({GID_A: 'controller'}, 0.0)
    t = _feed(c, range(1, 101))
    t = _feed(c, range(1, 201), t)  # climbs past the old stream's last number 100
    c.graph({GID_A: 'controller'}, t + 3.0)
    c.close(t + 3.0)
    assert c.lost == 0 and sum(s.received for s in c.streams) == 300


def test_the_issue_scenario_a_second_controller_for_5_s_loses_nothing():
    # Main publisher at 100 Hz from number 3500; a second one with the same node name interleaves
    # numbers 1..500 for 5 s, appearing and leaving in the graph 0.1 s late (the poll period).
    c = PublisherStreams()
    c.graph({GID_A: 'controller'}, 0.0)
    t, main, second = 0.0, 3500, 0
    for k in range(3000):
        t += 0.01
        main += 1
        c.observe(main, t)
        if 1000 <= k < 1500:
            second += 1
            c.observe(second, t + 0.001)
        if k % 10 == 0:
            both = {GID_A: 'controller', GID_B: 'controller'}
            c.graph(both if 1010 <= k < 1510 else {GID_A: 'controller'}, t)
    c.close(t)
    assert c.lost == 0
    assert sorted(s.received for s in c.streams) == [500, 3000]


def test_two_publishers_started_together_swap_streams_at_most_and_lose_nothing():
    c = PublisherStreams()
    c.graph({GID_A: 'a', GID_B: 'b'}, 0.0)
    t = 0.0
    for k in range(1, 1001):  # A1 B1 A2 B2 ...: every number arrives twice
        t = _feed(c, [k, k], t)
        if k % 10 == 0:
            c.graph({GID_A: 'a', GID_B: 'b'}, t)
    c.close(t)
    assert c.lost == 0 and sum(s.received for s in c.streams) == 2000


def test_random_publishers_coming_and_going_never_report_a_loss():
    # Any number of publishers, any interleaving, any start number, the graph polled every 0.1 s
    # (so it shows a publisher up to 0.1 s after its first message): with nothing lost, nothing may
    # be counted. Each publisher lives through one poll at least: one the graph never showed is
    # outside the guarantee (see PublisherStreams).
    rng = np.random.default_rng(7)
    for _ in range(300):
        c = PublisherStreams()
        pubs: dict[bytes, int] = {}
        polled: set[bytes] = set()
        t = 0.0
        for step in range(3000):
            t += 0.002
            if rng.random() < 0.004 or not pubs:
                pubs[bytes(rng.integers(0, 256, 16, dtype=np.uint8))] = int(rng.integers(0, 5000))
            if len(pubs) > 1 and rng.random() < 0.003:
                gid = list(pubs)[int(rng.integers(len(pubs)))]
                if gid in polled:
                    del pubs[gid]
            gid = list(pubs)[int(rng.integers(len(pubs)))]
            pubs[gid] += 1
            c.observe(pubs[gid], t)
            if step % 50 == 0:
                c.graph(dict.fromkeys(pubs, 'controller'), t)
                polled = set(pubs)
        c.graph(dict.fromkeys(pubs, 'controller'), t)  # as the recorder does before it closes
        c.close(t)
        assert c.lost == 0


def test_random_losses_of_a_steady_set_of_publishers_are_counted_exactly():
    # Three publishers (numbers far apart), each fed about every 15 ms, dropping runs of 1-50
    # messages at random; the graph never changes: every lost message is counted, on its stream.
    rng = np.random.default_rng(11)
    for _ in range(50):
        c = PublisherStreams()
        gids = {bytes([k]) * 16: k * 10_000 + int(rng.integers(0, 5000)) for k in range(3)}
        c.graph(dict.fromkeys(gids, 'controller'), 0.0)
        lost = dict.fromkeys(gids, 0)
        seen: set[bytes] = set()
        t = 0.0
        for step in range(3000):
            t += 0.005
            gid = list(gids)[int(rng.integers(3))]
            # Not before every publisher has sent once: a loss while one of the graph is still silent
            # may be that one's first message, and is not counted (see the next test but one).
            if rng.random() < 0.01 and len(seen) == 3:
                n = int(rng.integers(1, 51))
                gids[gid] += n
                lost[gid] += n
            gids[gid] += 1
            c.observe(gids[gid], t)
            seen.add(gid)
            if step % 20 == 0:
                c.graph(dict.fromkeys(gids, 'controller'), t)
        c.graph(dict.fromkeys(gids, 'controller'), t + 1.0)
        c.close(t + 1.0)
        # A loss shows only once a later message of its publisher arrives; here one always does.
        assert sorted(s.lost for s in c.streams) == sorted(lost.values())


def test_a_loss_is_charged_to_the_publisher_that_lost_it_and_never_exceeds_what_it_numbered():
    c = PublisherStreams()
    both = {GID_A: 'a', GID_B: 'b'}
    c.graph(both, 0.0)
    t = 0.0
    a, b = 1000, 0
    for k in range(400):
        t += 0.01
        a += 1
        if not 100 <= k < 130:  # A loses 30 messages
            c.observe(a, t)
        b += 1
        if not 200 <= k < 205:  # B loses 5
            c.observe(b, t + 0.001)
        if k % 10 == 0:
            c.graph(both, t)
    c.graph(both, t + 1.0)
    c.close(t + 1.0)
    by_first = {s.first: s for s in c.streams}
    assert (by_first[1001].lost, by_first[1].lost) == (30, 5)
    assert all(s.lost <= s.numbered - s.received for s in c.streams)


def test_a_new_publisher_whose_numbers_start_above_a_live_stream_is_not_a_gap():
    # Discovered late, its first number (5000) lies above the running publisher's: provisional, and
    # the running stream keeps being fed, so it cannot be that publisher after a loss.
    c = PublisherStreams()
    c.graph({GID_A: 'a'}, 0.0)
    t = _feed(c, range(1, 51))
    c.graph({GID_A: 'a', GID_B: 'b'}, t)
    for k in range(100):
        c.observe(51 + k, t)
        c.observe(5000 + k, t + 0.001)
        t += 0.01
    c.graph({GID_A: 'a', GID_B: 'b'}, t + 1.0)
    c.close(t + 1.0)
    assert c.lost == 0
    assert {(s.node, s.received) for s in c.streams} == {('a', 150), ('b', 100)}


def test_a_gap_just_after_a_new_publisher_appeared_is_counted_once_that_one_has_sent():
    # B is in the graph but has not sent when A loses 101..110; B's first message comes within the
    # grace: both publishers then hold a stream, so A's next one can only be A's.
    c = PublisherStreams(grace_s=0.5)
    c.graph({GID_A: 'a'}, 0.0)
    t = _feed(c, range(1, 101))
    c.graph({GID_A: 'a', GID_B: 'b'}, t)
    c.observe(111, t + 0.01)
    for k in range(40):
        c.observe(112 + k, t + 0.02 + 0.01 * k)
        c.observe(1 + k, t + 0.025 + 0.01 * k)
    c.graph({GID_A: 'a', GID_B: 'b'}, t + 0.6)
    assert c.lost == 10
    assert {(s.gid, s.lost) for s in c.streams} == {(GID_A, 10), (GID_B, 0)}


def test_a_gap_while_the_publishers_change_is_not_counted_an_undercount_never_a_false_loss():
    c = PublisherStreams()
    c.graph({GID_A: 'a'}, 0.0)
    t = _feed(c, range(1, 101))
    c.graph({GID_A: 'a', GID_B: 'b'}, t)  # B appears (and never sends) ...
    c.graph({GID_A: 'a'}, t + 0.1)  # ... and leaves, while A loses 101..110
    t = _feed(c, range(111, 200), t + 0.2)
    c.graph({GID_A: 'a'}, t + 1.0)
    c.close(t + 1.0)
    assert c.lost == 0


def test_a_publisher_the_graph_never_showed_then_a_new_one_above_it_is_no_loss():
    # X lives less than a poll period (never in the graph) and falls silent; N appears and its first
    # number lies above X's last. X's stream may be matched to N's endpoint, but it is not fed after
    # N appeared, so N's first message is not taken for X's next one.
    c = PublisherStreams()
    c.graph({GID_A: 'a'}, 0.0)
    t = _feed(c, range(1, 11))
    for k in range(5):  # X interleaved with A, 857..861
        c.observe(857 + k, t)
        c.observe(11 + k, t + 0.001)
        t += 0.01
    c.graph({GID_A: 'a'}, t)
    c.observe(16, t + 0.01)
    c.observe(1231, t + 0.02)  # N's first, before the graph shows N
    c.graph({GID_A: 'a', GID_C: 'n'}, t + 0.05)
    for k in range(60):
        c.observe(17 + k, t + 0.06 + 0.01 * k)
        c.observe(1232 + k, t + 0.065 + 0.01 * k)
        if k % 10 == 0:
            c.graph({GID_A: 'a', GID_C: 'n'}, t + 0.06 + 0.01 * k)
    c.graph({GID_A: 'a', GID_C: 'n'}, t + 2.0)
    c.close(t + 2.0)
    assert c.lost == 0


def test_a_gap_whose_publishers_left_before_the_graph_was_polled_again_is_still_counted():
    # CI, stop 22: B lost 2 during A's burst; the recorder polled the graph next only after both had
    # stopped, in the same tick as B's last message. B was still there when that message came.
    c = PublisherStreams()
    c.graph({GID_A: 'a', GID_B: 'b'}, 0.0)
    t = 0.0
    for k in range(20):
        c.observe(1000 + k, t)
        c.observe(1 + k, t + 0.005)
        t += 0.02
    c.graph({GID_A: 'a', GID_B: 'b'}, t)
    for k in range(30):  # B's 21 and 22 lost; no poll in between
        c.observe(1020 + k, t)
        c.observe(23 + k, t + 0.005)
        t += 0.02
    c.graph({}, t)
    c.close(t)
    assert [(s.gid, s.received, s.lost) for s in c.streams] == [(GID_A, 50, 0), (GID_B, 50, 2)]


def test_a_stream_retired_too_early_is_revived_without_a_loss():
    # A slow publisher (every 3 s) and one that leaves: the slow one looks stale and is retired,
    # but its next number still continues it.
    c = PublisherStreams(stale_s=2.0)
    c.graph({GID_A: 'slow', GID_B: 'fast'}, 0.0)
    c.observe(10, 0.0)
    t = _feed(c, range(1000, 1100), 0.01)
    c.graph({GID_A: 'slow'}, t + 2.5)  # fast left; both streams are stale now
    c.observe(11, t + 3.0)
    c.graph({GID_A: 'slow'}, t + 4.0)
    c.close(t + 4.0)
    assert c.lost == 0
    assert [s.received for s in c.live] == [2]


def test_messages_without_a_sequence_number_are_counted_apart():
    c = PublisherStreams()
    c.observe(None, 0.0)
    c.observe(0, 0.0)
    assert (c.unnumbered, c.streams, c.lost) == (2, [], 0)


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


# --- the soak driver, for a few seconds -------------------------------------------------------------


@pytest.mark.ros
def test_soak_driver_runs_the_loop_checks_the_bag_and_writes_its_section(tmp_path):
    from unicycle_abc_ros.bench import soak

    out = tmp_path / 'RELIABILITY.md'
    out.write_text('# R\n\n<!-- reliability-table:begin -->\nkept\n<!-- reliability-table:end -->\n')
    # A few seconds, so that it cannot rot; the intrusion's accounting is proven above.
    code = soak.main(['--minutes', '0.06', '--intrude-at-s', '0.5', '--intrude-for-s', '1.5', '--sample-s', '1',
                      '--out', str(out), '--work', str(tmp_path / 'work')])  # fmt: skip
    text = out.read_text()
    assert code == 0, text
    assert 'kept' in text and text.count(soak.BEGIN) == 1 and text.count(soak.END) == 1
    section = text.split(soak.BEGIN)[1].split(soak.END)[0]
    assert 'lost 0' in section and 'intrusion' in section and 'RSS' in section


def test_render_reliability_leaves_the_soak_section_alone():
    import importlib.util

    tool = Path(__file__).resolve().parents[2] / 'tools/render_reliability.py'
    spec = importlib.util.spec_from_file_location('render_reliability', tool)
    render = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(render)
    from unicycle_abc_ros.bench.soak import BEGIN, END

    soak = f'{BEGIN}\nsoak figures\n{END}\n'
    doc = f'# R\n{render.BEGIN}\nold\n{render.END}\n\n## Soak\n{soak}'
    assert render.render({}, doc).endswith(f'{render.END}\n\n## Soak\n{soak}')


def test_write_section_replaces_only_its_own_text(tmp_path):
    from unicycle_abc_ros.bench.soak import BEGIN, END, write_section

    doc = tmp_path / 'R.md'
    doc.write_text('# R\n\n<!-- reliability-table:begin -->\nt\n<!-- reliability-table:end -->\n')
    write_section(doc, ['first'])
    write_section(doc, ['second'])
    text = doc.read_text()
    assert text.count(BEGIN) == 1 and 'first' not in text and f'{BEGIN}\nsecond\n{END}' in text
    assert '<!-- reliability-table:begin -->\nt\n<!-- reliability-table:end -->' in text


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
