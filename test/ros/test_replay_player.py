"""The player publishes a bag's selected topics back onto ROS, byte for byte, with /clock, at a chosen speed."""

from __future__ import annotations

import signal
import statistics
import time

import pytest
from analysis_bags import SyntheticBag
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import wait_until
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from unicycle_abc_ros.core import ControllerConfig, Pose2D, Twist2D

pytestmark = pytest.mark.ros

DURATION_S = 2.0  # of the synthetic bag
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _bag(path):
    """2 s of odom and reference at 100 Hz (stamps from 1000 s), one latched controller_config."""
    bag = SyntheticBag(path, topics={'odom', 'reference', 'controller_config'})
    t0 = 1_000_000_000_000
    bag.config(t0, ControllerConfig())
    for k in range(int(DURATION_S * 100) + 1):
        t = t0 + 10_000_000 * k
        bag.odom(t, t, Pose2D(0.01 * k, 0.0, 0.0), Twist2D(1.0, 0.0))
        bag.reference(t, t, Pose2D(0.0, 0.01 * k, 0.0))
    return bag.close()


def test_player_publishes_selected_topics_with_clock_at_twice_the_speed(ros, spawn, tmp_path):
    node, ex = ros
    bag = _bag(tmp_path / 'bag')
    with AnyReader([bag]) as r:
        stored = [bytes(raw) for c, _, raw in r.messages() if c.topic == '/odom']
        end_ns = r.end_time - 1  # the last message's log time (rosbags' end_time is exclusive)
    odom: list[tuple[float, bytes]] = []
    clock: list[int] = []
    config: list[bytes] = []
    reference: list[bytes] = []
    node.create_subscription(Odometry, 'odom', lambda b: odom.append((time.monotonic(), b)), 1000, raw=True)
    node.create_subscription(Odometry, 'reference', reference.append, 1000, raw=True)
    node.create_subscription(String, 'controller_config', config.append, LATCHED, raw=True)
    node.create_subscription(Clock, '/clock', lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec), 1000)

    player = spawn(
        'player',
        str(bag),
        '--topics',
        'odom',
        'controller_config',
        '--rate',
        '2',
        '--delay',
        '0.5',
        '--ros-args',
        '-p',
        'wait_for_subscribers:=1',
    )  # the test node subscribes both
    done = wait_until(lambda: not player.alive(), 30.0, spin=lambda: ex.spin_once(timeout_sec=0.02))
    assert done, 'player did not finish'
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.02)
    assert player.stop(signal.SIGINT) == 0
    log = player.log_path.read_text()
    assert f'played {len(stored) + 1} messages' in log

    # Byte for byte and in order (RTPS may pad a payload to 4 bytes between processes).
    assert [b[: len(s)] for (_, b), s in zip(odom, stored)] == stored
    assert len(odom) == len(stored)
    assert len(config) == 1
    assert reference == [], 'an unselected topic was played'
    # 2 s of bag at rate 2 take about 1 s of wall time (loose bounds: the CPUs are shared).
    wall = odom[-1][0] - odom[0][0]
    assert 0.6 < wall < 1.6, wall
    # /clock carries bag time, never goes back, and ends at the bag's end.
    assert clock == sorted(clock)
    assert clock[-1] == end_ns
    assert clock[0] >= 1_000_000_000_000


def test_player_refuses_a_missing_bag(spawn, tmp_path):
    player = spawn('player', str(tmp_path / 'nope'))
    player.proc.wait(timeout=30)
    out = player.log_path.read_text()
    assert player.proc.returncode == 1
    assert 'player: error:' in out and 'no such file or directory' in out and 'Traceback' not in out


def test_controller_runs_against_a_played_bag_and_reproduces_its_commands(ros, spawn):
    # The shipped simulate bag's odom and reference (log time = stamp = simulated time), played
    # with /clock; a controller with use_sim_time and the bag's own (default) parameters steps on
    # them at 100 Hz of bag time. Its commands must follow the recorded ones: same law, same
    # inputs, up to which sample each tick happens to see.
    from pathlib import Path

    from geometry_msgs.msg import Twist
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    from unicycle_abc_ros.ros.conversions import controller_state_from_msg

    node, ex = ros
    live = Path(__file__).resolve().parents[2] / 'bags' / 'reference_sim'
    # The first 15 s of the 30 s bag (played at twice the speed): the estimates are within 1 % of
    # the truth by then, and u1 within 0.004 of v_hat (the recorded run).
    played_s = 15.0
    with AnyReader([live]) as r:
        conns = [c for c in r.connections if c.topic.lstrip('/') == 'cmd_vel']
        end_ns = r.start_time + round(played_s * 1e9)
        recorded = [r.deserialize(raw, c.msgtype) for c, t, raw in r.messages(connections=conns) if t <= end_ns]
    rec_v = [m.linear.x for m in recorded]
    got: list[tuple[float, float]] = []
    node.create_subscription(Twist, 'cmd_vel', lambda m: got.append((m.linear.x, m.angular.z)), qos_profile_sensor_data)
    states: list[dict[str, float]] = []
    node.create_subscription(JointState, 'controller_state', lambda m: states.append(controller_state_from_msg(m)), 100)
    controller = spawn('controller', '--ros-args', '-p', 'use_sim_time:=true')
    assert wait_until(lambda: node.count_publishers('cmd_vel') > 0, 20.0, spin=lambda: ex.spin_once(0.05))
    # /clock at 400 Hz of wall time = 200 Hz of bag time, so no 10 ms control tick is skipped; the
    # bag starts only once the controller subscribes both topics (else it misses the start).
    player = spawn(
        'player',
        str(live),
        '--topics',
        'odom',
        'reference',
        '--rate',
        '2.0',
        '--playback-duration',
        str(played_s),
        '--ros-args',
        '-p',
        'clock_hz:=400.0',
        '-p',
        'wait_for_subscribers:=1',
    )
    assert wait_until(lambda: not player.alive(), 90.0, spin=lambda: ex.spin_once(0.05)), 'player did not finish'
    ex.spin_once(0.2)
    moving = [v for v, _ in got if abs(v) > 1e-9]
    assert controller.alive()
    # /clock stopped at 15 s: a command per 10 ms tick up to there (a few late ones at most), no more.
    assert 0.8 * len(rec_v) < len(moving) <= len(rec_v) + 10, (len(moving), len(rec_v))
    # The paper's u1 trajectory: 0.925 at the start, then down to v_r = 0.5. Open loop, the first
    # tracking step can come a few ticks late on a loaded machine, when u1 has already fallen (0.900
    # seen once in a full suite), so the peak is that of the first tenth of a second.
    assert max(moving) == pytest.approx(max(rec_v), abs=0.05)
    # u1 settles where the controller's own estimate is (the recorded errors vanish: u1 -> v_hat), and
    # that estimate near v_r. Not within 1 %: this loop is open (the bag's robot tracks whatever this
    # controller says), so a control tick the loaded machine skips integrates its error never again and
    # nothing corrects the estimates afterwards. Measured with three busy loops beside the test: 10 %
    # of the ticks skipped, early, left v_hat at 0.467 and omega_hat at 0.526 (the CI failure of
    # 0.466 before). The estimates of the run itself are what replay checks exactly.
    v_hat = states[-1]['v_hat']
    assert statistics.median(moving[-200:]) == pytest.approx(v_hat, abs=0.005)
    assert v_hat == pytest.approx(0.5, abs=0.05)
