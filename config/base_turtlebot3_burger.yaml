# Base profile: ROBOTIS TurtleBot3 Burger (see config/base_ideal.yaml for how a profile is used).
# Sources of each figure:
#   wheel radius 0.033 m, separation 0.160 m: ROBOTIS-GIT/turtlebot3, turtlebot3_bringup/param/burger.yaml
#     (wheels.radius, wheels.separation); the ROBOTIS e-Manual's Burger specification agrees.
#   0.22 m/s, 2.84 rad/s: ROBOTIS e-Manual, TurtleBot3 specifications (maximum translational /
#     rotational velocity of the Burger); turtlebot3_teleop uses the same BURGER_MAX_LIN_VEL = 0.22,
#     BURGER_MAX_ANG_VEL = 2.84. The OpenCR firmware clamps v and omega each on its own, so they are
#     the speed limiter's velocity limits here, not the curvature-keeping `limits`.
#   4096 ticks/rev: ROBOTIS e-Manual, DYNAMIXEL XL430-W250 (the Burger's wheel motors), resolution
#     4096 pulse/rev.
#   acceleration: burger.yaml sets motors.profile_acceleration 0.0, i.e. no acceleration profile.
#   command_timeout 0.5 s: diff_drive_controller's default cmd_vel_timeout.
# Assumptions, NOT from a datasheet (measure your robot): motor_time_constant 0.05 s (the XL430's
# velocity loop), odometry at 30 Hz with 10 ms latency.
/**:
  ros__parameters:
    command_timeout: 0.5  # [s]
    geometry: {wheel_radius: 0.033, wheel_separation: 0.160}  # [m]
    linear_limiter: {max_velocity: 0.22, min_velocity: -0.22}  # [m/s]
    angular_limiter: {max_velocity: 2.84, min_velocity: -2.84}  # [rad/s]
    motor_time_constant: 0.05  # [s], assumption
    odometry: {ticks_per_rev: 4096, rate_hz: 30.0, latency: 0.01}  # rate and latency: assumptions
