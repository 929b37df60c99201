# Base profile: Clearpath Jackal (mid-size, skid-steer run as a differential drive); see
# config/base_ideal.yaml for how a profile is used.
# Sources of each figure:
#   limits, cmd_vel_timeout 0.25 s, publish_rate 50 Hz, wheel_separation_multiplier 1.5:
#     jackal/jackal, jackal_control/config/control.yaml (jackal_velocity_controller, a
#     diff_drive_controller: linear.x max_velocity 2.0 m/s, max_acceleration 20.0 m/s^2;
#     angular.z max_velocity 4.0 rad/s, max_acceleration 25.0 rad/s^2; a missing min_* is -max_*).
#   wheel radius 0.098 m, track 0.37559 m: jackal_description's jackal.urdf.xacro (as quoted by
#     several Jackal odometry nodes); the controller uses 1.5 x 0.37559 = 0.563 m, the effective
#     separation of the skid-steer, and so does the odometry.
# Not in the sources read: encoder resolution (continuous here), latency, motor lag: set them for
# your unit.
/**:
  ros__parameters:
    command_timeout: 0.25  # [s]
    geometry: {wheel_radius: 0.098, wheel_separation: 0.563}  # [m], 0.563 = 1.5 x 0.37559
    linear_limiter: {max_velocity: 2.0, min_velocity: -2.0, max_acceleration: 20.0, min_acceleration: -20.0}
    angular_limiter: {max_velocity: 4.0, min_velocity: -4.0, max_acceleration: 25.0, min_acceleration: -25.0}
    odometry: {ticks_per_rev: 0, rate_hz: 50.0, latency: 0.0}
