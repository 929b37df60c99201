"""Parameters are generated from the core dataclasses, validated as a whole set, and shipped in config/."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import rclpy
import yaml
from rclpy.context import Context
from rclpy.node import Node

from unicycle_abc_ros import parameters
from unicycle_abc_ros.core import ControllerConfig, Gains, Limits
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.ros import params
from unicycle_abc_ros.sim.plant import PlantConfig

CONFIG = Path(__file__).resolve().parents[2] / 'config'


def _flat(obj, prefix=''):
    """Independent flattening of a dataclass instance: dataclasses.asdict, then dotted keys."""
    out = {}
    items = dataclasses.asdict(obj).items() if dataclasses.is_dataclass(obj) else obj.items()
    for key, val in items:
        name = prefix + key
        if isinstance(val, dict):
            out.update(_flat(val, name + '.'))
        elif hasattr(val, '_fields'):
            out.update({f'{name}.{k}': v for k, v in val._asdict().items()})
        else:
            out[name] = val
    return out


@pytest.mark.parametrize(
    ('specs', 'instance'),
    [(params.controller_specs, ControllerConfig()), (params.plant_specs, PlantConfig())],
    ids=['controller', 'plant'],
)
def test_every_core_config_field_is_a_parameter_with_the_core_default(specs, instance):
    declared = {s.name: s.default for s in specs()}
    expected = _flat(instance)
    assert expected.items() <= declared.items()


def test_reference_parameters_cover_every_generator_field():
    from unicycle_abc_ros.core import CircleReference, FigureEightReference

    declared = {s.name: s.default for s in params.reference_specs()}
    for gen in (CircleReference(), FigureEightReference()):
        assert _flat(gen).items() <= declared.items()


@pytest.mark.parametrize('specs', [params.controller_specs, params.plant_specs, params.reference_specs])
def test_every_parameter_says_what_breaks_and_its_default_is_in_range(specs):
    for spec in specs():
        assert len(spec.description) > 20, spec.name
        if spec.range is not None:
            lo, hi = spec.range
            assert lo <= spec.default <= hi, spec.name
        params.descriptor(spec)  # builds, with the right type


def test_shell_settings_that_cannot_change_while_running_are_read_only():
    ro = {s.name for s in params.controller_specs() if s.read_only}
    assert ro == {
        'rate_hz',
        'stamped_cmd_vel',
        'wheel_joint_names',
        'joint_group_topic',
        'executor',
        'trigger',
        'path_rate_hz',
        'reference_type',
    }
    assert all(s.read_only for s in params.plant_specs() + params.reference_specs())


def test_whole_set_builds_the_core_config():
    values = {s.name: s.default for s in params.controller_specs()}
    values.update({'gains.k1': 2.0, 'limits.max_wheel': 6.4})
    config = params.controller_config_from_values(values)
    assert config.gains == Gains(k1=2.0) and config.limits == Limits(max_wheel=6.4)


def test_whole_set_is_rejected_with_the_core_reason():
    # Each value is in its own range, but together they contradict: v_hat0 = 0 lies outside [1, 2].
    values = {s.name: s.default for s in params.controller_specs()}
    values.update({'estimator.v_hat_min': 1.0, 'estimator.v_hat_max': 2.0})
    with pytest.raises(ConfigError, match=r'v_hat0=0.0 must lie in \[v_hat_min, v_hat_max\]'):
        params.controller_config_from_values(values)


def test_unknown_reference_kind_is_rejected_naming_the_valid_ones():
    values = {s.name: s.default for s in params.reference_specs()}
    values['kind'] = 'spiral'
    with pytest.raises(ConfigError, match='circle, line, figure_eight'):
        params.reference_from_values(values)


def _yaml_params(path: Path) -> dict:
    data = yaml.safe_load(path.read_text())
    return _flat(data['/**']['ros__parameters'])


@pytest.mark.parametrize(
    ('name', 'specs'),
    [('controller', params.controller_specs), ('plant', params.plant_specs), ('reference', params.reference_specs)],
)
def test_shipped_yaml_lists_every_parameter_with_its_default(name, specs):
    shipped = _yaml_params(CONFIG / f'{name}.yaml')
    declared = {s.name: s.default for s in specs()}
    assert shipped == declared


@pytest.fixture
def context(domain_id):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    yield ctx
    rclpy.shutdown(context=ctx)


def test_params_file_overrides_reach_the_core_config(context, tmp_path):
    from unicycle_abc_ros.ros.controller_node import ControllerNode

    override = tmp_path / 'tb3.yaml'
    override.write_text('/**:\n  ros__parameters:\n    gains:\n      k1: 2.0\n    limits:\n      max_linear: 0.22\n')
    node = ControllerNode(
        context=context,
        cli_args=['--ros-args', '--params-file', str(CONFIG / 'controller.yaml'), '--params-file', str(override)],
    )
    try:
        assert node.config.gains == Gains(k1=2.0, k2=3.5)
        assert node.config.limits == Limits(max_linear=0.22)
        assert math.isinf(node.config.limits.max_wheel)
        desc = node.describe_parameter('gains.k1')
        assert desc.floating_point_range[0].to_value == 100.0 and 'k1' in desc.description
        assert node.describe_parameter('rate_hz').read_only
    finally:
        node.destroy_node()


@pytest.mark.parametrize('name', ['plant', 'reference'])
def test_shipped_yaml_loads_through_rcl_into_the_node(context, name):
    from unicycle_abc_ros.ros.plant_node import PlantNode
    from unicycle_abc_ros.ros.reference_node import ReferenceNode

    cls, specs = {'plant': (PlantNode, params.plant_specs), 'reference': (ReferenceNode, params.reference_specs)}[name]
    node = cls(context=context, cli_args=['--ros-args', '--params-file', str(CONFIG / f'{name}.yaml')])
    try:
        assert params.values_of(node, specs()) == {s.name: s.default for s in specs()}
    finally:
        node.destroy_node()


def test_node_with_an_invalid_params_file_exits_1_with_the_reason(tmp_path, domain_id, monkeypatch, capsys):
    from unicycle_abc_ros.ros.controller_node import main

    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    estimator:\n      v_hat_max: -1.0\n')
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    assert main(['controller', '--ros-args', '--params-file', str(bad)]) == 1
    assert 'v_hat0=0.0 must lie in' in capsys.readouterr().err


def test_declaring_a_field_without_description_is_an_error():
    @dataclasses.dataclass(frozen=True)
    class Undocumented:
        mystery: float = 1.0

    with pytest.raises(ConfigError, match="'mystery' has no description"):
        parameters.specs_of(Undocumented)


def test_a_bound_the_declaration_excludes_passes_rclpy_but_the_set_is_refused_with_the_range(context):
    from rclpy.parameter import Parameter

    from unicycle_abc_ros.ros.controller_node import ControllerNode

    node = ControllerNode(context=context)
    try:
        desc = node.describe_parameter('limits.max_linear')
        assert desc.floating_point_range[0].from_value == 0.0 and '(0, inf]' in desc.additional_constraints
        result = node.set_parameters([Parameter('limits.max_linear', value=0.0)])[0]
        assert not result.successful
        assert 'max_linear must be a number > 0, i.e. in (0, inf]' in result.reason, result.reason
        assert math.isinf(node.config.limits.max_linear)  # the old set stays in force
    finally:
        node.destroy_node()


def test_a_node_declares_exactly_the_generated_parameters(context):
    node = Node('probe', context=context)
    try:
        values = params.declare(node, params.plant_specs())
        assert set(values) == {s.name for s in params.plant_specs()}
        assert params.plant_config_from_values(values) == PlantConfig()
    finally:
        node.destroy_node()


def test_plant_model_parameters_have_ranges_and_a_bad_set_is_rejected_with_the_core_reason():
    specs = {s.name: s for s in params.plant_specs()}
    assert specs['odometry.latency'].range == (0.0, 10.0)
    assert specs['linear_limiter.min_acceleration'].range == (-math.inf, 0.0)
    assert specs['odometry.ticks_per_rev'].default == 0 and isinstance(specs['odometry.ticks_per_rev'].default, int)
    values = {s.name: s.default for s in params.plant_specs()}
    values['angular_limiter.max_acceleration'] = 0.0  # in its range, but the base could never turn
    with pytest.raises(ConfigError, match='min_acceleration < 0 < max_acceleration'):
        params.plant_config_from_values(values)
    values = {s.name: s.default for s in params.plant_specs()} | {'calibration_error.separation': 0.7}
    with pytest.raises(ConfigError, match='calibration_error.separation'):
        params.plant_config_from_values(values)


def test_base_profiles_are_plant_parameter_files():
    declared = {s.name for s in params.plant_specs()}
    for path in sorted(CONFIG.glob('base_*.yaml')):
        assert set(_yaml_params(path)) <= declared, path.name


# --- the launch files' parameters are demo's (launch_support; the launch files themselves: test_launch_files.py)


def test_launch_nodes_get_exactly_the_arguments_demo_gives_its_processes():
    import argparse

    from unicycle_abc_ros.ros import demo
    from unicycle_abc_ros.ros.launch_support import launch_node, sim_nodes

    nodes = sim_nodes(base='turtlebot3_burger', law='kanayama')
    args = argparse.Namespace(scenario=None, base='turtlebot3_burger', law='kanayama', real_time=False, record=None)
    # demo's own readers are the controller and its observer; a launch has no observer: one fewer.
    specs = demo.loop_processes(args, 1, demo.demo_scenario(args))
    assert [n.executable for n in nodes] == ['plant', 'reference', 'controller']
    for node, spec in zip(nodes, specs, strict=True):
        rules = spec.args[spec.args.index('--ros-args') + 1 :][1::2]
        # Each -p name:=value, its value read as YAML (as rcl reads it), and nothing else.
        assert node.parameters == {r.split(':=')[0]: yaml.safe_load(r.split(':=')[1]) for r in rules}
    assert nodes[2].parameters['law'] == 'kanayama'
    assert nodes[0].parameters['odometry.rate_hz'] == 30.0  # the Burger's profile, as demo passes it
    with pytest.raises(ConfigError, match='only -p'):
        launch_node('x', ['--ros-args', '-r', 'a:=b'])


def test_launch_parameters_are_declared_by_the_nodes_they_go_to():
    from unicycle_abc_ros.ros.launch_support import base_controller_parameters, controller_nodes, sim_nodes

    declared = {
        'plant': {s.name for s in params.plant_specs()},
        'reference': {s.name for s in params.reference_specs()},
        'controller': {s.name for s in params.controller_specs()},
    }
    for node in sim_nodes(base='jackal', record_dir=None):
        assert set(node.parameters) - {'use_sim_time'} <= declared[node.executable], node.executable
    overrides, reference = controller_nodes(base='turtlebot3_burger')
    assert set(overrides) - {'use_sim_time'} <= declared['controller']
    assert set(reference.parameters) - {'use_sim_time'} <= declared['reference']
    assert reference.parameters['v_r'] == 0.15  # the Burger's own scenario, inside its limits
    # The controller takes the base's limits, as tune --base does: the Burger's 0.22 m/s and 2.84 rad/s.
    burger = base_controller_parameters('turtlebot3_burger')
    assert burger['limits.max_linear'] == 0.22 and burger['limits.max_angular'] == 2.84
    assert burger['geometry.wheel_radius'] == 0.033
    assert math.isclose(burger['limits.max_wheel'], 0.22 / 0.033)  # no wheel limit in the profile: v_max / r
