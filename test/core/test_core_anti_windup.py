"""Anti-windup: the hedge's derivation holds numerically, and the controller shapes what the base does.

The derivation (core.laws.hedge_rates): along the true error dynamics (Eq. 3) with the base driving
the law's command less a shortfall d, the hedged errors theta_e - chi, y_e - eta, z - xi obey the
unlimited closed loop, so the paper's Lyapunov identities hold for them whatever d is.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from unicycle_abc_ros.core.controller import ControllerConfig, TrackingController, estimate_bounds
from unicycle_abc_ros.core.laws import Hedge, adaptive_terms, braking_feedback, hedge_rates, safe_inverse
from unicycle_abc_ros.core.limiter import SpeedLimits
from unicycle_abc_ros.core.types import EstimatorConfig, Gains, Limits, TrackingError, Twist2D
from unicycle_abc_ros.sim.plant import PlantConfig, UnicyclePlant
from unicycle_abc_ros.sim.scenario import load_base, load_scenario
from unicycle_abc_ros.sim.simulator import simulate, steady_rms_position

GAINS = Gains(k1=1.25, k2=3.5, gamma_omega=1.0, gamma_v=1.0)
EPS = 0.1  # the singularity threshold


def _law(x, y, th, v_hat, w_hat, hedge, accel=math.inf):
    w = GAINS.k1 * th + w_hat
    psi, dpsi = safe_inverse(w, EPS)
    s, c = math.sin(th), math.cos(th)
    return (
        adaptive_terms(x, y, th, v_hat, w_hat, s, c, psi, dpsi, GAINS, hedge=hedge, max_acceleration=accel),
        psi,
        dpsi,
    )


def _phi(y, th, v_hat, w_hat):
    w = GAINS.k1 * th + w_hat
    return w * y + safe_inverse(w, EPS)[0] * v_hat * math.sin(th)


def _lyapunov_rates(state, v_r, w_r, d_v, d_w, accel=math.inf):
    """(dV0/dt, dV2/dt) of the hedged Lyapunov functions along Eq. 3, the base short of the command by d."""
    x, y, th, v_hat, w_hat, chi, eta, xi = state
    hedge = Hedge(chi, eta, xi)
    (u1, u2, vdot, wdot, z, w, _phi_val, _lyap), psi, dpsi = _law(x, y, th, v_hat, w_hat, hedge, accel)
    v, om = u1 - d_v, u2 - d_w  # what the base drives
    dx, dy, dth = om * y - v + v_r * math.cos(th), -om * x + v_r * math.sin(th), w_r - om
    dchi, deta, dxi = hedge_rates(
        hedge, d_v, d_w, x, y, math.sin(th), math.cos(th), w, v_hat, psi, dpsi, GAINS.k1, GAINS.k2, z, accel
    )
    # z' = x' - phi', phi' by a central difference along the state's own motion.
    h = 1e-6
    dphi = (
        _phi(y + h * dy, th + h * dth, v_hat + h * vdot, w_hat + h * wdot)
        - _phi(y - h * dy, th - h * dth, v_hat - h * vdot, w_hat - h * wdot)
    ) / (2 * h)
    dz = dx - dphi
    th_b, y_b, z_b = th - chi, y - eta, z - xi
    v_t, w_t = v_hat - v_r, w_hat - w_r
    dv0 = th_b * (dth - dchi) + w_t * wdot / GAINS.gamma_omega
    dv2 = y_b * (dy - deta) + z_b * (dz - dxi) + v_t * vdot / GAINS.gamma_v
    return dv0, dv2, th_b, y_b, z_b, w


@pytest.mark.parametrize('accel', [math.inf, 0.3])
@pytest.mark.parametrize('seed', range(6))
def test_the_hedged_errors_keep_the_papers_lyapunov_identities_whatever_the_shortfall(seed, accel):
    # accel: the base's acceleration bound, which bends the z-feedback k2 z into the braking curve
    # kappa(z) (braking_feedback); Proposition 2 then reads dV2/dt = -w_bar^2 y^2 - z kappa(z).
    rng = np.random.default_rng(seed)
    v_r, w_r = 0.5, 0.6
    for _ in range(50):
        x, y, th = rng.uniform(-0.6, 0.6, 3)
        chi, eta, xi = rng.uniform(-0.3, 0.3, 3)
        v_hat = rng.uniform(0.0, 1.0)
        d_v, d_w = rng.uniform(-2.0, 2.0, 2)
        # Proposition 1 holds for any omega_hat; Proposition 2's identity where omega_hat = omega_r.
        state = (x, y, th, v_hat, rng.uniform(-1, 1), chi, eta, xi)
        dv0, _, th_b, _, _, _ = _lyapunov_rates(state, v_r, w_r, d_v, d_w, accel)
        assert dv0 == pytest.approx(-GAINS.k1 * th_b**2, abs=1e-9)
        state = (x, y, th, v_hat, w_r, chi, eta, xi)
        _, dv2, _, y_b, z_b, w = _lyapunov_rates(state, v_r, w_r, d_v, d_w, accel)
        if abs(w) >= EPS:  # outside the band: the paper's dV2/dt = -w_bar^2 y^2 - k2 z^2, hedged
            kappa = braking_feedback(z_b, GAINS.k2, accel)
            assert dv2 == pytest.approx(-(w**2) * y_b**2 - z_b * kappa, abs=1e-7)
            assert z_b * kappa >= 0.0


def test_without_the_hedge_a_shortfall_breaks_the_identity():
    # The same check with the raw errors (hedge held at zero) fails: the shortfall's effect is what winds up.
    x, y, th, v_hat, d_v, d_w = 0.3, -0.2, 0.4, 0.5, 1.0, 0.5
    dv0, _, th_b, _, _, _ = _lyapunov_rates((x, y, th, v_hat, 0.6, 0.0, 0.0, 0.0), 0.5, 0.6, d_v, d_w)
    # chi' = d_w at a zero hedge: dV0/dt of the raw error has theta_e * d_w more than -k1 theta_e^2.
    raw_dv0 = dv0 + th_b * d_w
    assert raw_dv0 == pytest.approx(-GAINS.k1 * th**2 + th * d_w, abs=1e-9)
    assert abs(raw_dv0 + GAINS.k1 * th**2) > 0.1


def test_the_published_command_is_what_a_base_with_the_same_limiter_drives():
    lim = SpeedLimits(max_acceleration=0.5, min_acceleration=-0.5, max_jerk=5.0, min_jerk=-5.0)
    ctl = TrackingController(ControllerConfig(linear_limiter=lim, angular_limiter=lim))
    plant = UnicyclePlant(PlantConfig(linear_limiter=lim, angular_limiter=lim))
    err, dt = TrackingError(0.5, 0.4, 0.5), 0.01
    for k in range(300):
        st = ctl.step(err, dt)
        ctl.sent(st.command)
        plant.command(st.command, k * dt)
        plant.step(k * dt, dt)
        assert plant.twist == pytest.approx(st.command, abs=1e-12)  # the base's limiter has nothing left to do
        err = TrackingError(err.x_e * 0.99, err.y_e * 0.99, err.theta_e * 0.99)
    assert st.saturated or ctl.hedge != Hedge()  # the limiter did act in this run


def test_the_braking_curve_is_k2_z_without_a_limit_and_never_asks_more_than_the_base_can_take_back():
    zs = np.linspace(-2.0, 2.0, 401)
    assert all(braking_feedback(float(z), 3.5, math.inf) == 3.5 * z for z in zs)  # the paper's term, bit for bit
    curve = braking_feedback(zs, 3.5, 0.25)
    # A speed offset of kappa(z) is taken back at 0.25 m/s^2 over kappa^2 / (2 a) <= |z| of z.
    assert np.all(curve**2 / (2 * 0.25) <= np.abs(zs) + 1e-12)
    assert np.all(np.sign(curve) == np.sign(zs)) and np.all(np.abs(curve) <= 3.5 * np.abs(zs) + 1e-15)
    small = np.abs(zs) <= 2 * 0.25 / 3.5**2  # the linear part near zero: the paper's gain
    assert np.allclose(curve[small], 3.5 * zs[small])
    assert np.array_equal(curve, [braking_feedback(float(z), 3.5, 0.25) for z in zs])  # array form = float form


def test_the_brake_stops_as_fast_as_the_limiter_allows():
    lim = SpeedLimits(max_acceleration=0.5, min_acceleration=-0.5)
    ctl = TrackingController(ControllerConfig(linear_limiter=lim, angular_limiter=lim))
    ctl.sent(Twist2D(0.3, 0.2))
    ctl.sent(Twist2D(0.5, 0.4))
    cmd, wheels = ctl.brake(0.01)
    assert cmd == pytest.approx((0.495, 0.395))
    assert TrackingController(ControllerConfig()).brake(0.01) == ((0.0, 0.0), (0.0, 0.0))  # no limiter: zero


def test_default_estimate_bounds_are_the_bases_top_speed_and_turn_rate():
    burger = load_scenario('turtlebot3_burger_circle').controller
    assert estimate_bounds(burger) == (-0.22, 0.22, -2.84, 2.84)
    clip = ControllerConfig(limits=Limits(max_linear=0.3, max_wheel=5.0))
    v_lo, v_hi, w_lo, w_hi = estimate_bounds(clip)
    assert v_hi == pytest.approx(min(0.3, 5.0 * 0.033)) and v_lo == -v_hi
    assert w_hi == pytest.approx(2 * 5.0 * 0.033 / 0.160) and w_lo == -w_hi
    assert estimate_bounds(ControllerConfig()) == (-math.inf, math.inf, -math.inf, math.inf)
    # An initial estimate above the top speed starts at the bound (a limit tightened at run time is
    # not refused for it), and reset returns there.
    ctl = TrackingController(dataclasses.replace(burger, estimator=EstimatorConfig(v_hat0=0.5, omega_hat0=-9.0)))
    assert ctl.estimates == (0.22, -2.84)
    ctl.step(TrackingError(0.1, 0.0, 0.0), 0.01)
    ctl.reset()
    assert ctl.estimates == (0.22, -2.84)


def test_a_scenario_controller_shapes_with_its_bases_limiter_unless_it_sets_its_own():
    sc = load_scenario('paper_accel_limited')
    assert (
        sc.controller.linear_limiter
        == sc.plant.linear_limiter
        == SpeedLimits(max_acceleration=0.5, min_acceleration=-0.5)
    )
    jackal = load_scenario('jackal_circle')
    assert jackal.controller.angular_limiter == load_base('jackal').angular_limiter


@pytest.mark.parametrize('top_speed', [math.inf, 1.5])
def test_the_paper_on_a_half_metre_per_second_squared_base_converges_within_every_limit(top_speed):
    sc = load_scenario('paper_accel_limited')
    if math.isfinite(top_speed):  # the same base with a top speed and turn rate: finite default bounds
        lin = dataclasses.replace(sc.plant.linear_limiter, max_velocity=top_speed, min_velocity=-top_speed)
        ang = dataclasses.replace(sc.plant.angular_limiter, max_velocity=top_speed, min_velocity=-top_speed)
        plant = dataclasses.replace(sc.plant, linear_limiter=lin, angular_limiter=ang)
        sc = dataclasses.replace(
            sc, plant=plant, controller=dataclasses.replace(sc.controller, linear_limiter=lin, angular_limiter=ang)
        )
    r = simulate(sc)
    assert steady_rms_position(r) <= 0.002
    dt = 1.0 / sc.rate_hz
    for name in ('v', 'omega'):  # every command within the limits, from rest
        assert np.max(np.abs(np.diff(np.r_[0.0, r[name]]))) <= 0.5 * dt * (1 + 1e-9)
        assert np.max(np.abs(r[name])) <= top_speed
    v_lo, v_hi, w_lo, w_hi = estimate_bounds(sc.controller)
    assert np.all((v_lo <= r['v_hat']) & (r['v_hat'] <= v_hi) & (w_lo <= r['omega_hat']) & (r['omega_hat'] <= w_hi))
    assert np.max(np.abs(r['v_hat'])) < 1.0  # no wind-up: the raw-error law reaches 1e6 m/s here
    assert r['v_hat'][-1] == pytest.approx(0.5, abs=0.002) and r['omega_hat'][-1] == pytest.approx(0.6, abs=0.002)
