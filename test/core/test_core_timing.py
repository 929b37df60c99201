"""The timing model (core.timing): one instant per step, inputs carried there from their stamps.

Expected values are exact unicycle motion: a twist held over an interval moves the robot along
one circular arc (``integrate_unicycle``, itself checked against a fine RK4 integration of
Eq. 1 below), so carrying a pose over several held commands is the composition of their arcs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_abc_ros.core import CircleReference, Pose2D, Twist2D, integrate_unicycle
from unicycle_abc_ros.core.timing import CommandHistory, InputSample, InputTiming, TimingConfig, predict, step_dt
from unicycle_abc_ros.errors import ConfigError

MS = 1_000_000  # [ns]
T0 = 10_000 * MS


def _rk4(pose: Pose2D, twist: Twist2D, dt: float, n: int = 2000) -> Pose2D:
    # Eq. 1 integrated numerically: an independent check of the closed-form arcs.
    def f(s):
        return np.array([twist.v * math.cos(s[2]), twist.v * math.sin(s[2]), twist.omega])

    s = np.array(pose, dtype=float)
    h = dt / n
    for _ in range(n):
        k1 = f(s)
        k2 = f(s + 0.5 * h * k1)
        k3 = f(s + 0.5 * h * k2)
        k4 = f(s + h * k3)
        s = s + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return Pose2D(*s)


def _history(*commands: tuple[int, Twist2D]) -> CommandHistory:
    h = CommandHistory()
    for t, u in commands:
        h.add(t, u)
    return h


def test_prediction_is_the_identity_when_both_ages_are_zero():
    odom = InputSample(Pose2D(1.0, 2.0, 0.3), Twist2D(0.5, 0.6), T0)
    ref = InputSample(Pose2D(1.2, 2.1, 0.4), Twist2D(0.5, 0.6), T0)
    p = predict(T0, odom, ref, _history((T0 - 5 * MS, Twist2D(0.4, 0.2))), Twist2D(0.1, 0.1), True)
    assert p.robot is odom.pose and p.reference is ref.pose  # the same objects: bit for bit
    assert (p.odom_age_s, p.reference_age_s, p.odom_shift_m, p.reference_shift_m) == (0.0, 0.0, 0.0, 0.0)


def test_odometry_is_carried_by_the_commands_sent_as_exact_unicycle_motion():
    # Odom stamped T0; commands u_a (sent before T0, in effect at T0), u_b at T0 + 4 ms, u_c at
    # T0 + 15 ms; the step is at T0 + 25 ms. Exact: arc(u_a, 4 ms), arc(u_b, 11 ms), arc(u_c, 10 ms).
    ua, ub, uc = Twist2D(0.5, 0.6), Twist2D(0.8, -1.0), Twist2D(0.2, 2.0)
    h = _history((T0 - 3 * MS, ua), (T0 + 4 * MS, ub), (T0 + 15 * MS, uc))
    start = Pose2D(0.3, -0.2, 2.9)
    got = h.advance(start, T0, T0 + 25 * MS, fallback=Twist2D(9.0, 9.0))
    want = _rk4(_rk4(_rk4(start, ua, 0.004), ub, 0.011), uc, 0.010)
    assert got.x == pytest.approx(want.x, abs=1e-12)
    assert got.y == pytest.approx(want.y, abs=1e-12)
    assert got.theta == pytest.approx(want.theta, abs=1e-12)


def test_odometry_older_than_every_known_command_uses_its_own_twist_until_the_first():
    # The controller has just started: before its first command the robot moved as odom says.
    own, u = Twist2D(0.3, 0.1), Twist2D(0.6, 0.0)
    h = _history((T0 + 10 * MS, u))
    start = Pose2D(0.0, 0.0, 0.0)
    got = h.advance(start, T0, T0 + 30 * MS, fallback=own)
    want = integrate_unicycle(integrate_unicycle(start, own, 0.010), u, 0.020)
    assert got == pytest.approx(want, abs=1e-15)


def test_a_pose_newer_than_the_step_is_carried_back_along_its_own_twist():
    own = Twist2D(0.5, 0.6)
    start = Pose2D(1.0, 1.0, 0.5)
    back = _history((T0 - 50 * MS, Twist2D(2.0, 2.0))).advance(start, T0, T0 - 8 * MS, fallback=own)
    # Driving forward again for 8 ms with the same twist returns to the start.
    assert integrate_unicycle(back, own, 0.008) == pytest.approx(start, abs=1e-15)


def test_the_reference_is_carried_with_the_estimates_and_never_with_its_own_twist():
    circle = CircleReference(v_r=0.5, omega_r=0.6)
    sample = circle.sample(3.0)
    ref = InputSample(sample.pose, Twist2D(99.0, 99.0), T0)  # a twist that must not be read
    odom = InputSample(Pose2D(0.0, 0.0, 0.0), Twist2D(0.0, 0.0), T0 + 100 * MS)
    t = T0 + 100 * MS
    # Estimates at the truth: the carried pose is the reference 0.1 s later, exactly.
    exact = predict(t, odom, ref, CommandHistory(), Twist2D(0.5, 0.6), True).reference
    assert exact == pytest.approx(circle.sample(3.1).pose, abs=1e-12)
    # Estimates off by (0.1 m/s, 0.1 rad/s): the arc at the estimates, not the truth.
    off = predict(t, odom, ref, CommandHistory(), Twist2D(0.4, 0.5), True)
    assert off.reference == pytest.approx(integrate_unicycle(sample.pose, Twist2D(0.4, 0.5), 0.1), abs=1e-15)
    assert off.reference_shift_m == pytest.approx(0.04, abs=1e-3)  # about 0.4 m/s x 0.1 s
    assert off.reference_age_s == pytest.approx(0.1)


def test_without_compensation_the_inputs_are_used_as_they_are_and_only_the_ages_reported():
    odom = InputSample(Pose2D(0.0, 0.0, 0.0), Twist2D(0.5, 0.0), T0)
    ref = InputSample(Pose2D(1.0, 0.0, 0.0), Twist2D(0.5, 0.0), T0 + 5 * MS)
    p = predict(T0 + 20 * MS, odom, ref, _history((T0, Twist2D(0.5, 0.0))), Twist2D(0.5, 0.0), False)
    assert p.robot is odom.pose and p.reference is ref.pose
    assert (p.odom_age_s, p.reference_age_s) == pytest.approx((0.020, 0.015))
    assert (p.odom_shift_m, p.reference_shift_m) == (0.0, 0.0)


def _fed(config: TimingConfig, odom_ns: int, ref_ns: int, now_ns: int) -> InputTiming:
    tm = InputTiming(config)
    assert tm.accept('odom', InputSample(Pose2D(0, 0, 0), Twist2D(0.5, 0.0), odom_ns), now_ns) is None
    assert tm.accept('reference', InputSample(Pose2D(0, 0, 0), Twist2D(0.5, 0.0), ref_ns), now_ns) is None
    return tm


def test_an_input_stamped_longer_ago_than_max_prediction_s_is_stale_and_named():
    cfg = TimingConfig(max_prediction_s=0.2)
    now = T0 + 300 * MS
    tm = _fed(cfg, T0, now, now)  # odom stamped 0.3 s ago, received now
    (reason,) = tm.stale_reasons(now)
    assert reason.startswith('odom is delayed') and 'max_prediction_s' in reason
    assert _fed(cfg, T0 + 150 * MS, now, now).stale_reasons(now) == []


def test_without_compensation_only_input_timeout_s_limits_the_age():
    cfg = TimingConfig(max_prediction_s=0.2, latency_compensation=False)
    now = T0 + 300 * MS
    assert _fed(cfg, T0, now, now).stale_reasons(now) == []
    assert 'input_timeout_s' in _fed(cfg, T0, now, T0 + 600 * MS).stale_reasons(T0 + 600 * MS)[0]


def test_max_prediction_is_capped_at_input_timeout():
    assert TimingConfig(max_prediction_s=5.0, input_timeout_s=0.5).max_age_s == 0.5
    assert TimingConfig(max_prediction_s=0.1, input_timeout_s=0.5).max_age_s == 0.1


def test_nothing_received_for_input_timeout_s_is_stale_whatever_its_stamp():
    tm = _fed(TimingConfig(), T0, T0, T0)
    assert tm.stale_reasons(T0 + 500 * MS) == []
    assert [r.split(' (')[0] for r in tm.stale_reasons(T0 + 501 * MS)] == ['odom is stale', 'reference is stale']


def test_the_timer_integrates_one_period_and_the_odom_trigger_the_interval_between_stamps():
    timer, odom = TimingConfig(step_s=0.01), TimingConfig(step_s=0.01, trigger='odom', max_prediction_s=0.2)
    assert step_dt(timer, T0, T0 + 33 * MS) == 0.01
    assert step_dt(odom, T0, T0 + 33 * MS) == pytest.approx(0.033)
    assert step_dt(odom, T0, T0 + 450 * MS) == 0.2  # capped at max_prediction_s: lost messages
    assert step_dt(odom, None, T0) == 0.01  # first step after a start or a brake


def test_the_odom_trigger_remembers_the_last_tracking_step_and_forgets_it_on_a_brake():
    tm = _fed(TimingConfig(trigger='odom'), T0, T0, T0)
    tm.sent(T0, Twist2D(0.5, 0.0), tracking=True)
    tm.accept('odom', InputSample(Pose2D(0, 0, 0), Twist2D(0.5, 0.0), T0 + 40 * MS), T0 + 41 * MS)
    assert tm.previous_odom_ns == T0
    assert step_dt(tm.config, tm.previous_odom_ns, tm.last('odom').stamp_ns) == pytest.approx(0.040)
    tm.sent(T0 + 41 * MS, Twist2D(0.0, 0.0), tracking=False)
    assert tm.previous_odom_ns is None
    assert step_dt(tm.config, tm.previous_odom_ns, tm.last('odom').stamp_ns) == 0.01


def test_the_odom_trigger_steps_at_the_later_of_the_clock_and_the_odometry_stamp():
    tm = _fed(TimingConfig(trigger='odom'), T0 + 10 * MS, T0, T0)
    assert tm.step_time(T0) == T0 + 10 * MS  # lockstep: odom of t_k before the clock reads t_k
    assert tm.step_time(T0 + 13 * MS) == T0 + 13 * MS  # transport delay: now
    assert _fed(TimingConfig(), T0 + 10 * MS, T0, T0).step_time(T0) == T0  # timer: the clock


def test_out_of_order_duplicate_and_future_stamps_are_rejected():
    tm = _fed(TimingConfig(), T0, T0, T0)
    sample = InputSample(Pose2D(0, 0, 0), Twist2D(0, 0), T0)
    assert tm.accept('odom', sample, T0)[0] == 'out-of-order or duplicate stamp'
    assert tm.accept('odom', sample._replace(stamp_ns=T0 - MS), T0)[0] == 'out-of-order or duplicate stamp'
    assert tm.accept('odom', sample._replace(stamp_ns=T0 + 501 * MS), T0)[0] == 'stamp in the future'
    assert tm.accept('odom', sample._replace(stamp_ns=T0 + 500 * MS), T0) is None


def test_a_message_arriving_before_its_clock_tick_ages_from_its_stamp_by_at_most_one_step():
    # Lockstep: odom stamped t_k arrives while the clock reads t_(k-1) = t_k - 10 ms.
    tm = _fed(TimingConfig(step_s=0.01), T0 + 10 * MS, T0 + 10 * MS, T0)
    assert tm.stale_reasons(T0 + 510 * MS) == []
    assert tm.stale_reasons(T0 + 511 * MS) != []
    far = _fed(TimingConfig(step_s=0.01), T0 + 300 * MS, T0 + 300 * MS, T0)  # credit capped at one step
    assert far.stale_reasons(T0 + 511 * MS) != []


def test_a_clock_jumping_back_drops_the_inputs_and_the_command_history():
    tm = _fed(TimingConfig(), T0, T0, T0)
    tm.observe_clock(T0)
    tm.sent(T0, Twist2D(0.5, 0.0), tracking=True)
    assert tm.observe_clock(T0 - 1000 * MS) == pytest.approx(1.0)
    assert tm.last('odom') is None and tm.last('reference') is None and len(tm.commands) == 0
    assert tm.observe_clock(T0 - 990 * MS) == 0.0


def test_pruning_keeps_the_command_in_effect_at_the_oldest_instant_needed():
    h = _history((T0, Twist2D(0.1, 0.0)), (T0 + 10 * MS, Twist2D(0.2, 0.0)), (T0 + 20 * MS, Twist2D(0.3, 0.0)))
    full = h.advance(Pose2D(0, 0, 0), T0 + 15 * MS, T0 + 30 * MS, Twist2D(0, 0))
    h.prune(T0 + 15 * MS)
    assert len(h) == 2 and h.first_ns() == T0 + 10 * MS
    assert h.advance(Pose2D(0, 0, 0), T0 + 15 * MS, T0 + 30 * MS, Twist2D(0, 0)) == full


def test_a_newer_command_at_the_same_time_supersedes_the_old_one():
    h = _history((T0, Twist2D(0.5, 0.0)), (T0, Twist2D(0.0, 0.0)))  # a watchdog zero on a stalled clock
    assert len(h) == 1
    assert h.advance(Pose2D(0, 0, 0), T0, T0 + 10 * MS, Twist2D(1.0, 0.0)) == Pose2D(0.0, 0.0, 0.0)


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [
        ({'step_s': 0.0}, 'step_s'),
        ({'input_timeout_s': math.nan}, 'input_timeout_s'),
        ({'max_prediction_s': -1.0}, 'max_prediction_s'),
        ({'trigger': 'clock'}, 'trigger must be one of timer, odom'),
    ],
)
def test_invalid_timing_settings_are_rejected_with_their_name(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        TimingConfig(**kwargs)
