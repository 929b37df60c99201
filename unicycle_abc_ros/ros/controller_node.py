"""The controller node: odom + reference in, cmd_vel, wheel speeds and diagnostics out.

A thin shell around :class:`~unicycle_abc_ros.core.TrackingController` and the timing model
:class:`~unicycle_abc_ros.core.timing.InputTiming`: with ``trigger: timer`` a timer at ``rate_hz``
runs one control step with ``dt = 1/rate_hz``; with ``trigger: odom`` each accepted odom message
runs one and the command goes out at once. Each step compares robot and reference at one instant,
both carried there from their stamps (``latency_compensation``, see core.timing). Everything a real base needs from the shell lives
here: it brakes to zero and freezes adaptation until both inputs are fresh, never publishes a
non-finite command, and swaps parameter sets atomically between two steps (timers, subscriptions
and the parameter service share one executor thread).

Input faults (RELIABILITY.md measures each one). Every warning names its fault and is throttled
per fault, with the count of what the throttle held back:

- **rejected** messages, never used: a non-finite position, orientation or twist; a quaternion
  whose norm is more than ``quaternion_tolerance`` from 1 (within it, normalised); a
  ``header.frame_id`` other than ``expected_frame_id``; a stamp not newer than the last accepted
  one of that topic (out of order or duplicate); a stamp more than ``input_timeout_s`` ahead of the
  node clock.
- **stale** inputs brake: nothing accepted for ``input_timeout_s`` (a dropout, a dead publisher, a
  frozen stamp), or an accepted message whose stamp is older than that (delayed; with
  ``latency_compensation``, older than ``max_prediction_s`` if that is shorter).
- **jumps** (a message far from where the previous one and its twist predict) are used, with the
  warning ``odom jumped`` or ``reference jumped``: a teleport looks exactly like fast motion.
- **clock jumped back** (a restarted simulation or bag, a stepped system clock): the inputs are
  dropped, and the node brakes until fresh ones arrive on the new time line.
- **clock stalled**: a wall-clock watchdog publishes zeros once no control step has run for
  ``input_timeout_s`` of wall time, which happens when ``/clock`` stops under ``use_sim_time``.

Parameters that the node does not declare (a typo in a params file or a ``-p``) are refused at
configure, each named with its nearest declared name. For RViz and Foxglove it publishes
nav_msgs/Path topics (the contract's VISUALISATION_TOPIC_TYPES) at ``path_rate_hz``, from bounded
histories that the input callbacks fill. :mod:`.managed_controller_node` is this class on
rclpy.lifecycle.

The node holds the stages of its life, the control step and the parameter callbacks; its parts live
beside it: :mod:`.controller_inputs` (the input checks and the warning throttle),
:mod:`.controller_paths` (the path histories and messages), :mod:`.controller_diagnostics`.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from unicycle_abc_ros.contract import (
    CHILD_FRAME,
    ODOM_FRAME,
    TOPIC_CMD_VEL,
    TOPIC_CONTROLLER_CONFIG,
    TOPIC_CONTROLLER_STATE,
    TOPIC_ODOM,
    TOPIC_REFERENCE,
    TOPIC_WHEEL_SPEEDS,
    VISUALISATION_TOPIC_TYPES,
)
from unicycle_abc_ros.core.controller import ControllerConfig, ControlStep, TrackingController
from unicycle_abc_ros.core.geometry import tracking_error
from unicycle_abc_ros.core.loop import ControllerState, ControlLoop, controller_state
from unicycle_abc_ros.core.timing import InputTiming, Prediction, timing_record
from unicycle_abc_ros.core.types import TrackingError, Twist2D, WheelSpeeds
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.ros import params, spin_node
from unicycle_abc_ros.ros.controller_diagnostics import DIAGNOSTICS_PERIOD_S, StepCounters, diagnostics_msg
from unicycle_abc_ros.ros.controller_inputs import INPUT_QOS, FaultWarnings, InputChecks, InputGate, seconds_to_ns
from unicycle_abc_ros.ros.controller_paths import LastStep, PathHistory, path_messages
from unicycle_abc_ros.ros.conversions import (
    config_msg,
    controller_state_msg,
    float64_array_msg,
    ns_to_time_msg,
    odometry_from_pose,
    twist_msg,
    twist_stamped_msg,
    wheel_joint_state,
)

__all__ = ['ControllerNode', 'main']

#: Late joiners (a recorder, replay) get the configuration in force.
CONFIG_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

_WATCHDOG_PERIOD_S = 0.1  # how often the stalled-clock watchdog looks [s, wall clock]
_ZERO = Twist2D(0.0, 0.0)
_ZERO_WHEELS = WheelSpeeds(0.0, 0.0)


class ControllerNode(Node):
    """Adaptive backstepping (or baseline) tracking controller; see the module docstring.

    Its life has the stages of a managed node, which :class:`ManagedControllerNode` exposes as
    lifecycle transitions: parameters are declared at construction (so that ``ros2 param describe``
    works before anything else), :meth:`_configure` validates them and builds the law, the
    publishers and the subscriptions, :meth:`_activate` starts the timers, :meth:`_deactivate`
    publishes one zero command and stops them, :meth:`_cleanup` drops what configure built. This
    unmanaged node runs configure and activate in its constructor.
    """

    #: It checks its overrides itself, in configure: a managed controller then fails that transition.
    validates_own_parameters = True

    #: Lifecycle publishers and transitions instead of starting at once (ManagedControllerNode).
    managed = False

    def __init__(self, node_name: str = 'controller', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._specs = params.controller_specs()
        values = params.declare(self, self._specs)
        self.executor_kind = str(values['executor'])
        if self.executor_kind not in params.EXECUTORS:
            msg = f'executor must be one of {", ".join(params.EXECUTORS)}, got {self.executor_kind!r}'
            raise ConfigError(msg)
        self._controller: TrackingController | None = None
        self._active = False
        self._entities: list = []  # publishers, subscriptions and services of configure
        self._timers: list = []  # of activate
        self._robot_path, self._reference_path = PathHistory(), PathHistory()
        self._last_prediction: LastStep | None = None
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        if not self.managed:
            self._configure()
            self._activate()

    # --- the stages of the node's life ---------------------------------------------------------

    def _configure(self) -> None:
        """Validate every parameter (typos included) through core, build the law and the I/O."""
        unknown = params.unknown_parameters(self)
        if unknown:
            raise ConfigError(params.unknown_parameters_message(self.get_fully_qualified_name(), unknown))
        values = params.values_of(self, self._specs)
        self._joint_names = list(values['wheel_joint_names'])
        if len(self._joint_names) != 2:
            msg = f'wheel_joint_names must name exactly (left, right), got {self._joint_names!r}'
            raise ConfigError(msg)
        self._controller = TrackingController(params.controller_config_from_values(values))
        self._rate_hz = float(values['rate_hz'])
        self._dt = 1.0 / self._rate_hz
        self._path_rate_hz = float(values['path_rate_hz'])
        self._warnings = FaultWarnings(self.get_logger(), float(values['warning_period_s']))
        self._timing = InputTiming(params.timing_config_from_values(values))
        self._loop = ControlLoop(self._controller, self._timing)  # the control step (core.loop)
        self._trigger = self._timing.config.trigger
        self._inputs = InputGate(self._timing, self._warnings, InputChecks.from_values(values))
        self._read_input_checks(values)
        self._stamped = bool(values['stamped_cmd_vel'])
        self._reference_type = str(values['reference_type'])
        if self._reference_type == 'pose' and self._controller.needs_reference_twist:
            msg = (
                'reference_type pose has no twist for law kanayama with reference_twist message: '
                'set reference_twist: estimated, or law: composite'
            )
            raise ConfigError(msg)

        pub = self.create_lifecycle_publisher if self.managed else self.create_publisher
        self._cmd_pub = pub(TwistStamped if self._stamped else Twist, TOPIC_CMD_VEL, 10)
        self._wheel_pub = pub(JointState, TOPIC_WHEEL_SPEEDS, 10)
        group_topic = values['joint_group_topic']
        self._group_pub = pub(Float64MultiArray, group_topic, 10) if group_topic else None
        self._state_pub = pub(JointState, TOPIC_CONTROLLER_STATE, 10)
        self._config_pub = pub(String, TOPIC_CONTROLLER_CONFIG, CONFIG_QOS)
        self._diag_pub = pub(DiagnosticArray, '/diagnostics', 10)
        self._path_pubs = {}
        if self._path_rate_hz > 0.0:
            self._path_pubs = {topic: pub(Path, topic, 1) for topic in VISUALISATION_TOPIC_TYPES}
        self._entities = [
            p
            for p in (
                self._cmd_pub,
                self._wheel_pub,
                self._group_pub,
                self._state_pub,
                self._config_pub,
                self._diag_pub,
                *self._path_pubs.values(),
            )
            if p is not None
        ]

        self._was_fresh = False
        self._counters = StepCounters()
        self._last_reasons: list[str] = []
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._last_step_wall_ns: int | None = None

        # rclpy does not manage subscriptions: their callbacks return at once unless active.
        self._entities.append(self.create_subscription(Odometry, TOPIC_ODOM, self._on_odom, INPUT_QOS))
        if self._reference_type == 'pose':
            sub = self.create_subscription(PoseStamped, TOPIC_REFERENCE, self._on_reference_pose, INPUT_QOS)
        else:
            sub = self.create_subscription(Odometry, TOPIC_REFERENCE, self._on_reference, INPUT_QOS)
        self._entities.append(sub)
        self._entities.append(self.create_service(Trigger, '~/reset', self._on_reset))

    def _activate(self) -> None:
        """Start the control, diagnostics, watchdog and path timers; publish the configuration in force."""
        self._active = True
        self._last_step_wall_ns = None  # the watchdog counts from the first step of this activation
        self._timers = [
            self.create_timer(self._dt, self._on_timer),
            self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics),
            self.create_timer(_WATCHDOG_PERIOD_S, self._on_watchdog, clock=self._wall),
        ]
        if self._path_pubs:
            self._timers.append(self.create_timer(1.0 / self._path_rate_hz, self._publish_paths))
        self._publish_config()
        timing = self._timing.config
        self.get_logger().info(
            f'law={self.config.law}, trigger={self._trigger} ({self._rate_hz:g} Hz timer), latency compensation '
            f'{"on" if timing.latency_compensation else "off"}, cmd_vel as '
            f'{"TwistStamped" if self._stamped else "Twist"}; waiting for odom and reference'
        )

    def _deactivate(self, reason: str = 'deactivated') -> None:
        """Publish one zero command, then stop every timer: nothing is published after that zero."""
        self._brake_once(reason)
        self._active = False
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers = []

    def _brake_once(self, reason: str) -> None:
        if self._controller is None:
            return
        self._was_fresh = False
        self._last_reasons = [reason]
        self._last_prediction = None
        now_ns = self.get_clock().now().nanoseconds
        self._publish(now_ns, _ZERO, _ZERO_WHEELS, self._state_values(None, None), tracking=False)

    def _cleanup(self) -> None:
        """Drop what configure built; the estimates start again from v_hat0, omega_hat0."""
        if self._active:
            self._deactivate()
        if self._controller is not None:
            self._controller.reset()
        for entity in self._entities:
            if self.managed and entity in self.publishers:
                self.destroy_lifecycle_publisher(entity)
            elif entity in self.publishers:
                self.destroy_publisher(entity)
            elif entity in self.subscriptions:
                self.destroy_subscription(entity)
            else:
                self.destroy_service(entity)
        self._entities = []
        self._path_pubs = {}
        self._robot_path.clear()
        self._reference_path.clear()
        self._last_prediction = None
        self._controller = None

    # --- accessors for tests and composition -------------------------------------------------

    @property
    def config(self) -> ControllerConfig:
        return self._controller.config

    @property
    def controller(self) -> TrackingController:
        return self._controller

    # --- inputs --------------------------------------------------------------------------------

    @property
    def timing(self) -> InputTiming:
        return self._timing

    def _read_input_checks(self, values: dict[str, object]) -> None:
        self._timing.reconfigure(params.timing_config_from_values(values))
        self._warnings.period_s = float(values['warning_period_s'])
        self._inputs.checks = InputChecks.from_values(values)

    def _now(self) -> Time:
        """The node clock; a backward jump drops the inputs, which belong to the old time line."""
        now = self.get_clock().now()
        back_s = self._timing.observe_clock(now.nanoseconds)
        if back_s > 0.0:
            self._warnings.warn(
                'clock jumped back',
                f'clock jumped back by {back_s:.3f} s: dropped odom and reference, braking until fresh ones arrive',
            )
        return now

    def _on_odom(self, msg: Odometry) -> None:
        if not self._active:
            return
        now = self._now()
        if self._accept(msg, TOPIC_ODOM, now.nanoseconds) and self._trigger == 'odom':
            self._step(now.nanoseconds)

    def _on_reference(self, msg: Odometry) -> None:
        if self._active:
            self._accept(msg, TOPIC_REFERENCE, self._now().nanoseconds)

    def _on_reference_pose(self, msg: PoseStamped) -> None:
        if self._active:  # checked as an Odometry without a twist: one gate for both types
            self._accept(odometry_from_pose(msg), TOPIC_REFERENCE, self._now().nanoseconds)

    def _accept(self, msg: Odometry, topic: str, now_ns: int) -> bool:
        self._counters.received[topic] += 1
        sample = self._inputs.accept(msg, topic, now_ns, self._counters.rejected[topic])
        if sample is None:
            return False
        history = self._robot_path if topic == TOPIC_ODOM else self._reference_path
        history.add(sample.stamp_ns, sample.pose, msg.header.frame_id or ODOM_FRAME)
        return True

    # --- the control step ------------------------------------------------------------------------

    def _on_timer(self) -> None:
        now_ns = self._now().nanoseconds
        self._last_step_wall_ns = self._wall.now().nanoseconds
        if self._trigger == 'timer':
            self._step(now_ns)
            return
        # trigger: odom steps on arrival; the timer only brakes when an input goes stale.
        reasons = self._timing.stale_reasons(now_ns)
        if reasons:
            self._brake(now_ns, reasons)

    def _step(self, now_ns: int) -> None:
        """One control step at the instant the timing model picks (the clock, or a later odom stamp)."""
        out = self._loop.step(now_ns)
        self._last_step_wall_ns = self._wall.now().nanoseconds
        t_ns = out.t_ns
        if out.tracked is None:
            self._brake(t_ns, list(out.reasons))
            return
        error, pred, dt, step, singular = out.tracked
        if step is None:
            self._counters.singular += 1
            self._brake(t_ns, [singular], error, pred)
            return
        if not all(math.isfinite(v) for v in (*step.command, *step.wheels)):
            # core.saturate already zeroes a non-finite law output; this guard is the last word.
            self._brake(t_ns, ['the law produced a non-finite command'], error, pred)
            return
        if not self._was_fresh:
            self._was_fresh = True
            self.get_logger().info('odom and reference fresh: tracking')
        c = self._counters
        c.steps += 1
        c.saturated += step.saturated
        c.in_band += self._controller.has_singularity_band and abs(step.law.w_bar) < self.config.singularity_threshold
        c.ages[TOPIC_ODOM].append(pred.odom_age_s)
        c.ages[TOPIC_REFERENCE].append(pred.reference_age_s)
        # Kept for the path timer: a reference to what the step computed anyway, nothing more.
        reference = self._timing.last(TOPIC_REFERENCE)
        carry = reference.twist if self._controller.needs_reference_twist else Twist2D(*step.estimates)
        self._last_prediction = LastStep(t_ns, self._timing.last(TOPIC_ODOM), pred, reference, carry)
        self._publish(t_ns, step.command, step.wheels, self._state_values(error, step, pred, dt), tracking=True)

    def _brake(
        self, t_ns: int, reasons: list[str], error: TrackingError | None = None, pred: Prediction | None = None
    ) -> None:
        """Brake (zero, or to rest within the base's limits); ``error`` is given when the inputs were fresh
        and the law itself failed."""
        self._counters.braking += 1
        odom, reference = self._timing.last(TOPIC_ODOM), self._timing.last(TOPIC_REFERENCE)
        never = odom is None or reference is None
        text = '; '.join(reasons)
        if never:  # start-up, or after a clock jump (warned already): expected for a moment
            self.get_logger().info(f'publishing zero commands: {text}', throttle_duration_sec=5.0)
        else:  # throttled per set of reasons, numbers left out: 'odom is stale', 'reference is delayed'
            fault = '; '.join(r.split(' (')[0] for r in reasons)
            self._warnings.warn(fault, f'braking to zero, adaptation frozen: {text}')
        self._was_fresh = False
        self._last_reasons = reasons
        self._last_prediction = None
        state = self._state_values(error, None, pred)
        if error is not None:
            state = state._replace(inputs_fresh=1.0)
        elif not never:  # stale: show the last error the inputs describe, as they are
            e = tracking_error(odom.pose, reference.pose)
            state = state._replace(x_e=e.x_e, y_e=e.y_e, theta_e=e.theta_e)
        # To rest as fast as the base's limiter allows: zero on a base without one.
        self._publish(t_ns, *self._loop.brake(), state, tracking=False)

    def _on_watchdog(self) -> None:
        """Wall clock: publish zero when control steps stopped (the node clock stalled) after they had run."""
        if self._last_step_wall_ns is None:
            return  # under use_sim_time, no /clock yet: nothing was ever commanded
        idle_ns = self._wall.now().nanoseconds - self._last_step_wall_ns
        if idle_ns <= seconds_to_ns(self._timing.config.input_timeout_s):
            return
        source = '/clock has not advanced' if self.get_parameter('use_sim_time').value else 'the control timer stopped'
        self._warnings.warn(
            'clock stalled',
            f'clock stalled: no control step for {idle_ns * 1e-9:.2f} s of wall time ({source}); publishing zero',
        )
        self._counters.braking += 1
        self._was_fresh = False
        self._last_reasons = ['clock stalled']
        self._last_prediction = None
        now_ns = self.get_clock().now().nanoseconds
        self._publish(now_ns, _ZERO, _ZERO_WHEELS, self._state_values(None, None), tracking=False)

    def _state_values(
        self,
        error: TrackingError | None,
        step: ControlStep | None,
        pred: Prediction | None = None,
        dt: float = 0.0,
    ) -> ControllerState:
        est = step.estimates if step is not None else self._controller.estimates
        odom, reference = self._timing.last(TOPIC_ODOM), self._timing.last(TOPIC_REFERENCE)
        return controller_state(est, error, step, pred, dt, odom, reference)

    def _publish(self, t_ns: int, cmd: Twist2D, wheels: WheelSpeeds, state: ControllerState, tracking: bool) -> None:
        """Publish one step, stamped ``t_ns``, and note the command for the odometry prediction."""
        self._loop.sent(t_ns, cmd, tracking)
        stamp = ns_to_time_msg(t_ns)
        if self._stamped:
            self._cmd_pub.publish(twist_stamped_msg(cmd, stamp, CHILD_FRAME))
        else:
            self._cmd_pub.publish(twist_msg(cmd))
        self._wheel_pub.publish(wheel_joint_state(wheels, self._joint_names, stamp))
        if self._group_pub is not None:
            self._group_pub.publish(float64_array_msg(wheels))
        self._state_pub.publish(controller_state_msg(state, stamp))

    # --- parameters ------------------------------------------------------------------------------

    def _validate_parameters(self, changed: list[Parameter]) -> SetParametersResult:
        """Build the whole new set through core; reject it, with core's reason, if it is invalid."""
        try:
            merged = self._merged(changed)
            params.controller_config_from_values(merged)
            params.timing_config_from_values(merged)
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, changed: list[Parameter]) -> None:
        # Runs on the executor thread, so it falls between two control steps: atomic.
        if self._controller is None:
            return  # not configured: configure reads the values in force
        values = params.values_of(self, self._specs)
        self._read_input_checks(values)
        config = params.controller_config_from_values(values)
        if config != self.config:
            self._controller.reconfigure(config)
            self.get_logger().info(f'applied {", ".join(p.name for p in changed)}')
        self._publish_config()

    def _merged(self, changed: list[Parameter]) -> dict[str, object]:
        values = params.values_of(self, self._specs)
        values.update({p.name: p.value for p in changed if p.name in values})
        return values

    def _publish_config(self) -> None:
        self._config_pub.publish(
            config_msg(
                self.config, rate_hz=self._rate_hz, stamped_cmd_vel=self._stamped, **timing_record(self._timing.config)
            )
        )

    # --- paths for RViz and Foxglove ----------------------------------------------------------

    def _publish_paths(self) -> None:
        """The contract's nav_msgs/Path topics, from the input histories and the last tracking step."""
        frame = self._inputs.checks.expected_frame_id or ODOM_FRAME
        stamp = self.get_clock().now().to_msg()
        paths = path_messages(self._robot_path, self._reference_path, self._last_prediction, stamp, frame)
        for topic, msg in paths.items():
            self._path_pubs[topic].publish(msg)

    # --- services and diagnostics ------------------------------------------------------------

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._controller.reset()
        est = self._controller.estimates
        response.success = True
        response.message = f'estimates reset to v_hat={est.v_hat:g}, omega_hat={est.omega_hat:g}'
        self.get_logger().info(response.message)
        return response

    def _publish_diagnostics(self) -> None:
        c, self._counters = self._counters, StepCounters()
        estimates, stamp = self._controller.estimates, self.get_clock().now().to_msg()
        name = self.get_fully_qualified_name()
        self._diag_pub.publish(diagnostics_msg(c, name, self.config.law, estimates, self._last_reasons, stamp))


def main(args: list[str] | None = None) -> int:
    return spin_node(ControllerNode, args, executor_kind=lambda node: node.executor_kind)


if __name__ == '__main__':
    raise SystemExit(main())
