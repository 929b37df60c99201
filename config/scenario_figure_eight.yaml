# Time-varying v_r and omega_r (outside Assumption 1): a stress test for the adaptive law.
name: figure_eight
description: Figure-eight (lemniscate of Gerono), time-varying v_r and omega_r
duration_s: 60.0
rate_hz: 100.0
reference: {kind: figure_eight, amplitude: 2.0, period: 40.0}
initial_error: [0.2, 0.2, 0.2]
controller:
  law: adaptive
  singularity_threshold: 0.1
  gains: {k1: 1.25, k2: 3.5}
