"""The batched simulator reproduces the scalar simulator, robot by robot."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from unicycle_abc_ros.core import Limits, TrackingError
from unicycle_abc_ros.sim.batch import BATCH_COLUMNS, BatchSpec, simulate_batch
from unicycle_abc_ros.sim.cli import main as simulate_main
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


def test_batch_of_the_paper_scenario_converges_everywhere():
    n = 50
    spec = BatchSpec(np.full(n, 1.25), np.full(n, 3.5), np.tile([0.5, 0.4, 0.5], (n, 1)), np.full(n, 0.5), np.full(n, 0.6))
    res = simulate_batch(spec)
    assert res.converged.all()
    assert res.final_estimates == pytest.approx(np.tile([0.5, 0.6], (n, 1)), rel=0.01)


def test_batch_flags_non_finite_robots_instead_of_crashing():
    # Unguarded law, theta_e(0) = -0.5, sampled so that one robot lands exactly on w_bar = 0.
    spec = BatchSpec(
        np.array([1.25, 1.25]), np.array([3.5, 3.5]), np.array([[0.5, 0.4, 0.5], [0.5, 0.4, 0.0]]),
        np.full(2, 0.5), np.full(2, 0.6), law='adaptive_unguarded', duration_s=2.0,
    )  # fmt: skip
    res = simulate_batch(spec)
    assert res.finite.tolist() == [True, False]


def test_batch_rejects_mismatched_array_lengths():
    with pytest.raises(ValueError, match='N = 2'):
        BatchSpec(np.ones(2), np.ones(3), np.zeros((2, 3)), np.ones(2), np.ones(2))


def test_batch_cli_writes_one_documented_row_per_robot(tmp_path, capsys):
    out = tmp_path / 'sweep.csv'
    rc = simulate_main(['--batch', '20', '--k1', '1:2', '--k2', '2:4', '--error-spread', '0.1', '0.1', '0.1',
                        '--duration', '10', '--csv', str(out)])  # fmt: skip
    assert rc == 0
    assert 'robot-steps/s' in capsys.readouterr().out
    header = out.read_text().splitlines()[0].split(',')
    assert tuple(header) == BATCH_COLUMNS
    table = np.loadtxt(out, delimiter=',', skiprows=1)
    assert table.shape == (20, len(BATCH_COLUMNS))
    assert ((table[:, 0] >= 1) & (table[:, 0] <= 2)).all()
