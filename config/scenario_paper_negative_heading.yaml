# The paper's scenario with theta_e(0) = -0.5: w_bar = k1 theta_e + omega_hat starts at -0.625
# and must cross 0 to reach omega_r = 0.6. The unguarded law divides by zero on the way
# (try --law adaptive_unguarded); the default singularity-safe form passes through.
name: paper_negative_heading
description: Paper scenario with theta_e(0) = -0.5, crossing the w_bar = 0 singularity
duration_s: 30.0
rate_hz: 100.0
reference: {kind: circle, v_r: 0.5, omega_r: 0.6}
initial_error: [0.5, 0.4, -0.5]
controller:
  law: adaptive
  singularity_threshold: 0.1
  gains: {k1: 1.25, k2: 3.5}
