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
