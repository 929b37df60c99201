"""The managed controller: lifecycle transitions over DDS, and nothing moves the robot after deactivate.

The process test drives the installed ``managed_controller`` through lifecycle_msgs' ChangeState
and GetState services, exactly what ``ros2 lifecycle set/get`` calls, while this test feeds odom
and reference at 100 Hz the whole time (so an ungated timer or subscription would show up as
commands). The in-process tests cover the error transition and cleanup.
"""

from __future__ import annotations

import time

import pytest
from geometry_msgs.msg import Twist, TwistStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import Odometry
from probe_harness import REFERENCE_POSE, ROBOT_POSE, Probe
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.qos import QoSProfile, ReliabilityPolicy

from unicycle_abc_ros.core import Twist2D
from unicycle_abc_ros.ros.conversions import odometry_msg, time_msg_to_ns
from unicycle_abc_ros.ros.managed_controller_node import ManagedControllerNode

pytestmark = pytest.mark.ros

WAIT_S = 20.0  # bound on any one wait; a loaded 2-core machine starts a node in 2-5 s
SILENCE_S = 1.0  # 100 control periods at 100 Hz: an ungated timer would publish ~100 commands


class _Driver:
    """The test node: feeds odom and reference, records cmd_vel, calls the lifecycle services."""

    def __init__(self, node, executor) -> None:
        self.node, self.executor = node, executor
        self.cmds: list[tuple[int, Twist2D]] = []  # (stamp [ns], command), in arrival order
        odom = node.create_publisher(Odometry, 'odom', 10)
        ref = node.create_publisher(Odometry, 'reference', 10)

        def feed() -> None:
            stamp = node.get_clock().now().to_msg()
            odom.publish(odometry_msg(ROBOT_POSE, Twist2D(0.0, 0.0), stamp, 'odom', 'base_link'))
            ref.publish(odometry_msg(REFERENCE_POSE, Twist2D(0.5, 0.6), stamp, 'odom', 'reference_link'))

        node.create_timer(0.01, feed)
        node.create_subscription(
            TwistStamped,
            'cmd_vel',
            lambda m: self.cmds.append((time_msg_to_ns(m.header.stamp), Twist2D(m.twist.linear.x, m.twist.angular.z))),
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE),
        )
        self.get = node.create_client(GetState, '/controller/get_state')
        self.change = node.create_client(ChangeState, '/controller/change_state')

    def spin_until(self, pred, timeout: float = WAIT_S) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return pred()

    def _call(self, client, request):
        assert client.wait_for_service(timeout_sec=WAIT_S), f'{client.srv_name} not available'
        future = client.call_async(request)
        assert self.spin_until(future.done), f'{client.srv_name} did not answer'
        return future.result()

    def state(self) -> str:
        return self._call(self.get, GetState.Request()).current_state.label

    def transition(self, transition_id: int) -> bool:
        return self._call(self.change, ChangeState.Request(transition=Transition(id=transition_id))).success

    def publishers(self) -> int:
        return self.node.count_publishers('/cmd_vel')


def _moving(cmd: Twist2D) -> bool:
    return cmd.v != 0.0 or cmd.omega != 0.0


def test_lifecycle_over_dds_configure_activate_deactivate_and_no_command_after_deactivate(spawn, ros):
    node, executor = ros
    controller = spawn('managed_controller', '--ros-args', '-p', 'stamped_cmd_vel:=true')
    d = _Driver(node, executor)

    assert d.state() == 'unconfigured'
    assert d.publishers() == 0  # configure creates the publishers

    assert d.transition(Transition.TRANSITION_CONFIGURE)
    assert d.state() == 'inactive'
    assert d.spin_until(lambda: d.publishers() == 1 and d.node.get_publishers_info_by_topic('/cmd_vel'))
    d.spin_until(lambda: False, SILENCE_S)  # inputs keep coming; an inactive node must stay silent
    assert d.cmds == []

    assert d.transition(Transition.TRANSITION_ACTIVATE)
    assert d.state() == 'active'
    assert d.spin_until(lambda: any(_moving(c) for _, c in d.cmds)), 'no tracking command after activate'

    assert d.transition(Transition.TRANSITION_DEACTIVATE)
    replied_ns = node.get_clock().now().nanoseconds
    # The deactivation zero arrives (in order, one reliable writer), then silence.
    assert d.spin_until(lambda: d.cmds and not _moving(d.cmds[-1][1])), 'no zero command on deactivate'
    count = len(d.cmds)
    d.spin_until(lambda: False, SILENCE_S)
    assert len(d.cmds) == count, f'{len(d.cmds) - count} commands published after deactivate'
    last_stamp, last = max(d.cmds, key=lambda sc: sc[0])
    assert not _moving(last) and last_stamp < replied_ns  # the newest command is the zero, sent before the reply
    assert d.state() == 'inactive'

    assert d.transition(Transition.TRANSITION_CLEANUP)
    assert d.state() == 'unconfigured'
    assert d.spin_until(lambda: d.publishers() == 0)
    assert controller.stop() == 0, controller.output()


@pytest.fixture
def probe(domain_id):
    p = Probe(domain_id)
    yield p
    p.close()


def test_an_error_during_a_transition_brakes_and_lands_unconfigured(probe, monkeypatch):
    ctl = probe.add(ManagedControllerNode)
    cmds: list[Twist2D] = []
    probe.node.create_subscription(Twist, 'cmd_vel', lambda m: cmds.append(Twist2D(m.linear.x, m.angular.z)), 10)
    assert ctl.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert probe.spin_until(lambda: probe.node.count_publishers('cmd_vel') == 1, WAIT_S)
    assert probe.spin_until(lambda: bool(probe.node.get_publishers_info_by_topic('/cmd_vel')), WAIT_S)

    def broken() -> None:
        raise RuntimeError('a fault while activating')

    monkeypatch.setattr(ctl, '_activate', broken)
    assert ctl.trigger_activate() == TransitionCallbackReturn.ERROR
    assert ctl._state_machine.current_state[1] == 'unconfigured'  # on_error succeeded
    assert probe.spin_until(lambda: bool(cmds), WAIT_S), 'on_error published no brake command'
    assert cmds == [Twist2D(0.0, 0.0)]
    assert not ctl.configured


def test_cleanup_resets_the_estimates_and_a_second_configure_tracks_again(probe):
    ctl = probe.add(ManagedControllerNode, params={'estimator.v_hat0': 0.1})
    probe.watch_controller()
    probe.feed()
    assert ctl.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert ctl.trigger_activate() == TransitionCallbackReturn.SUCCESS
    assert probe.spin_until(lambda: ctl.controller.estimates.v_hat != 0.1, WAIT_S), 'never adapted'
    assert ctl.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
    adapted = ctl.controller.estimates
    assert adapted.v_hat != 0.1  # deactivate keeps the estimates: a pause, not a reset
    assert ctl.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
    assert ctl.trigger_configure() == TransitionCallbackReturn.SUCCESS
    assert ctl.controller.estimates.v_hat == 0.1 and ctl.controller.estimates.omega_hat == 0.0
    assert ctl.trigger_activate() == TransitionCallbackReturn.SUCCESS
    n = len(probe.cmds)
    assert probe.spin_until(lambda: any(c.v != 0.0 for c in probe.cmds[n:]), WAIT_S), 'no tracking after reactivation'


def test_configure_rejects_an_invalid_set_with_the_core_reason_and_describes_before_configure(probe):
    ctl = probe.add(ManagedControllerNode, params={'estimator.v_hat_max': -1.0})
    # Declared at construction: `ros2 param describe` works while unconfigured.
    assert 'k2' in ctl.describe_parameter('gains.k2').description
    assert ctl.trigger_configure() == TransitionCallbackReturn.FAILURE
    assert ctl._state_machine.current_state[1] == 'unconfigured'
    assert not ctl.configured
