"""The reference node: publishes the virtual reference robot from the core generators.

It samples the same :func:`~unicycle_abc_ros.core.make_reference` generators that ``simulate``
uses, at ``rate_hz``, as nav_msgs/Odometry in ``odom`` with child frame ``reference_link``; the
twist carries (v_r, omega_r) of that instant.

Time base: ``t = 0`` is the node clock at the first timer tick (with ``min_subscribers``: the
first tick at which that many subscribers are matched), so with ``use_sim_time`` the reference
starts at the first /clock reading it sees, and the generator's ``start_time`` is counted from
there. A clock that jumps back (a restarted clock master) restarts the reference.
"""

from __future__ import annotations

from nav_msgs.msg import Odometry
from rclpy.node import Node

from unicycle_abc_ros.contract import ODOM_FRAME, REFERENCE_CHILD_FRAME, TOPIC_REFERENCE
from unicycle_abc_ros.ros import params, spin_node
from unicycle_abc_ros.ros.conversions import odometry_msg

__all__ = ['ReferenceNode', 'main']


class ReferenceNode(Node):
    """Publishes ``reference`` at ``rate_hz``; see the module docstring for its time base."""

    def __init__(self, **kwargs) -> None:
        super().__init__('reference', **kwargs)
        values = params.declare(self, params.reference_specs())
        self._kind = values['kind']
        self._reference = params.reference_from_values(values)
        self._t0_ns: int | None = None
        self._min_subscribers = int(values['min_subscribers'])
        self._pub = self.create_publisher(Odometry, TOPIC_REFERENCE, 10)
        self.create_timer(1.0 / float(values['rate_hz']), self._on_timer)
        self.get_logger().info(f'{self._kind} reference {self._reference!r}')

    @property
    def t0_ns(self) -> int | None:
        """Node-clock time of the reference's t = 0 [ns], once it has started."""
        return self._t0_ns

    def _on_timer(self) -> None:
        if self._t0_ns is None and self._pub.get_subscription_count() < self._min_subscribers:
            self.get_logger().info(f'waiting for {self._min_subscribers} subscribers before starting', once=True)
            return
        now = self.get_clock().now()
        now_ns = now.nanoseconds
        if self._t0_ns is None or now_ns < self._t0_ns:
            self._t0_ns = now_ns
            self.get_logger().info(f'reference t = 0 at node-clock time {now_ns * 1e-9:.3f} s')
        sample = self._reference.sample((now_ns - self._t0_ns) * 1e-9)
        self._pub.publish(odometry_msg(sample.pose, sample.twist, now.to_msg(), ODOM_FRAME, REFERENCE_CHILD_FRAME))


def main(args: list[str] | None = None) -> int:
    return spin_node(ReferenceNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
