"""Following a leader seen through a sensor, headless (config/scenario_follow.yaml): the targets and a lost target.

The leader is a base on the follower's plant model driven through the maneuvers profile; the
follower sees it at 30 Hz, 50 ms late, with 5 mm / 5 mrad noise. The yardstick is the leader's true
pose at the follow time; the means are over the run after its first 10 s.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from unicycle_abc_ros.paths import config_dir
from unicycle_abc_ros.sim.scenario import Perception, load_scenario
from unicycle_abc_ros.sim.simulator import simulate


def _errors(result) -> np.ndarray:
    after = result['t'] >= 10.0
    return np.hypot(result['x'] - result['x_r'], result['y'] - result['y_r'])[after]


def _with_law(scenario, law: str, twist: str = 'message'):
    return dataclasses.replace(
        scenario, controller=dataclasses.replace(scenario.controller, law=law, reference_twist=twist)
    )


@pytest.fixture(scope='module')
def follow():
    return load_scenario('follow')


def test_composite_follows_the_leader_within_6mm_mean_and_1p5x_kanayama_told_its_twist(follow):
    composite = _errors(simulate(follow))
    told = _errors(simulate(_with_law(follow, 'kanayama', 'message')))
    assert composite.mean() <= 0.006, composite.mean()
    assert composite.mean() <= 1.5 * told.mean(), (composite.mean(), told.mean())
    assert composite.max() <= 0.030, composite.max()


def test_the_papers_law_does_not_follow_the_leader(follow):
    # Its adaptation assumes a constant twist (Assumption 1): the maneuvers break it, as README states.
    assert _errors(simulate(_with_law(follow, 'adaptive'))).mean() > 0.05


@pytest.mark.parametrize('target_timeout_s', [0.5, 0.2])
def test_a_lost_target_brakes_within_the_limits_never_toward_a_stale_pose_and_resumes_without_a_jump(
    tmp_path, target_timeout_s
):
    text = (config_dir() / 'scenario_follow.yaml').read_text()
    text += (
        'plant:\n'
        '  linear_limiter: {max_acceleration: 1.0, min_acceleration: -1.0}\n'
        '  angular_limiter: {max_acceleration: 2.0, min_acceleration: -2.0}\n'
    )
    path = tmp_path / 'scenario_follow_lost.yaml'
    path.write_text(text)
    base = load_scenario(path)
    lost_from, lost_to = 30.0, 33.0
    scenario = dataclasses.replace(
        base, perception=dataclasses.replace(base.perception, outages=((lost_from, lost_to),))
    )
    assert isinstance(scenario.perception, Perception)
    r = simulate(scenario)
    t, v, w, fresh = r['t'], r['v'], r['omega'], r['inputs_fresh']
    dt = 1.0 / scenario.rate_hz
    last_seen = r.references[r.references[:, 0] < lost_from, 0].max()  # the last pose's stamp [s]
    braking = np.flatnonzero((t > lost_from) & (fresh == 0.0))
    assert braking.size, 'never braked'
    k0 = braking[0]
    timeout = scenario.controller.follow.target_timeout_s
    assert t[k0] <= last_seen + timeout + 2 * dt  # brakes within target_timeout_s of the last pose's stamp
    assert t[k0] > last_seen + timeout - 2 * dt  # and not before
    returned = r.references[r.references[:, 0] >= lost_to, 1].min()  # the first pose's arrival [s]
    back = k0 + int(np.argmax(fresh[k0:] == 1.0))  # the first tracking step after the loss
    assert back > k0 and t[back] >= returned - 1e-9  # it waits for a pose that arrived
    during = np.arange(k0, back)
    # Not one command toward the stale pose: each one only slows down, toward rest, on both axes.
    assert np.all(np.abs(v[during][1:]) <= np.abs(v[during][:-1]) + 1e-12)
    assert np.all(np.abs(w[during][1:]) <= np.abs(w[during][:-1]) + 1e-12)
    assert np.all(v[during] * v[k0 - 1] >= 0.0) and np.all(w[during] * w[k0 - 1] >= 0.0)
    assert v[during][-1] == 0.0 and w[during][-1] == 0.0  # at rest before the target is back
    # Within the braking distance of the base's 1 m/s^2 from the speed it had.
    v0 = abs(v[k0 - 1])
    travelled = np.hypot(np.diff(r['x'][during]), np.diff(r['y'][during])).sum()
    assert travelled <= v0 * v0 / (2.0 * 1.0) + 2 * v0 * dt, (travelled, v0)
    # The resume: the follow time moved on from where it was held, so the reference pose never jumps.
    after = np.flatnonzero(t >= t[k0])
    steps = np.hypot(np.diff(r['x_r'][after]), np.diff(r['y_r'][after]))
    assert steps.max() <= 1.2 * 0.5 * 2 * dt + 1e-3, steps.max()
    assert t[back] <= returned + 0.1  # and takes it up at once
    # And it recovers: the last 10 s within the target's mean.
    tail = t >= t[-1] - 10.0
    assert np.hypot(r['x'] - r['x_r'], r['y'] - r['y_r'])[tail].mean() <= 0.006
    assert math.isfinite(travelled)


@pytest.mark.parametrize('twist', ['message', 'estimated'])
def test_each_follower_of_a_batch_is_the_scalar_simulation(follow, twist):
    # The follow reference comes from the leader's samples alone, so the batch computes it once.
    from unicycle_abc_ros.sim.batch import scenario_batch, simulate_batch
    from unicycle_abc_ros.sim.simulator import steady_rms_position

    scenario = _with_law(follow, 'kanayama', twist)
    batch = simulate_batch(scenario_batch(scenario, 3))
    one = simulate(scenario)
    e = np.hypot(one['x'] - one['x_r'], one['y'] - one['y_r'])
    for i in range(3):
        assert batch.true_steady_rms_position[i] == pytest.approx(steady_rms_position(one), rel=1e-9, abs=1e-12)
        assert batch.iae_true_position[i] == pytest.approx(e.sum() / scenario.rate_hz, rel=1e-9)
        assert batch.braked_steps[i] == int((one['inputs_fresh'] == 0.0).sum()) > 0  # the wait at the start


def test_the_batch_refuses_to_follow_with_the_composite_law_saying_why(follow):
    from unicycle_abc_ros.errors import ConfigError
    from unicycle_abc_ros.sim.batch import scenario_batch

    with pytest.raises(ConfigError, match='composite adapts corrections the batch lacks; simulate without --batch'):
        scenario_batch(follow, 2)
