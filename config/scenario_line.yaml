# A straight line breaks Assumption 1 (omega_r = 0): w_bar -> 0, so the law lives inside the
# singularity band for good. It stays bounded; see README "Straight lines".
name: line
description: Straight-line reference, omega_r = 0 (outside Assumption 1)
duration_s: 30.0
rate_hz: 100.0
reference: {kind: line, v_r: 0.5}
initial_error: [0.5, 0.4, 0.5]
controller:
  law: adaptive
  singularity_threshold: 0.1
  gains: {k1: 1.25, k2: 3.5}
