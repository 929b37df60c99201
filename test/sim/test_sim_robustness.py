"""The robustness study: its CLI writes what it documents, and each effect does what physics predicts."""

from __future__ import annotations

import csv
import dataclasses

import numpy as np
import pytest

from unicycle_abc_ros.cli.robustness import main
from unicycle_abc_ros.core.types import EstimatorConfig
from unicycle_abc_ros.sim.batch import BatchSpec, simulate_batch
from unicycle_abc_ros.sim.plant import PlantConfig
from unicycle_abc_ros.sim.robustness import EFFECTS, ROBUSTNESS_COLUMNS, run_study

_BY_NAME = {e.name: e for e in EFFECTS}


def _paper_robot(**changes):
    """One robot from the paper's start on the paper's circle, at the paper's gains."""
    return BatchSpec(
        np.full(1, 1.25), np.full(1, 3.5), np.array([[0.5, 0.4, 0.5]]), np.full(1, 0.5), np.full(1, 0.6), **changes
    )


def _rows(name, values, duration=20.0, starts=1):
    """Grid rows of one effect at ``values``, both laws, no bisection: {(law, magnitude): row}."""
    effect = dataclasses.replace(_BY_NAME[name], values=tuple(values))
    rows, _ = run_study([effect], starts=starts, duration_s=duration, bisect=0, stream=_Null())
    return {(r['law'], r['magnitude']): r for r in rows}


class _Null:
    def write(self, _text):
        pass

    def flush(self):
        pass


def test_cli_writes_the_documented_csv_table_and_figure_with_a_progress_bar(tmp_path, capsys):
    out, fig = tmp_path / 'rob', tmp_path / 'fig' / 'robustness.png'
    rc = main(
        [
            '--out',
            str(out),
            '--figure',
            str(fig),
            '--effects',
            'noise_position',
            'latency',
            '--points',
            '2',
            '--starts',
            '2',
            '--duration',
            '40',
            '--bisect',
            '1',
        ]
    )
    assert rc == 0
    captured = capsys.readouterr()
    assert '100.0%' in captured.err  # the bar ends full, on stderr
    assert 'latency: breaks at' in captured.out
    with (out / 'robustness.csv').open() as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == ROBUSTNESS_COLUMNS
        rows = list(reader)
    grid = [r for r in rows if r['stage'] == 'grid']
    # 2 effects x 2 magnitudes x 2 laws; each row aggregates the 2 starts.
    assert len(grid) == 8 and {r['starts'] for r in grid} == {'2'}
    # latency's grid (0, 0.55 s) brackets the breakdown; one halving tries 0.275 s (fine, compensated).
    assert [float(r['magnitude']) for r in rows if r['stage'] == 'bisect'] == [pytest.approx(0.275)]
    md = (out / 'robustness.md').read_text()
    assert (
        '## Where the adaptive law breaks down' in md and '| odometry latency (compensated) | 275 ms | 550 ms |' in md
    )
    assert fig.stat().st_size > 10_000


def test_cli_rejects_an_empty_study():
    assert main(['--starts', '0']) == 1


def test_zero_magnitude_of_every_effect_reproduces_the_ideal_run():
    # Each effect at 0 (noise, latency with and without compensation, motor lag, radius error) is the
    # ideal base; the one start is the paper's error, so every zero row is the plain paper run.
    ideal = simulate_batch(_paper_robot(duration_s=20.0))
    for name in ('noise_position', 'noise_heading', 'latency', 'latency_uncompensated', 'motor_tau', 'radius_error'):
        row = _rows(name, [0.0])[('adaptive', 0.0)]
        assert row['steady_rms_true_m'] == ideal.true_steady_rms_position[0], name
        assert row['iae_true_m_s'] == ideal.iae_true_position[0], name
        assert not row['broken']


def test_odometry_noise_is_filtered_by_the_loop_and_never_breaks_it():
    # The loop responds to noise through gains of order 1/s at 100 Hz: the true error stays well
    # below the noise it is fed (a low-pass of white noise), and the estimates do not drift.
    rows = _rows('noise_position', [0.0, 0.02])
    for law in ('adaptive', 'kanayama'):
        noisy = rows[(law, 0.02)]
        assert rows[(law, 0.0)]['steady_rms_true_m'] < noisy['steady_rms_true_m'] < 0.5 * 0.02
        assert not noisy['broken']


def test_compensated_latency_is_invisible_until_max_prediction_then_the_robot_brakes():
    # Ideal base: the commands the controller sent are what moved the robot, so carrying a 0.3 s old
    # reading along them is exact. Past max_prediction_s = 0.5 s every reading is stale on arrival:
    # the controller brakes at every step, the wheels never turn, the error is the reference's run.
    rows = _rows('latency', [0.0, 0.3, 0.55], duration=40.0)
    assert rows[('adaptive', 0.3)]['steady_rms_true_m'] == pytest.approx(
        rows[('adaptive', 0.0)]['steady_rms_true_m'], rel=0.2
    )
    # (Not equal: the robot waits 0.3 s for its first reading, so its transient starts later.)
    late = rows[('adaptive', 0.55)]
    assert late['broken'] and 'brakes on stale odometry' in late['reason'] and late['peak_wheel_rad_s'] == 0.0


def test_uncompensated_latency_leaves_a_steady_error_of_v_r_times_the_latency():
    # Steering on a pose L old, the robot settles L behind: the error is v_r * L = 0.5 * 0.1 = 50 mm.
    rows = _rows('latency_uncompensated', [0.1], duration=30.0)
    for law in ('adaptive', 'kanayama'):
        assert rows[(law, 0.1)]['steady_rms_true_m'] == pytest.approx(0.05, rel=0.05)


def test_odometry_slower_than_max_prediction_brakes_between_readings():
    # At 5 Hz the reading is at most 0.2 s old and carried exactly: as the ideal run. At 1 Hz it
    # ages past max_prediction_s = 0.5 s for half of every period, and the controller brakes.
    rows = _rows('odometry_rate', [1.0, 5.0])
    ideal = _rows('latency', [0.0])[('adaptive', 0.0)]
    assert rows[('adaptive', 5.0)]['steady_rms_true_m'] == pytest.approx(ideal['steady_rms_true_m'], rel=1e-6)
    slow = rows[('adaptive', 1.0)]
    assert slow['broken'] and 'brakes on stale odometry' in slow['reason'] and slow['braked_s'] > 5.0


def test_a_plus_two_percent_radius_error_drifts_the_truth_unseen_by_odometry():
    # Both wheels 2 % larger: the base drives (1 + e) v and (1 + e) omega for each command, the same
    # circle but 2 % faster, while its encoder odometry (nominal radius) reports the commanded motion.
    # The controller tracks its odometry perfectly; the true robot leads the reference by the angle
    # e omega_r t, a chord of 2 R sin(e omega_r t / 2) with R = v_r / omega_r.
    plant = _BY_NAME['radius_error'].apply(PlantConfig(), 0.02)
    res = simulate_batch(_paper_robot(duration_s=20.0, plant=plant))
    t = np.arange(1001, 2001) * 0.01  # the last 10 s
    chord = 2 * (0.5 / 0.6) * np.sin(0.02 * 0.6 * t / 2)
    assert res.max_pos_error_after[0] < 0.01  # odometry: tracked
    # (10 %: the lead also accrues, at other speeds, during the transient of the first seconds.)
    assert res.true_steady_rms_position[0] == pytest.approx(np.sqrt(np.mean(chord**2)), rel=0.1)
    assert res.final_estimates[0] == pytest.approx([0.5, 0.6], abs=0.01)  # the estimates are right


def test_a_controller_that_knows_the_base_limiter_holds_at_a_quarter_of_a_metre_per_second_squared():
    # The study's controller shapes with its base's limiter, brakes within its acceleration and
    # hedges its estimates: at 0.25 m/s^2 (the robot needs ~4 s to reach the 0.93 m/s the law first
    # asks for; unaware of the limiter, v_hat ran to 1e7 m/s at 0.5) the adaptive law converges from
    # the paper's start and a drawn one (the one that limit-cycled without the braking curve), with
    # unbiased estimates.
    rows = _rows('acceleration_limit', [0.25], duration=40.0, starts=2)
    held = rows[('adaptive', 0.25)]
    assert not held['broken'], held['reason']
    assert abs(held['v_hat_bias_m_s']) < 0.01 and abs(held['omega_hat_bias_rad_s']) < 0.01


def test_a_limiter_the_controller_does_not_know_winds_the_estimates_up():
    # The limiter only in the base, the estimates adapting on the raw errors: the errors the law
    # integrates while the base accelerates are not parameter error, and v_hat runs away. The
    # hedge alone, with the base's limiter unknown to the controller, cannot see it either.
    plant = _BY_NAME['acceleration_limit'].apply(PlantConfig(), 0.25)
    for anti_windup in ('off', 'hedge'):
        res = simulate_batch(
            _paper_robot(duration_s=30.0, plant=plant, estimator=EstimatorConfig(anti_windup=anti_windup))
        )
        assert not (res.finite[0] and abs(res.final_estimates[0, 0] - 0.5) < 1.0), anti_windup


def test_a_motor_lag_of_a_fifth_of_a_second_leaves_the_steady_state_alone():
    # On the circle the wheel targets are constant once converged, and a first-order lag passes a
    # constant target unchanged: the lag only slows the transient.
    rows = _rows('motor_tau', [0.0, 0.2], duration=40.0)
    for law in ('adaptive', 'kanayama'):
        assert not rows[(law, 0.2)]['broken']
        assert rows[(law, 0.2)]['steady_rms_true_m'] < 2 * rows[(law, 0.0)]['steady_rms_true_m'] + 1e-6
