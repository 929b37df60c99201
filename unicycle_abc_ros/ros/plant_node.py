"""The plant node: a simulated unicycle base that takes cmd_vel and publishes odom.

It steps :class:`~unicycle_abc_ros.sim.plant.UnicyclePlant` (exact arc integration, command
timeout, limits, delay, seeded odometry noise) at a fixed rate.

Two time modes
--------------
``publish_clock: false`` (default): a timer at ``rate_hz`` on the node clock integrates the time
that actually elapsed since the previous step, with the command held since then (zero-order
hold sampled at the plant's ticks, like a real base's control loop).

``publish_clock: true``: the plant is the **clock master** and steps in **lockstep** with the
controller. Run every other node with ``use_sim_time: true``. Step ``k`` is:

1. publish ``odom`` stamped ``t_k = k / rate_hz``, then ``/clock = t_k``;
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

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg

from unicycle_abc_ros.contract import CHILD_FRAME, ODOM_FRAME, TOPIC_CMD_VEL, TOPIC_ODOM, TOPIC_REFERENCE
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
from unicycle_abc_ros.sim.plant import PlantConfig, UnicyclePlant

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
        self.dropped_commands = 0  # stale stamped or non-finite commands
        self.steps = 0  # integration steps so far

        self._odom_pub = self.create_publisher(Odometry, TOPIC_ODOM, 10)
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
        self._plant.command(Twist2D(twist.v, twist.omega), cmd_ns * 1e-9)
        if self._lockstep and cmd_ns >= self._t_ns:
            self._cmd_ready = True
            self._maybe_advance()

    # --- node-clock mode -------------------------------------------------------------------------

    def _on_timer(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        last, self._last_ns = self._last_ns, now_ns
        if last is not None and now_ns > last:  # a backward jump (sim time restarted) only resyncs
            self._plant.step(last * 1e-9, (now_ns - last) * 1e-9)
            self.steps += 1
        self._publish_odom(now_ns)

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
        self._plant.step(self._t_ns * 1e-9, self._dt_ns * 1e-9)
        self._t_ns += self._dt_ns
        self.steps += 1
        self._publish_tick()

    def _publish_tick(self) -> None:
        self._publish_odom(self._t_ns)  # before the tick: the controller's step k sees odom(t_k)
        self._clock_pub.publish(clock_msg(self._t_ns))
        self._tick_wall_ns = self._wall.now().nanoseconds
        self._cmd_ready = False
        self._ref_ready = not self._wait_reference

    def _watchdog(self) -> None:
        if self._wall.now().nanoseconds - self._tick_wall_ns >= self._timeout_ns:
            self._advance()

    def _publish_odom(self, t_ns: int) -> None:
        self._odom_pub.publish(
            odometry_msg(
                self._plant.measured_pose(),
                self._plant.twist,
                ns_to_time_msg(t_ns),
                ODOM_FRAME,
                CHILD_FRAME,
                self._pose_cov,
                self._twist_cov,
            )
        )


def main(args: list[str] | None = None) -> int:
    return spin_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
