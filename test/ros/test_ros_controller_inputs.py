"""Fast tests of the controller's inputs, in one process and one executor: braking until both are fresh, stale,
non-finite and best-effort odometry, an input that arrives before its clock tick, and the law at w_bar = 0.

Each test has its own ROS domain and its own rclpy context (the ``probe`` fixture), and every wait is bounded.
"""

from __future__ import annotations

import math
import time

import pytest
from nav_msgs.msg import Odometry
from probe_harness import REFERENCE_POSE, ROBOT_POSE, nonzero
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from unicycle_abc_ros.core import Twist2D
from unicycle_abc_ros.ros.controller_node import ControllerNode
from unicycle_abc_ros.ros.conversions import controller_state_from_msg, ns_to_time_msg, odometry_msg

pytestmark = pytest.mark.ros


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
    assert probe.spin_until(lambda: nonzero(probe.cmds[-1]), 10.0)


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
    assert probe.spin_until(lambda: probe.states[-1]['inputs_fresh'] == 1.0 and nonzero(probe.cmds[-1]), 5.0)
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
        lambda m: fresh.__setitem__(
            m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, controller_state_from_msg(m)['inputs_fresh']
        ),
        100,
    )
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
    assert nonzero(probe.cmds[-1])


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
