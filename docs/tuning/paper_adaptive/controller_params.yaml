# Tuned by: tune --scenario paper --law adaptive --max-linear 0.93 --max-angular 1.0 --max-wheel 30 --out docs/tuning/paper_adaptive
# law adaptive, objective iae_position (mean over 6 starts x 4 plants); see report.md.
#   controller --ros-args --params-file controller_params.yaml
# Parameters not listed keep their defaults (config/controller.yaml).
/**:
  ros__parameters:
    law: adaptive
    rate_hz: 100.0
    singularity_threshold: 0.1
    gains:
      k1: 1.4797102406461171
      k2: 1.417548109574072
      gamma_omega: 1.0110734428477348
      gamma_v: 1.0443563201390376
    kanayama:
      kx: 1.0
      ky: 4.0
      ktheta: 4.0
    estimator:
      v_hat0: 0.0
      omega_hat0: 0.0
      v_hat_min: -.inf
      v_hat_max: .inf
      omega_hat_min: -.inf
      omega_hat_max: .inf
      freeze_when_saturated: true
    limits:
      max_linear: 0.93
      max_angular: 1.0
      max_wheel: 30.0
    geometry:
      wheel_radius: 0.033
      wheel_separation: 0.16
