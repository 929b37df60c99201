"""Fast tests of the plant and reference nodes, in one process and one executor: command timeout and delay,
reproducible odometry noise, and the reference generators from their first tick.

Each test has its own ROS domain and its own rclpy context (the ``probe`` fixture), and every wait is bounded.
"""

from __future__ import annotations

import time

import pytest
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from probe_harness import Probe
from rclpy.qos import DurabilityPolicy, QoSProfile

from unicycle_abc_ros.core import Pose2D, Twist2D
from unicycle_abc_ros.ros.conversions import ns_to_time_msg, odometry_sample, quaternion_from_yaw, twist_stamped_msg
from unicycle_abc_ros.ros.plant_node import PlantNode
from unicycle_abc_ros.ros.reference_node import ReferenceNode

pytestmark = pytest.mark.ros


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
    [
        ('circle', {}),
        ('line', {'v_r': 0.3}),
        ('figure_eight', {'amplitude': 1.5, 'period': 20.0}),
        ('maneuvers', {'ramp_s': 0.5}),
    ],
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


def _path_msg(t0_ns: int, poses: list[tuple[float, float, float, float]], frame: str = 'odom') -> Path:
    msg = Path()
    msg.header.frame_id = frame
    for dt, x, y, th in poses:
        p = PoseStamped()
        p.header.stamp = ns_to_time_msg(t0_ns + round(dt * 1e9))
        p.header.frame_id = frame
        p.pose.position.x, p.pose.position.y = x, y
        q = quaternion_from_yaw(th)
        p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z, p.pose.orientation.w = q
        msg.poses.append(p)
    return msg


def test_reference_plays_a_stamped_path_on_its_own_stamps_and_refuses_a_bad_one(probe):
    node = probe.add(ReferenceNode, params={'kind': 'path'})
    seen: list = []
    probe.node.create_subscription(Odometry, 'reference', lambda m: seen.append(odometry_sample(m)), 100)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = probe.node.create_publisher(Path, 'reference_trajectory', latched)
    probe.spin_for(0.5)
    assert not seen  # nothing to play yet
    now_ns = node.get_clock().now().nanoseconds
    line = [(0.1 * k, 0.05 * k, 0.0, 0.0) for k in range(60)]  # 0.5 m/s along x for 5.9 s, from now
    pub.publish(_path_msg(now_ns, line))
    assert probe.spin_until(lambda: len(seen) >= 30, 15.0)
    for s in seen:
        t = (s.stamp_ns - now_ns) * 1e-9
        if 0.0 < t < 5.8:
            assert s.pose.x == pytest.approx(0.5 * t, abs=1e-6) and s.twist.v == pytest.approx(0.5, abs=1e-6)
    # A path that goes back in time is refused; the last good one plays on.
    bad = [(0.0, 0.0, 0.0, 0.0), (0.2, 0.1, 0.0, 0.0), (0.1, 0.2, 0.0, 0.0)]
    pub.publish(_path_msg(now_ns, bad))
    n = len(seen)
    assert probe.spin_until(lambda: len(seen) >= n + 20, 15.0)
    t = (seen[-1].stamp_ns - now_ns) * 1e-9
    assert t < 5.8 and seen[-1].pose.x == pytest.approx(0.5 * t, abs=1e-6)
