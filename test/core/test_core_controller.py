"""The tracking controller: adaptation policy under saturation, bounds, reset, reconfiguration."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from unicycle_abc_ros.core import (
    ControllerConfig,
    EstimatorConfig,
    Limits,
    TrackingController,
    TrackingError,
    Twist2D,
    config_from_dict,
    config_to_dict,
)
from unicycle_abc_ros.core.limiter import SpeedLimits
from unicycle_abc_ros.errors import ConfigError, SingularityError

PAPER_ERROR = TrackingError(0.5, 0.4, 0.5)


def test_unsaturated_step_integrates_estimates_by_forward_euler():
    # omega_hat_dot = theta_e = 0.5 and v_hat_dot = 0.336257 (see test_core_laws), dt = 0.01.
    c = TrackingController(ControllerConfig())
    st = c.step(PAPER_ERROR, 0.01)
    assert st.adapted and not st.saturated
    assert c.estimates.omega_hat == pytest.approx(0.005)
    assert c.estimates.v_hat == pytest.approx(0.01 * st.law.v_hat_dot)
    assert st.estimates == (0.0, 0.0)  # the step reports the estimates it used


def test_estimates_freeze_while_the_command_is_saturated_when_asked_to():
    cfg = ControllerConfig(limits=Limits(max_linear=0.1), estimator=EstimatorConfig(anti_windup='freeze'))
    c = TrackingController(cfg)
    st = c.step(PAPER_ERROR, 0.01)
    assert st.saturated and not st.adapted
    assert c.estimates == (0.0, 0.0)
    assert st.command.v == pytest.approx(0.1)


def test_estimates_adapt_under_saturation_on_the_hedged_errors_by_default():
    c = TrackingController(ControllerConfig(limits=Limits(max_linear=0.1)))
    st = c.step(PAPER_ERROR, 0.01)
    assert st.saturated and st.adapted
    assert c.estimates.omega_hat == pytest.approx(0.005)  # the hedge starts at zero: this step is Eq. 7's
    hedge = c.hedge
    # The clip scales u1 and u2 by one factor: both fell short, and from a zero hedge one Euler step is
    # chi = dt d_omega, eta = dt d_omega x_e.
    d_w = st.law.omega - st.command.omega
    assert d_w > 0.0
    assert hedge.theta == pytest.approx(0.01 * d_w, rel=1e-12)
    assert hedge.y == pytest.approx(0.01 * d_w * PAPER_ERROR.x_e, rel=1e-12)
    st2 = c.step(PAPER_ERROR, 0.01)
    # Eq. 11 on the hedged errors: y_e - eta, z - xi, with the hedge step 1 left.
    g, s, co = c.config.gains, math.sin(PAPER_ERROR.theta_e), math.cos(PAPER_ERROR.theta_e)
    w = st2.law.w_bar
    expected = g.gamma_v * (s * (PAPER_ERROR.y_e - hedge.y) - (st2.law.z - hedge.z) * (w * s - co))
    assert st2.law.v_hat_dot == pytest.approx(expected, rel=1e-12)


def test_estimates_integrate_under_saturation_when_anti_windup_is_off():
    cfg = ControllerConfig(limits=Limits(max_linear=0.1), estimator=EstimatorConfig(anti_windup='off'))
    c = TrackingController(cfg)
    assert c.step(PAPER_ERROR, 0.01).adapted
    assert c.estimates.omega_hat == pytest.approx(0.005)
    c.step(PAPER_ERROR, 0.01)
    assert c.hedge == (0.0, 0.0, 0.0)
    assert c.estimates.omega_hat == pytest.approx(0.010)  # Eq. 7 on the raw theta_e, twice


def test_estimates_are_projected_onto_their_bounds():
    cfg = ControllerConfig(estimator=EstimatorConfig(omega_hat_max=0.002, v_hat_min=0.0, v_hat_max=1.0))
    c = TrackingController(cfg)
    c.step(PAPER_ERROR, 0.01)
    assert c.estimates.omega_hat == 0.002


def test_reset_restores_the_initial_estimates():
    c = TrackingController(ControllerConfig(estimator=EstimatorConfig(v_hat0=0.3, omega_hat0=0.1)))
    for _ in range(10):
        c.step(PAPER_ERROR, 0.01)
    assert c.estimates != (0.3, 0.1)
    c.reset()
    assert c.estimates == (0.3, 0.1)


def test_reconfigure_keeps_estimates_and_changes_the_law():
    c = TrackingController(ControllerConfig())
    c.step(PAPER_ERROR, 0.01)
    before = c.estimates
    c.reconfigure(dataclasses.replace(c.config, law='kanayama'))
    assert c.estimates == before
    st = c.step(PAPER_ERROR, 0.01, Twist2D(0.5, 0.6))
    assert st.law.v == pytest.approx(0.5 * math.cos(0.5) + 1.0 * 0.5)


def test_unguarded_law_raises_where_the_guarded_default_stays_finite():
    err = TrackingError(0.5, 0.4, 0.0)  # w_bar = omega_hat = 0 exactly
    with pytest.raises(SingularityError):
        TrackingController(ControllerConfig(law='adaptive_unguarded')).step(err, 0.01)
    st = TrackingController(ControllerConfig()).step(err, 0.01)
    assert all(math.isfinite(v) for v in st.command)


def test_step_rejects_non_positive_period():
    with pytest.raises(ConfigError, match='dt'):
        TrackingController(ControllerConfig()).step(PAPER_ERROR, 0.0)


def test_non_finite_error_brakes_and_does_not_adapt():
    c = TrackingController(ControllerConfig())
    st = c.step(TrackingError(math.nan, 0.0, 0.0), 0.01)
    assert st.command == (0.0, 0.0) and not st.adapted
    assert c.estimates == (0.0, 0.0)


def test_config_survives_a_json_round_trip_including_infinite_limits():
    lim = SpeedLimits(max_acceleration=0.5, min_acceleration=-0.5)
    cfg = ControllerConfig(
        law='paper_printed',
        limits=Limits(max_wheel=6.67),
        linear_limiter=lim,
        estimator=EstimatorConfig(anti_windup='freeze'),
    )
    assert config_from_dict(json.loads(json.dumps(config_to_dict(cfg)))) == cfg


@pytest.mark.parametrize(('freeze', 'mode'), [(True, 'freeze'), (False, 'off')])
def test_a_config_recorded_before_anti_windup_replays_as_the_controller_that_recorded_it(freeze, mode):
    cfg = config_from_dict({'law': 'adaptive', 'estimator': {'v_hat0': 0.1, 'freeze_when_saturated': freeze}})
    assert cfg.estimator == EstimatorConfig(v_hat0=0.1, anti_windup=mode)
    assert not cfg.linear_limiter.active  # nor did it shape its command


@pytest.mark.parametrize(
    ('data', 'fragment'),
    [
        ({'law': 'pid'}, 'law must be one of'),
        ({'singularity_threshold': 0.0}, 'singularity_threshold'),
        ({'gains': {'k1': -1.0}}, 'k1'),
        ({'gains': {'k9': 1.0}}, 'k9'),
        ({'estimator': {'v_hat_min': 1.0, 'v_hat_max': 0.0}}, 'v_hat_min'),
        ({'estimator': {'omega_hat0': 2.0, 'omega_hat_max': 1.0}}, 'omega_hat0'),
    ],
)
def test_invalid_config_is_rejected_with_its_reason(data, fragment):
    with pytest.raises(ConfigError, match=fragment):
        config_from_dict(data)
