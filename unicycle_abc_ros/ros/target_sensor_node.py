"""The target sensor node: a leader's true pose as a sensor reports it, for the follow demo and tests.

    target_sensor --ros-args -r truth:=/leader/ground_truth -r target:=/follower/reference \\
        -p rate_hz:=30.0 -p latency_s:=0.05 -p position_noise:=0.005 -p heading_noise:=0.005

It subscribes ``truth`` (``nav_msgs/Odometry``: a plant's ``ground_truth``) and publishes
``target`` (``geometry_msgs/PoseStamped``), the perception model of ``simulate``
(:meth:`~unicycle_abc_ros.sim.scenario.Perception.observe`): a sample at each multiple of
``1 / rate_hz`` (the first truth message at or after it), its pose disturbed by Gaussian noise,
dropped with probability ``dropout``, stamped with the instant it shows the leader, and published
``latency_s`` later on the node clock. A mocap system, a fiducial tracker or a detector does the same
to a follower: the controller is given where the leader was and when, never how fast it moves.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node

from unicycle_abc_ros.ros import params, spin_node
from unicycle_abc_ros.ros.conversions import odometry_sample, pose_stamped_msg
from unicycle_abc_ros.sim.scenario import Perception

__all__ = ['TargetSensorNode', 'main', 'target_sensor_specs']

_RELEASE_PERIOD_S = 0.002  # how often due samples are checked for publication [s, node clock]


def target_sensor_specs() -> list[params.ParamSpec]:
    return [
        params.ParamSpec(
            'rate_hz', 30.0, 'Samples per second [Hz] (at the multiples of 1/rate_hz).', (0.1, 1000.0), read_only=True
        ),
        params.ParamSpec(
            'latency_s',
            0.05,
            'Time [s] from the instant a sample shows to its publication.',
            (0.0, 10.0),
            read_only=True,
        ),
        params.ParamSpec('position_noise', 0.005, '1-sigma noise [m] on x and y.', (0.0, 10.0), read_only=True),
        params.ParamSpec('heading_noise', 0.005, '1-sigma noise [rad] on the heading.', (0.0, 3.2), read_only=True),
        params.ParamSpec('dropout', 0.0, 'Probability that a sample is lost.', (0.0, 0.99), read_only=True),
        params.ParamSpec('seed', 0, 'Seed of the noise and dropout draws.', (0, 2**31 - 1), read_only=True),
    ]


class TargetSensorNode(Node):
    """``truth`` (Odometry) -> ``target`` (PoseStamped): sampled, noisy, late, sometimes lost."""

    def __init__(self, **kwargs) -> None:
        super().__init__('target_sensor', **kwargs)
        values = params.declare(self, target_sensor_specs())
        self._perception = Perception(
            rate_hz=float(values['rate_hz']),
            position_noise=float(values['position_noise']),
            heading_noise=float(values['heading_noise']),
            dropout=float(values['dropout']),
            seed=int(values['seed']),
        )
        self._period_ns = round(1e9 / self._perception.rate_hz)
        self._latency_ns = round(float(values['latency_s']) * 1e9)
        self._rng = np.random.default_rng(self._perception.seed)
        self._next_ns: int | None = None  # the next sample instant [ns]
        self._pending: deque[tuple[int, PoseStamped]] = deque()  # (due [ns], message), in stamp order
        self._pub = self.create_publisher(PoseStamped, 'target', 10)
        self.create_subscription(Odometry, 'truth', self._on_truth, 50)
        self.create_timer(_RELEASE_PERIOD_S, self._release)
        p = self._perception
        self.get_logger().info(
            f'target at {p.rate_hz:g} Hz, {float(values["latency_s"]) * 1e3:g} ms late, noise '
            f'{p.position_noise * 1e3:g} mm / {p.heading_noise * 1e3:g} mrad, dropout {p.dropout:g}'
        )

    def _on_truth(self, msg: Odometry) -> None:
        sample = odometry_sample(msg)
        if sample is None:
            return
        pose, _, stamp_ns = sample
        if self._next_ns is None or stamp_ns < self._next_ns - 10 * self._period_ns:  # the first, or a new time line
            self._next_ns = math.ceil(stamp_ns / self._period_ns) * self._period_ns
        if stamp_ns < self._next_ns:
            return
        self._next_ns += self._period_ns * (1 + (stamp_ns - self._next_ns) // self._period_ns)
        seen = self._perception.observe(self._rng, stamp_ns * 1e-9, pose)
        if seen is not None:
            out = pose_stamped_msg(stamp_ns, seen, msg.header.frame_id)
            self._pending.append((stamp_ns + self._latency_ns, out))
        self._release()

    def _release(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        while self._pending and self._pending[0][0] <= now_ns:
            self._pub.publish(self._pending.popleft()[1])


def main(args: list[str] | None = None) -> int:
    return spin_node(TargetSensorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
