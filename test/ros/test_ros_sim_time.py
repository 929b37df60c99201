"""Fast tests of the controller under use_sim_time, in one process and one executor: the lockstep closed loop,
and a hand-fed clock for ``trigger: odom`` and the latency compensation.

Each test has its own ROS domain and its own rclpy context (the ``probe`` fixture), and every wait is bounded.
"""

from __future__ import annotations

import time

import pytest
from nav_msgs.msg import Odometry
from probe_harness import ROBOT_POSE, Probe
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from unicycle_abc_ros.core import Pose2D, Twist2D
from unicycle_abc_ros.ros.controller_node import ControllerNode
from unicycle_abc_ros.ros.conversions import controller_state_from_msg, ns_to_time_msg, odometry_msg
from unicycle_abc_ros.ros.demo import TrackingObserver
from unicycle_abc_ros.ros.plant_node import PlantNode
from unicycle_abc_ros.ros.reference_node import ReferenceNode

pytestmark = pytest.mark.ros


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
            JointState,
            'controller_state',
            lambda m: self.states.__setitem__(_ns(m.header.stamp), controller_state_from_msg(m)),
            100,
        )
        from diagnostic_msgs.msg import DiagnosticArray

        n.create_subscription(
            DiagnosticArray,
            '/diagnostics',
            lambda m: self.diagnostics.extend({kv.key: kv.value for kv in s.values} for s in m.status),
            10,
        )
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
