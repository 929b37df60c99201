# The paper's Simulation Studies: v_r = 0.5 m/s, omega_r = 0.6 rad/s,
# (x_e, y_e, theta_e)(0) = (0.5, 0.4, 0.5), k1 = 1.25, k2 = 3.5, v_hat(0) = omega_hat(0) = 0.
# The reference starts at pose (0, 0, 0); the robot's start pose follows from Eq. 3.
name: paper
description: Paper, Simulation Studies (Figures 2-6)
duration_s: 30.0
rate_hz: 100.0
reference: {kind: circle, v_r: 0.5, omega_r: 0.6, start_x: 0.0, start_y: 0.0, start_theta: 0.0}
initial_error: [0.5, 0.4, 0.5]
controller:
  law: adaptive
  singularity_threshold: 0.1
  gains: {k1: 1.25, k2: 3.5}
  estimator: {v_hat0: 0.0, omega_hat0: 0.0}
# Effort limits for `tune` (the ideal base has none): this run's own peaks, rounded up to 2
# significant digits. Measured: `simulate --scenario paper --batch 1 --error-spread 0 0 0 --csv p.csv`
# gives peak_abs_v 0.925 m/s, peak_abs_omega 0.846 rad/s, peak_abs_wheel 29.5 rad/s (u1 and u2 as
# the plain `simulate --scenario paper` prints them; test_scenario_effort_limits.py rechecks).
# Keys: sim.tune.EffortLimits' fields, as tune's --max-* options: max_linear [m/s], max_angular
# [rad/s], max_wheel [rad/s], max_accel_linear [m/s^2], max_accel_angular [rad/s^2]; absent or
# .inf: no limit. A --max-* option, then a base with limits (--base), take precedence.
effort_limits: {max_linear: 0.93, max_angular: 0.85, max_wheel: 30.0}
