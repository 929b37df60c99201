"""The batched simulator reproduces the scalar simulator, robot by robot."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from unicycle_abc_ros.cli.simulate import main as simulate_main
from unicycle_abc_ros.core import Limits, TrackingError
from unicycle_abc_ros.sim.batch import BATCH_COLUMNS, BatchSpec, scenario_batch, simulate_batch
from unicycle_abc_ros.sim.scenario import load_scenario
from unicycle_abc_ros.sim.simulator import simulate


def _scalar(k1, k2, err, law='adaptive', limits=Limits(), duration=10.0):
    sc = load_scenario('paper')
    ctrl = dataclasses.replace(
        sc.controller, law=law, limits=limits, gains=dataclasses.replace(sc.controller.gains, k1=k1, k2=k2)
    )
    return simulate(dataclasses.replace(sc, controller=ctrl, initial_error=TrackingError(*err), duration_s=duration))


@pytest.mark.parametrize('law', ['adaptive', 'paper_printed', 'kanayama'])
def test_each_robot_of_a_batch_matches_the_scalar_simulator(law):
    rng = np.random.default_rng(11)
    n = 6
    k1, k2 = rng.uniform(0.8, 2.0, n), rng.uniform(1.0, 5.0, n)
    e0 = np.column_stack([rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n), rng.uniform(0.2, 0.8, n)])
    limits = Limits(max_linear=1.5, max_angular=2.0)
    spec = BatchSpec(k1, k2, e0, np.full(n, 0.5), np.full(n, 0.6), law=law, duration_s=10.0, limits=limits)
    res = simulate_batch(spec)
    for i in range(n):
        s = _scalar(k1[i], k2[i], e0[i], law=law, limits=limits)
        assert res.final_error[i] == pytest.approx([s['x_e'][-1], s['y_e'][-1], s['theta_e'][-1]], abs=1e-9)
        assert res.peak_abs_v[i] == pytest.approx(np.max(np.abs(s['v'])), rel=1e-9)
        late = s['t'] >= 8.0
        assert res.max_pos_error_after[i] == pytest.approx(
            max(np.max(np.abs(s['x_e'][late])), np.max(np.abs(s['y_e'][late]))), rel=1e-7
        )


def _numpy_trig_is_math() -> bool:
    a = np.random.default_rng(0).uniform(-4.0, 4.0, 10_000)
    return np.array_equal(np.sin(a), [math.sin(x) for x in a]) and np.array_equal(np.cos(a), [math.cos(x) for x in a])


@pytest.mark.parametrize(
    ('name', 'law', 'limits'),
    [
        ('paper', 'adaptive', Limits(0.4, 1.0, 12.0)),
        ('paper', 'kanayama', Limits(0.4, 1.0, 12.0)),
        ('line', 'adaptive', Limits()),
        ('paper_negative_heading', 'paper_printed', Limits(max_linear=0.6)),
    ],
)
def test_on_an_exact_base_a_robot_of_a_batch_equals_the_scalar_simulator_bit_for_bit(name, law, limits):
    # Both loops run core's functions (tracking_error, safe_inverse, adaptive_terms, saturate,
    # integrate_unicycle, the reference's arc), the batch on arrays and the scalar on floats, in the
    # same order; their forms agree element by element (test/core/test_core_array_forms.py), so the
    # runs agree to the bit: with saturation by the controller and by the base, and on a line (the
    # small-angle branch of the arc). A vectorised sin or cos that rounds unlike math's breaks that
    # premise, not this code: the test is skipped there.
    if not _numpy_trig_is_math():
        pytest.skip("numpy's sin and cos round unlike math's on this platform")
    sc = load_scenario(name)
    sc = dataclasses.replace(
        sc,
        duration_s=10.0,
        plant=dataclasses.replace(sc.plant, limits=Limits(0.3, 0.8, 10.0)),
        controller=dataclasses.replace(sc.controller, law=law, limits=limits),
    )
    res = simulate_batch(scenario_batch(sc, 2))
    s = simulate(sc)
    late = s['t'] >= 8.0  # scenario_batch's settle_from_s
    assert (np.abs(s['v']) > 0.3).any()  # the base clips what the controller sends
    for i in range(2):
        assert res.final_error[i].tolist() == [s['x_e'][-1], s['y_e'][-1], s['theta_e'][-1]]
        assert res.peak_abs_v[i] == np.max(np.abs(s['v'])) and res.peak_abs_omega[i] == np.max(np.abs(s['omega']))
        assert res.max_pos_error_after[i] == max(np.max(np.abs(s['x_e'][late])), np.max(np.abs(s['y_e'][late])))
        assert res.max_heading_error_after[i] == np.max(np.abs(s['theta_e'][late]))


def test_batch_of_the_paper_scenario_converges_everywhere():
    n = 50
    spec = BatchSpec(
        np.full(n, 1.25), np.full(n, 3.5), np.tile([0.5, 0.4, 0.5], (n, 1)), np.full(n, 0.5), np.full(n, 0.6)
    )
    res = simulate_batch(spec)
    assert res.converged.all()
    assert res.final_estimates == pytest.approx(np.tile([0.5, 0.6], (n, 1)), rel=0.01)


def test_batch_flags_non_finite_robots_instead_of_crashing():
    # Unguarded law, theta_e(0) = -0.5, sampled so that one robot lands exactly on w_bar = 0.
    spec = BatchSpec(
        np.array([1.25, 1.25]),
        np.array([3.5, 3.5]),
        np.array([[0.5, 0.4, 0.5], [0.5, 0.4, 0.0]]),
        np.full(2, 0.5),
        np.full(2, 0.6),
        law='adaptive_unguarded',
        duration_s=2.0,
    )
    res = simulate_batch(spec)
    assert res.finite.tolist() == [True, False]


def test_batch_rejects_mismatched_array_lengths():
    with pytest.raises(ValueError, match='N = 2'):
        BatchSpec(np.ones(2), np.ones(3), np.zeros((2, 3)), np.ones(2), np.ones(2))


def test_batch_cli_writes_one_documented_row_per_robot(tmp_path, capsys):
    out = tmp_path / 'sweep.csv'
    rc = simulate_main(
        [
            '--batch',
            '20',
            '--k1',
            '1:2',
            '--k2',
            '2:4',
            '--error-spread',
            '0.1',
            '0.1',
            '0.1',
            '--duration',
            '10',
            '--csv',
            str(out),
        ]
    )
    assert rc == 0
    assert 'robot-steps/s' in capsys.readouterr().out
    header = out.read_text().splitlines()[0].split(',')
    assert tuple(header) == BATCH_COLUMNS
    table = np.loadtxt(out, delimiter=',', skiprows=1)
    assert table.shape == (20, len(BATCH_COLUMNS))
    assert ((table[:, 0] >= 1) & (table[:, 0] <= 2)).all()


# --- per-robot gains, the base, true errors --------------------------------------------------------


def test_every_gain_may_be_per_robot_and_matches_robots_run_one_by_one():
    from unicycle_abc_ros.core import KanayamaGains

    rng = np.random.default_rng(2)
    n = 4
    e0 = np.tile([0.3, 0.2, 0.4], (n, 1))
    per_robot = {
        'gamma_omega': rng.uniform(0.5, 2, n),
        'gamma_v': rng.uniform(0.5, 2, n),
        'singularity_threshold': rng.uniform(0.05, 0.2, n),
    }
    k1, k2 = rng.uniform(1, 2, n), rng.uniform(2, 4, n)
    together = simulate_batch(BatchSpec(k1, k2, e0, np.full(n, 0.5), np.full(n, 0.6), duration_s=5.0, **per_robot))
    for i in range(n):
        one = simulate_batch(
            BatchSpec(
                k1[i : i + 1],
                k2[i : i + 1],
                e0[i : i + 1],
                np.full(1, 0.5),
                np.full(1, 0.6),
                duration_s=5.0,
                **{k: float(v[i]) for k, v in per_robot.items()},
            )
        )
        assert together.final_error[i] == pytest.approx(one.final_error[0], abs=1e-12)
    kx, ky, kt = rng.uniform(0.5, 2, n), rng.uniform(2, 6, n), rng.uniform(2, 6, n)
    kan = simulate_batch(
        BatchSpec(k1, k2, e0, np.full(n, 0.5), np.full(n, 0.6), law='kanayama', duration_s=5.0, kx=kx, ky=ky, ktheta=kt)
    )
    for i in range(n):
        one = simulate_batch(
            BatchSpec(
                k1[:1],
                k2[:1],
                e0[:1],
                np.full(1, 0.5),
                np.full(1, 0.6),
                law='kanayama',
                duration_s=5.0,
                kanayama=KanayamaGains(kx[i], ky[i], kt[i]),
            )
        )
        assert kan.final_error[i] == pytest.approx(one.final_error[0], abs=1e-12)


def test_batch_rejects_a_gain_that_is_not_positive_for_every_robot():
    with pytest.raises(ValueError, match='gamma_v must be finite and > 0'):
        BatchSpec(np.ones(2), np.ones(2), np.zeros((2, 3)), np.ones(2), np.ones(2), gamma_v=np.array([1.0, -1.0]))


def test_ideal_batch_reports_true_errors_equal_to_the_odometry_ones():
    n = 3
    spec = BatchSpec(
        np.full(n, 1.25),
        np.full(n, 3.5),
        np.tile([0.5, 0.4, 0.5], (n, 1)),
        np.full(n, 0.5),
        np.full(n, 0.6),
        duration_s=10.0,
    )
    res = simulate_batch(spec)
    # Ideal base: odometry is the truth, seen at the same instant.
    assert res.true_final_error == pytest.approx(res.final_error, abs=1e-12)
    assert res.true_max_pos_error_after == pytest.approx(res.max_pos_error_after, abs=1e-12)
    # No limits: the peak wheel speed is that of the peak command, (|v| + b/2 |omega|) / r at most.
    assert (res.peak_abs_wheel <= (res.peak_abs_v + 0.08 * res.peak_abs_omega) / 0.033 + 1e-9).all()
    assert (res.iae_true_position > 0).all() and res.table().shape == (n, len(BATCH_COLUMNS))


def test_batch_on_a_real_base_sees_odometry_and_reports_the_truth():
    from unicycle_abc_ros.sim.scenario import load_base

    n = 2
    burger = load_base('turtlebot3_burger')
    plants = (
        dataclasses.replace(burger, calibration_error=dataclasses.replace(burger.calibration_error, left_radius=0.01)),
        burger,
    )
    spec = BatchSpec(
        np.full(n, 1.25),
        np.full(n, 3.5),
        np.tile([0.05, 0.03, 0.05], (n, 1)),
        np.full(n, 0.15),
        np.full(n, 0.5),
        duration_s=20.0,
        limits=Limits(0.22, 2.84),
        plant=plants,
    )
    res = simulate_batch(spec)
    assert res.finite.all()
    # The miscalibrated robot tracks in its odometry, but truly drifts away from the reference.
    assert res.max_pos_error_after[0] < 0.02 < res.true_max_pos_error_after[0]
    assert res.true_max_pos_error_after[1] < 0.02
    assert (res.peak_abs_wheel <= 0.22 / 0.033 * 1.02 + 2.84 * 0.08 / 0.033).all()


# --- the controller's timing model: latency, rate, staleness ---------------------------------------


def _effect_plants():
    """Bases on which the timing model matters, each with other plant effects on too."""
    from unicycle_abc_ros.core.limiter import SpeedLimits
    from unicycle_abc_ros.sim.plant import CalibrationError, OdometryConfig, PlantConfig

    return [
        # 125 ms latency: not a multiple of the 10 ms step, so each reading waits for the next tick.
        PlantConfig(odometry=OdometryConfig(latency=0.125)),
        # 20 Hz odometry 30 ms late, with encoder ticks and a motor lag: ages from 30 to 80 ms.
        PlantConfig(odometry=OdometryConfig(ticks_per_rev=4096, rate_hz=20.0, latency=0.03), motor_time_constant=0.05),
        # Everything at once: speed limiter, calibration error, noise, lag, ticks, rate and latency.
        PlantConfig(
            linear_limiter=SpeedLimits(max_acceleration=2.0, min_acceleration=-2.0),
            angular_limiter=SpeedLimits(max_acceleration=3.0, min_acceleration=-3.0),
            motor_time_constant=0.03,
            calibration_error=CalibrationError(left_radius=0.01),
            noise_position_std=0.002,
            noise_heading_std=0.002,
            noise_seed=7,
            odometry=OdometryConfig(ticks_per_rev=1024, rate_hz=30.0, latency=0.02),
        ),
        # 0.6 s latency: every reading is older than max_prediction_s = 0.5 s, so it brakes throughout.
        PlantConfig(odometry=OdometryConfig(latency=0.6)),
    ]


@pytest.mark.parametrize(('law', 'compensate'), [('adaptive', True), ('adaptive', False), ('kanayama', True)])
def test_each_robot_of_a_batch_runs_the_scalar_timing_model_on_a_real_base(law, compensate):
    from unicycle_abc_ros.sim.scenario import ScenarioTiming

    plants = _effect_plants()
    n, duration = len(plants), 6.0
    sc = load_scenario('paper')
    e0 = np.tile(list(sc.initial_error), (n, 1))
    spec = BatchSpec(
        np.full(n, 1.25),
        np.full(n, 3.5),
        e0,
        np.full(n, 0.5),
        np.full(n, 0.6),
        law=law,
        duration_s=duration,
        plant=plants,
        latency_compensation=compensate,
        steady_window_s=2.0,
    )
    res = simulate_batch(spec)
    for i, plant in enumerate(plants):
        one = dataclasses.replace(
            sc,
            plant=plant,
            duration_s=duration,
            timing=ScenarioTiming(latency_compensation=compensate),
            controller=dataclasses.replace(sc.controller, law=law),
        )
        s = simulate(one)
        true = s.true_error()
        assert res.final_error[i] == pytest.approx([s['x_e'][-1], s['y_e'][-1], s['theta_e'][-1]], abs=1e-9)
        assert res.true_final_error[i] == pytest.approx(true[-1], abs=1e-9)
        late = s['t'] >= s['t'][-1] - 2.0 + 1e-9
        # The scalar records the estimates a step used (before its update): those of the window's first step.
        first = np.argmax(late)
        assert res.estimates_at_window_start[i] == pytest.approx([s['v_hat'][first], s['omega_hat'][first]], abs=1e-9)
        assert res.braked_steps[i] == np.sum(s['inputs_fresh'] == 0.0)
        assert res.iae_true_position[i] == pytest.approx(
            np.sum(np.hypot(true[:, 0], true[:, 1])) / sc.rate_hz, abs=1e-9
        )
        assert res.true_steady_rms_position[i] == pytest.approx(
            np.sqrt(np.mean(true[late, 0] ** 2 + true[late, 1] ** 2)), abs=1e-9
        )
        assert res.peak_abs_v[i] == pytest.approx(np.max(np.abs(s['v'])), abs=1e-9)
    # The 0.6 s latency robot never gets a fresh reading: it brakes at every step and never moves.
    assert res.braked_steps[3] == res.steps
    assert res.final_estimates[3] == pytest.approx([0.0, 0.0], abs=0.0)


def test_latency_compensation_removes_the_tracking_error_of_a_late_odometry():
    from unicycle_abc_ros.sim.plant import OdometryConfig, PlantConfig

    # Odometry 0.2 s late on an otherwise ideal base: compensated, the commands the controller sent
    # are what moved the robot, so the prediction is exact and it tracks as without latency;
    # uncompensated it steers on a pose 0.2 s old, which lags the truth by v_r * 0.2 = 0.1 m.
    late = PlantConfig(odometry=OdometryConfig(latency=0.2))
    kw = dict(duration_s=30.0, plant=[PlantConfig(), late])
    base = (np.full(2, 1.25), np.full(2, 3.5), np.tile([0.5, 0.4, 0.5], (2, 1)), np.full(2, 0.5), np.full(2, 0.6))
    on = simulate_batch(BatchSpec(*base, **kw))
    off = simulate_batch(BatchSpec(*base, latency_compensation=False, **kw))
    assert on.true_steady_rms_position[1] == pytest.approx(on.true_steady_rms_position[0], rel=0.2)
    assert on.true_steady_rms_position[1] < 0.002
    assert 0.05 < off.true_steady_rms_position[1] < 0.15


def _shipped_scenarios():
    from unicycle_abc_ros.paths import config_dir

    return sorted(p.stem.removeprefix('scenario_') for p in config_dir().glob('scenario_*.yaml'))


@pytest.mark.parametrize('name', _shipped_scenarios())
def test_a_shipped_scenario_runs_as_a_batch_on_its_own_base_and_timing_equal_to_simulate(name):
    from unicycle_abc_ros.errors import ConfigError
    from unicycle_abc_ros.sim.batch import scenario_batch

    sc = dataclasses.replace(load_scenario(name), duration_s=10.0)  # long enough for every base effect
    kind = dict(sc.reference).get('kind', 'circle')
    if kind == 'leader':  # a batch of followers; the composite law is simulate's only
        sc = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, law='kanayama'))
    elif kind not in ('circle', 'line'):
        with pytest.raises(ConfigError, match='a batch needs a circle or line reference'):
            scenario_batch(sc)
        return
    res = simulate_batch(scenario_batch(sc, 2))  # two identical robots: each equals the scalar run
    s = simulate(sc)
    true = s.true_error()
    for i in range(2):
        assert res.final_error[i] == pytest.approx([s['x_e'][-1], s['y_e'][-1], s['theta_e'][-1]], abs=1e-9)
        assert res.true_final_error[i] == pytest.approx(true[-1], abs=1e-9)  # the base's own odometry
        assert res.peak_abs_v[i] == pytest.approx(np.max(np.abs(s['v'])), abs=1e-9)
        assert res.braked_steps[i] == np.sum(s['inputs_fresh'] == 0.0)


def test_the_simulate_cli_batch_runs_the_scenarios_base(tmp_path, capsys):
    # The Burger scenario's base has limits, a motor lag and encoder odometry at its own rate: the
    # batch's rows must be those of that base, not of the ideal one (its true error differs from odometry's).
    csv = tmp_path / 'b.csv'
    args = [
        '--scenario',
        'turtlebot3_burger_circle',
        '--batch',
        '2',
        '--error-spread',
        '0',
        '0',
        '0',
        '--csv',
        str(csv),
    ]
    assert simulate_main(args) == 0
    capsys.readouterr()
    rows = np.genfromtxt(csv, delimiter=',', names=True)
    s = simulate(load_scenario('turtlebot3_burger_circle'))
    true = s.true_error()
    assert rows['true_x_e'][0] == pytest.approx(true[-1][0], abs=1e-9)
    assert rows['true_x_e'][0] != pytest.approx(rows['x_e'][0], abs=1e-6)
