"""replay: the recorded inputs through the core law reproduce the recorded commands, and a changed command is caught."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from analysis_bags import SyntheticBag, write_closed_loop

from unicycle_abc_ros.analysis import replay
from unicycle_abc_ros.cli import replay as replay_cli
from unicycle_abc_ros.core import ControllerConfig, Limits
from unicycle_abc_ros.core.types import Pose2D, Twist2D

REPO = Path(__file__).resolve().parents[2]
LIVE = REPO / 'bags' / 'reference_live'


def test_replay_of_a_core_closed_loop_deviates_by_zero(tmp_path, capsys):
    # The bag was produced by core.TrackingController itself, with the reference one sample
    # older than the odom (as when it arrives just after the timer) and three braking steps.
    # Picking the exact messages by their stamps reproduces every command to rounding: the bag
    # stores the heading as a quaternion, so the yaw read back differs from the one used by ~1e-16.
    bag = write_closed_loop(tmp_path / 'loop', steps=400)
    res = replay.replay_bag(bag)
    assert (res.steps, res.braking_steps, res.tracking_steps) == (400, 3, 397)
    assert max(*res.max_cmd_deviation, *res.max_estimate_deviation, *res.max_raw_deviation) < 1e-12
    assert (res.inputs_missing, res.commands_unpaired) == (0, 0)
    assert replay_cli.main([str(bag)]) == 0
    assert 'OK: max deviation' in capsys.readouterr().out


def test_an_unstamped_command_logged_after_the_next_steps_state_is_still_paired_with_its_own_step(tmp_path):
    # The recorder can log one step's cmd_vel (a Twist, no stamp) after the next step's
    # controller_state (seen in a lockstep demo: 8 steps unpaired, 1.4e-2 m/s "deviation"). Each
    # step takes the command nearest to what replay computed among those logged around its state.
    bag = write_closed_loop(tmp_path / 'late', steps=300, late_cmd=frozenset({100, 150, 151, 200}))
    res = replay.replay_bag(bag)
    assert (res.inputs_missing, res.commands_unpaired) == (0, 0)
    assert max(*res.max_cmd_deviation, *res.max_estimate_deviation) < 1e-12
    # After a stall the recorder took nine steps' commands, then their nine states (as seen).
    bag = write_closed_loop(tmp_path / 'burst', steps=300, burst=range(120, 129))
    res = replay.replay_bag(bag)
    assert (res.inputs_missing, res.commands_unpaired) == (0, 0)
    assert max(*res.max_cmd_deviation, *res.max_estimate_deviation) < 1e-12
    # The recorder stalled 80 ms between one step's command and its state (as seen).
    bag = write_closed_loop(tmp_path / 'stall', steps=300, stall_at=150)
    res = replay.replay_bag(bag)
    assert (res.inputs_missing, res.commands_unpaired) == (0, 0)
    assert max(*res.max_cmd_deviation, *res.max_estimate_deviation) < 1e-12
    # A late command that was changed is still found changed (its own is the nearest, 1e-4 off;
    # a neighbour's differs by a step's change of u1, about 1e-3 here).
    bag = write_closed_loop(tmp_path / 'late_tampered', steps=300, late_cmd=frozenset({150}), tamper={150: 1e-4})
    res = replay.replay_bag(bag)
    assert res.max_cmd_deviation[0] == pytest.approx(1e-4, rel=1e-6) and res.commands_unpaired == 0


def test_replay_with_the_newest_reference_instead_of_the_used_one_would_deviate(tmp_path):
    # The same loop, but its controller_state claims the reference of the odom's own instant:
    # replay then feeds a different reference than the one behind the recorded command, and the
    # deviation is far above rounding. This is what picking messages by stamp guards against.
    bag = write_closed_loop(tmp_path / 'lag0', steps=200, reference_lag=1, claim_lag=0)
    res = replay.replay_bag(bag)
    assert res.max_cmd_deviation[0] > 1e-4


def test_replay_uses_recorded_parameters_including_limits_and_baseline(tmp_path):
    # Kanayama reads the reference twist; tight wheel limits saturate and freeze adaptation.
    cfg = ControllerConfig(law='kanayama', limits=Limits(max_wheel=8.0))
    bag = write_closed_loop(tmp_path / 'kan', steps=200, config=cfg, stamped_cmd=True)
    res = replay.replay_bag(bag)
    assert res.law == 'kanayama'
    assert res.max_deviation < 1e-12


def test_replay_reports_a_changed_command_and_exits_1(tmp_path, capsys):
    bag = write_closed_loop(tmp_path / 'tampered', steps=200, tamper={150: 1e-3})
    res = replay.replay_bag(bag)
    assert res.max_cmd_deviation[0] == pytest.approx(1e-3, rel=1e-6)
    assert res.max_cmd_deviation[1] < 1e-12
    out_json = tmp_path / 'replay.json'
    assert replay_cli.main([str(bag), '--tolerance', '1e-6', '--json', str(out_json)]) == 1
    assert 'MISMATCH' in capsys.readouterr().out
    assert json.loads(out_json.read_text())['max_deviation'] == pytest.approx(1e-3, rel=1e-6)
    # A tolerance above the change accepts it.
    assert replay_cli.main([str(bag), '--tolerance', '2e-3']) == 0


def test_replay_without_controller_config_is_a_clear_error(tmp_path, capsys):
    bag = SyntheticBag(tmp_path / 'nocfg', topics={'odom', 'reference', 'cmd_vel', 'controller_state'})
    bag.odom(0, 0, Pose2D(0.0, 0.0, 0.0))
    bag.reference(0, 0, Pose2D(0.0, 0.0, 0.0))
    bag.cmd(1, Twist2D(0.0, 0.0))
    bag.state(1, 1, inputs_fresh=1.0)
    path = bag.close()
    assert replay_cli.main([str(path)]) == 1
    err = capsys.readouterr().err
    assert 'replay: error:' in err and 'controller_config' in err and 'Traceback' not in err


def test_replay_of_the_shipped_live_bag_deviates_by_about_zero():
    assert (LIVE / 'metadata.yaml').exists(), f'{LIVE} is missing: it ships with the repository (bags/README.md)'
    res = replay.replay_bag(LIVE)
    assert res.tracking_steps > 1000
    assert res.inputs_missing == 0
    assert res.max_deviation < 1e-9


def test_replay_of_a_simulate_bag_deviates_by_about_zero(tmp_path):
    # The simulator's bags carry the same topics as a live run; replay must agree with them too.
    import dataclasses

    from unicycle_abc_ros.sim.scenario import load_scenario
    from unicycle_abc_ros.sim.simulator import simulate, write_bag

    scenario = dataclasses.replace(load_scenario('paper'), duration_s=5.0)
    bag = write_bag(simulate(scenario), tmp_path / 'sim')
    res = replay.replay_bag(bag)
    assert res.tracking_steps == 501
    assert res.max_deviation < 1e-9


def test_last_step_whose_input_came_after_the_recording_stopped_is_reported_not_failed(tmp_path, capsys):
    bag = write_closed_loop(tmp_path / 'cut', steps=100, omit_odom=frozenset({99}))
    res = replay.replay_bag(bag)
    assert (res.cut_off, res.inputs_missing) == (1, 0)
    assert replay_cli.main([str(bag)]) == 0
    assert '1 last steps not replayed' in capsys.readouterr().out


def test_step_whose_input_is_missing_mid_bag_fails_the_replay(tmp_path, capsys):
    bag = write_closed_loop(tmp_path / 'hole', steps=100, omit_odom=frozenset({50}))
    res = replay.replay_bag(bag)
    # The step without its odom is not replayed; the next one restarts from the recorded estimates,
    # so the remaining steps are still checked (and agree), but the replay is incomplete.
    assert (res.cut_off, res.inputs_missing) == (0, 1)
    assert res.max_deviation < 1e-12
    assert replay_cli.main([str(bag)]) == 1
    assert 'INCOMPLETE' in capsys.readouterr().out
