# A circle inside the TurtleBot3 Burger's limits (0.22 m/s, 2.84 rad/s), on the Burger base profile.
# With the paper's gains, v_hat(0) = omega_hat(0) = 0 and this initial error, the law's commands on
# the ideal plant stay in u1 in [0.130, 0.188] m/s and u2 in [0.062, 0.621] rad/s (computed with
# simulate, 40 s): no saturation, so the estimates never freeze and what differs from the ideal
# run is the base itself (motor lag, 4096-tick encoders, 30 Hz odometry with 10 ms latency).
name: turtlebot3_burger_circle
description: v_r = 0.15 m/s, omega_r = 0.5 rad/s on a TurtleBot3 Burger (within its limits)
duration_s: 40.0
rate_hz: 100.0
reference: {kind: circle, v_r: 0.15, omega_r: 0.5, start_x: 0.0, start_y: 0.0, start_theta: 0.0}
initial_error: [0.05, 0.03, 0.05]
base: turtlebot3_burger
controller:
  law: adaptive
  singularity_threshold: 0.1
  gains: {k1: 1.25, k2: 3.5}
  estimator: {v_hat0: 0.0, omega_hat0: 0.0}
  limits: {max_linear: 0.22, max_angular: 2.84}  # the base's, so the controller scales, not the base
  geometry: {wheel_radius: 0.033, wheel_separation: 0.160}
