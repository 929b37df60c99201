"""analyze on synthetic runs whose metrics are worked out by hand."""

from __future__ import annotations

import json
import math

import pytest
from analysis_bags import KNOWN_N, NS, SyntheticBag, write_known_run

from unicycle_abc_ros.analysis.metrics import Decimator, SettlingTracker, SignalMetrics, SignalStats
from unicycle_abc_ros.cli import analyze as cli
from unicycle_abc_ros.core import Pose2D, TrackingError, Twist2D, robot_pose_from_error

H = 0.01  # [s], sample period of the known run


@pytest.fixture(scope='module')
def known(tmp_path_factory):
    """Analyse the known run once; return its metrics dict."""
    base = tmp_path_factory.mktemp('known')
    bag = write_known_run(base / 'known_run')
    out = base / 'out'
    assert cli.main([str(bag), '--out', str(out), '--quiet', '--no-figures']) == 0
    return json.loads((out / 'metrics.json').read_text())['runs'][0]


# The known run (analysis_bags.write_known_run): N = 401 samples at t_k = 0.01 k s, k = 0..400, with
#   x_e = 0.1 m for k <= 100, y_e = -0.05 m for k <= 200, theta_e = 0.2 rad for k <= 50, else 0.
# Trapezoid rule over the 400 intervals: a value held over n intervals contributes n*v*h, and the
# interval where it drops to 0 contributes v*h/2.


def test_heading_error_metrics_match_hand_computation(known):
    th = known['errors']['theta_e_rad']
    # 51 samples of 0.2: rms = 0.2 sqrt(51/401); IAE = 50*0.2*h + 0.1*h = 0.101; ISE = 50*0.04*h + 0.02*h = 0.0202
    assert th['rms'] == pytest.approx(0.2 * math.sqrt(51 / 401), rel=1e-9)
    assert th['max_abs'] == pytest.approx(0.2, rel=1e-9)
    assert th['iae'] == pytest.approx(0.101, rel=1e-9)
    assert th['ise'] == pytest.approx(0.0202, rel=1e-9)


def test_position_error_metrics_match_hand_computation(known):
    e = known['errors']
    # x_e: 101 samples of 0.1 -> rms 0.1 sqrt(101/401), IAE = 100*0.1*h + 0.05*h = 0.1005, ISE = 0.01 + 0.00005
    assert e['x_e_m']['rms'] == pytest.approx(0.1 * math.sqrt(101 / 401), rel=1e-9)
    assert e['x_e_m']['iae'] == pytest.approx(0.1005, rel=1e-9)
    assert e['x_e_m']['ise'] == pytest.approx(0.01005, rel=1e-9)
    # y_e: 201 samples of -0.05 -> IAE = 200*0.05*h + 0.025*h = 0.10025, ISE = 200*0.0025*h + 0.00125*h
    assert e['y_e_m']['max_abs'] == pytest.approx(0.05, rel=1e-9)
    assert e['y_e_m']['iae'] == pytest.approx(0.10025, rel=1e-9)
    assert e['y_e_m']['ise'] == pytest.approx(0.0050125, rel=1e-9)
    # distance p: p1 = sqrt(0.1^2 + 0.05^2) for k <= 100, 0.05 for 101..200, 0 after.
    p1 = math.sqrt(0.0125)
    pos = e['position_m']
    assert pos['max_abs'] == pytest.approx(p1, rel=1e-9)
    assert pos['rms'] == pytest.approx(math.sqrt((101 * 0.0125 + 100 * 0.0025) / 401), rel=1e-9)
    # IAE = h (100 p1 + (p1 + 0.05)/2 + 99*0.05 + 0.05/2) = h (100.5 p1 + 5.0)
    assert pos['iae'] == pytest.approx(H * (100.5 * p1 + 5.0), rel=1e-9)
    # ISE = h (100*0.0125 + (0.0125 + 0.0025)/2 + 99*0.0025 + 0.0025/2) = h * 1.50625
    assert pos['ise'] == pytest.approx(H * 1.50625, rel=1e-9)


def test_settling_time_is_first_sample_after_last_excursion(known):
    s = known['settling']
    # band 0.02: the distance is 0.05 > band up to k = 200, so it settles at t_201 = 2.01 s;
    # |theta_e| = 0.2 > band up to k = 50, so 0.51 s.
    assert s['position_s'] == pytest.approx(2.01, abs=1e-9)
    assert s['heading_s'] == pytest.approx(0.51, abs=1e-9)


def test_control_effort_uses_zero_order_hold_on_log_times(known):
    eff = known['effort']
    # Log times t_k = 0.01 k + 0.001 (k mod 2): held intervals are 11 ms after even k, 9 ms after odd k.
    # u1 = 0.6 for k = 0..100 (51 even, 50 odd: 1.011 s), 0.5 for k = 101..399 (149 even, 150 odd: 2.989 s):
    #   int u1^2 = 0.36*1.011 + 0.25*2.989 = 1.11121.  u2 = 0.6 throughout 4.000 s: int u2^2 = 1.44.
    assert eff['u1_sq_integral'] == pytest.approx(1.11121, rel=1e-9)
    assert eff['u2_sq_integral'] == pytest.approx(1.44, rel=1e-9)
    assert eff['u1_peak'] == pytest.approx(0.6)
    assert eff['u2_peak'] == pytest.approx(0.6)


def test_cmd_vel_jitter_is_std_of_receive_periods(known):
    tm = known['timing']
    # 200 periods of 11 ms and 200 of 9 ms: mean 10 ms, population std 1 ms; none over 1.5 * 10 ms.
    assert tm['cmd_period_mean_ms'] == pytest.approx(10.0, rel=1e-9)
    assert tm['cmd_period_std_ms'] == pytest.approx(1.0, rel=1e-6)
    assert tm['cmd_period_min_ms'] == pytest.approx(9.0, rel=1e-9)
    assert tm['cmd_period_max_ms'] == pytest.approx(11.0, rel=1e-9)
    assert tm['nominal_period_ms'] == pytest.approx(10.0)
    assert tm['late_periods'] == 0
    # Each controller step is stamped 2 ms after the odom stamp it used (and logged 0.5 ms later still).
    assert tm['latency_mean_ms'] == pytest.approx(2.0, abs=1e-6)
    assert tm['latency_max_ms'] == pytest.approx(2.0, abs=1e-6)


def test_wheel_peaks_and_saturated_fraction(known):
    w = known['wheels']
    # left is -20 rad/s once (k = 200), right 12 throughout; 40 of the 396 fresh steps (k = 40..79)
    # have saturation_scale 0.8; 5 of 401 steps (k < 5) had stale input.
    assert w['left_peak'] == 20.0
    assert w['right_peak'] == 12.0
    assert w['saturated_fraction'] == pytest.approx(40 / 396)
    assert w['braking_fraction'] == pytest.approx(5 / 401)


def test_final_estimates_are_compared_with_reference_twist(known):
    est = known['estimates']
    # v_hat ramps to 0.49 (true 0.5: -2 %), omega_hat to 0.606 (true 0.6: +1 %).
    assert est['v_hat_final'] == pytest.approx(0.49)
    assert est['omega_hat_final'] == pytest.approx(0.606)
    assert (est['v_r'], est['omega_r']) == (0.5, 0.6)
    assert est['v_hat_rel_error'] == pytest.approx(-0.02)
    assert est['omega_hat_rel_error'] == pytest.approx(0.01)


def test_disagreement_with_controller_diagnostics_is_reported(known):
    d = known['diagnostics']
    # The recorded x_e is off by 3 mm at k = 300 only; steps k < 5 had stale input and are not checked.
    assert d['checked_steps'] == KNOWN_N - 5
    assert d['unmatched_steps'] == 0
    assert d['same_inputs_max_abs']['x_e_m'] == pytest.approx(0.003, abs=1e-12)
    assert d['same_inputs_max_abs']['y_e_m'] < 1e-12
    assert d['same_inputs_max_abs']['theta_e_rad'] < 1e-12
    assert known['samples']['aligned'] == KNOWN_N
    assert known['law'] == 'adaptive'
    assert known['rate_hz'] == 100.0


def test_reference_is_interpolated_to_odom_stamps(tmp_path):
    # A straight reference along x at 0.5 m/s sampled at t_k = 0.01 k; odom stamped half-way between,
    # at t_k + 5 ms, with a constant error. Linear interpolation is exact on a line, so the recomputed
    # error is the constant, although no reference sample shares an odom stamp.
    bag = SyntheticBag(tmp_path / 'line', topics={'odom', 'reference'})
    e = TrackingError(0.1, 0.05, 0.02)
    for k in range(100):
        t_ns = 10_000_000 * k
        bag.reference(t_ns, t_ns, Pose2D(0.5 * t_ns / NS, 0.0, 0.0), Twist2D(0.5, 0.0))
        if k < 99:
            s_ns = t_ns + 5_000_000
            bag.odom(s_ns, s_ns, robot_pose_from_error(Pose2D(0.5 * s_ns / NS, 0.0, 0.0), e))
    path = bag.close()
    out = tmp_path / 'out'
    assert cli.main([str(path), '--out', str(out), '--quiet', '--no-figures']) == 0
    m = json.loads((out / 'metrics.json').read_text())['runs'][0]
    assert m['samples']['aligned'] == 99
    for key, val in (('x_e_m', 0.1), ('y_e_m', 0.05), ('theta_e_rad', 0.02)):
        assert m['errors'][key]['rms'] == pytest.approx(val, rel=1e-9)
        assert m['errors'][key]['max_abs'] == pytest.approx(val, rel=1e-9)


def test_namespaced_topics_are_found_by_relative_name(tmp_path):
    bag = SyntheticBag(tmp_path / 'ns', prefix='/robot1/', topics={'odom', 'reference'})
    for k in range(10):
        t_ns = 10_000_000 * k
        bag.reference(t_ns, t_ns, Pose2D(0.0, 0.0, 0.0))
        bag.odom(t_ns, t_ns, Pose2D(-0.1, 0.0, 0.0))
    path = bag.close()
    out = tmp_path / 'out'
    assert cli.main([str(path), '--out', str(out), '--quiet', '--no-figures']) == 0
    m = json.loads((out / 'metrics.json').read_text())['runs'][0]
    assert m['errors']['x_e_m']['max_abs'] == pytest.approx(0.1)


def test_signal_stats_are_zero_for_a_zero_signal():
    st = SignalStats()
    for k in range(5):
        st.add(0.1 * k, 0.0)
    assert st.result() == SignalMetrics(rms=0.0, max_abs=0.0, iae=0.0, ise=0.0)


def test_settling_is_none_when_the_run_ends_outside_the_band():
    tr = SettlingTracker(0.1)
    for t, v in ((0.0, 0.0), (1.0, 0.5)):
        tr.add(t, v)
    assert tr.result() is None


def test_decimator_keeps_at_most_max_points_and_the_last_row():
    d = Decimator(2, expected=10_000, max_points=100)
    for k in range(10_000):
        d.add((float(k), 0.0))
    arr = d.array()
    assert len(arr) <= 101
    assert arr[0, 0] == 0.0 and arr[-1, 0] == 9999.0


def test_wall_clock_recording_of_a_simulated_loop_is_timed_on_the_loop_clock(tmp_path):
    # The known run again, recorded by a wall-clock recorder while the loop ran 4x faster than real
    # time in simulated time: log times are epoch nanoseconds advancing at 1/4 the loop's rate.
    # Everything physical must come out as before; only reception (jitter) is on the wall clock.
    epoch = 1_700_000_000 * NS
    bag = write_known_run(tmp_path / 'wall', log_clock=lambda ns: epoch + ns // 4)
    out = tmp_path / 'out'
    assert cli.main([str(bag), '--out', str(out), '--quiet', '--no-figures']) == 0
    m = json.loads((out / 'metrics.json').read_text())['runs'][0]
    # Same hand-computed values as test_control_effort_uses_zero_order_hold_on_log_times: the
    # commands' loop times are interpolated from the odom stamps received around them.
    assert m['effort']['u1_sq_integral'] == pytest.approx(1.11121, rel=1e-6)
    assert m['effort']['u2_sq_integral'] == pytest.approx(1.44, rel=1e-6)
    assert m['settling']['position_s'] == pytest.approx(2.01, abs=1e-9)
    assert m['timing']['latency_mean_ms'] == pytest.approx(2.0, abs=1e-6)
    # Receive periods are a quarter of the loop's: 11/4 and 9/4 ms, mean 2.5 ms.
    assert m['timing']['cmd_period_mean_ms'] == pytest.approx(2.5, rel=1e-6)
    assert m['timing']['cmd_period_std_ms'] == pytest.approx(0.25, rel=1e-3)
