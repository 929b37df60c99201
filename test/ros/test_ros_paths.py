"""The paths for RViz and Foxglove: the contract's nav_msgs/Path topics, what they hold, and their bound."""

from __future__ import annotations

import math

import pytest
from nav_msgs.msg import Path
from probe_harness import REFERENCE_POSE, ROBOT_POSE, Probe

from unicycle_abc_ros import contract
from unicycle_abc_ros.core import Pose2D
from unicycle_abc_ros.ros.controller_node import ControllerNode
from unicycle_abc_ros.ros.controller_paths import PathHistory
from unicycle_abc_ros.ros.conversions import time_msg_to_ns, yaw_from_quaternion

pytestmark = pytest.mark.ros

WAIT_S = 15.0


@pytest.fixture
def probe(domain_id):
    p = Probe(domain_id)
    yield p
    p.close()


def _poses(msg: Path) -> list[tuple[int, Pose2D]]:
    out = []
    for ps in msg.poses:
        o = ps.pose.orientation
        out.append(
            (
                time_msg_to_ns(ps.header.stamp),
                Pose2D(ps.pose.position.x, ps.pose.position.y, yaw_from_quaternion(o.x, o.y, o.z, o.w)),
            )
        )
    return out


def _close(a: Pose2D, b: Pose2D, tol: float = 1e-9) -> bool:
    return abs(a.x - b.x) < tol and abs(a.y - b.y) < tol and abs(math.remainder(a.theta - b.theta, math.tau)) < tol


def test_paths_show_inputs_prediction_and_future_and_the_future_empties_while_braking(probe):
    probe.add(ControllerNode, params={'path_rate_hz': 20.0})
    last: dict[str, Path] = {}
    for topic in contract.VISUALISATION_TOPIC_TYPES:
        probe.node.create_subscription(Path, topic, lambda m, t=topic: last.__setitem__(t, m), 10)
    feed = probe.feed()
    tracking = (contract.TOPIC_REFERENCE_FUTURE, contract.TOPIC_PREDICTED_ROBOT, contract.TOPIC_PREDICTED_REFERENCE)
    assert probe.spin_until(lambda: len(last) == 5 and all(last[t].poses for t in tracking), WAIT_S)

    robot = _poses(last[contract.TOPIC_ROBOT_PATH])
    reference = _poses(last[contract.TOPIC_REFERENCE_PATH])
    assert all(m.header.frame_id == 'odom' for m in last.values())
    # The feed publishes fixed poses: every kept pose is that pose, at most one per PATH_SPACING_S of stamps.
    assert robot and all(_close(p, ROBOT_POSE) for _, p in robot)
    assert reference and all(_close(p, REFERENCE_POSE) for _, p in reference)

    # The prediction the step used: from the input at its stamp to the step's instant (later or equal).
    for topic, measured in (
        (contract.TOPIC_PREDICTED_ROBOT, ROBOT_POSE),
        (contract.TOPIC_PREDICTED_REFERENCE, REFERENCE_POSE),
    ):
        (t0, p0), (t1, _) = _poses(last[topic])
        assert _close(p0, measured) and t1 >= t0, topic

    # The future starts where the reference was carried to, and is one constant-twist arc: poses
    # PATH_SPACING_S apart in stamp, equal chords, equal heading steps.
    future = _poses(last[contract.TOPIC_REFERENCE_FUTURE])
    n = round(contract.PATH_FUTURE_S / contract.PATH_SPACING_S)
    assert len(future) == n + 1
    assert {b[0] - a[0] for a, b in zip(future, future[1:])} == {round(contract.PATH_SPACING_S * 1e9)}
    chords = [math.dist((a.x, a.y), (b.x, b.y)) for (_, a), (_, b) in zip(future, future[1:])]
    turns = [math.remainder(b.theta - a.theta, math.tau) for (_, a), (_, b) in zip(future, future[1:])]
    assert max(chords) - min(chords) < 1e-9 and max(turns) - min(turns) < 1e-9

    feed.odom_on = False  # stale odom: the controller brakes and knows no future
    assert probe.spin_until(lambda: all(len(last[t].poses) == 0 for t in tracking), WAIT_S)
    kept = robot[:-1]  # the last one is the newest, replaced by each message
    assert kept == _poses(last[contract.TOPIC_ROBOT_PATH])[: len(kept)]  # the past stays


def test_path_rate_zero_publishes_no_path(probe):
    probe.add(ControllerNode, params={'path_rate_hz': 0.0})
    assert probe.spin_until(lambda: probe.node.count_publishers('cmd_vel') == 1, WAIT_S)
    assert all(probe.node.count_publishers(t) == 0 for t in contract.VISUALISATION_TOPIC_TYPES)


def test_path_history_is_bounded_spaced_ends_at_the_newest_and_restarts_on_a_clock_jump():
    history = PathHistory(history_s=2.0, spacing_s=0.1)
    for k in range(1000):  # 10 s of 100 Hz input, the last at 9.99 s
        history.add(k * 10_000_000, Pose2D(k * 0.01, 0.0, 0.0))
    poses = history.poses()
    kept = poses[:-1]
    assert len(kept) == 20  # 2 s / 0.1 s: 8.0 s ... 9.9 s
    assert kept[-1][0] == 9_900_000_000
    assert {b[0] - a[0] for a, b in zip(kept, kept[1:])} == {100_000_000}
    assert poses[-1][0] == 9_990_000_000  # the newest ends the path, although it is not a kept one
    history.add(5_000_000_000, Pose2D(0.0, 0.0, 0.0))  # stamps jumped back
    assert history.poses() == [(5_000_000_000, Pose2D(0.0, 0.0, 0.0))]
