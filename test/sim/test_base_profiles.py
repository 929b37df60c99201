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
    # The controller shapes its command with the base's limiter (the scenario inherits the profile's),
    # so from rest on no command it sends asks more than the base's acceleration.
    assert sc.controller.linear_limiter == lin and sc.controller.angular_limiter == ang
    if np.isfinite(lin.max_acceleration):
        assert np.max(np.abs(np.diff(np.r_[0.0, r['v']]))) / dt <= lin.max_acceleration * (1 + 1e-12)
        assert np.max(np.abs(np.diff(np.r_[0.0, r['omega']]))) / dt <= ang.max_acceleration * (1 + 1e-12)
    assert np.all(r['saturation_scale'][r['inputs_fresh'] == 1.0] == 1.0)  # never saturated: no frozen estimates
    assert steady_rms_position(r) < 0.01


def test_the_paper_circle_on_a_burger_falls_behind_with_estimates_within_what_the_base_can_drive():
    # v_r = 0.5 m/s against the Burger's 0.22: every command is scaled down and the robot falls
    # behind the reference for good. The hedge keeps adapting on what the law could influence:
    # omega_hat still learns omega_r, and v_hat stops at the base's top speed (its default bound).
    r = simulate(load_scenario('turtlebot3_burger_paper'))
    fresh = r['inputs_fresh'] == 1.0
    assert np.all(r['saturation_scale'][fresh][1:] < 1.0)
    assert np.max(np.abs(r['v_hat'])) <= 0.22 and r['v_hat'][-1] == 0.22
    assert abs(r['omega_hat'][-1] - 0.6) < 0.01
    assert np.max(np.abs(r['v'])) <= 0.22 + 1e-12
    err = r.true_error()
    assert np.hypot(err[-1, 0], err[-1, 1]) > 0.5
