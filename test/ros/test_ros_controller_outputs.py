"""Fast tests of what the controller publishes, in one process and one executor: stamped commands, wheel
speeds through the wheel geometry, and diagnostics.

Each test has its own ROS domain and its own rclpy context (the ``probe`` fixture), and every wait is bounded.
"""

from __future__ import annotations

import time

import pytest
from geometry_msgs.msg import TwistStamped
from probe_harness import REFERENCE_POSE, nonzero
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from unicycle_abc_ros.core import Twist2D
from unicycle_abc_ros.ros.controller_node import ControllerNode

pytestmark = pytest.mark.ros


def test_stamped_commands_carry_the_node_clock(probe):
    probe.add(ControllerNode, params={'stamped_cmd_vel': True})
    stamps: list[float] = []
    probe.node.create_subscription(
        TwistStamped,
        'cmd_vel',
        lambda m: stamps.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec - time.time()),
        10,
    )
    assert probe.spin_until(lambda: len(stamps) >= 20, 15.0)
    # Stamp minus receipt time (both system clock): fresh, not zero, not from the future.
    assert all(-0.5 < age < 0.01 for age in stamps)


def test_wheel_outputs_are_the_command_through_the_wheel_geometry(probe):
    from std_msgs.msg import Float64MultiArray

    from unicycle_abc_ros.core import WheelGeometry, wheel_speeds

    geometry = {'geometry.wheel_radius': 0.05, 'geometry.wheel_separation': 0.3}
    probe.add(
        ControllerNode,
        params={
            **geometry,
            'joint_group_topic': 'wheel_controller/commands',
            'wheel_joint_names': ['l', 'r'],
            'stamped_cmd_vel': True,  # so that each wheel message can be matched to its command by stamp
        },
    )
    cmds: dict[tuple[int, int], Twist2D] = {}
    joints: dict[tuple[int, int], JointState] = {}
    groups: list[list[float]] = []

    def key(msg) -> tuple[int, int]:
        return msg.header.stamp.sec, msg.header.stamp.nanosec

    probe.node.create_subscription(
        TwistStamped, 'cmd_vel', lambda m: cmds.__setitem__(key(m), Twist2D(m.twist.linear.x, m.twist.angular.z)), 100
    )
    probe.node.create_subscription(JointState, 'wheel_speeds', lambda m: joints.__setitem__(key(m), m), 100)
    probe.node.create_subscription(
        Float64MultiArray, 'wheel_controller/commands', lambda m: groups.append(list(m.data)), 100
    )
    probe.feed()
    moving = lambda: [k for k, c in cmds.items() if nonzero(c) and k in joints]  # noqa: E731
    assert probe.spin_until(lambda: len(moving()) >= 10 and groups and any(groups[-1]), 15.0)
    geometry = WheelGeometry(0.05, 0.3)
    for k in moving():
        assert list(joints[k].name) == ['l', 'r']
        assert list(joints[k].velocity) == pytest.approx(list(wheel_speeds(cmds[k], geometry)), rel=1e-12)
    # The group command is the same [left, right] pair, unstamped: it matches one of the commands.
    assert any(groups[-1] == pytest.approx(list(wheel_speeds(c, geometry)), rel=1e-12) for c in cmds.values())


def test_diagnostics_warn_while_braking_and_are_ok_while_tracking(probe):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    probe.add(ControllerNode)
    statuses: list = []
    probe.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: statuses.extend(m.status), 10)
    # No inputs at all: every step in the first second brakes.
    assert probe.spin_until(lambda: bool(statuses), 5.0)
    assert statuses[-1].level == DiagnosticStatus.WARN and 'no odom received yet' in statuses[-1].message
    # Robot on the reference with the estimates at the truth: the law is exact, nothing to warn about.
    probe.nodes[-1].set_parameters(
        [Parameter('estimator.v_hat0', value=0.5), Parameter('estimator.omega_hat0', value=0.6)]
    )
    probe.call(probe.node.create_client(Trigger, '/controller/reset'), Trigger.Request())
    probe.feed(robot=REFERENCE_POSE)
    n = len(statuses)
    assert probe.spin_until(lambda: len(statuses) > n + 1, 5.0)  # one full second of tracking
    assert statuses[-1].level == DiagnosticStatus.OK, statuses[-1].message


def test_the_command_never_changes_faster_than_the_bases_limiter_and_the_brake_ramps_down(probe):
    # linear_limiter / angular_limiter, the base profile's names: the node shapes what it publishes,
    # so the base has nothing left to limit, and a brake on stale odometry ramps down within them.
    a, rate = 0.5, 50.0
    limiter = {
        f'{axis}_limiter.{b}_acceleration': s * a
        for axis in ('linear', 'angular')
        for b, s in (('max', 1), ('min', -1))
    }
    probe.add(ControllerNode, params={**limiter, 'rate_hz': rate, 'stamped_cmd_vel': True})
    cmds: dict[int, tuple[float, float]] = {}

    def on_cmd(m) -> None:
        cmds[m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec] = (m.twist.linear.x, m.twist.angular.z)

    probe.node.create_subscription(TwistStamped, 'cmd_vel', on_cmd, 100)
    feed = probe.feed()
    assert probe.spin_until(lambda: any(v > 0.3 for v, _ in cmds.values()), 15.0)
    feed.odom_on = False
    stop_ns = max(cmds)
    last = lambda: cmds[max(cmds)]  # noqa: E731
    assert probe.spin_until(lambda: max(cmds) > stop_ns and last() == (0.0, 0.0), 15.0)
    series = [cmds[k] for k in sorted(cmds)]
    step = a / rate * (1 + 1e-9)
    assert abs(series[0][0]) <= step and abs(series[0][1]) <= step  # from rest
    for (v0, w0), (v1, w1) in zip(series, series[1:]):
        assert abs(v1 - v0) <= step and abs(w1 - w0) <= step
    braking = [c for k, c in sorted(cmds.items()) if k > stop_ns and c != (0.0, 0.0)]
    assert len(braking) > 5  # the stop took several steps: shaped, not a jump to zero
