"""The reference node: publishes the virtual reference robot from the core generators.

It samples the same :func:`~unicycle_abc_ros.core.make_reference` generators that ``simulate``
uses, at ``rate_hz``, as nav_msgs/Odometry in ``odom`` with child frame ``reference_link``; the
twist carries (v_r, omega_r) of that instant. ``kind: file`` plays a CSV trajectory, ``kind: path``
the latest stamped nav_msgs/Path on ``reference_trajectory`` (:mod:`unicycle_abc_ros.core.trajectory`;
a trajectory's twist is its own central difference, read only by a law told to read it).

Time base: ``t = 0`` is the node clock at the first timer tick (with ``min_subscribers``: the
first tick at which that many subscribers are matched), so with ``use_sim_time`` the reference
starts at the first /clock reading it sees, and the generator's ``start_time`` is counted from
there. A clock that jumps back (a restarted clock master) restarts the reference. ``kind: path``
plays its poses at their own stamps (node-clock time), at rest before the first and after the last.
"""

from __future__ import annotations

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile

from unicycle_abc_ros.contract import ODOM_FRAME, REFERENCE_CHILD_FRAME, TOPIC_REFERENCE, TOPIC_REFERENCE_TRAJECTORY
from unicycle_abc_ros.core.trajectory import TimedTrajectory
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.ros import params, spin_node
from unicycle_abc_ros.ros.conversions import odometry_msg, twist_msg, yaw_from_quaternion

# A path published once, before this node started, still reaches it.
_LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)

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
        drive = str(values['drive_topic'])
        self._drive = self.create_publisher(Twist, drive, 10) if drive else None
        if self._kind == 'path':
            self.create_subscription(Path, TOPIC_REFERENCE_TRAJECTORY, self._on_path, _LATCHED)
            self.get_logger().info(f'playing the nav_msgs/Path on {TOPIC_REFERENCE_TRAJECTORY} on its own stamps')
        else:
            self.get_logger().info(f'{self._kind} reference {self._reference!r}')
        self.create_timer(1.0 / float(values['rate_hz']), self._on_timer)

    def _on_path(self, msg: Path) -> None:
        """A new trajectory: its poses at their stamps (node-clock time); a bad one is refused, the last kept."""
        where = f'nav_msgs/Path on {TOPIC_REFERENCE_TRAJECTORY}'
        try:
            if msg.header.frame_id not in ('', ODOM_FRAME):
                raise ConfigError(f'{where}: frame_id {msg.header.frame_id!r}, expected {ODOM_FRAME!r}')
            poses = msg.poses
            # On the first pose's stamp: seconds since 1970 in a float would lose microseconds.
            stamps = [p.header.stamp.sec * 1_000_000_000 + p.header.stamp.nanosec for p in poses]
            t0_ns = stamps[0] if stamps else 0
            t = [(ns - t0_ns) * 1e-9 for ns in stamps]
            x = [p.pose.position.x for p in poses]
            y = [p.pose.position.y for p in poses]
            th = [yaw_from_quaternion(q.x, q.y, q.z, q.w) for q in (p.pose.orientation for p in poses)]
            self._reference = TimedTrajectory(t, x, y, th, where=where, rows=list(range(len(t))), item='pose')
            self._t0_ns = t0_ns
        except ConfigError as err:
            self.get_logger().error(
                f'refused: {err}' + (' (still playing the previous one)' if self._reference else '')
            )
            return
        self.get_logger().info(f'trajectory of {len(t)} poses from stamp {t0_ns * 1e-9:.3f} s, {t[-1]:.3f} s long')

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
        if self._kind == 'path':  # absolute time: the path's own stamps
            if self._reference is None:
                self.get_logger().info(f'waiting for a nav_msgs/Path on {TOPIC_REFERENCE_TRAJECTORY}', once=True)
                return
            assert self._t0_ns is not None  # set with the trajectory
            sample = self._reference.sample((now_ns - self._t0_ns) * 1e-9)
            self._publish(sample, now)
            return
        if self._t0_ns is None or now_ns < self._t0_ns:
            self._t0_ns = now_ns
            self.get_logger().info(f'reference t = 0 at node-clock time {now_ns * 1e-9:.3f} s')
        self._publish(self._reference.sample((now_ns - self._t0_ns) * 1e-9), now)

    def _publish(self, sample, now) -> None:
        self._pub.publish(odometry_msg(sample.pose, sample.twist, now.to_msg(), ODOM_FRAME, REFERENCE_CHILD_FRAME))
        if self._drive is not None:
            self._drive.publish(twist_msg(sample.twist))


def main(args: list[str] | None = None) -> int:
    return spin_node(ReferenceNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
