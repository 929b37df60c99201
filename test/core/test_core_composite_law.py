"""The composite law: its Lyapunov identity, convergence where the paper's law has none, and its information."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from unicycle_abc_ros.core.controller import ControllerConfig, TrackingController
from unicycle_abc_ros.core.geometry import error_dynamics
from unicycle_abc_ros.core.laws import CompositeLaw, Estimates
from unicycle_abc_ros.core.loop import track
from unicycle_abc_ros.core.timing import CommandHistory, InputSample, TimingConfig
from unicycle_abc_ros.core.types import CompositeGains, KanayamaGains, Pose2D, TrackingError, Twist2D
from unicycle_abc_ros.sim.scenario import load_scenario
from unicycle_abc_ros.sim.simulator import simulate, steady_rms_position

KAN = KanayamaGains()
ADAPT = CompositeGains(gamma_v=1.3, gamma_omega=0.7, leak=0.4)  # not the defaults: the identity holds for any


def _lyapunov(err, delta, twist_error):
    x, y, th = err
    v_t, w_t = twist_error[0] - delta[0], twist_error[1] - delta[1]
    return (
        0.5 * (x * x + y * y)
        + (1.0 - math.cos(th)) / KAN.ky
        + v_t**2 / (2 * ADAPT.gamma_v)
        + w_t**2 / (2 * ADAPT.gamma_omega)
    )


@pytest.mark.parametrize('omega_r', [0.6, 0.0, -0.4])
def test_the_lyapunov_derivative_is_the_derived_one_along_the_true_error_dynamics(omega_r):
    # dV/dt by the chain rule along Eq. 3 and the law's own rates, against the printed identity;
    # e is the estimator's error (v_r - v_e, omega_r - omega_e), held constant.
    rng = np.random.default_rng(7)
    law = CompositeLaw(KAN, ADAPT)
    for _ in range(200):
        err = TrackingError(*rng.uniform(-0.5, 0.5, 2), rng.uniform(-1.0, 1.0))
        delta = Estimates(*rng.uniform(-0.2, 0.2, 2))
        e = rng.uniform(-0.1, 0.1, 2)
        true = Twist2D(0.5, omega_r)
        given = Twist2D(true.v - e[0], true.omega - e[1])
        out = law.evaluate(err, delta, given)
        d_err = error_dynamics(err, Twist2D(out.v, out.omega), true)
        h = 1e-6
        grad = [
            (_lyapunov(tuple(err[j] + (h if j == i else 0.0) for j in range(3)), delta, e) - _lyapunov(err, delta, e))
            / h
            for i in range(3)
        ]
        grad_d = [
            (_lyapunov(err, (delta[0] + (h if i == 0 else 0.0), delta[1] + (h if i == 1 else 0.0)), e)
             - _lyapunov(err, delta, e)) / h
            for i in range(2)
        ]  # fmt: skip
        v_dot = sum(g * d for g, d in zip(grad, d_err)) + grad_d[0] * out.v_hat_dot + grad_d[1] * out.omega_hat_dot
        x, y, th = err
        v_hat = given.v + delta.v_hat
        derived = (
            -KAN.kx * x * x
            - v_hat * KAN.ktheta * math.sin(th) ** 2 / KAN.ky
            - ADAPT.leak / ADAPT.gamma_v * delta.v_hat * (delta.v_hat - e[0])
            - ADAPT.leak / ADAPT.gamma_omega * delta.omega_hat * (delta.omega_hat - e[1])
        )
        assert v_dot == pytest.approx(derived, abs=1e-4)


def _on(name: str, law: str = 'composite', **changes):
    sc = load_scenario(name)
    return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, law=law, **changes))


@pytest.mark.parametrize('name', ['line', 'figure_eight'])
def test_the_composite_law_tracks_a_line_and_a_figure_eight_where_the_paper_law_keeps_its_offset(name):
    composite = steady_rms_position(simulate(_on(name)))
    paper = steady_rms_position(simulate(_on(name, 'adaptive')))
    assert composite <= 0.002  # issue target: 2 mm RMS in the last 10 s
    assert paper > 0.1  # the paper's law: 190 mm (line), 224 mm (figure-eight)


def test_on_a_line_a_lateral_offset_is_removed_not_held():
    # omega_r = 0: the equilibria with y_e != 0 that adaptation from the tracking error alone has are gone.
    sc = dataclasses.replace(_on('line'), initial_error=TrackingError(0.0, 0.3, 0.0), duration_s=20.0)
    res = simulate(sc)
    e = res.true_error()
    y = np.abs(e[:, 1])
    assert y[-1] < 1e-3 and y[-1] < 0.5 * y[-1000]  # under 1 mm at 20 s, and still shrinking (halved in 10 s)
    assert np.max(y) <= 0.3 + 1e-9


def test_the_composite_law_never_reads_the_reference_messages_twist():
    cfg = ControllerConfig(law='composite')
    timing = TimingConfig()
    odom = InputSample(Pose2D(0.0, 0.1, 0.0), Twist2D(0.0, 0.0), 0)
    outs = []
    for twist in (Twist2D(0.5, 0.6), Twist2D(-7.0, 99.0)):
        c = TrackingController(cfg)
        for k in range(3):  # three reference poses along a line: the estimator's only input
            ref = InputSample(Pose2D(0.005 * k, 0.0, 0.0), twist, k * 10_000_000)
            odom_k = odom._replace(stamp_ns=k * 10_000_000)
            tracked = track(c, timing, CommandHistory(), k * 10_000_000, odom_k, ref, None)
        outs.append(tracked.step.command)
    assert outs[0] == outs[1]
    assert outs[0].v == pytest.approx(0.5 + KAN.kx * tracked.error.x_e, abs=0.05)
