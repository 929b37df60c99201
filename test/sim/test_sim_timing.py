"""The simulator runs the node's timing model: injected link delays, their compensation, and replay of it.

Why the expected values: without compensation a delay ``d`` of the odometry makes the controller
see the robot ``v_r d`` behind where it is, and it drives the true error to about ``-v_r d``
(0.5 m/s x 0.2 s = 100 mm); a delayed reference reads as a reference ``v_r d`` behind, the same
size. With compensation the odometry is carried over ``d`` by the very commands that moved the
robot (exact in the simulator's plant), and the reference by the estimates, which converge to
``(v_r, omega_r)``: what is left is the plain loop's own steady-state error (0.57 mm in the paper
scenario, still converging at 20-30 s) plus ``(v_r - v_hat) d``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from unicycle_abc_ros.analysis.replay import replay_bag
from unicycle_abc_ros.core import TrackingController, integrate_unicycle, tracking_error
from unicycle_abc_ros.sim.scenario import ScenarioTiming, load_scenario
from unicycle_abc_ros.sim.simulator import simulate, steady_rms_position, write_bag

V_R = 0.5
PLAIN_MM = 0.57  # simulate --scenario paper, no delay


def _paper(**timing) -> object:
    return dataclasses.replace(load_scenario('paper'), timing=ScenarioTiming(**timing))


def test_without_delays_simulate_is_the_plain_loop_bit_for_bit():
    # The loop as it was before the timing model: error of the current poses, ZOH, exact arc.
    sc = load_scenario('paper')
    got = simulate(sc)
    ctl = TrackingController(sc.controller)
    pose, ref = sc.robot_start(), sc.make_reference()
    dt = 1.0 / sc.rate_hz
    for k in range(len(got.data)):
        err = tracking_error(pose, ref.sample(k * dt).pose)
        assert (got['x_e'][k], got['y_e'][k], got['theta_e'][k]) == tuple(err)
        assert (got['x'][k], got['y'][k], got['theta'][k]) == tuple(pose)
        pose = integrate_unicycle(pose, ctl.step(err, dt).command, dt)
    assert not got['odom_prediction'].any() and not got['reference_prediction'].any()


@pytest.mark.parametrize('delay_s', [0.05, 0.1, 0.2])
def test_odometry_delay_is_compensated_by_the_commands_sent(delay_s):
    on = steady_rms_position(simulate(_paper(odom_delay_s=delay_s)))
    off = steady_rms_position(simulate(_paper(odom_delay_s=delay_s, latency_compensation=False)))
    assert on < 2e-3  # the target for 0.2 s (98 mm before)
    assert on < PLAIN_MM * 1e-3 * 1.2
    assert off == pytest.approx(V_R * delay_s, rel=0.05)


@pytest.mark.parametrize('delay_s', [0.05, 0.1])
def test_reference_delay_is_compensated_by_the_estimates(delay_s):
    on = steady_rms_position(simulate(_paper(reference_delay_s=delay_s)))
    off = steady_rms_position(simulate(_paper(reference_delay_s=delay_s, latency_compensation=False)))
    assert on < 2e-3
    assert off == pytest.approx(V_R * delay_s, rel=0.05)


def test_the_error_the_law_used_is_the_true_error_once_the_estimates_converge():
    r = simulate(_paper(odom_delay_s=0.2, reference_delay_s=0.1))
    late = r['t'] >= 20.0
    gap = np.column_stack([r['x_e'], r['y_e']])[late] - r.true_error()[late][:, :2]
    # The odometry is carried exactly; the reference 0.1 s along the arc at (v_hat, omega_hat)
    # instead of (v_r, omega_r): the two ends differ by about 0.1 s x |v_hat - v_r| (plus the turn
    # error's share, 0.1 s x |omega_hat - omega_r| x v_r x 0.1 s / 2).
    bound = 0.1 * (np.abs(r['v_hat'][late] - V_R) + 0.5 * V_R * 0.1 * np.abs(r['omega_hat'][late] - 0.6))
    assert np.all(np.hypot(gap[:, 0], gap[:, 1]) <= 1.01 * bound + 1e-9)
    assert np.max(np.abs(gap)) < 3e-4  # |v_hat - v_r| < 3e-3 from 20 s on
    assert np.all(r['odom_age'][late] == pytest.approx(0.2)) and np.all(r['reference_age'][late] == pytest.approx(0.1))


def test_a_delay_beyond_max_prediction_s_brakes_and_freezes_the_estimates():
    r = simulate(_paper(odom_delay_s=0.2, max_prediction_s=0.15))
    assert not r['inputs_fresh'].any()
    assert not r['v'].any() and not r['omega'].any()
    assert not r['v_hat'].any() and not r['omega_hat'].any()


def test_replay_recomputes_the_prediction_of_a_delayed_run_exactly(tmp_path):
    result = simulate(_paper(odom_delay_s=0.2, reference_delay_s=0.1))
    write_bag(result, tmp_path / 'delayed')
    r = replay_bag(tmp_path / 'delayed')
    assert r.ok(1e-12), r.lines(1e-12)
    assert r.latency_compensation and r.braking_steps == 20  # the first 0.2 s: no odometry yet
    assert r.max_dt_deviation == 0.0


def test_replay_without_the_prediction_does_not_reproduce_a_compensated_run(tmp_path):
    # The same commands, but the bag claims compensation was off: replay must see the difference.
    result = simulate(_paper(odom_delay_s=0.2, reference_delay_s=0.1))
    claimed_off = dataclasses.replace(result.scenario, timing=ScenarioTiming(latency_compensation=False))
    write_bag(dataclasses.replace(result, scenario=claimed_off), tmp_path / 'mislabelled')
    r = replay_bag(tmp_path / 'mislabelled')
    assert not r.ok(1e-6) and r.max_deviation > 1e-3
