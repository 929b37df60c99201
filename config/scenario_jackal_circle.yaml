# A circle for a Clearpath Jackal (2.0 m/s, 4.0 rad/s; accelerations 20 m/s^2 and 25 rad/s^2):
# v_r = 1.0 m/s on a 2 m radius, from the paper's initial error, with the paper's gains. The law's
# commands stay inside the base's limits (test_base_profiles.py), so
# what differs from the ideal run is the base: its acceleration limits and 50 Hz odometry.
name: jackal_circle
description: v_r = 1.0 m/s, omega_r = 0.5 rad/s on a Clearpath Jackal (within its limits)
duration_s: 30.0
rate_hz: 100.0
reference: {kind: circle, v_r: 1.0, omega_r: 0.5, start_x: 0.0, start_y: 0.0, start_theta: 0.0}
initial_error: [0.5, 0.4, 0.5]
base: jackal
controller:
  law: adaptive
  singularity_threshold: 0.1
  gains: {k1: 1.25, k2: 3.5}
  estimator: {v_hat0: 0.0, omega_hat0: 0.0}
  limits: {max_linear: 2.0, max_angular: 4.0}  # the base's, so the controller scales, not the base
  geometry: {wheel_radius: 0.098, wheel_separation: 0.563}
