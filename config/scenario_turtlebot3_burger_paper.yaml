# The paper's circle (v_r = 0.5 m/s, omega_r = 0.6 rad/s, initial error (0.5, 0.4, 0.5)) on a
# TurtleBot3 Burger. It does not fit: v_r alone is more than twice the Burger's 0.22 m/s, so the
# controller scales every command down by its limits, and the robot falls behind the reference for
# good; the scenario shows how. The estimates do not wind up: they adapt on the errors less what
# the limits caused (estimator.anti_windup: hedge), omega_hat still learns omega_r, and v_hat
# stops at the base's top speed, its default bound.
name: turtlebot3_burger_paper
description: Paper scenario on a TurtleBot3 Burger (does not fit its 0.22 m/s)
duration_s: 30.0
rate_hz: 100.0
reference: {kind: circle, v_r: 0.5, omega_r: 0.6, start_x: 0.0, start_y: 0.0, start_theta: 0.0}
initial_error: [0.5, 0.4, 0.5]
base: turtlebot3_burger
controller:
  law: adaptive
  singularity_threshold: 0.1
  gains: {k1: 1.25, k2: 3.5}
  estimator: {v_hat0: 0.0, omega_hat0: 0.0}
  limits: {max_linear: 0.22, max_angular: 2.84}
  geometry: {wheel_radius: 0.033, wheel_separation: 0.160}
