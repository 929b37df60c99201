"""The launch files: their arguments, what they start, and ``ros2 launch`` end to end.

Needs ``launch`` and ``launch_ros``, which are not on PyPI: in the plain ``.venv`` this file is
skipped with that reason. It runs in a ROS 2 install or in the rosval environment
(``/work/shared/rosval``: ``. ROOT/env.sh``, then ``python -m pytest test/test_launch_files.py``);
the end-to-end test also needs ``ros2`` and ``colcon`` on PATH. What the launch files compute is
tested in the plain ``.venv`` too (``launch_support``, in test_ros_params.py).
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import signal
import subprocess
import time

import pytest

_WHY = 'launch and launch_ros are not on PyPI; run in a ROS 2 install or the rosval environment (/work/shared/rosval)'
launch = pytest.importorskip('launch', reason=_WHY)
launch_ros = pytest.importorskip('launch_ros', reason=_WHY)

from ros_harness import REPO, ros_env  # noqa: E402

from unicycle_abc_ros.ros.launch_support import base_controller_parameters, sim_nodes  # noqa: E402

LAUNCH_DIR = REPO / 'launch'


def _module(name: str):
    spec = importlib.util.spec_from_file_location(name.replace('.', '_'), LAUNCH_DIR / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _actions(name: str, **args: str):
    """What the launch file's OpaqueFunction returns for these arguments (defaults for the rest)."""
    module = _module(name)
    context = launch.LaunchContext()
    for arg, (default, _) in module.ARGUMENTS.items():
        context.launch_configurations[arg] = args.get(arg, default)
    return context, module._nodes(context)


def _nodes(actions):
    return [a for a in actions if isinstance(a, launch_ros.actions.Node)]


def _parameters(context, node) -> list:
    """The node's parameters as launch_ros evaluates them: dicts of values, and file paths as str."""
    from launch_ros.utilities import evaluate_parameters

    return [p if isinstance(p, dict) else str(p) for p in evaluate_parameters(context, node._Node__parameters)]


def test_launch_files_declare_the_documented_arguments():
    sim = {a.name for a in _module('sim.launch.py').generate_launch_description().get_launch_arguments()}
    assert sim == {
        'namespace',
        'base',
        'scenario',
        'law',
        'params_file',
        'use_sim_time',
        'record',
        'record_dir',
        'log_level',
    }
    ctl = {a.name for a in _module('controller.launch.py').generate_launch_description().get_launch_arguments()}
    assert {'namespace', 'params_file', 'base', 'odom_topic', 'cmd_vel_topic', 'stamped', 'reference', 'managed'} <= ctl


def test_sim_launch_starts_the_loop_with_the_parameters_demo_gives_it():
    context, actions = _actions('sim.launch.py', base='turtlebot3_burger', record='true', params_file='/tmp/mine.yaml')
    nodes = _nodes(actions)
    assert [n.node_executable for n in nodes] == ['plant', 'reference', 'controller', 'recorder']
    expected = sim_nodes(base='turtlebot3_burger', record_dir='bags')
    for node, spec in zip(nodes, expected, strict=True):
        parameters = _parameters(context, node)  # [the demo's parameters, then the user's file]
        assert parameters[0] == spec.parameters, node.node_executable
        assert ('/tmp/mine.yaml' in parameters) == (node.node_executable != 'recorder')
    assert (
        _parameters(context, nodes[0])[0]['linear_limiter.max_velocity'] == 0.22
    )  # the Burger's profile reached the plant


def test_controller_launch_remaps_stamps_and_takes_the_base_profile():
    context, actions = _actions(
        'controller.launch.py',
        base='turtlebot3_burger',
        odom_topic='/odom',
        cmd_vel_topic='/diff_drive_controller/cmd_vel',
    )
    controller, reference = _nodes(actions)
    assert controller.node_executable == 'controller' and reference.node_executable == 'reference'
    controller._perform_substitutions(context)
    assert dict(controller.expanded_remapping_rules) == {'odom': '/odom', 'cmd_vel': '/diff_drive_controller/cmd_vel'}
    overrides = _parameters(context, controller)[1]
    assert overrides['stamped_cmd_vel'] is True
    assert base_controller_parameters('turtlebot3_burger').items() <= overrides.items()
    _, managed = _actions('controller.launch.py', managed='true', autostart='true', reference='false')
    (node,) = _nodes(managed)
    assert isinstance(node, launch_ros.actions.LifecycleNode) and node.node_executable == 'managed_controller'
    assert len(managed) == 3  # the node and two event handlers: configure on start, activate when inactive


@pytest.mark.slow
@pytest.mark.skipif(
    shutil.which('ros2') is None or shutil.which('colcon') is None, reason='needs ros2 and colcon on PATH'
)
def test_ros2_launch_sim_converges_and_ctrl_c_ends_every_process_with_0(tmp_path, domain_id):
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from unicycle_abc_ros.ros.conversions import controller_state_from_msg, time_msg_to_sec

    ws = tmp_path / 'ws'
    (ws / 'src').mkdir(parents=True)
    shutil.copytree(
        REPO,
        ws / 'src' / 'unicycle_abc_ros',
        ignore=shutil.ignore_patterns(
            '.venv', '.git', 'build', 'install', 'log', 'bags', '__pycache__', '.pytest_cache', '.hypothesis', 'docs'
        ),
    )
    env = ros_env(domain_id)
    build = subprocess.run(
        ['colcon', 'build'], cwd=ws, env=env, capture_output=True, text=True, timeout=300, check=False
    )
    assert build.returncode == 0, build.stdout + build.stderr
    log = (tmp_path / 'launch.log').open('wb')
    proc = subprocess.Popen(
        ['sh', '-c', '. install/setup.sh && exec ros2 launch unicycle_abc_ros sim.launch.py'],
        cwd=ws,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = Node('launch_probe', context=ctx)
        states = []
        node.create_subscription(
            JointState,
            'controller_state',
            lambda m: states.append((time_msg_to_sec(m.header.stamp), controller_state_from_msg(m))),
            100,
        )
        executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        deadline = time.monotonic() + 90.0
        # The paper's criterion (Figure 2): every error below 0.02 from 8 s of loop time on; watch to 12 s.
        while time.monotonic() < deadline and not (states and states[-1][0] >= 12.0) and proc.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        late = [s for t, s in states if t >= 8.0]
        assert late, f'the loop did not reach 12 s:\n{(tmp_path / "launch.log").read_text()}'
        assert max(max(abs(s['x_e']), abs(s['y_e']), abs(s['theta_e'])) for s in late) < 0.02
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole process group
        try:
            code = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            code = proc.wait(timeout=10)
        log.close()
    out = (tmp_path / 'launch.log').read_text()
    assert code == 0, out
    for name in ('plant', 'reference', 'controller'):
        assert re.search(rf'\[{name}-\d+\]: process has finished cleanly', out), out
    assert 'process has died' not in out, out
