"""The in-process harness of the ros tests: one context and executor hosting the nodes under test and a probe node.

The probe node feeds them (:meth:`Probe.feed`: a fixed odom and reference at 100 Hz, which a test
can stop or spoil) and watches them; every wait is bounded. ``test/ros/conftest.py`` gives each
test its own :class:`Probe` (the ``probe`` fixture) on its own ROS domain.
"""

from __future__ import annotations

import time

import rclpy
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from unicycle_abc_ros.core import Pose2D, TrackingError, Twist2D, robot_pose_from_error
from unicycle_abc_ros.ros.conversions import controller_state_from_msg, odometry_msg

__all__ = ['REFERENCE_POSE', 'ROBOT_POSE', 'Probe', 'nonzero']

REFERENCE_POSE = Pose2D(0.0, 0.0, 0.0)
# The paper's initial error: a robot that the adaptive law must drive (u1, u2 != 0).
ROBOT_POSE = robot_pose_from_error(REFERENCE_POSE, TrackingError(0.5, 0.4, 0.5))


class Probe:
    """One context and executor hosting the nodes under test and a probe node with helpers."""

    def __init__(self, domain_id: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Node] = []
        self.node = self.add(Node, 'probe')
        self.cmds: list[Twist2D] = []
        self.states: list[dict[str, float]] = []

    def add(self, cls, *args, params: dict | None = None, **kwargs):
        overrides = [Parameter(k, value=v) for k, v in (params or {}).items()]
        node = cls(*args, context=self.context, parameter_overrides=overrides, **kwargs)
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, pred, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return pred()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def watch_controller(self, stamped: bool = False) -> None:
        def on_cmd(msg):
            tw = msg.twist if stamped else msg
            self.cmds.append(Twist2D(tw.linear.x, tw.angular.z))

        self.node.create_subscription(TwistStamped if stamped else Twist, 'cmd_vel', on_cmd, 100)
        self.node.create_subscription(
            JointState, 'controller_state', lambda m: self.states.append(controller_state_from_msg(m)), 100
        )

    def feed(self, robot: Pose2D = ROBOT_POSE, reference: Pose2D = REFERENCE_POSE, qos=10):
        """Publish a fixed odom and reference at 100 Hz; returns a switchboard to stop or spoil them."""
        feed = _Feed(self.node, robot, reference, qos)
        self.node.create_timer(0.01, feed.tick)
        return feed

    def call(self, client, request, timeout: float = 10.0):
        assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not available'
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout), f'{client.srv_name} did not answer'
        return future.result()

    def close(self) -> None:
        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)


class _Feed:
    def __init__(self, node: Node, robot: Pose2D, reference: Pose2D, qos) -> None:
        self.node = node
        self.odom_pub = node.create_publisher(Odometry, 'odom', qos)
        self.ref_pub = node.create_publisher(Odometry, 'reference', 10)
        self.robot, self.reference = robot, reference
        self.odom_on = self.ref_on = True
        self.spoil = None  # callable(msg) applied to odom before publishing
        self.last_good_odom_ns = 0

    def tick(self) -> None:
        stamp = self.node.get_clock().now().to_msg()
        if self.odom_on:
            msg = odometry_msg(self.robot, Twist2D(0.0, 0.0), stamp, 'odom', 'base_link')
            if self.spoil is not None:
                self.spoil(msg)
            else:
                self.last_good_odom_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
            self.odom_pub.publish(msg)
        if self.ref_on:
            self.ref_pub.publish(odometry_msg(self.reference, Twist2D(0.5, 0.6), stamp, 'odom', 'reference_link'))


def nonzero(cmd: Twist2D) -> bool:
    return cmd.v != 0.0 or cmd.omega != 0.0
