"""A parameter the controller does not declare is refused, by name, with the nearest known name.

rclpy drops an override for an undeclared name without a word, so before this a params file with
``gains: {kk2: 3.0}`` ran with the default k2. Refused, not warned: the controller drives a robot,
and a typo in ``limits.max_linaer`` would leave the base unlimited.
"""

from __future__ import annotations

import subprocess

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_harness import executable, ros_env

from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.paths import config_file
from unicycle_abc_ros.ros import params

pytestmark = pytest.mark.ros

TYPO_FILE = '/**:\n  ros__parameters:\n    gains: {kk2: 3.0}\n    rate_hzz: 50.0\n'


@pytest.fixture
def context(domain_id):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    yield ctx
    rclpy.shutdown(context=ctx)


def test_unknown_overrides_are_listed_with_the_nearest_declared_name(context):
    node = Node(
        'probe',
        context=context,
        parameter_overrides=[
            Parameter('gains.kk2', value=3.0),
            Parameter('gains.k1', value=2.0),
            Parameter('zzz_unrelated', value=1),
        ],
    )
    try:
        params.declare(node, params.controller_specs())
        # gains.k1 is declared (and use_sim_time, which rclpy declares itself, is never reported).
        assert params.unknown_parameters(node) == [('gains.kk2', 'gains.k2'), ('zzz_unrelated', None)]
    finally:
        node.destroy_node()


def test_a_params_file_typo_stops_the_controller_naming_the_nearest_parameters(
    tmp_path, domain_id, monkeypatch, capsys
):
    from unicycle_abc_ros.ros.controller_node import main

    typo = tmp_path / 'typo.yaml'
    typo.write_text(TYPO_FILE)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    assert main(['controller', '--ros-args', '--params-file', str(typo)]) == 1
    err = capsys.readouterr().err
    assert "'gains.kk2' (did you mean 'gains.k2'?)" in err, err
    assert "'rate_hzz' (did you mean 'rate_hz'?)" in err, err
    assert 'refused' in err


def test_a_command_line_typo_stops_the_installed_controller_with_exit_1(tmp_path, domain_id):
    # The executable as `ros2 run` starts it; a -p override is as undeclared as a params-file one.
    proc = subprocess.run(
        [executable('controller'), '--ros-args', '-p', 'limits.max_linaer:=0.22'],
        env=ros_env(domain_id),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "'limits.max_linaer' (did you mean 'limits.max_linear'?)" in proc.stderr, proc.stderr
    assert 'Traceback' not in proc.stderr


def test_the_shipped_params_file_and_a_section_for_another_node_are_not_typos(context, tmp_path):
    from unicycle_abc_ros.ros.controller_node import ControllerNode

    other = tmp_path / 'other.yaml'
    other.write_text('plant:\n  ros__parameters:\n    command_timeout: 0.3\n')  # not this node's section
    node = ControllerNode(
        context=context,
        cli_args=[
            '--ros-args',
            '--params-file',
            str(config_file('controller.yaml')),
            '--params-file',
            str(other),
            '-p',
            'use_sim_time:=false',
        ],
    )
    try:
        assert params.unknown_parameters(node) == []
    finally:
        node.destroy_node()


def test_managed_controller_refuses_to_configure_with_a_typo_and_stays_unconfigured(context, tmp_path):
    from rclpy.lifecycle import TransitionCallbackReturn

    from unicycle_abc_ros.ros.managed_controller_node import ManagedControllerNode

    typo = tmp_path / 'typo.yaml'
    typo.write_text(TYPO_FILE)
    node = ManagedControllerNode(context=context, cli_args=['--ros-args', '--params-file', str(typo)])
    try:
        assert node.trigger_configure() == TransitionCallbackReturn.FAILURE
        assert node._state_machine.current_state[1] == 'unconfigured'
        assert not node.configured
        with pytest.raises(ConfigError, match=r"'gains.kk2' \(did you mean 'gains.k2'\?\)"):
            node._configure()
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    ('executable_name', 'typo', 'nearest'),
    [
        ('plant', 'command_timeot:=0.3', 'command_timeout'),
        ('reference', 'start.xx:=1.0', 'start.x'),
    ],
)
def test_every_node_refuses_an_undeclared_override_naming_the_nearest_parameter(
    domain_id, executable_name, typo, nearest
):
    # spin_node checks every node it starts; the controller checks in configure (managed: that transition).
    proc = subprocess.run(
        [executable(executable_name), '--ros-args', '-p', typo],
        env=ros_env(domain_id),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    name = typo.split(':=')[0]
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert f"'{name}' (did you mean '{nearest}'?)" in proc.stderr, proc.stderr
    assert 'Traceback' not in proc.stderr
