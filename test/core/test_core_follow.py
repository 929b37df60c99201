"""The follow geometry (core.follow): the leader's own path a time gap behind, the stand-off, a lost target.

The leader here is a sequence of twists integrated exactly (Eq. 2), sampled at 30 Hz; the follower's
reference is asked at 100 Hz, as the control loop asks it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_abc_ros.core.follow import FollowConfig, LeaderFollower
from unicycle_abc_ros.core.kinematics import integrate_unicycle
from unicycle_abc_ros.core.types import Pose2D, Twist2D

RATE_HZ = 30.0
STEP_S = 0.01


def _leader(phases: list[tuple[float, float, float]], dt: float = 1e-3):
    """Sampler of the leader driven by ``phases`` of (duration [s], v, omega): t -> (pose, twist)."""
    times, poses, twists = [0.0], [Pose2D(0.0, 0.0, 0.0)], []
    for duration, v, w in phases:
        for _ in range(round(duration / dt)):
            poses.append(integrate_unicycle(poses[-1], Twist2D(v, w), dt))
            twists.append(Twist2D(v, w))
            times.append(times[-1] + dt)
    twists.append(twists[-1])

    def at(t: float) -> tuple[Pose2D, Twist2D]:
        k = min(int(t / dt), len(twists) - 1)
        return integrate_unicycle(poses[k], twists[k], t - k * dt), twists[k]

    return at, times[-1]


def _run(phases, config: FollowConfig, *, until: float | None = None, silent=(), told=False):
    """The follower's references at every step, with the leader seen at 30 Hz (not during ``silent``)."""
    at, end = _leader(phases)
    follower = LeaderFollower(config, told_twist=told)
    rows, next_sample = [], 0
    for k in range(round((until or end) / STEP_S) + 1):
        t = k * STEP_S
        while next_sample / RATE_HZ <= t + 1e-12:
            ts = next_sample / RATE_HZ
            next_sample += 1
            if not any(a <= ts < b for a, b in silent):
                pose, twist = at(ts)
                follower.observe(pose, twist, round(ts * 1e9))
        if any(a + 0.5 <= t < b for a, b in silent):
            continue  # the loop brakes after input_timeout_s: no step asks for a reference
        ref = follower.reference(round(t * 1e9), STEP_S)
        if ref is not None:  # None until the leader is standoff_m from its start
            rows.append((t, ref, at(t)[0]))
    return rows, at


def test_reference_is_the_leaders_pose_a_time_gap_ago_on_a_line_and_an_arc():
    cfg = FollowConfig(enabled=True, time_gap_s=1.5, standoff_m=0.0)
    rows, at = _run([(10.0, 0.5, 0.0), (10.0, 0.5, 0.6)], cfg)
    for t, ref, _ in rows:
        if t < 2.0 or abs(t - 1.5 - 10.0) < 0.5 * cfg.window_s + 0.05:  # the start; the fit straddling the kink
            continue
        pose, twist = at(t - 1.5)
        assert ref.follow_time_ns == round((t - 1.5) * 1e9)
        assert math.hypot(ref.pose.x - pose.x, ref.pose.y - pose.y) < 1e-4  # the cubic on an arc of 0.83 m radius
        assert abs(math.remainder(ref.pose.theta - pose.theta, math.tau)) < 1e-9 + 1e-5
        assert ref.twist.v == pytest.approx(twist.v, abs=2e-3)
        assert ref.twist.omega == pytest.approx(twist.omega, abs=1e-6)


def test_a_stopped_leader_is_followed_to_the_standoff_and_waited_for_there():
    cfg = FollowConfig(enabled=True, time_gap_s=1.5, standoff_m=0.3, slow_down_m=0.2)
    rows, at = _run([(6.0, 0.5, 0.2), (8.0, 0.0, 0.0)], cfg)
    leader_end = at(14.0)[0]
    last = rows[-1][1]
    gap = math.hypot(last.pose.x - leader_end.x, last.pose.y - leader_end.y)
    assert 0.3 <= gap < 0.3 + 1e-3  # it slows down linearly over slow_down_m and comes to rest at the stand-off
    assert abs(last.twist.v) < 1e-4 and last.rate < 1e-3
    times = [r.follow_time_ns for _, r, _ in rows]
    assert all(b >= a for a, b in zip(times, times[1:]))  # the follow time never goes back
    for t, ref, leader in rows:  # never closer than the stand-off once the leader is ahead by it
        if t > 1.0:
            assert math.hypot(ref.pose.x - leader.x, ref.pose.y - leader.y) >= 0.3 - 1e-9
    # Slowing down, not stopping dead: the reference speed falls through the slow-down distance.
    speeds = [ref.twist.v for t, ref, _ in rows if 6.0 <= t]
    assert max(abs(b - a) for a, b in zip(speeds, speeds[1:])) < 0.5 * 1.2 * STEP_S / 0.2 * 0.5 + 1e-3


def test_a_turn_on_the_spot_is_turned_on_the_spot_at_that_point_of_the_path():
    turn = (math.pi / 2) / 2.0
    cfg = FollowConfig(enabled=True, time_gap_s=1.5, standoff_m=0.0)
    rows, at = _run([(4.0, 0.5, 0.0), (2.0, 0.0, turn), (4.0, 0.5, 0.0)], cfg)
    half = 0.5 * cfg.window_s + 0.05  # where the fit window lies inside the 2 s turn
    during = [ref for t, ref, _ in rows if 4.0 + half < t - 1.5 < 6.0 - half]
    assert during and all(abs(r.twist.v) < 1e-6 for r in during)
    assert all(r.twist.omega == pytest.approx(turn, abs=1e-6) for r in during)
    assert all(math.hypot(r.pose.x - 2.0, r.pose.y) < 1e-6 for r in during)  # on the spot: x = 4 s * 0.5 m/s


def test_a_turn_on_the_spot_behind_the_standoff_waits_then_turns_where_the_leader_did():
    turn = (math.pi / 2) / 2.0
    cfg = FollowConfig(enabled=True, time_gap_s=1.5, standoff_m=0.3)
    rows, _ = _run([(4.0, 0.5, 0.0), (4.0, 0.0, turn), (8.0, 0.5, 0.0)], cfg)  # turns by pi
    held = [ref for t, ref, _ in rows if 6.5 < t < 8.0]  # the leader turns in place: the follower waits
    assert held and all(abs(r.twist.v) < 5e-3 and r.twist.omega == 0.0 for r in held)
    assert all(0.3 <= math.hypot(r.pose.x - 2.0, r.pose.y) < 0.31 for r in held)
    # Where the fit window (0.4 s) lies inside the turn, the reference turns on the spot at x = 2 m.
    turned = [ref for _, ref, _ in rows if abs(ref.twist.omega) > 0.1 and abs(ref.twist.v) < 1e-3]
    assert turned and all(abs(r.pose.x - 2.0) < 1e-3 and abs(r.pose.y) < 1e-6 for r in turned)
    assert max(r.twist.omega for r in turned) == pytest.approx(1.2 * turn, abs=1e-6)  # at the catch-up rate
    assert all(abs(r.pose.theta) == pytest.approx(math.pi, abs=1e-3) for _, r, _ in rows[-10:])


def test_a_leader_that_reverses_is_reversed_with_and_one_that_backs_into_the_follower_is_waited_for():
    # The reversing leader stays 1 m away; a 0.4 s window fits inside its 0.5 s reverse.
    far = FollowConfig(enabled=True, time_gap_s=3.0, standoff_m=0.3, window_s=0.4)
    rows, _ = _run([(3.0, 0.5, 0.0), (0.5, -0.3, 0.0), (4.0, 0.5, 0.0)], far)
    # Where the fit window (0.4 s) lies inside the 0.5 s reverse (s in (3.2, 3.3)), the follower reverses too.
    backing = [ref.twist.v for t, ref, _ in rows if 3.2 < t - 3.0 < 3.3]
    assert backing and all(v == pytest.approx(-0.3, abs=1e-6) for v in backing)
    cfg = FollowConfig(enabled=True, time_gap_s=1.5, standoff_m=0.3)
    rows, at = _run([(3.0, 0.5, 0.0), (1.2, -0.3, 0.0), (3.0, 0.0, 0.0)], cfg)  # backs up toward the follower
    times = [r.follow_time_ns for _, r, _ in rows]
    assert all(b >= a for a, b in zip(times, times[1:]))  # it never backs away: the follow time only waits
    assert all(r.twist.v >= 0.0 for t, r, _ in rows if t > 3.0)
    end = rows[-1]
    assert abs(end[1].twist.v) < 1e-3  # at rest; the leader, which backed into it, is closer than the stand-off
    assert math.hypot(end[1].pose.x - end[2].x, end[1].pose.y - end[2].y) < 0.3


def test_a_lost_target_holds_the_follow_time_and_the_resume_neither_jumps_nor_loses_the_gap():
    cfg = FollowConfig(enabled=True, time_gap_s=1.5, standoff_m=0.3, catch_up=0.2)
    rows, at = _run([(30.0, 0.5, 0.3)], cfg, silent=[(10.0, 12.0)])
    before = [r for t, r, _ in rows if t < 10.5][-1]
    after = [(t, r) for t, r, _ in rows if t >= 12.0]
    t_back, first = after[0]
    assert first.follow_time_ns >= before.follow_time_ns
    step = math.hypot(first.pose.x - before.pose.x, first.pose.y - before.pose.y)
    assert step <= 0.5 * 1.2 * 2 * STEP_S + 1e-4  # no jump: at most the catch-up's advance over one capped interval
    gaps = [t - r.follow_time_ns * 1e-9 for t, r in after]
    assert gaps[0] > 1.5 + 1.0  # held through the loss
    assert all(b <= a + 1e-9 for a, b in zip(gaps, gaps[1:]))  # it only gains
    recovered = next(t for t, g in zip([t for t, _ in after], gaps) if g <= 1.5 + 1e-9)
    assert recovered - t_back == pytest.approx((gaps[0] - 1.5) / 0.2, abs=0.05)
    # Across the silent samples the reference is the straight interpolation: bounded, never NaN.
    assert all(np.isfinite(r.pose).all() for _, r in after)


def test_the_baseline_told_the_twist_gets_the_leaders_own_twist_at_the_follow_time():
    cfg = FollowConfig(enabled=True, time_gap_s=1.0, standoff_m=0.0)
    rows, at = _run([(3.0, 0.4, 0.0), (3.0, 0.4, 0.5)], cfg, told=True)
    for t, ref, _ in rows:
        if t > 1.5 and abs(t - 1.0 - 3.0) > 1.0 / RATE_HZ:  # the samples' twist, interpolated between them
            assert tuple(ref.twist) == pytest.approx(tuple(at(t - 1.0)[1]), abs=1e-9)


@pytest.mark.parametrize(
    ('field', 'value'), [('time_gap_s', 0.0), ('standoff_m', -0.1), ('window_s', 0.0), ('catch_up', 2.0)]
)
def test_follow_parameters_outside_their_ranges_are_refused_by_name(field, value):
    with pytest.raises(Exception, match=field):
        FollowConfig(**{field: value})
