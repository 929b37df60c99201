"""Following a leader over DDS: two namespaced robots, the follower seeing the leader's PoseStamped.

``demo --scenario follow`` starts six node processes on this test's domain (leader driver and
base, the target sensor, the follower's controller and base, the recorder); it must end in its
report, live within 1.5x of the same scenario headless, with one bag that ``analyze`` reads.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest
from ros_harness import wait_until

pytestmark = pytest.mark.ros


def _processes_on_domain(domain_id: int) -> list[int]:
    """PIDs (other than this one) whose environment has ``ROS_DOMAIN_ID=domain_id``."""
    mine = f'ROS_DOMAIN_ID={domain_id}'.encode()
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            if mine in (entry / 'environ').read_bytes().split(b'\0'):
                found.append(int(entry.name))
        except OSError:
            continue
    return found


def test_follow_demo_two_robots_in_one_bag_live_within_1p5x_of_headless(domain_id, tmp_path, capsys):
    from unicycle_abc_ros.bags import summarize_bag
    from unicycle_abc_ros.ros.demo import main

    code = main(['--scenario', 'follow', '--duration', '20', '--domain-id', str(domain_id), '--record', str(tmp_path)])
    out = capsys.readouterr().out
    ratio = re.search(r'live / headless path error: ([0-9.]+) \((OK|FAILED)', out)
    assert ratio is not None and ratio.group(2) == 'OK' and float(ratio.group(1)) <= 1.5, out
    assert code == 0, out
    assert 'two robots, /leader and /follower' in out and 't =  20.0 s' in out
    (bag,) = [p for p in tmp_path.iterdir() if p.is_dir() and not p.name.endswith('_report')]
    topics = summarize_bag(bag).topics
    for name in ('/leader/ground_truth', '/follower/ground_truth', '/follower/controller_state', '/leader/cmd_vel'):
        assert topics[name].count >= 1000, (name, topics[name])  # 20 s at 100 Hz, both robots in one bag
    target = topics['/follower/reference']
    assert target.msgtype == 'geometry_msgs/msg/PoseStamped' and 500 <= target.count <= 700  # 30 Hz over ~20 s
    report = tmp_path / f'{bag.name}_report'
    assert (report / 'follow.json').is_file() and (report / 'fig_follow.png').stat().st_size > 10_000
    assert re.search(r'bag path error [0-9.]+ mm against the observer.s [0-9.]+ mm \(OK\)', out), out
    # Every process it started has ended.
    assert wait_until(lambda: not _processes_on_domain(domain_id), 10.0), _processes_on_domain(domain_id)


def test_a_pose_target_for_kanayama_told_the_twist_is_refused_in_one_line(spawn):
    proc = spawn('controller', '--ros-args', '-p', 'reference_type:=pose', '-p', 'law:=kanayama')
    assert wait_until(lambda: not proc.alive(), 30.0), proc.output()[-2000:]
    assert proc.stop() != 0
    assert (
        'reference_type pose has no twist for law kanayama with reference_twist message: set reference_twist: '
        'estimated, or law: composite' in proc.output()
    )
