# Follow a leader seen through a sensor (core.follow): the leader is a base on the same plant model,
# driven through the maneuvers profile (straight runs, turns both ways, speed changes, a stop); the
# follower sees its pose at 30 Hz, 50 ms late, with 5 mm / 5 mrad noise, and drives its path 1.5 s
# behind, 0.3 m away at least. The error's yardstick is the leader's true pose at the follow time.
name: follow
description: Follow a leader's path 1.5 s behind, its pose seen at 30 Hz, 50 ms late, 5 mm / 5 mrad noise
duration_s: 60.0
rate_hz: 100.0
reference:
  kind: leader
  profile: {kind: maneuvers, v_r: 0.5, omega_r: 0.6}
initial_pose: [-0.4, 0.0, 0.0]  # 0.4 m behind the leader, at rest
timing: {reference_delay_s: 0.05}
perception: {rate_hz: 30.0, position_noise: 0.005, heading_noise: 0.005, seed: 1}
controller:
  law: composite
  follow: {enabled: true, time_gap_s: 1.5, standoff_m: 0.3}
