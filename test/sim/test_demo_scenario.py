"""The demo runs a scenario and a base profile: the node arguments it builds, checked without starting them."""

from __future__ import annotations

import pytest

from unicycle_abc_ros.ros import params
from unicycle_abc_ros.ros.demo import demo_scenario, loop_processes, parser


def _params(spec) -> dict[str, str]:
    args = spec.args
    return dict(args[i + 1].split(':=', 1) for i, a in enumerate(args) if a == '-p')


def test_demo_defaults_to_the_paper_scenario_on_the_ideal_base():
    args = parser().parse_args([])
    sc = demo_scenario(args)
    plant, reference, controller = loop_processes(args, 2, sc)
    assert sc.name == 'paper' and sc.base == ''
    p, r = _params(plant), _params(reference)
    assert (r['kind'], float(r['v_r']), float(r['omega_r'])) == ('circle', 0.5, 0.6)
    # Only the start pose and the loop settings: every other plant field is the ideal default.
    assert set(p) == {
        'initial_pose.x',
        'initial_pose.y',
        'initial_pose.theta',
        'rate_hz',
        'publish_clock',
        'lockstep_wait_for_reference',
        'lockstep_min_subscribers',
    }


def test_demo_base_runs_its_own_scenario_and_every_argument_is_a_declared_parameter():
    args = parser().parse_args(['--base', 'turtlebot3_burger'])
    sc = demo_scenario(args)
    assert sc.name == 'turtlebot3_burger_circle' and sc.base == 'turtlebot3_burger'
    plant, reference, controller = loop_processes(args, 2, sc)
    p, r, c = _params(plant), _params(reference), _params(controller)
    assert float(p['linear_limiter.max_velocity']) == 0.22 and float(p['angular_limiter.max_velocity']) == 2.84
    assert int(p['odometry.ticks_per_rev']) == 4096 and float(r['v_r']) == 0.15
    assert float(c['limits.max_linear']) == 0.22
    # The controller shapes with the base's limiter, under the profile's own parameter names.
    assert float(c['linear_limiter.max_velocity']) == 0.22 and float(c['angular_limiter.max_velocity']) == 2.84
    declared = {
        'plant': {s.name for s in params.plant_specs()},
        'reference': {s.name for s in params.reference_specs()},
        'controller': {s.name for s in params.controller_specs()},
    }
    for spec in (plant, reference, controller):
        unknown = set(_params(spec)) - declared[spec.name] - {'use_sim_time'}
        assert not unknown, (spec.name, unknown)


def test_demo_base_with_another_scenario_puts_that_base_under_it():
    sc = demo_scenario(parser().parse_args(['--base', 'jackal', '--scenario', 'paper']))
    assert sc.name == 'paper' and sc.base == 'jackal'
    assert sc.plant.geometry.wheel_radius == pytest.approx(0.098)
    assert sc.controller.linear_limiter == sc.plant.linear_limiter  # the controller knows its new base


def test_demo_names_an_unknown_base():
    with pytest.raises(ValueError, match='nope'):
        demo_scenario(parser().parse_args(['--base', 'nope']))
