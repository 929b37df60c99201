"""The ideal-base fast paths of ``simulate`` and ``simulate_batch`` equal their general paths bit for bit.

Why equality is expected: on an exact base (ideal, no command delay, odometry latency or noise)
without link delays, the controller holds at every tick a reading stamped at that tick, so the
timing model's prediction is the identity and nothing is stale; the fast paths skip exactly that
machinery and run the same arithmetic for the rest. The general path is forced with
``fast_path=False`` and every output is compared with ``==`` (NaN equal to NaN).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from unicycle_abc_ros.core import Limits, TrackingError
from unicycle_abc_ros.sim import simulator
from unicycle_abc_ros.sim.batch import BatchSpec, simulate_batch
from unicycle_abc_ros.sim.batch_plant import BatchPlant
from unicycle_abc_ros.sim.plant import OdometryConfig, PlantConfig, is_exact_base, stamps_fall_on_ticks
from unicycle_abc_ros.sim.scenario import ScenarioTiming, load_scenario
from unicycle_abc_ros.sim.simulator import simulate, takes_fast_path


def _assert_same_run(fast, general):
    assert fast.stopped == general.stopped
    for name in ('data', 'odometry', 'references', 'ground_truth'):
        a, b = getattr(fast, name), getattr(general, name)
        assert a.shape == b.shape, name
        assert np.array_equal(a, b, equal_nan=True), name


def _assert_same_batch(fast, general):
    for f in dataclasses.fields(fast):
        if f.name != 'spec':
            assert np.array_equal(getattr(fast, f.name), getattr(general, f.name), equal_nan=True), f.name


def _kanayama_paper():
    sc = load_scenario('paper')
    return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, law='kanayama'))


@pytest.mark.parametrize(
    'scenario',
    [
        load_scenario('paper'),
        load_scenario('line'),
        load_scenario('figure_eight'),
        load_scenario('paper_negative_heading'),
        _kanayama_paper(),
    ],
    ids=['paper', 'line', 'figure_eight', 'paper_negative_heading', 'kanayama'],
)
def test_fast_simulate_equals_the_general_loop_bit_for_bit(scenario):
    assert takes_fast_path(scenario)
    _assert_same_run(simulate(scenario), simulate(scenario, fast_path=False))


def test_fast_simulate_with_base_and_controller_limits_equals_the_general_loop():
    # The ideal base still clips by its own limits: the fast path must clip as the plant does.
    sc = load_scenario('paper')
    sc = dataclasses.replace(
        sc,
        plant=dataclasses.replace(sc.plant, limits=Limits(0.3, 0.8, 10.0)),
        controller=dataclasses.replace(sc.controller, limits=Limits(0.4, 1.0, 12.0)),
    )
    fast = simulate(sc)
    assert (np.abs(fast['v']) > 0.3 + 1e-12).any()  # the controller sends more than the base drives
    _assert_same_run(fast, simulate(sc, fast_path=False))


def test_fast_simulate_of_a_run_stopped_by_the_singularity_keeps_the_messages_of_that_step():
    # Unguarded law, theta_e(0) = 0 and omega_hat(0) = 0: w_bar = 0 exactly at t = 0, so the run
    # stops at its first step, after the odometry and reference of that step were received.
    sc = load_scenario('paper')
    sc = dataclasses.replace(
        sc,
        initial_error=TrackingError(0.5, 0.4, 0.0),
        controller=dataclasses.replace(sc.controller, law='adaptive_unguarded'),
    )
    fast = simulate(sc)
    assert fast.stopped and len(fast.data) == 0 and len(fast.odometry) == len(fast.references) == 1
    _assert_same_run(fast, simulate(sc, fast_path=False))


@pytest.mark.parametrize(
    'change',
    [
        {'plant': PlantConfig(odometry=OdometryConfig(latency=0.02))},
        {'plant': PlantConfig(command_delay=0.01)},
        {'plant': PlantConfig(noise_position_std=0.001)},
        {'plant': PlantConfig(motor_time_constant=0.05)},
        {'timing': ScenarioTiming(odom_delay_s=0.02)},
        {'timing': ScenarioTiming(reference_delay_s=0.02)},
        # dt = 10 000 000.5 ns: some stamps t_k + dt round to another nanosecond than t_(k+1).
        {'rate_hz': 1.0 / 0.0100000005},
    ],
    ids=['latency', 'command_delay', 'noise', 'motor_lag', 'odom_delay', 'reference_delay', 'off_tick_stamps'],
)
def test_a_scenario_with_any_effect_of_a_real_base_takes_the_general_loop(change, monkeypatch):
    sc = dataclasses.replace(load_scenario('paper'), duration_s=0.5, **change)
    assert not takes_fast_path(sc)

    def refuse(scenario):
        raise AssertionError('the fast path ran')

    monkeypatch.setattr(simulator, '_simulate_exact', refuse)
    simulate(sc)  # the general loop, or the AssertionError above


def test_the_base_profiles_take_the_general_loop_and_the_ideal_one_the_fast():
    assert not takes_fast_path(load_scenario('turtlebot3_burger_paper'))
    assert not takes_fast_path(load_scenario('jackal_circle'))
    assert is_exact_base(PlantConfig())
    assert stamps_fall_on_ticks(100.0, 3001) and not stamps_fall_on_ticks(1.0 / 0.0100000005, 3001)


# --- the batch ------------------------------------------------------------------------------------


@pytest.mark.parametrize('law', ['adaptive', 'adaptive_unguarded', 'paper_printed', 'kanayama'])
@pytest.mark.parametrize('limits', [Limits(), Limits(1.0, 1.5, 20.0)], ids=['unlimited', 'limited'])
def test_fast_batch_equals_the_general_batch_bit_for_bit(law, limits):
    rng = np.random.default_rng(3)
    n = 12
    spec = BatchSpec(
        rng.uniform(0.8, 2.0, n),
        rng.uniform(1.0, 5.0, n),
        rng.uniform(-0.5, 0.5, (n, 3)),
        rng.choice([0.5, 0.3], n),
        rng.choice([0.6, -0.4, 0.0], n),
        law=law,
        limits=limits,
        duration_s=10.0,
        plant=PlantConfig(limits=Limits(1.2, 1.2, 25.0)) if limits.max_linear < 2 else PlantConfig(),
    )
    _assert_same_batch(simulate_batch(spec), simulate_batch(spec, fast_path=False))


def test_robots_of_a_batch_with_several_references_equal_those_run_alone():
    # The reference is tabulated once per distinct (v_r, omega_r) and gathered per robot.
    rng = np.random.default_rng(8)
    n = 5
    v_r, omega_r = np.array([0.5, 0.3, 0.5, 0.2, 0.3]), np.array([0.6, 0.6, -0.3, 0.0, 0.6])
    k1, k2, e0 = rng.uniform(1, 2, n), rng.uniform(2, 4, n), rng.uniform(-0.3, 0.3, (n, 3))
    together = simulate_batch(BatchSpec(k1, k2, e0, v_r, omega_r, duration_s=5.0))
    for i in range(n):
        s = slice(i, i + 1)
        alone = simulate_batch(BatchSpec(k1[s], k2[s], e0[s], v_r[s], omega_r[s], duration_s=5.0))
        assert np.array_equal(together.final_error[i], alone.final_error[0])
        assert together.iae_true_position[i] == alone.iae_true_position[0]


def test_a_batch_with_one_real_base_takes_the_general_path(monkeypatch):
    calls = []
    step_exact = BatchPlant.step_exact

    def spy(self, *args):
        calls.append(1)
        return step_exact(self, *args)

    monkeypatch.setattr(BatchPlant, 'step_exact', spy)
    n = 2
    base = (np.full(n, 1.25), np.full(n, 3.5), np.tile([0.5, 0.4, 0.5], (n, 1)), np.full(n, 0.5), np.full(n, 0.6))
    simulate_batch(
        BatchSpec(*base, duration_s=0.5, plant=[PlantConfig(), PlantConfig(odometry=OdometryConfig(latency=0.02))])
    )
    assert calls == []
    simulate_batch(BatchSpec(*base, duration_s=0.5))
    assert len(calls) == 51  # one per step of the all-ideal batch
