"""The headless simulator against the paper's Simulation Studies (Figures 2-6).

Expected values and why:
- Errors below 0.02 from 8 s on: Figure 2 shows x_e, y_e and theta_e settled well before
  10 s; the orientation loop alone has poles at s^2 + k1 s + 1 = 0, i.e. -0.625 +- 0.78j,
  whose envelope e^{-0.625 t} is below 1 % of its start by 7.4 s.
- omega_hat within 1 % of 0.6 and v_hat within 1 % of 0.5 at 30 s: Figure 6, and Prop. 1's
  LaSalle argument (omega_tilde -> 0); v_hat -> v_r since y_e, z -> 0 forces sin-term balance.
- Commands: u2(0) = k1 theta_e(0) + omega_hat(0) = 0.625 and u2 -> omega_r = 0.6; u1(0) =
  0.9249 by hand (test_core_laws) and u1 -> v_r = 0.5. Figure 5 shows both inside
  [0.4, 1.0] m/s and [0.5, 0.9] rad/s, with no reversal and no spike.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from unicycle_abc_ros import contract
from unicycle_abc_ros.cli.simulate import main as simulate_main
from unicycle_abc_ros.sim.scenario import load_scenario
from unicycle_abc_ros.sim.simulator import simulate, summarize, write_bag


@pytest.fixture(scope='module')
def paper():
    return simulate(load_scenario('paper'))


def test_paper_scenario_matches_the_published_setup():
    sc = load_scenario('paper')
    assert sc.reference == {
        'kind': 'circle',
        'v_r': 0.5,
        'omega_r': 0.6,
        'start_x': 0.0,
        'start_y': 0.0,
        'start_theta': 0.0,
    }
    assert tuple(sc.initial_error) == (0.5, 0.4, 0.5)
    assert (sc.controller.gains.k1, sc.controller.gains.k2) == (1.25, 3.5)
    assert (sc.controller.estimator.v_hat0, sc.controller.estimator.omega_hat0) == (0.0, 0.0)
    assert (sc.duration_s, sc.rate_hz, sc.controller.law) == (30.0, 100.0, 'adaptive')


def test_paper_run_starts_from_the_published_errors(paper):
    assert (paper['x_e'][0], paper['y_e'][0], paper['theta_e'][0]) == pytest.approx((0.5, 0.4, 0.5), abs=1e-12)


def test_paper_errors_stay_below_two_centimetres_from_eight_seconds(paper):
    late = paper['t'] >= 8.0
    for name in ('x_e', 'y_e', 'theta_e'):
        assert np.max(np.abs(paper[name][late])) < 0.02, name


def test_paper_estimates_converge_to_the_true_reference_velocities(paper):
    assert paper['omega_hat'][-1] == pytest.approx(0.6, rel=0.01)
    assert paper['v_hat'][-1] == pytest.approx(0.5, rel=0.01)


def test_paper_commands_stay_in_figure_5_range(paper):
    assert paper['v'][0] == pytest.approx(0.9249, abs=1e-4)
    assert paper['omega'][0] == pytest.approx(0.625, abs=1e-12)
    assert 0.4 <= paper['v'].min() and paper['v'].max() <= 1.0
    assert 0.5 <= paper['omega'].min() and paper['omega'].max() <= 0.9
    assert paper['v'][-1] == pytest.approx(0.5, abs=0.01)
    assert paper['omega'][-1] == pytest.approx(0.6, abs=0.01)


def test_paper_run_never_enters_the_singularity_band(paper):
    # w_bar = u2 stays near 0.6 > threshold 0.1, so the guarded law is the derived law throughout.
    assert paper['w_bar'].min() > 0.5


def test_negative_initial_heading_crosses_w_bar_zero_within_about_a_second():
    sc = load_scenario('paper_negative_heading')
    res = simulate(sc)
    crossing = res['t'][np.argmax(res['w_bar'] > 0)]
    assert res['w_bar'][0] == pytest.approx(-0.625)
    assert 0.3 < crossing < 1.5


def test_guarded_law_converges_through_the_singularity_from_negative_heading():
    res = simulate(load_scenario('paper_negative_heading'))
    late = res['t'] >= 8.0
    for name in ('x_e', 'y_e', 'theta_e'):
        assert np.max(np.abs(res[name][late])) < 0.02, name
    assert res['omega_hat'][-1] == pytest.approx(0.6, rel=0.01)
    assert res['v_hat'][-1] == pytest.approx(0.5, rel=0.01)
    assert np.isfinite(res.data).all()


@pytest.mark.parametrize('rate', [100.0, 1000.0])
def test_unguarded_law_blows_up_at_the_crossing_and_worse_with_finer_sampling(rate):
    # With the exact 1/w_bar the u1 spike scales like 1/w_bar^2 at the sample nearest the
    # crossing; sampling finer lands nearer zero. The guarded form's peak does not move.
    sc = dataclasses.replace(load_scenario('paper_negative_heading'), duration_s=3.0, rate_hz=rate)
    unguarded = simulate(
        dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, law='adaptive_unguarded'))
    )
    guarded = simulate(sc)
    assert np.max(np.abs(unguarded['v'])) > 50 * np.max(np.abs(guarded['v']))
    assert np.max(np.abs(guarded['v'])) < 3.0


def test_straight_line_reference_stays_bounded_inside_the_band():
    res = simulate(load_scenario('line'))
    assert np.isfinite(res.data).all()
    assert np.max(np.abs(res['v'])) < 3.0 and np.max(np.abs(res['omega'])) < 3.0
    assert abs(res['w_bar'][-1]) < 0.1  # omega_r = 0: w_bar -> 0, the band is where it lives
    assert abs(res['theta_e'][-1]) < 0.01  # the orientation loop does not need Assumption 1


def test_kanayama_baseline_tracks_the_paper_reference():
    sc = load_scenario('paper')
    res = simulate(dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, law='kanayama')))
    late = res['t'] >= 8.0
    assert max(np.max(np.abs(res[n][late])) for n in ('x_e', 'y_e', 'theta_e')) < 0.02


def test_summary_reports_the_paper_figures(paper):
    s = summarize(paper)
    assert max(s.max_abs_error_after) < 0.02
    assert s.final_estimates == pytest.approx((0.5, 0.6), rel=0.01)
    assert s.true_velocities == (0.5, 0.6)


def test_sim_bag_holds_the_live_topics_stamped_in_sim_time(paper, tmp_path):
    bag = write_bag(paper, tmp_path / 'run')
    assert (bag / 'metadata.yaml').is_file()
    assert list(bag.glob('*.mcap'))
    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types == {'/' + t: m for t, m in contract.TOPIC_TYPES.items()}
        counts = {c.topic.lstrip('/'): c.msgcount for c in reader.connections}
        assert counts[contract.TOPIC_ODOM] == len(paper['t']) == 3001
        assert counts[contract.TOPIC_CONTROLLER_CONFIG] == 1
        assert reader.start_time == 0 and reader.duration == 30_000_000_001
        conns = [c for c in reader.connections if c.topic == '/' + contract.TOPIC_CONTROLLER_STATE]
        _, t_ns, raw = next(reader.messages(connections=conns))
        msg = reader.deserialize(raw, conns[0].msgtype)
        assert tuple(msg.name) == contract.CONTROLLER_STATE_FIELDS
        assert msg.position[:3] == pytest.approx((0.5, 0.4, 0.5))
        cfg_conn = [c for c in reader.connections if c.topic == '/' + contract.TOPIC_CONTROLLER_CONFIG]
        _, _, raw = next(reader.messages(connections=cfg_conn))
        cfg = json.loads(reader.deserialize(raw, 'std_msgs/msg/String').data)
        assert cfg['gains']['k1'] == 1.25 and cfg['rate_hz'] == 100.0


def test_simulate_cli_writes_a_bag_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / 'bag'
    assert simulate_main(['--scenario', 'paper', '--out', str(out), '--duration', '2']) == 0
    assert 'omega_hat' in capsys.readouterr().out
    assert simulate_main(['--scenario', 'paper', '--out', str(out), '--duration', '2']) == 1
    assert 'refusing to overwrite' in capsys.readouterr().err


def test_simulate_cli_reports_an_unknown_scenario_without_traceback(capsys):
    assert simulate_main(['--scenario', 'nope', '--no-bag']) == 1
    err = capsys.readouterr().err
    assert 'no scenario' in err and 'Traceback' not in err


def test_simulate_cli_json_summary(capsys):
    assert simulate_main(['--scenario', 'paper', '--no-bag', '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['final_estimates'] == pytest.approx([0.5, 0.6], rel=0.01)
