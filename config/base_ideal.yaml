# Base profile: the ideal unicycle (the default of every plant parameter). The paper scenario and
# the shipped bags use it. A base profile is a plant parameter file: a scenario names it with
# `base: ideal` (its `plant:` section then overrides single fields), and the plant node takes it as
#   plant --ros-args --params-file config/base_ideal.yaml
# Only plant-model parameters belong here (no rate_hz, publish_clock, ...).
/**:
  ros__parameters:
    command_timeout: 0.5  # [s]
    limits: {max_linear: .inf, max_angular: .inf, max_wheel: .inf}
    geometry: {wheel_radius: 0.033, wheel_separation: 0.160}  # [m]
    linear_limiter: {max_velocity: .inf, min_velocity: -.inf, max_acceleration: .inf,
                     min_acceleration: -.inf, max_jerk: .inf, min_jerk: -.inf}
    angular_limiter: {max_velocity: .inf, min_velocity: -.inf, max_acceleration: .inf,
                      min_acceleration: -.inf, max_jerk: .inf, min_jerk: -.inf}
    motor_time_constant: 0.0  # [s]
    calibration_error: {left_radius: 0.0, right_radius: 0.0, separation: 0.0}
    odometry: {ticks_per_rev: 0, rate_hz: 0.0, latency: 0.0}
