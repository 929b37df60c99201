"""The controller node: odom + reference in, cmd_vel, wheel speeds and diagnostics out.

A thin shell around :class:`~unicycle_abc_ros.core.TrackingController`: a timer at ``rate_hz``
runs one control step with ``dt = 1/rate_hz``. Everything a real base needs from the shell lives
here: it brakes to zero and freezes adaptation until both inputs are fresh, rejects non-finite
inputs, never publishes a non-finite command, and swaps parameter sets atomically between two
steps (timers, subscriptions and the parameter service share one executor thread).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger

from unicycle_abc_ros.contract import (
    CHILD_FRAME,
    CONTROLLER_STATE_FIELDS,
    TOPIC_CMD_VEL,
    TOPIC_CONTROLLER_CONFIG,
    TOPIC_CONTROLLER_STATE,
    TOPIC_ODOM,
    TOPIC_REFERENCE,
    TOPIC_WHEEL_SPEEDS,
)
from unicycle_abc_ros.core.controller import ControllerConfig, ControlStep, TrackingController
from unicycle_abc_ros.core.geometry import tracking_error
from unicycle_abc_ros.core.types import TrackingError, Twist2D, WheelSpeeds
from unicycle_abc_ros.errors import ConfigError, SingularityError
from unicycle_abc_ros.ros import params, spin_node
from unicycle_abc_ros.ros.conversions import (
    OdometrySample,
    config_msg,
    controller_state_msg,
    float64_array_msg,
    odometry_sample,
    twist_msg,
    twist_stamped_msg,
    wheel_joint_state,
)

__all__ = ['ControllerNode', 'main']

#: Subscriptions are best effort so that they match reliable and best-effort publishers alike
#: (a best-effort reader accepts both; a reliable one refuses best-effort writers).
INPUT_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
#: Late joiners (a recorder, replay) get the configuration in force.
CONFIG_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

_WARN_PERIOD_S = 2.0  # throttle for repeated warnings [s, wall clock]
_DIAGNOSTICS_PERIOD_S = 1.0  # [s, node clock]
_ZERO = Twist2D(0.0, 0.0)
_ZERO_WHEELS = WheelSpeeds(0.0, 0.0)


class _Input(NamedTuple):
    sample: OdometrySample
    received_ns: int  # node clock at receipt [ns]


class _Counters:
    """What happened since the last diagnostics message."""

    def __init__(self) -> None:
        self.steps = 0
        self.braking = 0
        self.saturated = 0
        self.in_band = 0
        self.singular = 0
        self.rejected = {TOPIC_ODOM: 0, TOPIC_REFERENCE: 0}


class ControllerNode(Node):
    """Adaptive backstepping (or baseline) tracking controller; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__('controller', **kwargs)
        self._specs = params.controller_specs()
        values = params.declare(self, self._specs)
        self._controller = TrackingController(params.controller_config_from_values(values))
        self._rate_hz = float(values['rate_hz'])
        self._dt = 1.0 / self._rate_hz
        self._timeout_ns = _seconds_to_ns(values['input_timeout_s'])
        self._stamped = bool(values['stamped_cmd_vel'])
        self._joint_names = list(values['wheel_joint_names'])
        if len(self._joint_names) != 2:
            msg = f'wheel_joint_names must name exactly (left, right), got {self._joint_names!r}'
            raise ConfigError(msg)

        self._cmd_pub = self.create_publisher(TwistStamped if self._stamped else Twist, TOPIC_CMD_VEL, 10)
        self._wheel_pub = self.create_publisher(JointState, TOPIC_WHEEL_SPEEDS, 10)
        group_topic = values['joint_group_topic']
        self._group_pub = self.create_publisher(Float64MultiArray, group_topic, 10) if group_topic else None
        self._state_pub = self.create_publisher(JointState, TOPIC_CONTROLLER_STATE, 10)
        self._config_pub = self.create_publisher(String, TOPIC_CONTROLLER_CONFIG, CONFIG_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)

        self._odom: _Input | None = None
        self._reference: _Input | None = None
        self._was_fresh = False
        self._frames: dict[str, str] = {}
        self._frames_warned = False
        self._counters = _Counters()
        self._last_reasons: list[str] = []

        self.create_subscription(Odometry, TOPIC_ODOM, self._on_odom, INPUT_QOS)
        self.create_subscription(Odometry, TOPIC_REFERENCE, self._on_reference, INPUT_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        # Registered after declaring, so that declaration itself does not run them.
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.create_timer(self._dt, self._on_timer)
        self.create_timer(_DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self._publish_config()
        self.get_logger().info(
            f'law={self.config.law} at {self._rate_hz:g} Hz, cmd_vel as '
            f'{"TwistStamped" if self._stamped else "Twist"}; waiting for odom and reference'
        )

    # --- accessors for tests and composition -------------------------------------------------

    @property
    def config(self) -> ControllerConfig:
        return self._controller.config

    @property
    def controller(self) -> TrackingController:
        return self._controller

    # --- inputs --------------------------------------------------------------------------------

    def _on_odom(self, msg: Odometry) -> None:
        self._odom = self._accept(msg, TOPIC_ODOM) or self._odom

    def _on_reference(self, msg: Odometry) -> None:
        self._reference = self._accept(msg, TOPIC_REFERENCE) or self._reference

    def _accept(self, msg: Odometry, topic: str) -> _Input | None:
        sample = odometry_sample(msg)
        if sample is None:
            self._counters.rejected[topic] += 1
            self.get_logger().warning(
                f'rejected a {topic} message with a non-finite pose, orientation or twist field',
                throttle_duration_sec=_WARN_PERIOD_S,
            )
            return None
        self._frames[topic] = msg.header.frame_id
        if not self._frames_warned and len(set(self._frames.values())) > 1:
            # Both poses must be in one frame for the error to mean anything; say so once.
            self._frames_warned = True
            self.get_logger().warning(
                f'odom is in frame {self._frames[TOPIC_ODOM]!r} but reference in '
                f'{self._frames[TOPIC_REFERENCE]!r}: the tracking error mixes frames'
            )
        return _Input(sample, self.get_clock().now().nanoseconds)

    def _stale_reasons(self, now_ns: int) -> list[str]:
        reasons = []
        for name, inp in ((TOPIC_ODOM, self._odom), (TOPIC_REFERENCE, self._reference)):
            if inp is None:
                reasons.append(f'no {name} received yet')
                continue
            age_ns = now_ns - inp.received_ns
            if age_ns < 0:
                reasons.append(f'{name} received in the future (the clock jumped back)')
            elif age_ns > self._timeout_ns:
                reasons.append(f'{name} is stale ({age_ns * 1e-9:.2f} s > input_timeout_s)')
        return reasons

    # --- the control step ------------------------------------------------------------------------

    def _on_timer(self) -> None:
        now = self.get_clock().now()
        reasons = self._stale_reasons(now.nanoseconds)
        if reasons:
            self._brake(now, reasons)
            return
        error = tracking_error(self._odom.sample.pose, self._reference.sample.pose)
        reference_twist = self._reference.sample.twist if self._controller.needs_reference_twist else None
        try:
            step = self._controller.step(error, self._dt, reference_twist)
        except SingularityError as err:
            self._counters.singular += 1
            self._brake(now, [str(err)], error)
            return
        if not all(math.isfinite(v) for v in (*step.command, *step.wheels)):
            # core.saturate already zeroes a non-finite law output; this guard is the last word.
            self._brake(now, ['the law produced a non-finite command'], error)
            return
        if not self._was_fresh:
            self._was_fresh = True
            self.get_logger().info('odom and reference fresh: tracking')
        self._counters.steps += 1
        self._counters.saturated += step.saturated
        band = self.config.law != 'kanayama' and abs(step.law.w_bar) < self.config.singularity_threshold
        self._counters.in_band += band
        self._publish(now, step.command, step.wheels, self._state_values(error, step))

    def _brake(self, now: Time, reasons: list[str], error: TrackingError | None = None) -> None:
        """Publish zero; ``error`` is given when the inputs were fresh and the law itself failed."""
        self._counters.braking += 1
        never = self._odom is None or self._reference is None
        text = '; '.join(reasons)
        if never:  # start-up: expected for a moment, not worth a warning
            self.get_logger().info(f'publishing zero commands: {text}', throttle_duration_sec=5.0)
        else:
            self.get_logger().warning(
                f'braking to zero, adaptation frozen: {text}', throttle_duration_sec=_WARN_PERIOD_S
            )
        self._was_fresh = False
        self._last_reasons = reasons
        state = self._state_values(error, None)
        if error is not None:
            state['inputs_fresh'] = 1.0
        elif not never:  # stale: show the last error the inputs describe
            e = tracking_error(self._odom.sample.pose, self._reference.sample.pose)
            state.update(x_e=e.x_e, y_e=e.y_e, theta_e=e.theta_e)
        self._publish(now, _ZERO, _ZERO_WHEELS, state)

    def _state_values(self, error: TrackingError | None, step: ControlStep | None) -> dict[str, float]:
        est = step.estimates if step is not None else self._controller.estimates
        values = dict.fromkeys(CONTROLLER_STATE_FIELDS, 0.0)
        if error is not None:
            values.update(x_e=error.x_e, y_e=error.y_e, theta_e=error.theta_e)
        values.update(v_hat=est.v_hat, omega_hat=est.omega_hat)
        if step is not None:
            law = step.law
            values.update(
                z=law.z,
                w_bar=law.w_bar,
                phi=law.phi,
                lyapunov=law.lyapunov,
                u1_raw=law.v,
                u2_raw=law.omega,
                saturation_scale=step.scale,
                adapting=float(step.adapted),
                inputs_fresh=1.0,
            )
        if self._odom is not None:
            values['odom_stamp'] = self._odom.sample.stamp_ns * 1e-9
        if self._reference is not None:
            values['reference_stamp'] = self._reference.sample.stamp_ns * 1e-9
        # Diagnostics are plotted and recorded; keep them finite too (the raw law output can be inf).
        return {k: (v if math.isfinite(v) else 0.0) for k, v in values.items()}

    def _publish(self, now: Time, cmd: Twist2D, wheels: WheelSpeeds, state: dict[str, float]) -> None:
        stamp = now.to_msg()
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
            params.controller_config_from_values(self._merged(changed))
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, changed: list[Parameter]) -> None:
        # Runs on the executor thread, so it falls between two control steps: atomic.
        values = params.values_of(self, self._specs)
        self._timeout_ns = _seconds_to_ns(values['input_timeout_s'])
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
        self._config_pub.publish(config_msg(self.config, rate_hz=self._rate_hz, stamped_cmd_vel=self._stamped))

    # --- services and diagnostics ------------------------------------------------------------

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self._controller.reset()
        est = self._controller.estimates
        response.success = True
        response.message = f'estimates reset to v_hat={est.v_hat:g}, omega_hat={est.omega_hat:g}'
        self.get_logger().info(response.message)
        return response

    def _publish_diagnostics(self) -> None:
        c, self._counters = self._counters, _Counters()
        level, problems = DiagnosticStatus.OK, []
        if c.braking:
            problems.append(f'braking in {c.braking} steps: {"; ".join(self._last_reasons) or "law"}')
        if c.singular:
            problems.append(f'w_bar = 0 in {c.singular} steps (adaptive_unguarded)')
        if c.in_band:
            problems.append(f'w_bar inside the singularity band in {c.in_band} steps')
        if c.saturated:
            problems.append(f'saturated in {c.saturated} steps')
        for topic, n in c.rejected.items():
            if n:
                problems.append(f'rejected {n} non-finite {topic} messages')
        if problems:
            level = DiagnosticStatus.WARN
        est = self._controller.estimates
        status = DiagnosticStatus(
            level=level,
            name=f'{self.get_fully_qualified_name()}: tracking',
            message='; '.join(problems) or f'tracking ({self.config.law})',
            hardware_id='',
            values=[
                KeyValue(key='law', value=self.config.law),
                KeyValue(key='steps_tracking', value=str(c.steps)),
                KeyValue(key='steps_braking', value=str(c.braking)),
                KeyValue(key='steps_saturated', value=str(c.saturated)),
                KeyValue(key='steps_in_singularity_band', value=str(c.in_band)),
                KeyValue(key='rejected_odom', value=str(c.rejected[TOPIC_ODOM])),
                KeyValue(key='rejected_reference', value=str(c.rejected[TOPIC_REFERENCE])),
                KeyValue(key='v_hat', value=f'{est.v_hat:.6g}'),
                KeyValue(key='omega_hat', value=f'{est.omega_hat:.6g}'),
            ],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)


def _seconds_to_ns(seconds: float) -> int:
    return int(round(float(seconds) * 1e9))


def main(args: list[str] | None = None) -> int:
    return spin_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
