"""The adaptive law against the paper's Lyapunov identities, and the baseline against its formula.

V0 and V2 are evaluated independently of the law's code (numpy, complex-valued), and their
time derivatives along the true error dynamics (Eq. 3) are taken by the complex-step method:
dV/dt = Im V(s + i h f(s)) / h, exact to rounding for analytic V, with no step-size error.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_abc_ros.core import (
    AdaptiveBacksteppingLaw,
    Estimates,
    Gains,
    KanayamaGains,
    KanayamaLaw,
    TrackingError,
    Twist2D,
    error_dynamics,
    safe_inverse,
)
from unicycle_abc_ros.errors import ConfigError, SingularityError

GAINS = Gains(k1=1.25, k2=3.5)
N_STATES = 4000


def _random_states(rng, n, min_abs_wbar=0.3):
    """States (x_e, y_e, theta_e, v_hat, omega_hat) and a true v_r, with |w_bar| >= min_abs_wbar."""
    out = []
    while len(out) < n:
        xe, ye = rng.uniform(-2, 2, 2)
        th = rng.uniform(-3.0, 3.0)
        vh, wh = rng.uniform(-1.5, 1.5, 2)
        v_r = rng.uniform(-1.5, 1.5)
        if abs(GAINS.k1 * th + wh) >= min_abs_wbar:
            out.append((xe, ye, th, vh, wh, v_r))
    return out


def _phi(ye, th, vh, wh, gains, psi):
    w = gains.k1 * th + wh
    return w * ye + psi(w) * vh * np.sin(th)


def _v2(s, v_r, gains, psi=lambda w: 1.0 / w):
    xe, ye, th, vh, wh = s
    z = xe - _phi(ye, th, vh, wh, gains, psi)
    return 0.5 * (ye**2 + (vh - v_r) ** 2 / gains.gamma_v + z**2)


def _v0(s, omega_r, gains):
    xe, ye, th, vh, wh = s
    return 0.5 * (th**2 + (wh - omega_r) ** 2 / gains.gamma_omega)


def _vector_field(law, s, v_r, omega_r):
    """d/dt (x_e, y_e, theta_e, v_hat, omega_hat) along Eq. 3 under the law."""
    xe, ye, th, vh, wh = s
    out = law.evaluate(TrackingError(xe, ye, th), Estimates(vh, wh))
    de = error_dynamics(TrackingError(xe, ye, th), Twist2D(out.v, out.omega), Twist2D(v_r, omega_r))
    return np.array([*de, out.v_hat_dot, out.omega_hat_dot]), out


def _complex_step(fun, s, f, h=1e-30):
    return np.imag(fun(np.asarray(s, dtype=complex) + 1j * h * f)) / h


def test_orientation_lyapunov_derivative_is_minus_k1_theta_squared():
    # Proposition 1: V0 = theta_e^2/2 + omega_tilde^2/2, dV0/dt = -k1 theta_e^2 for any omega_r.
    rng = np.random.default_rng(1)
    law = AdaptiveBacksteppingLaw(GAINS)
    worst = 0.0
    for xe, ye, th, vh, wh, v_r in _random_states(rng, N_STATES):
        omega_r = rng.uniform(-1.5, 1.5)
        s = (xe, ye, th, vh, wh)
        f, _ = _vector_field(law, s, v_r, omega_r)
        dv0 = _complex_step(lambda q: _v0(q, omega_r, GAINS), s, f)
        expected = -GAINS.k1 * th * th
        worst = max(worst, abs(dv0 - expected) / max(abs(expected), 1e-12))
    assert worst < 1e-9


def test_derived_u1_gives_paper_lyapunov_identity_when_omega_hat_equals_omega_r():
    # Proposition 2 as proved: with omega_hat = omega_r at the instant, dV2/dt = -w^2 y_e^2 - k2 z^2
    # exactly, for any true v_r (the v_tilde terms cancel through Eq. 11).
    rng = np.random.default_rng(2)
    law = AdaptiveBacksteppingLaw(GAINS)
    worst = 0.0
    for xe, ye, th, vh, wh, v_r in _random_states(rng, N_STATES):
        s = (xe, ye, th, vh, wh)
        f, out = _vector_field(law, s, v_r, omega_r=wh)
        dv2 = _complex_step(lambda q: _v2(q, v_r, GAINS), s, f)
        expected = -(out.w_bar**2) * ye * ye - GAINS.k2 * out.z**2
        worst = max(worst, abs(dv2 - expected) / max(abs(expected), 1e-9))
    assert worst < 1e-9


def test_lyapunov_identity_holds_by_central_difference_too():
    # The same identity by a central difference along the vector field, independent of complex
    # arithmetic: h = 1e-5 gives truncation ~h^2 and rounding ~eps/h, both far below 1e-6.
    rng = np.random.default_rng(3)
    law = AdaptiveBacksteppingLaw(GAINS)
    worst = 0.0
    for xe, ye, th, vh, wh, v_r in _random_states(rng, 500):
        s = np.array((xe, ye, th, vh, wh))
        f, out = _vector_field(law, s, v_r, omega_r=wh)
        h = 1e-5
        dv2 = (_v2(s + h * f, v_r, GAINS) - _v2(s - h * f, v_r, GAINS)) / (2 * h)
        expected = -(out.w_bar**2) * ye * ye - GAINS.k2 * out.z**2
        worst = max(worst, abs(dv2 - expected) / max(abs(expected), 1e-3))
    assert worst < 1e-6


def test_identity_holds_for_non_unit_adaptation_gains():
    gains = Gains(k1=0.7, k2=2.0, gamma_omega=3.0, gamma_v=0.4)
    law = AdaptiveBacksteppingLaw(gains)
    rng = np.random.default_rng(4)
    for _ in range(500):
        xe, ye, th, vh, wh = rng.uniform(-1, 1, 5)
        v_r = rng.uniform(-1, 1)
        if abs(gains.k1 * th + wh) < 0.3:
            continue
        s = (xe, ye, th, vh, wh)
        f, out = _vector_field(law, s, v_r, omega_r=wh)
        dv2 = _complex_step(lambda q: _v2(q, v_r, gains), s, f)
        assert dv2 == pytest.approx(-(out.w_bar**2) * ye * ye - gains.k2 * out.z**2, rel=1e-9, abs=1e-12)


def test_printed_eq10_violates_the_lyapunov_identity():
    # The print uses v_hat and omega_hat where d(v_hat)/dt and d(omega_hat)/dt belong, so the
    # residual is z * (dphi/dv_hat (v_hat_dot - v_hat) + dphi/domega_hat (omega_hat_dot - omega_hat)).
    rng = np.random.default_rng(5)
    printed = AdaptiveBacksteppingLaw(GAINS, variant='paper_printed')
    big = 0
    states = _random_states(rng, 1000)
    for xe, ye, th, vh, wh, v_r in states:
        s = (xe, ye, th, vh, wh)
        f, out = _vector_field(printed, s, v_r, omega_r=wh)
        dv2 = _complex_step(lambda q: _v2(q, v_r, GAINS), s, f)
        expected = -(out.w_bar**2) * ye * ye - GAINS.k2 * out.z**2
        big += abs(dv2 - expected) > 1e-3 * max(abs(expected), 1.0)
    assert big > 0.9 * len(states)


def test_printed_and_derived_differ_only_in_the_two_rate_terms():
    rng = np.random.default_rng(6)
    derived = AdaptiveBacksteppingLaw(GAINS)
    printed = AdaptiveBacksteppingLaw(GAINS, variant='paper_printed')
    for xe, ye, th, vh, wh, _ in _random_states(rng, 200):
        e, est = TrackingError(xe, ye, th), Estimates(vh, wh)
        a, b = derived.evaluate(e, est), printed.evaluate(e, est)
        w = a.w_bar
        d_vhat = math.sin(th) / w
        d_omega = ye - vh * math.sin(th) / w**2
        gap = d_vhat * (a.v_hat_dot - vh) + d_omega * (a.omega_hat_dot - wh)
        assert b.v - a.v == pytest.approx(gap, rel=1e-9, abs=1e-12)
        assert (b.omega, b.z, b.v_hat_dot) == (a.omega, a.z, a.v_hat_dot)


def test_paper_initial_command_matches_hand_computation():
    # (x_e, y_e, theta_e) = (0.5, 0.4, 0.5), v_hat = omega_hat = 0, k1 = 1.25, k2 = 3.5:
    # w = 0.625, phi = w y_e = 0.25, z = 0.25,
    # v_hat_dot = sin(.5)*.4 - .25*(.625 sin(.5) - cos(.5)) = 0.336257,
    # u1 = w^2 x_e - k1 y_e (0 - w) - (sin(.5)/w) v_hat_dot - y_e theta_e + k2 z
    #    = 0.195313 + 0.3125 - 0.257936 - 0.2 + 0.875 = 0.924877.
    out = AdaptiveBacksteppingLaw(GAINS).evaluate(TrackingError(0.5, 0.4, 0.5), Estimates(0.0, 0.0))
    assert out.omega == pytest.approx(0.625, abs=1e-12)
    assert out.z == pytest.approx(0.25, abs=1e-12)
    vdot = math.sin(0.5) * 0.4 - 0.25 * (0.625 * math.sin(0.5) - math.cos(0.5))
    assert out.v_hat_dot == pytest.approx(vdot, abs=1e-12)
    u1 = 0.625**2 * 0.5 + 1.25 * 0.4 * 0.625 - math.sin(0.5) / 0.625 * vdot - 0.4 * 0.5 + 3.5 * 0.25
    assert out.v == pytest.approx(u1, abs=1e-12)
    assert out.v == pytest.approx(0.924877, abs=1e-6)


@pytest.mark.parametrize('threshold', [0.05, 0.1, 0.3])
def test_guarded_law_equals_derived_law_outside_the_band(threshold):
    rng = np.random.default_rng(7)
    exact = AdaptiveBacksteppingLaw(GAINS)
    safe = AdaptiveBacksteppingLaw(GAINS, singularity_threshold=threshold)
    for xe, ye, th, vh, wh, _ in _random_states(rng, 2000, min_abs_wbar=threshold):
        e, est = TrackingError(xe, ye, th), Estimates(vh, wh)
        assert safe.evaluate(e, est) == exact.evaluate(e, est)  # bit for bit


def test_guarded_law_is_finite_and_bounded_on_a_dense_grid_through_the_singularity():
    # Sweep w_bar through 0 by omega_hat, densely, at every combination of the other states.
    eps = 0.1
    law = AdaptiveBacksteppingLaw(GAINS, singularity_threshold=eps)
    grid = np.linspace(-1.0, 1.0, 5)
    worst = 0.0
    for xe in grid:
        for ye in grid:
            for th in grid:
                for vh in np.linspace(-1.0, 1.0, 3):
                    for w in np.linspace(-2 * eps, 2 * eps, 401):  # includes w_bar = 0 exactly
                        out = law.evaluate(TrackingError(xe, ye, th), Estimates(vh, w - GAINS.k1 * th))
                        vals = np.array(out)
                        assert np.isfinite(vals).all()
                        worst = max(worst, abs(out.v), abs(out.phi))
    # Bound from |psi| <= 1.09/eps and |psi'| <= 2/eps^2 with |states| <= 1: a few hundred, not inf.
    assert worst < 2e3


def test_unguarded_law_raises_exactly_at_the_singularity():
    law = AdaptiveBacksteppingLaw(GAINS)
    with pytest.raises(SingularityError):
        law.evaluate(TrackingError(0.5, 0.4, 0.2), Estimates(0.3, -GAINS.k1 * 0.2))


def test_safe_inverse_is_continuous_with_continuous_slope_at_the_threshold():
    eps = 0.2
    for sign in (1.0, -1.0):
        inside = safe_inverse(sign * (eps - 1e-12), eps)
        outside = safe_inverse(sign * (eps + 1e-12), eps)
        assert inside[0] == pytest.approx(outside[0], rel=1e-9)
        assert inside[1] == pytest.approx(outside[1], rel=1e-9)
    assert safe_inverse(0.0, eps) == (0.0, 2.0 / eps**2)
    ws = np.linspace(-eps, eps, 20001)
    psi = np.array([safe_inverse(w, eps)[0] for w in ws])
    assert np.max(np.abs(psi)) <= 1.09 / eps  # max at w = eps sqrt(2/3): (4/3) sqrt(2/3) / eps


def test_guarded_law_identity_has_only_the_documented_band_term():
    # Inside the band, dV2/dt = -w^2 y^2 - k2 z^2 + (1 - w psi(w)) v_hat sin(theta_e) y_e.
    eps = 0.3
    law = AdaptiveBacksteppingLaw(GAINS, singularity_threshold=eps)

    def psi(w):
        # complex-analytic extension of the inner cubic (we only evaluate inside the band)
        return w / eps**2 * (2 - w**2 / eps**2)

    rng = np.random.default_rng(8)
    for _ in range(1000):
        xe, ye, th, vh = rng.uniform(-1, 1, 4)
        w = rng.uniform(-0.9 * eps, 0.9 * eps)
        wh = w - GAINS.k1 * th
        v_r = rng.uniform(-1, 1)
        s = (xe, ye, th, vh, wh)
        f, out = _vector_field(law, s, v_r, omega_r=wh)
        dv2 = _complex_step(lambda q: _v2(q, v_r, GAINS, psi), s, f)
        band = (1 - w * psi(w)) * vh * math.sin(th) * ye
        expected = -(w**2) * ye * ye - GAINS.k2 * out.z**2 + band
        assert dv2 == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_kanayama_law_matches_its_formula_and_needs_the_reference_twist():
    g = KanayamaGains(kx=1.0, ky=4.0, ktheta=4.0)
    law = KanayamaLaw(g)
    out = law.evaluate(TrackingError(0.3, -0.2, 0.1), Estimates(0, 0), Twist2D(0.5, 0.6))
    assert out.v == pytest.approx(0.5 * math.cos(0.1) + 1.0 * 0.3)
    assert out.omega == pytest.approx(0.6 + 0.5 * (4.0 * -0.2 + 4.0 * math.sin(0.1)))
    with pytest.raises(ConfigError):
        law.evaluate(TrackingError(0, 0, 0), Estimates(0, 0), None)


def test_adaptive_law_ignores_the_reference_twist():
    law = AdaptiveBacksteppingLaw(GAINS)
    e, est = TrackingError(0.3, -0.2, 0.4), Estimates(0.2, 0.1)
    assert law.evaluate(e, est, Twist2D(5.0, -3.0)) == law.evaluate(e, est, None)


@pytest.mark.parametrize(
    ('kwargs', 'fragment'),
    [
        ({'singularity_threshold': -0.1}, 'singularity_threshold'),
        ({'singularity_threshold': math.nan}, 'singularity_threshold'),
        ({'variant': 'typo'}, 'variant'),
    ],
)
def test_law_rejects_bad_settings_with_a_reason(kwargs, fragment):
    with pytest.raises(ConfigError, match=fragment):
        AdaptiveBacksteppingLaw(GAINS, **kwargs)


@pytest.mark.parametrize('field', ['k1', 'k2', 'gamma_omega', 'gamma_v'])
@pytest.mark.parametrize('value', [0.0, -1.0, math.nan, math.inf])
def test_gains_must_be_positive_and_finite(field, value):
    with pytest.raises(ConfigError, match=field):
        Gains(**{field: value})
