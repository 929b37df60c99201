# The paper's circle on a base whose speed limiter allows 0.5 m/s^2 and 0.5 rad/s^2 (issue 17's
# case): the robot starts from rest, the law first asks 0.93 m/s. The controller shapes its command
# with the base's limiter (inherited: the plant block below is its base), brakes within its
# acceleration and hedges its estimates (estimator.anti_windup: hedge), so they do not wind up.
# Measured: `simulate --scenario paper_accel_limited` 1.49 mm RMS true error over the last 10 s;
# anti_windup freeze 1.93 mm; a controller that does not know the limiter, adapting on the raw
# errors: v_hat -1.3e6 m/s, 1.8 m.
name: paper_accel_limited
description: Paper scenario on a base limited to 0.5 m/s^2 and 0.5 rad/s^2
duration_s: 30.0
rate_hz: 100.0
reference: {kind: circle, v_r: 0.5, omega_r: 0.6, start_x: 0.0, start_y: 0.0, start_theta: 0.0}
initial_error: [0.5, 0.4, 0.5]
plant:
  linear_limiter: {max_acceleration: 0.5, min_acceleration: -0.5}
  angular_limiter: {max_acceleration: 0.5, min_acceleration: -0.5}
controller:
  law: adaptive
  singularity_threshold: 0.1
  gains: {k1: 1.25, k2: 3.5}
  estimator: {v_hat0: 0.0, omega_hat0: 0.0}
# Effort limits for `tune`: the base's limiter has no velocity limit, so these are the paper's own peaks.
effort_limits: {max_linear: 0.93, max_angular: 0.85, max_wheel: 30.0}
