"""Loss accounting per publisher, the pure stream counter (recording.PublisherStreams): gaps, restarts and
publishers that come and go, without DDS. test_record_publishers.py runs the recorder over real DDS.
"""

from __future__ import annotations

import numpy as np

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
