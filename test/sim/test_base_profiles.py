"""Each base profile has a scenario that fits it, and the paper's circle does not fit a Burger.

"Fits" means the law's commands stay within the base's own limits (its speed limiter's velocity
and acceleration limits) with no saturation, so the estimates never freeze and what differs from
the ideal run is the base's dynamics and odometry, not a clipped command.
"""

from __future__ import annotations

import numpy as np
import pytest

from unicycle_abc_ros.sim.scenario import base_names, load_scenario
from unicycle_abc_ros.sim.simulator import simulate, steady_rms_position

#: base profile -> the scenario that lies inside its limits
FITTING = {'ideal': 'paper', 'turtlebot3_burger': 'turtlebot3_burger_circle', 'jackal': 'jackal_circle'}


def test_every_base_profile_has_a_fitting_scenario():
    assert set(base_names()) == set(FITTING)


@pytest.mark.parametrize(('base', 'name'), [(b, n) for b, n in FITTING.items() if b != 'ideal'])
def test_a_base_scenario_stays_within_the_base_limits_and_tracks(base, name):
    sc = load_scenario(name)
    assert sc.base == base
    r = simulate(sc)
    lin, ang = sc.plant.linear_limiter, sc.plant.angular_limiter
    dt = 1.0 / sc.rate_hz
    assert np.max(np.abs(r['v'])) < lin.max_velocity and np.max(np.abs(r['omega'])) < ang.max_velocity
    if np.isfinite(lin.max_acceleration):  # the first step starts from rest: the limiter ramps it
        assert np.max(np.abs(np.diff(r['v'][1:]))) / dt < lin.max_acceleration
    assert np.all(r['saturation_scale'][r['inputs_fresh'] == 1.0] == 1.0)  # never saturated: no frozen estimates
    assert steady_rms_position(r) < 0.01


def test_the_paper_circle_on_a_burger_falls_behind_with_frozen_estimates():
    # v_r = 0.5 m/s against the Burger's 0.22: every command is scaled down, so adaptation freezes
    # at v_hat(0) = omega_hat(0) = 0 and the robot falls behind the reference for good.
    r = simulate(load_scenario('turtlebot3_burger_paper'))
    fresh = r['inputs_fresh'] == 1.0
    assert np.all(r['saturation_scale'][fresh][1:] < 1.0)
    assert np.all(r['v_hat'] == 0.0) and np.all(r['omega_hat'] == 0.0)
    assert np.max(np.abs(r['v'])) <= 0.22 + 1e-12
    err = r.true_error()
    assert np.hypot(err[-1, 0], err[-1, 1]) > 0.5
