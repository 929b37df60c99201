"""The reference estimators against known twists: arcs, lines, steps, with noise, delay, gaps and disorder."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_abc_ros.core.reference import make_reference
from unicycle_abc_ros.core.reference_estimation import (
    ReferenceEstimatorConfig,
    WindowFit,
    make_estimator,
)
from unicycle_abc_ros.core.types import Pose2D
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.sim.study import estimator_lag


def _feed(est, reference, rate_hz, duration_s, noise=0.0, seed=0, skip=lambda t: False):
    rng = np.random.default_rng(seed)
    out = []
    for j in range(int(duration_s * rate_hz) + 1):
        t = j / rate_hz
        if skip(t):
            continue
        p = reference.sample(t).pose
        n = rng.normal(0.0, noise, 3) if noise else (0.0, 0.0, 0.0)
        est.update(Pose2D(p.x + n[0], p.y + n[1], p.theta + n[2]), round(t * 1e9))
        out.append((t, est.estimate()))
    return out


@pytest.mark.parametrize('kind', ['circle', 'line'])
@pytest.mark.parametrize('method', ['kalman', 'kalman_accel'])
def test_the_arc_filters_estimate_a_constant_twist_without_bias_and_predict_the_pose_ahead(kind, method):
    ref = make_reference(kind, v_r=0.5, omega_r=0.6)
    est = make_estimator(ReferenceEstimatorConfig(method=method))
    t, belief = _feed(est, ref, 30.0, 10.0)[-1]
    true = ref.sample(t).twist
    assert belief.twist.v == pytest.approx(true.v, abs=1e-6)
    assert belief.twist.omega == pytest.approx(true.omega, abs=1e-6)
    # 50 ms ahead of the last sample, along the estimated arc: the true pose there.
    ahead = belief.predict(belief.stamp_ns + 50_000_000)
    p = ref.sample(t + 0.05).pose
    assert math.hypot(ahead.x - p.x, ahead.y - p.y) < 1e-6


def test_the_window_fit_follows_a_constant_twist_within_its_curvature_bias():
    ref = make_reference('circle', v_r=0.5, omega_r=0.6)
    t, belief = _feed(WindowFit(ReferenceEstimatorConfig()), ref, 30.0, 10.0)[-1]
    assert belief.twist.omega == pytest.approx(0.6, abs=1e-6)  # theta is exactly linear in time
    assert belief.twist.v == pytest.approx(0.5, abs=2e-3)  # a quadratic is not an arc


@pytest.mark.parametrize('method', ['kalman', 'kalman_accel', 'window'])
def test_noisy_poses_give_a_twist_within_its_stated_uncertainty(method):
    ref = make_reference('circle', v_r=0.5, omega_r=0.6)
    cfg = ReferenceEstimatorConfig(method=method, position_noise=0.005, heading_noise=0.005)
    beliefs = [b for t, b in _feed(make_estimator(cfg), ref, 30.0, 30.0, noise=0.005, seed=3) if t > 5.0]
    dv = np.array([b.twist.v - 0.5 for b in beliefs])
    dw = np.array([b.twist.omega - 0.6 for b in beliefs])
    sv = np.array([b.twist_std.v for b in beliefs])
    sw = np.array([b.twist_std.omega for b in beliefs])
    # Consistent: the normalised errors have about unit spread (a filter far overconfident would fail this).
    assert np.sqrt(np.mean((dv / sv) ** 2)) < 3.0
    assert np.sqrt(np.mean((dw / sw) ** 2)) < 3.0
    assert abs(np.mean(dv)) < 0.01 and abs(np.mean(dw)) < 0.02  # no bias beyond the noise's


@pytest.mark.parametrize('method', ['kalman', 'kalman_accel'])
def test_a_gap_in_the_samples_is_one_longer_interval_for_the_arc_filters(method):
    ref = make_reference('circle', v_r=0.5, omega_r=0.6)
    est = make_estimator(ReferenceEstimatorConfig(method=method))
    rows = _feed(est, ref, 30.0, 12.0, skip=lambda t: 5.0 < t < 6.5)  # 1.5 s without a sample
    t, belief = next((t, b) for t, b in rows if t > 6.5)  # the first sample after the gap
    assert belief.twist.omega == pytest.approx(0.6, abs=1e-6)
    p = ref.sample(t).pose
    assert math.hypot(belief.pose.x - p.x, belief.pose.y - p.y) < 1e-6


@pytest.mark.parametrize('method', ['kalman', 'kalman_accel', 'window'])
def test_an_older_or_repeated_stamp_is_refused_and_one_from_another_time_line_restarts(method):
    est = make_estimator(ReferenceEstimatorConfig(method=method))
    ref = make_reference('line', v_r=0.5)
    _feed(est, ref, 10.0, 3.0)
    before = est.estimate()
    assert not est.update(Pose2D(9.0, 9.0, 0.0), before.stamp_ns)  # the same stamp
    assert not est.update(Pose2D(9.0, 9.0, 0.0), before.stamp_ns - 50_000_000)  # 50 ms older
    assert est.estimate() == before
    assert est.update(Pose2D(1.0, 2.0, 0.3), 0)  # 3 s back: a restarted clock
    after = est.estimate()
    assert after.pose == Pose2D(1.0, 2.0, 0.3) and after.twist.v == 0.0 and after.stamp_ns == 0


@pytest.mark.parametrize(
    ('method', 'knob', 'smooth', 'sharp'),
    [('kalman', 'turn_change', 0.1, 2.0), ('kalman_accel', 'turn_change', 0.3, 10.0), ('window', 'window_s', 1.0, 0.3)],
)
def test_each_estimator_trades_lag_for_noise_along_its_one_setting(method, knob, smooth, sharp):
    # The README's estimator table compares the two along this trade-off (lag to 63 % of a step in
    # omega against the settled noise of omega), not at one arbitrary setting each.
    quick = estimator_lag(method, 0.005, **{knob: sharp})
    calm = estimator_lag(method, 0.005, **{knob: smooth})
    assert quick['lag_s'] < calm['lag_s'] and quick['omega_rms'] > calm['omega_rms']
    exact = estimator_lag(method, 0.0, **{knob: sharp})
    assert exact['lag_s'] <= 0.1 and exact['omega_rms'] < 1e-3  # noise-free: a few samples, then exact


def test_a_bad_estimator_setting_is_refused_with_its_name():
    with pytest.raises(ConfigError, match='method'):
        ReferenceEstimatorConfig(method='median')
    with pytest.raises(ConfigError, match='position_noise'):
        ReferenceEstimatorConfig(position_noise=0.0)


def test_the_acceleration_filter_follows_a_speed_ramp_that_the_constant_twist_filter_lags():
    # v = 0.5 t along a line: a fixed point of the acceleration model, a ramp for the constant one.
    def feed(method):
        est = make_estimator(ReferenceEstimatorConfig(method=method))
        for j in range(61):
            t = j / 30.0
            est.update(Pose2D(0.25 * t * t, 0.0, 0.0), round(t * 1e9))
        return est.estimate().twist.v - 0.5 * 2.0

    assert abs(feed('kalman_accel')) < 1e-4
    assert feed('kalman') < -1e-3  # behind the ramp (1.7 mm/s at the default process noise)
