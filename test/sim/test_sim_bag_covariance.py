"""A simulated bag's odometry reports the covariances the plant and reference nodes publish."""

from __future__ import annotations

import dataclasses

from rosbags.highlevel import AnyReader

from unicycle_abc_ros import contract
from unicycle_abc_ros.sim.scenario import load_scenario
from unicycle_abc_ros.sim.simulator import simulate, write_bag


def test_simulated_odometry_reports_the_covariances_the_plant_node_publishes(tmp_path):
    sc = load_scenario('paper')
    noisy = dataclasses.replace(sc.plant, noise_position_std=0.01, noise_heading_std=0.02)
    bag = write_bag(simulate(dataclasses.replace(sc, duration_s=0.1, plant=noisy)), tmp_path / 'bag')
    first = {}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            first.setdefault(conn.topic, reader.deserialize(raw, conn.msgtype))
    odom, truth, ref = first['/odom'], first['/ground_truth'], first['/reference']
    assert odom.pose.covariance.tolist() == contract.pose_covariance(0.01, 0.02)
    assert odom.twist.covariance.tolist() == contract.twist_covariance(0.0, 0.0)
    assert truth.pose.covariance.tolist() == contract.pose_covariance(0.0, 0.0)
    assert truth.twist.covariance.tolist() == contract.twist_covariance(0.0, 0.0)
    assert ref.pose.covariance.tolist() == [0.0] * 36  # the reference node sets none
    assert ref.twist.covariance.tolist() == [0.0] * 36
