"""The plant node: a simulated differential-drive base that takes cmd_vel and publishes odom.

It steps :class:`~unicycle_abc_ros.sim.plant.UnicyclePlant` (command timeout, limits, delay,
diff_drive_controller's speed limiter, motor lag, encoders, odometry rate, latency, calibration
error, seeded odometry noise) at a fixed rate. ``odom`` carries what the base reports: each
odometry reading, stamped with the instant it refers to, published once it is due (its
``publish_s``, i.e. stamp + ``odometry.latency``, has been reached on the plant's clock).
``ground_truth`` carries the true pose and twist every step, stamped with the step's end.
Before the first step both carry the start pose, stamped with the first tick.

Two time modes
--------------
``publish_clock: false`` (default): a timer at ``rate_hz`` on the node clock integrates the time
that actually elapsed since the previous step, with the command held since then (zero-order
hold sampled at the plant's ticks, like a real base's control loop).

``publish_clock: true``: the plant is the **clock master** and steps in **lockstep** with the
controller. Run every other node with ``use_sim_time: true``. Step ``k`` is:

1. publish every ``odom`` reading due by ``t_k = k / rate_hz`` (stamped with its own stamp; with the
   ideal default that is the one stamped ``t_k``) and ``ground_truth`` stamped ``t_k``, then
   ``/clock = t_k``;
2. the clock tick fires the controller's timer (its ``rate_hz`` must equal the plant's), which
   answers with one ``cmd_vel``;
3. on that command (for TwistStamped: the first one stamped ``>= t_k``) and, with
   ``lockstep_wait_for_reference``, the reference sample stamped ``>= t_k``, or else after
   ``lockstep_timeout_s`` of wall-clock time, integrate exactly ``1/rate_hz`` from ``t_k`` with
   the latest command, and go to 1 with ``k + 1``.

With ``lockstep_min_subscribers: n`` time holds at ``t_0 = 0`` until ``odom`` has ``n`` matched
subscribers, so that a recorder or test observer started with the loop misses nothing.

Simulated time therefore advances exactly one period per step, as fast as the loop can
answer, and never stops: a missing controller only slows it to one step per timeout. The plant's
integration is deterministic; the controller sees the odometry of step ``k`` (published before
the tick). The reference node is a peer on the same tick, so the controller sees its sample of
``t_k`` or, usually, of ``t_{k-1}``, as with a real reference at the same rate; waiting for the
reference keeps that lag at one step even on a busy machine. Only one clock master may run
per domain.

Stamped commands are checked as Jazzy's diff_drive_controller does: one older than
``command_timeout`` relative to the plant's time is dropped; unlike diff_drive_controller, a zero
stamp is not replaced by "now", so it is dropped too.
"""

from __future__ import annotations

import math
from collections import deque

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg

from unicycle_abc_ros.contract import (
    CHILD_FRAME,
    ODOM_FRAME,
    TOPIC_CMD_VEL,
    TOPIC_GROUND_TRUTH,
    TOPIC_ODOM,
    TOPIC_REFERENCE,
)
from unicycle_abc_ros.core.types import Twist2D
from unicycle_abc_ros.ros import params, spin_node
from unicycle_abc_ros.ros.conversions import (
    clock_msg,
    ns_to_time_msg,
    odometry_msg,
    pose_covariance,
    time_msg_to_ns,
    twist_covariance,
    twist_from_msg,
)
from unicycle_abc_ros.sim.plant import OdometryReading, PlantConfig, UnicyclePlant

__all__ = ['PlantNode', 'main']

#: Best effort matches reliable and best-effort command publishers alike.
CMD_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
_WARN_PERIOD_S = 2.0


class PlantNode(Node):
    """Simulated differential-drive base; see the module docstring for the two time modes."""

    def __init__(self, **kwargs) -> None:
        super().__init__('plant', **kwargs)
        values = params.declare(self, params.plant_specs())
        self._config: PlantConfig = params.plant_config_from_values(values)
        self._plant = UnicyclePlant(self._config)
        self._dt_ns = int(round(1e9 / float(values['rate_hz'])))
        self._stamped = bool(values['stamped_cmd_vel'])
        self._lockstep = bool(values['publish_clock'])
        self._pose_cov = pose_covariance(self._config.noise_position_std, self._config.noise_heading_std)
        self._twist_cov = twist_covariance(0.0, 0.0)  # the applied twist is known exactly
        self._truth_cov = pose_covariance(0.0, 0.0)
        # Readings not yet due, oldest first; before the first step, the start pose.
        start = OdometryReading(0.0, 0.0, self._config.initial_pose, Twist2D(0.0, 0.0))
        self._odom_queue: deque[OdometryReading] = deque()
        self._start_reading: OdometryReading | None = start
        self._epoch_ns: int | None = 0 if values['publish_clock'] else None  # see _plant_s
        self.dropped_commands = 0  # stale stamped or non-finite commands
        self.steps = 0  # integration steps so far

        self._odom_pub = self.create_publisher(Odometry, TOPIC_ODOM, 10)
        self._truth_pub = self.create_publisher(Odometry, TOPIC_GROUND_TRUTH, 10)
        self.create_subscription(TwistStamped if self._stamped else Twist, TOPIC_CMD_VEL, self._on_cmd, CMD_QOS)
        if self._lockstep:
            self._clock_pub = self.create_publisher(ClockMsg, '/clock', QoSProfile(depth=1))
            self._t_ns = 0
            self._wall = Clock(clock_type=ClockType.STEADY_TIME)
            self._timeout_ns = int(round(float(values['lockstep_timeout_s']) * 1e9))
            self._min_subscribers = int(values['lockstep_min_subscribers'])
            self._tick_wall_ns = 0
            self._cmd_ready = False
            self._wait_reference = bool(values['lockstep_wait_for_reference'])
            self._ref_ready = not self._wait_reference
            if self._wait_reference:
                self.create_subscription(Odometry, TOPIC_REFERENCE, self._on_reference, CMD_QOS)
            self.create_timer(0.5 * float(values['lockstep_timeout_s']), self._watchdog, clock=self._wall)
            self._publish_tick()
        else:
            self._last_ns: int | None = None
            self.create_timer(self._dt_ns * 1e-9, self._on_timer)
        mode = 'lockstep clock master' if self._lockstep else 'node clock'
        self.get_logger().info(
            f'plant at {1e9 / self._dt_ns:g} Hz ({mode}), start pose {tuple(self._config.initial_pose)}'
        )

    @property
    def plant(self) -> UnicyclePlant:
        return self._plant

    def _plant_s(self, t_ns: int) -> float:
        """Plant time [s] of a node-clock instant: seconds since the first one the node saw.

        A float holds an epoch time (~1.7e9 s) only to ~0.2 us; relative to the node's start it
        keeps nanoseconds, so stamps and due times convert back exactly.
        """
        if self._epoch_ns is None:
            self._epoch_ns = t_ns
        return (t_ns - self._epoch_ns) * 1e-9

    def _node_ns(self, t_s: float) -> int:
        return self._epoch_ns + round(t_s * 1e9)

    def _now_ns(self) -> int:
        return self._t_ns if self._lockstep else self.get_clock().now().nanoseconds

    # --- commands --------------------------------------------------------------------------------

    def _on_cmd(self, msg: Twist | TwistStamped) -> None:
        now_ns = self._now_ns()
        if self._stamped:
            cmd_ns = time_msg_to_ns(msg.header.stamp)
            twist = twist_from_msg(msg.twist)
            age_s = (now_ns - cmd_ns) * 1e-9
            if age_s > self._config.command_timeout:
                self.dropped_commands += 1
                self.get_logger().warning(
                    f'dropped a TwistStamped {age_s:.3f} s old (> command_timeout)',
                    throttle_duration_sec=_WARN_PERIOD_S,
                )
                return
        else:
            cmd_ns = now_ns
            twist = twist_from_msg(msg)
        if not (math.isfinite(twist.v) and math.isfinite(twist.omega)):
            self.dropped_commands += 1
            self.get_logger().warning('ignored a non-finite command', throttle_duration_sec=_WARN_PERIOD_S)
            return
        self._plant.command(Twist2D(twist.v, twist.omega), self._plant_s(cmd_ns))
        if self._lockstep and cmd_ns >= self._t_ns:
            self._cmd_ready = True
            self._maybe_advance()

    # --- node-clock mode -------------------------------------------------------------------------

    def _on_timer(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        last, self._last_ns = self._last_ns, now_ns
        if last is not None and now_ns > last:  # a backward jump (sim time restarted) only resyncs
            self._plant.step(self._plant_s(last), (now_ns - last) * 1e-9)
            self.steps += 1
        self._publish_outputs(now_ns)

    # --- lockstep mode ---------------------------------------------------------------------------

    def _on_reference(self, msg: Odometry) -> None:
        if time_msg_to_ns(msg.header.stamp) >= self._t_ns:
            self._ref_ready = True
            self._maybe_advance()

    def _maybe_advance(self) -> None:
        if self._cmd_ready and self._ref_ready:
            self._advance()

    def _holding(self) -> bool:
        return self.steps == 0 and self._odom_pub.get_subscription_count() < self._min_subscribers

    def _advance(self) -> None:
        if self._holding():
            self.get_logger().info(
                f'holding simulated time at 0 until odom has {self._min_subscribers} subscribers',
                once=True,
            )
            return
        self._plant.step(self._plant_s(self._t_ns), self._dt_ns * 1e-9)
        self._t_ns += self._dt_ns
        self.steps += 1
        self._publish_tick()

    def _publish_tick(self) -> None:
        self._publish_outputs(self._t_ns)  # before the tick: the controller's step k sees odom(t_k)
        self._clock_pub.publish(clock_msg(self._t_ns))
        self._tick_wall_ns = self._wall.now().nanoseconds
        self._cmd_ready = False
        self._ref_ready = not self._wait_reference

    def _watchdog(self) -> None:
        if self._wall.now().nanoseconds - self._tick_wall_ns >= self._timeout_ns:
            self._advance()

    def _publish_outputs(self, t_ns: int) -> None:
        """Publish the odometry readings due by ``t_ns`` and the ground truth at ``t_ns``."""
        if self._start_reading is not None:  # the first tick: the start pose, as a base that just came up
            start, self._start_reading = self._start_reading, None
            t_s = self._plant_s(t_ns)
            self._odom_queue.append(start._replace(stamp_s=t_s, publish_s=t_s))
        self._odom_queue.extend(self._plant.take_odometry())
        while self._odom_queue and self._node_ns(self._odom_queue[0].publish_s) <= t_ns:
            reading = self._odom_queue.popleft()
            self._odom_pub.publish(
                odometry_msg(
                    reading.pose,
                    reading.twist,
                    ns_to_time_msg(self._node_ns(reading.stamp_s)),
                    ODOM_FRAME,
                    CHILD_FRAME,
                    self._pose_cov,
                    self._twist_cov,
                )
            )
        self._truth_pub.publish(
            odometry_msg(
                self._plant.pose,
                self._plant.twist,
                ns_to_time_msg(t_ns),
                ODOM_FRAME,
                CHILD_FRAME,
                self._truth_cov,
                self._twist_cov,
            )
        )


def main(args: list[str] | None = None) -> int:
    return spin_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
