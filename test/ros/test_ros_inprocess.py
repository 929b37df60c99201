"""Fast tests: the nodes in one process and one executor, with a probe node that feeds and watches them.

Each test has its own ROS domain and its own rclpy context, and every wait is bounded.
"""

from __future__ import annotations

import math
import time

import pytest
import rclpy
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from unicycle_abc_ros.core import Pose2D, TrackingError, Twist2D, robot_pose_from_error
from unicycle_abc_ros.ros.controller_node import ControllerNode
from unicycle_abc_ros.ros.conversions import (
    controller_state_from_msg,
    ns_to_time_msg,
    odometry_msg,
    odometry_sample,
    twist_stamped_msg,
)
from unicycle_abc_ros.ros.demo import TrackingObserver
from unicycle_abc_ros.ros.plant_node import PlantNode
from unicycle_abc_ros.ros.reference_node import ReferenceNode

pytestmark = pytest.mark.ros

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


@pytest.fixture
def probe(domain_id):
    p = Probe(domain_id)
    yield p
    p.close()


def _nonzero(cmd: Twist2D) -> bool:
    return cmd.v != 0.0 or cmd.omega != 0.0


# --- controller: inputs ----------------------------------------------------------------------


def test_controller_publishes_zero_and_does_not_adapt_before_both_inputs(probe):
    probe.add(ControllerNode)
    probe.watch_controller()
    feed = probe.feed()
    feed.ref_on = False  # odom alone is not enough
    assert probe.spin_until(lambda: len(probe.cmds) >= 50, 15.0)
    assert all(c == Twist2D(0.0, 0.0) for c in probe.cmds)
    assert all(s['inputs_fresh'] == 0.0 and s['adapting'] == 0.0 for s in probe.states)
    assert all(s['v_hat'] == 0.0 and s['omega_hat'] == 0.0 for s in probe.states)
    feed.ref_on = True  # and with both, the same node tracks: the zeros above were not an accident
    assert probe.spin_until(lambda: _nonzero(probe.cmds[-1]), 10.0)


def test_stale_odometry_brakes_to_zero_freezes_adaptation_and_resumes(probe):
    probe.add(ControllerNode, params={'input_timeout_s': 0.3})
    probe.watch_controller()
    feed = probe.feed()
    assert probe.spin_until(lambda: probe.states and probe.states[-1]['inputs_fresh'] == 1.0, 15.0)
    probe.spin_for(0.3)
    feed.odom_on = False
    stopped = time.monotonic()
    assert probe.spin_until(lambda: probe.states[-1]['inputs_fresh'] == 0.0, 5.0)
    # The controller brakes at the first step after the input is 0.3 s old; allow executor jitter.
    assert time.monotonic() - stopped < 0.3 + 0.4
    frozen = probe.states[-1]['v_hat'], probe.states[-1]['omega_hat']
    n = len(probe.cmds)
    probe.spin_for(0.5)
    assert all(c == Twist2D(0.0, 0.0) for c in probe.cmds[n:])
    assert (probe.states[-1]['v_hat'], probe.states[-1]['omega_hat']) == frozen
    feed.odom_on = True
    assert probe.spin_until(lambda: probe.states[-1]['inputs_fresh'] == 1.0 and _nonzero(probe.cmds[-1]), 5.0)
    assert probe.spin_until(lambda: probe.states[-1]['v_hat'] != frozen[0], 5.0)  # adapting again


def test_input_that_arrives_just_before_its_clock_tick_ages_from_its_stamp(probe):
    """The plant publishes odom stamped t_k, then /clock = t_k: the controller can hold the message
    while its clock still reads t_(k-1). It must brake input_timeout_s after the stamp, not one step early."""
    rate_hz, timeout_s = 50.0, 0.5
    probe.add(ControllerNode, params={'use_sim_time': True, 'rate_hz': rate_hz, 'input_timeout_s': timeout_s})
    clock_pub = probe.node.create_publisher(Clock, '/clock', QoSProfile(depth=1))
    odom_pub = probe.node.create_publisher(Odometry, 'odom', 10)
    ref_pub = probe.node.create_publisher(Odometry, 'reference', 10)
    fresh: dict[int, float] = {}  # step time [ns] -> inputs_fresh
    probe.node.create_subscription(
        JointState,
        'controller_state',
        lambda m: fresh.__setitem__(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                                    controller_state_from_msg(m)['inputs_fresh']),
        100,
    )  # fmt: skip
    assert probe.spin_until(lambda: probe.node.count_subscribers('/clock') >= 1, 10.0)
    assert probe.spin_until(lambda: probe.node.count_subscribers('odom') >= 1, 10.0)
    step_ns = int(1e9 / rate_hz)

    def inputs(t_ns: int) -> None:
        stamp = ns_to_time_msg(t_ns)
        odom_pub.publish(odometry_msg(ROBOT_POSE, Twist2D(0.0, 0.0), stamp, 'odom', 'base_link'))
        ref_pub.publish(odometry_msg(REFERENCE_POSE, Twist2D(0.5, 0.6), stamp, 'odom', 'reference_link'))

    def tick(t_ns: int) -> float:
        clock_pub.publish(Clock(clock=ns_to_time_msg(t_ns)))
        assert probe.spin_until(lambda: t_ns in fresh, 5.0), f'no control step at {t_ns * 1e-9:.2f} s'
        return fresh[t_ns]

    t_ns = 10**9
    for _ in range(10):  # tracking, each input published with its tick
        inputs(t_ns)
        tick(t_ns)
        t_ns += step_ns
    assert fresh[t_ns - step_ns] == 1.0
    last_ns = t_ns
    inputs(last_ns)  # the last inputs, one step ahead of the clock
    probe.spin_for(0.1)
    while t_ns < last_ns + int(timeout_s * 1e9):
        assert tick(t_ns) == 1.0, f'braked at {(t_ns - last_ns) * 1e-9:.2f} s after the last stamp'
        t_ns += step_ns
    assert tick(t_ns) == 1.0  # exactly input_timeout_s old: not yet stale
    assert tick(t_ns + step_ns) == 0.0  # older: brakes


@pytest.mark.parametrize(
    'spoil',
    [
        pytest.param(lambda m: setattr(m.pose.pose.position, 'x', math.nan), id='position'),
        pytest.param(lambda m: setattr(m.pose.pose.orientation, 'z', math.inf), id='orientation'),
        pytest.param(lambda m: setattr(m.twist.twist.angular, 'z', math.nan), id='twist'),
    ],
)
def test_non_finite_odometry_is_rejected_and_nothing_non_finite_is_published(probe, spoil):
    probe.add(ControllerNode, params={'input_timeout_s': 0.3})
    probe.watch_controller()
    feed = probe.feed()
    assert probe.spin_until(lambda: probe.states and probe.states[-1]['inputs_fresh'] == 1.0, 15.0)
    feed.spoil = spoil
    spoilt_from = feed.last_good_odom_ns
    # The bad odom is dropped, so the last good one ages out: the controller brakes.
    assert probe.spin_until(lambda: probe.states[-1]['inputs_fresh'] == 0.0, 5.0)
    probe.spin_for(0.3)
    assert probe.states[-1]['odom_stamp'] == pytest.approx(spoilt_from * 1e-9, abs=1e-6)
    assert all(math.isfinite(v) for c in probe.cmds for v in c)
    assert all(math.isfinite(v) for s in probe.states for v in s.values())
    assert probe.cmds[-1] == Twist2D(0.0, 0.0)


def test_odometry_from_a_best_effort_publisher_is_accepted(probe):
    probe.add(ControllerNode)
    probe.watch_controller()
    probe.feed(qos=QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
    assert probe.spin_until(lambda: probe.states and probe.states[-1]['inputs_fresh'] == 1.0, 15.0)
    assert _nonzero(probe.cmds[-1])


def test_unguarded_law_at_w_bar_zero_brakes_instead_of_dividing_by_zero(probe):
    # Robot on the reference: theta_e = 0, and omega_hat0 = 0, so w_bar = k1 theta_e + omega_hat = 0 exactly.
    # With v_hat0 = 0.5 the guarded law would command u1 = v_hat cos(0) = 0.5; the unguarded one cannot.
    probe.add(ControllerNode, params={'law': 'adaptive_unguarded', 'estimator.v_hat0': 0.5})
    probe.watch_controller()
    probe.feed(robot=REFERENCE_POSE)
    assert probe.spin_until(lambda: len(probe.states) >= 30 and probe.states[-1]['odom_stamp'] > 0, 15.0)
    probe.spin_for(0.2)
    assert all(c == Twist2D(0.0, 0.0) for c in probe.cmds)
    state = probe.states[-1]
    assert state['saturation_scale'] == 0.0 and state['adapting'] == 0.0
    assert state['inputs_fresh'] == 1.0  # braking for the law, not for the inputs


def test_guarded_law_at_w_bar_zero_drives_on(probe):
    # The counterpart of the test above: the same state, the default law, u1 = 0.5 m/s. The feed
    # re-stamps one frozen pose, which the commands sent contradict: the law alone, no prediction.
    probe.add(ControllerNode, params={'estimator.v_hat0': 0.5, 'latency_compensation': False})
    probe.watch_controller()
    probe.feed(robot=REFERENCE_POSE)
    assert probe.spin_until(lambda: probe.states and probe.states[-1]['inputs_fresh'] == 1.0, 15.0)
    assert probe.cmds[-1].v == pytest.approx(0.5, abs=0.01)


# --- controller: parameters and services ---------------------------------------------------------


def _param_msgs(**values) -> list[ParameterMsg]:
    return [Parameter(name.replace('__', '.'), value=v).to_parameter_msg() for name, v in values.items()]


def test_invalid_parameter_set_is_rejected_with_its_reason_and_old_gains_stay(probe):
    controller = probe.add(ControllerNode)
    client = probe.node.create_client(SetParametersAtomically, '/controller/set_parameters_atomically')
    # k1 is valid on its own, but the set is not: v_hat0 = 0 would lie outside [-inf, -1].
    result = probe.call(
        client,
        SetParametersAtomically.Request(parameters=_param_msgs(gains__k1=2.0, estimator__v_hat_max=-1.0)),
    ).result
    assert not result.successful
    assert 'v_hat0=0.0 must lie in [v_hat_min, v_hat_max]' in result.reason
    assert controller.get_parameter('gains.k1').value == 1.25
    assert controller.config.gains.k1 == 1.25
    assert math.isinf(controller.config.estimator.v_hat_max)


def test_out_of_range_parameter_is_rejected_by_its_descriptor(probe):
    controller = probe.add(ControllerNode)
    client = probe.node.create_client(SetParameters, '/controller/set_parameters')
    (result,) = probe.call(client, SetParameters.Request(parameters=_param_msgs(gains__k2=-3.0))).results
    assert not result.successful and controller.config.gains.k2 == 3.5


def test_valid_limit_update_takes_effect_and_is_republished(probe):
    probe.add(ControllerNode)
    probe.watch_controller()
    configs: list[str] = []
    probe.node.create_subscription(
        String,
        'controller_config',
        lambda m: configs.append(m.data),
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL),
    )
    probe.feed()
    # Unlimited, the paper's initial error asks for u1 around 0.9 m/s (see config/controller.yaml).
    assert probe.spin_until(lambda: probe.cmds and abs(probe.cmds[-1].v) > 0.2, 15.0)
    assert probe.spin_until(lambda: bool(configs), 5.0)
    client = probe.node.create_client(SetParameters, '/controller/set_parameters')
    (result,) = probe.call(client, SetParameters.Request(parameters=_param_msgs(limits__max_linear=0.05))).results
    assert result.successful, result.reason
    n = len(probe.cmds)
    assert probe.spin_until(lambda: len(probe.cmds) > n + 20, 5.0)
    assert all(abs(c.v) <= 0.05 + 1e-12 for c in probe.cmds[n + 1 :])
    assert probe.spin_until(lambda: '"max_linear": 0.05' in configs[-1], 5.0)


def test_reset_service_restores_the_initial_estimates(probe):
    probe.add(ControllerNode)
    probe.watch_controller()
    probe.feed()
    assert probe.spin_until(lambda: probe.states and abs(probe.states[-1]['v_hat']) > 0.05, 15.0)
    client = probe.node.create_client(Trigger, '/controller/reset')
    response = probe.call(client, Trigger.Request())
    assert response.success
    n = len(probe.states)
    assert probe.spin_until(lambda: len(probe.states) > n + 5, 5.0)
    # The first step after the reset used v_hat0 = omega_hat0 = 0 (then adaptation goes on).
    assert any(s['v_hat'] == 0.0 and s['omega_hat'] == 0.0 for s in probe.states[n:])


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
    moving = lambda: [k for k, c in cmds.items() if _nonzero(c) and k in joints]  # noqa: E731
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


# --- plant ----------------------------------------------------------------------------------------


def _watch_odom(probe: Probe) -> list:
    seen: list = []
    probe.node.create_subscription(Odometry, 'odom', lambda m: seen.append(odometry_sample(m)), 100)
    return seen


def test_plant_drops_stamped_commands_older_than_the_timeout(probe):
    probe.add(PlantNode, params={'stamped_cmd_vel': True, 'command_timeout': 0.2})
    odom = _watch_odom(probe)
    pub = probe.node.create_publisher(TwistStamped, 'cmd_vel', 10)
    assert probe.spin_until(lambda: len(odom) > 5 and pub.get_subscription_count() > 0, 15.0)

    def send(age_s: float) -> None:
        now_ns = probe.node.get_clock().now().nanoseconds
        pub.publish(twist_stamped_msg(Twist2D(1.0, 0.0), ns_to_time_msg(now_ns - int(age_s * 1e9)), 'base_link'))

    for _ in range(30):  # 0.5 s old: diff_drive_controller would drop these, so must the plant
        send(0.5)
        probe.spin_for(0.01)
    assert all(s.twist == Twist2D(0.0, 0.0) and s.pose == Pose2D(0.0, 0.0, 0.0) for s in odom)
    for _ in range(30):  # fresh ones drive it
        send(0.0)
        probe.spin_for(0.01)
    assert probe.spin_until(lambda: odom[-1].pose.x > 0.05, 5.0)


def test_plant_stops_when_commands_stop(probe):
    probe.add(PlantNode, params={'command_timeout': 0.2})
    odom = _watch_odom(probe)
    pub = probe.node.create_publisher(Twist, 'cmd_vel', 10)
    assert probe.spin_until(lambda: len(odom) > 5 and pub.get_subscription_count() > 0, 15.0)
    cmd = Twist()
    cmd.linear.x, cmd.angular.z = 0.5, 0.2
    for _ in range(20):
        pub.publish(cmd)
        probe.spin_for(0.01)
    assert probe.spin_until(lambda: odom[-1].twist == Twist2D(0.5, 0.2), 2.0)
    assert probe.spin_until(lambda: odom[-1].twist == Twist2D(0.0, 0.0), 0.2 + 0.5)
    x = odom[-1].pose.x
    probe.spin_for(0.2)
    assert odom[-1].pose.x == x > 0.0


def test_plant_odometry_noise_is_reproducible_from_its_seed(probe):
    noisy = {'noise_position_std': 0.05, 'noise_heading_std': 0.01}
    seen: dict[str, list] = {'/a': [], '/b': [], '/c': []}
    for ns, seed in (('/a', 7), ('/b', 7), ('/c', 8)):
        probe.add(PlantNode, namespace=ns, params={**noisy, 'noise_seed': seed})
        probe.node.create_subscription(Odometry, f'{ns}/odom', lambda m, ns=ns: seen[ns].append(m), 100)
    assert probe.spin_until(lambda: all(len(v) >= 10 for v in seen.values()), 15.0)
    poses = {ns: [odometry_sample(m).pose for m in msgs[:10]] for ns, msgs in seen.items()}
    # The robot stands still at the origin: everything reported is noise, with the configured covariance.
    assert poses['/a'] == poses['/b'] != poses['/c']
    assert any(abs(p.x) > 1e-3 for p in poses['/a'])
    assert seen['/a'][0].pose.covariance[0] == pytest.approx(0.05**2)


def test_plant_applies_commands_after_the_command_delay(probe):
    probe.add(PlantNode, params={'command_delay': 0.4, 'command_timeout': 1.0})
    odom = _watch_odom(probe)
    pub = probe.node.create_publisher(Twist, 'cmd_vel', 10)
    assert probe.spin_until(lambda: len(odom) > 5 and pub.get_subscription_count() > 0, 15.0)
    cmd = Twist()
    cmd.linear.x = 0.5
    pub.publish(cmd)
    sent = time.monotonic()
    assert probe.spin_until(lambda: odom[-1].twist.v == 0.5, 3.0)
    # Applied at the first plant step after 0.4 s; allow executor jitter on a busy machine.
    assert 0.4 <= time.monotonic() - sent < 0.4 + 0.3


@pytest.mark.parametrize(
    ('kind', 'extra'),
    [('circle', {}), ('line', {'v_r': 0.3}), ('figure_eight', {'amplitude': 1.5, 'period': 20.0})],
)
def test_reference_publishes_the_core_generator_from_its_first_tick(probe, kind, extra):
    from unicycle_abc_ros.core import make_reference

    start = {'start.x': 1.0, 'start.theta': 0.5}
    probe.add(ReferenceNode, params={'kind': kind, 'min_subscribers': 1, **start, **extra})
    seen: list = []
    probe.node.create_subscription(Odometry, 'reference', lambda m: seen.append((m, odometry_sample(m))), 100)
    assert probe.spin_until(lambda: len(seen) >= 20, 15.0)
    msg, first = seen[0]
    assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'reference_link')
    ref = make_reference(kind, start_x=1.0, start_theta=0.5, **extra)
    # min_subscribers = 1 (the probe): the probe sees t = 0, at the start position.
    assert (first.pose.x, first.pose.y) == pytest.approx((1.0, 0.0), abs=1e-12)
    for _, s in seen:
        expected = ref.sample((s.stamp_ns - first.stamp_ns) * 1e-9)
        assert s.twist.v == pytest.approx(expected.twist.v, abs=1e-12)
        assert s.twist.omega == pytest.approx(expected.twist.omega, abs=1e-12)
        assert s.pose.x == pytest.approx(expected.pose.x, abs=1e-9)
        assert s.pose.y == pytest.approx(expected.pose.y, abs=1e-9)
    if kind == 'line':
        assert all(s.twist.omega == 0.0 for _, s in seen)


# --- closed loops in one executor ---------------------------------------------------------------


@pytest.mark.parametrize('law', ['adaptive', 'kanayama'])
def test_in_process_lockstep_loop_tracks_the_paper_circle(probe, law):
    sim = {'use_sim_time': True}
    observer = TrackingObserver(probe.node)
    probe.add(ReferenceNode, params=sim)
    probe.add(ControllerNode, params={**sim, 'law': law})
    probe.spin_for(0.3)
    plant = probe.add(
        PlantNode,
        params={
            'publish_clock': True,
            'lockstep_wait_for_reference': True,
            'lockstep_min_subscribers': 2,
            'initial_pose.x': ROBOT_POSE.x,
            'initial_pose.y': ROBOT_POSE.y,
            'initial_pose.theta': ROBOT_POSE.theta,
        },
    )
    wall0 = time.monotonic()
    assert probe.spin_until(lambda: observer.elapsed_s >= 10.0, 60.0), f'only {observer.elapsed_s:.1f} s in 60 s'
    wall = time.monotonic() - wall0
    late = [e for t, e in observer.errors if t >= 8.0]
    assert len(late) >= 150  # most of the 200 samples in [8, 10] s were compared
    assert max(max(abs(c) for c in e) for e in late) < 0.02
    assert plant.steps * 0.01 / wall > 1.0  # even in one Python thread, faster than real time


class _ManualClock:
    """A controller under use_sim_time, fed by hand: /clock, odom and reference with chosen stamps."""

    def __init__(self, probe: Probe, **params) -> None:
        self.probe = probe
        self.node = probe.add(ControllerNode, params={'use_sim_time': True, **params})
        n = probe.node
        self.clock_pub = n.create_publisher(Clock, '/clock', QoSProfile(depth=1))
        self.odom_pub = n.create_publisher(Odometry, 'odom', 10)
        self.ref_pub = n.create_publisher(Odometry, 'reference', 10)
        self.states: dict[int, dict[str, float]] = {}  # controller_state stamp [ns] -> fields
        self.diagnostics: list[dict[str, str]] = []
        n.create_subscription(
            JointState, 'controller_state',
            lambda m: self.states.__setitem__(_ns(m.header.stamp), controller_state_from_msg(m)), 100,
        )  # fmt: skip
        from diagnostic_msgs.msg import DiagnosticArray

        n.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: self.diagnostics.extend({kv.key: kv.value for kv in s.values} for s in m.status), 10,
        )  # fmt: skip
        for topic in ('/clock', 'odom', 'reference'):
            assert probe.spin_until(lambda t=topic: n.count_subscribers(t) >= 1, 10.0), topic

    def clock(self, t_ns: int) -> None:
        self.clock_pub.publish(Clock(clock=ns_to_time_msg(t_ns)))

    def odom(self, pose: Pose2D, t_ns: int, twist: Twist2D = Twist2D(0.0, 0.0)) -> None:
        self.odom_pub.publish(odometry_msg(pose, twist, ns_to_time_msg(t_ns), 'odom', 'base_link'))

    def reference(self, pose: Pose2D, t_ns: int, twist: Twist2D = Twist2D(0.5, 0.6)) -> None:
        self.ref_pub.publish(odometry_msg(pose, twist, ns_to_time_msg(t_ns), 'odom', 'reference_link'))

    def state_at(self, t_ns: int, fresh: bool = True) -> dict[str, float]:
        """The state of the step at ``t_ns``: by default one that tracked (a timer may brake there first)."""

        def done() -> bool:
            return t_ns in self.states and (not fresh or self.states[t_ns]['inputs_fresh'] == 1.0)

        assert self.probe.spin_until(done, 5.0), f'no step at {t_ns * 1e-9:.3f} s: {self.states.get(t_ns)}'
        return self.states[t_ns]


def _ns(stamp) -> int:
    return stamp.sec * 10**9 + stamp.nanosec


def test_odom_trigger_steps_once_per_odom_at_its_instant_and_integrates_the_stamp_interval(probe):
    from unicycle_abc_ros.core import CircleReference

    mc = _ManualClock(probe, trigger='odom', rate_hz=50.0)
    circle = CircleReference()
    # Warm-up until a step tracks (a best-effort reader can miss the first messages of a new writer);
    # then 0.8 s of silence, so that the controller brakes and forgets its last step.
    t_ns = 200_000_000
    while not any(s['inputs_fresh'] == 1.0 for s in mc.states.values()):
        assert t_ns < 700_000_000, 'the controller never tracked'
        mc.clock(t_ns)
        probe.spin_for(0.05)
        mc.reference(circle.sample(t_ns * 1e-9).pose, t_ns)
        probe.spin_for(0.05)  # the reference first: the step runs when odom arrives
        mc.odom(ROBOT_POSE, t_ns)
        probe.spin_for(0.1)
        t_ns += 10_000_000
    mc.states.clear()
    # Odometry at an irregular 30-45 ms; the clock reads each odom's stamp when it arrives.
    stamps = [10**9 + k * 10**6 for k in (0, 30, 70, 100, 145, 175)]
    for t_ns in stamps:
        mc.clock(t_ns)
        probe.spin_for(0.05)  # the clock first: a reference stamped ahead of it would be from the future
        mc.reference(circle.sample(t_ns * 1e-9).pose, t_ns)
        probe.spin_for(0.05)
        mc.odom(ROBOT_POSE, t_ns)
        mc.state_at(t_ns)  # one step, at once, stamped with the odom's instant
    fresh = {t: s for t, s in mc.states.items() if s['inputs_fresh'] == 1.0}
    assert sorted(fresh) == stamps
    dts = [fresh[t]['step_dt'] for t in stamps]
    # The first step after the start integrates one nominal period (1/rate_hz); then each the interval.
    assert dts == pytest.approx([0.02] + [(b - a) * 1e-9 for a, b in zip(stamps, stamps[1:])], abs=1e-12)
    assert all(fresh[t]['odom_age'] == 0.0 for t in stamps)


def test_latency_compensation_carries_a_late_reference_to_the_step_with_the_estimates(probe):
    from unicycle_abc_ros.core import CircleReference

    # Estimates at the truth, robot exactly on the circle at t, the reference 100 ms late:
    # carried 0.1 s along the arc at (v_hat, omega_hat) = (v_r, omega_r) it is the circle at t, so
    # the error the law uses is zero; used as it is, the reference lies 0.05 m behind (x_e = -0.05).
    mc = _ManualClock(probe, **{'estimator.v_hat0': 0.5, 'estimator.omega_hat0': 0.6, 'rate_hz': 50.0})
    circle = CircleReference()
    t_ns = 10**9
    mc.clock(t_ns)

    def step(t_ns: int) -> dict[str, float]:
        mc.odom(circle.sample(t_ns * 1e-9).pose, t_ns, Twist2D(0.5, 0.6))
        mc.reference(circle.sample(t_ns * 1e-9 - 0.1).pose, t_ns - 10**8)
        probe.spin_for(0.05)
        mc.clock(t_ns)
        return mc.state_at(t_ns)

    for _ in range(3):
        t_ns += 20_000_000
        s = step(t_ns)
    assert s['inputs_fresh'] == 1.0 and s['reference_age'] == pytest.approx(0.1) and s['odom_age'] == 0.0
    assert abs(s['x_e']) < 1e-6 and abs(s['y_e']) < 1e-6
    assert s['reference_prediction'] == pytest.approx(0.05, abs=1e-3)
    (result,) = probe.call(
        probe.node.create_client(SetParameters, '/controller/set_parameters'),
        SetParameters.Request(parameters=[Parameter('latency_compensation', value=False).to_parameter_msg()]),
    ).results
    assert result.successful, result.reason
    t_ns += 20_000_000
    s = step(t_ns)
    assert s['x_e'] == pytest.approx(-0.05, abs=2e-3) and s['reference_prediction'] == 0.0
    # The diagnostics report the input ages of their period (p50 and max, in ms).
    for _ in range(60):
        t_ns += 20_000_000
        step(t_ns)
    assert probe.spin_until(lambda: any('reference_age_p50_ms' in d for d in mc.diagnostics), 5.0)
    # The last full period: its steps all had the reference 100 ms late and the odom of their instant.
    d = [d for d in mc.diagnostics if int(d['steps_tracking']) >= 40][-1]
    assert float(d['reference_age_p50_ms']) == pytest.approx(100.0, abs=1e-6)
    assert float(d['odom_age_max_ms']) == pytest.approx(0.0, abs=1e-6)
