"""analyze with ground truth: tracking as odometry sees it against true tracking, and the drift between them.

The bags are real simulator runs written into tmp_path: the paper scenario on the ideal base, and
on a base whose two wheels are both ``EPS`` larger than the nominal radius its odometry assumes.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from analysis_bags import TS, SyntheticBag, odometry
from matplotlib.figure import Figure

from unicycle_abc_ros.analysis import analyze_bag
from unicycle_abc_ros.analysis.figures import plot_error
from unicycle_abc_ros.analysis.metrics import AnalysisOptions
from unicycle_abc_ros.bags import TopicNames, open_run
from unicycle_abc_ros.cli import analyze as cli
from unicycle_abc_ros.core import Pose2D
from unicycle_abc_ros.sim.plant import CalibrationError, OdometryConfig, PlantConfig
from unicycle_abc_ros.sim.scenario import load_scenario
from unicycle_abc_ros.sim.simulator import simulate, write_bag

EPS = 0.01  # [1], the radius calibration error of both wheels
NEW_BLOCKS = ('true_errors', 'true_settling', 'drift')


def _analyze(tmp_path, *bags, extra=()):
    out = tmp_path / 'out'
    assert cli.main([*map(str, bags), '--out', str(out), '--quiet', '--no-figures', *extra]) == 0
    return json.loads((out / 'metrics.json').read_text())['runs'], out


def _plant(**changes) -> PlantConfig:
    return dataclasses.replace(PlantConfig(), **changes)


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """The paper scenario, ideal and with a radius error; each simulated, written and analysed once."""
    base = tmp_path_factory.mktemp('truth')
    paper = load_scenario('paper')
    calibrated = dataclasses.replace(paper, plant=_plant(calibration_error=CalibrationError(EPS, EPS, 0.0)))
    out = {}
    for name, scenario in (('ideal', paper), ('radius', calibrated)):
        result = simulate(scenario)
        bag = write_bag(result, base / name)
        res = analyze_bag(bag, name, TopicNames(), AnalysisOptions())
        out[name] = (result, bag, res)
    return out


def _close(a, b, tol):
    """``a`` and ``b`` (nested metric dicts) agree to ``tol`` in every number."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _close(a[k], b[k], tol)
    elif isinstance(a, float) or isinstance(b, float):
        assert a is not None and b is not None and abs(a - b) <= tol, (a, b)
    else:
        assert a == b


def test_simulated_bag_carries_the_plant_truth_every_step(runs):
    result, bag, _ = runs['radius']
    with open_run(bag) as run:
        truth = [rec for _, rec in run.records(['ground_truth'])]
        odom = [rec for _, rec in run.records(['odom'])]
    assert len(truth) == len(result.data)
    # The pose is the SimResult's truth (x, y, theta), stamped at each step; odom is what the base reported.
    k = len(truth) - 1
    assert truth[k].stamp_ns == round(result['t'][k] * 1e9)
    assert (truth[k].pose.x, truth[k].pose.y) == (result['x'][k], result['y'][k])
    assert math.hypot(odom[k].pose.x - truth[k].pose.x, odom[k].pose.y - truth[k].pose.y) > 0.1
    # Its twist is the plant's true body twist: (1 + EPS) times what the odometry measured.
    assert truth[k].twist.v == pytest.approx((1 + EPS) * odom[k].twist.v, rel=1e-9)


def test_bag_without_ground_truth_analyses_exactly_as_before(runs, tmp_path):
    result, _, with_truth = runs['radius']
    bag = write_bag(dataclasses.replace(result, ground_truth=None), tmp_path / 'no_truth')
    plain = analyze_bag(bag, 'radius', TopicNames(), AnalysisOptions()).metrics.to_dict()
    assert not any(block in plain for block in NEW_BLOCKS)
    assert 'ground_truth' not in plain['samples']
    # Every metric of the bag without ground truth is, bit for bit, the one with it.
    full = with_truth.metrics.to_dict()
    for block in NEW_BLOCKS:
        full.pop(block)
    full['samples'] = {k: v for k, v in full['samples'].items() if not k.startswith('ground_truth')}
    full['bag'] = plain['bag']
    assert plain == full


def test_ideal_base_true_tracking_equals_tracking_as_odometry_sees_it(runs):
    # The ideal base reports its true pose as odometry, at the same stamps: the two error blocks agree.
    m = runs['ideal'][2].metrics.to_dict()
    _close(m['true_errors'], m['errors'], 1e-12)
    _close(m['true_settling'], m['settling'], 1e-12)
    assert m['drift']['position_m'] == {'rms': 0.0, 'max_abs': 0.0}
    assert m['drift']['samples'] == m['samples']['odom']


def test_radius_error_is_invisible_to_odometry_but_not_to_the_truth(runs):
    # The base turns commands into wheel speeds with the nominal radius and integrates its odometry
    # with it too, so odometry sees an ideal unicycle that does exactly what it is told: the loop it
    # closes is the ideal one, and tracking as odometry sees it is the ideal run's (to round-off).
    ideal, radius = runs['ideal'][2].metrics.to_dict(), runs['radius'][2].metrics.to_dict()
    _close(radius['errors'], ideal['errors'], 1e-9)
    assert radius['errors']['steady_position_rms_m'] < 1e-3
    # The truth drives 1 % faster with the same curvature (v and omega both scale by 1 + EPS), so it
    # runs ahead of the reference along the circle: 0.13 m RMS over the last 10 s (derived below).
    assert radius['true_errors']['steady_position_rms_m'] > 100 * radius['errors']['steady_position_rms_m']
    assert radius['true_settling']['position_s'] is None  # the truth never settles into the 20 mm band


def _heading_turned(result) -> np.ndarray:
    """Theta(t): the heading the odometry turned since the start, unwrapped [rad], at each odom message."""
    th = np.unwrap(result.odometry[:, 4])
    return th - th[0]


def test_radius_error_heading_drift_is_epsilon_times_the_heading_turned(runs):
    # Both wheels EPS larger: the true omega = r (1 + EPS)(w_r - w_l) / b = (1 + EPS) times the
    # odometry's, from the same wheel angles, at every instant (continuous encoders, no lag). So
    # theta_true - theta_0 = (1 + EPS)(theta_odom - theta_0) exactly, and the heading drift is
    # EPS * Theta with Theta the heading turned: about 0.6 rad/s * 30 s + 0.5 rad = 18.5 rad,
    # 0.185 rad. Theta grows monotonically, so the maximum is the final value.
    result, _, res = runs['radius']
    turned = _heading_turned(result)
    assert turned[-1] == pytest.approx(18.5, abs=0.01)
    assert res.metrics.drift.heading_rad.max_abs == pytest.approx(EPS * turned[-1], rel=1e-9)


def test_radius_error_position_drift_is_the_chord_of_the_heading_drift(runs):
    # After the transient both the odometry and the truth move on circles of radius R = v_r / omega_r
    # (the true twist is (1 + EPS) times the odometry's, so its curvature omega / v is the same). A
    # point on such a circle is its centre plus R times the unit normal at its heading, so the drift is
    # |c_true - c_odom + R (n(theta_true) - n(theta_odom))| = 2 R sin(EPS Theta / 2) up to the offset of
    # the two centres that the first seconds leave (a few mm): 2 * 0.833 * sin(0.0925) = 0.154 m at 30 s.
    # Odometry is on the reference (0.6 mm), so the true error in the last 10 s is that drift too.
    result, _, res = runs['radius']
    m = res.metrics.to_dict()
    radius = 0.5 / 0.6  # [m], the paper's circle
    chord = 2 * radius * np.sin(EPS * _heading_turned(result) / 2)
    assert m['drift']['final_m'] == pytest.approx(chord[-1], abs=0.01)
    assert m['drift']['position_m']['max_abs'] == pytest.approx(chord[-1], abs=0.01)
    t = result.odometry[:, 0]
    last = t >= t[-1] - 10.0 + 1e-9
    steady = float(np.sqrt(np.mean(chord[last] ** 2)))
    assert m['true_errors']['steady_position_rms_m'] == pytest.approx(steady, abs=0.01)


def test_drift_is_taken_at_the_odom_stamp_not_at_its_arrival(tmp_path):
    # Odometry delivered 50 ms late on an otherwise exact base: each reading is the truth at its stamp,
    # so the drift is round-off; compared at arrival it would be v * 50 ms = 25 mm on the circle.
    scenario = dataclasses.replace(
        load_scenario('paper'), duration_s=3.0, plant=_plant(odometry=OdometryConfig(latency=0.05))
    )
    bag = write_bag(simulate(scenario), tmp_path / 'latency')
    (m,), _ = _analyze(tmp_path, bag)
    assert m['drift']['position_m']['max_abs'] < 1e-9
    assert m['drift']['samples'] == m['samples']['odom']


def _renamed_truth_bag(path):
    """11 samples, 10 ms apart: reference still at the origin, odom 0.1 m behind it, the truth 0.3 m
    behind it on ``/sim/truth``: x_e = 0.1 m as odometry sees it, 0.3 m true, a drift of 0.2 m."""
    bag = SyntheticBag(path, topics={'odom', 'reference'})
    bag.types['truth'] = 'nav_msgs/msg/Odometry'
    bag.conn['truth'] = bag.w.add_connection('/sim/truth', 'nav_msgs/msg/Odometry', typestore=TS)
    for k in range(11):
        t_ns = 10_000_000 * k
        bag.reference(t_ns, t_ns, Pose2D(0.0, 0.0, 0.0))
        bag.odom(t_ns, t_ns, Pose2D(-0.1, 0.0, 0.0))
        bag.write('truth', t_ns, odometry(t_ns, Pose2D(-0.3, 0.0, 0.0)))
    return bag.close()


def test_ground_truth_topic_option_names_the_truth_topic(tmp_path):
    bag = _renamed_truth_bag(tmp_path / 'renamed')
    (m,), _ = _analyze(tmp_path, bag, extra=['--ground-truth-topic', '/sim/truth'])
    assert m['errors']['x_e_m']['max_abs'] == pytest.approx(0.1, abs=1e-12)
    assert m['true_errors']['x_e_m']['max_abs'] == pytest.approx(0.3, abs=1e-12)
    assert m['drift']['position_m']['rms'] == pytest.approx(0.2, abs=1e-12)
    assert m['samples']['ground_truth_aligned'] == 11
    # Without the option the default name `ground_truth` is not in the bag, which is fine: no truth.
    (plain,), _ = _analyze(tmp_path / 'plain', bag)
    assert not any(block in plain for block in NEW_BLOCKS)


def test_named_ground_truth_topic_that_is_missing_exits_1_naming_the_option(tmp_path, capsys):
    bag = _renamed_truth_bag(tmp_path / 'renamed')
    assert cli.main([str(bag), '--out', str(tmp_path / 'out'), '--quiet', '--ground-truth-topic', '/nope']) == 1
    err = capsys.readouterr().err
    assert err.startswith('analyze: error: ')
    assert "topic '/nope' for ground_truth is not in the bag" in err
    assert '--ground-truth-topic' in err
    assert 'Traceback' not in err


def test_report_shows_true_rows_and_a_dash_for_a_bag_without_ground_truth(runs, tmp_path):
    _, with_truth, _ = runs['radius']
    without = _renamed_truth_bag(tmp_path / 'no_truth')  # no `ground_truth` topic under the default name
    _, out = _analyze(tmp_path, with_truth, without, extra=['--label', 'radius', '--label', 'none'])
    report = (out / 'report.md').read_text()
    row = next(line for line in report.splitlines() if line.startswith('| true steady-state RMS position error'))
    cells = [c.strip() for c in row.strip('|').split('|')]
    assert float(cells[1]) == pytest.approx(0.13, abs=0.01) and cells[2] == '-'
    assert '| odometry drift from the truth, max [m] |' in report
    assert 'as odometry sees it' in report and 'true tracking' in report


def test_plot_error_overlays_the_true_error_when_the_run_has_it(runs):
    ax = Figure().add_subplot()
    plot_error(ax, [runs['radius'][2]], 'x_e')
    labels = ax.get_legend_handles_labels()[1]
    assert labels == ['radius', 'radius true']
    ax = Figure().add_subplot()
    res = runs['radius'][2]
    plot_error(ax, [res._replace(series=res.series._replace(truth=res.series.truth[:0]))], 'x_e')
    assert ax.get_legend_handles_labels()[1] == ['radius']
