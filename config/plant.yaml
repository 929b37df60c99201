# Plant (simulated base) defaults. Every parameter is read-only: set it at start.
#   plant --ros-args --params-file config/plant.yaml
# Unlimited is spelled .inf. Write floats with a decimal point. A range (0, 1] excludes 0.
# Generated from the declarations: python -m unicycle_abc_ros.parameters --write (do not edit).
/**:
  ros__parameters:
    rate_hz: 100.0  # [Hz], [1, 10000]; in lockstep each step advances /clock by 1/rate_hz
    stamped_cmd_vel: false  # TwistStamped in, checked for freshness like diff_drive_controller
    # Simulated time: with publish_clock the plant is the clock master and steps in lockstep with
    # the controller (use_sim_time: true on every other node), faster than real time.
    publish_clock: false
    lockstep_wait_for_reference: false  # also wait for the reference's sample of each step
    lockstep_min_subscribers: 0  # [0, 1000]; hold time at 0 until odom has this many subscribers
    lockstep_timeout_s: 0.1  # [s], (0, 10]; wall clock; step anyway when no command comes
    initial_pose:  # in odom
      x: 0.0  # [m], [-1e6, 1e6]
      y: 0.0  # [m], [-1e6, 1e6]
      theta: 0.0  # [rad], [-pi, pi]
    command_timeout: 0.5  # [s], (0, 60]; the robot stops when the last command is older
    limits:  # what the simulated base can do; it clips beyond them, keeping the curvature
      max_linear: .inf  # [m/s], (0, inf]
      max_angular: .inf  # [rad/s], (0, inf]
      max_wheel: .inf  # [rad/s], (0, inf]; per wheel
    geometry:  # nominal: what the base's kinematics and odometry assume
      wheel_radius: 0.033  # [m], (0, inf)
      wheel_separation: 0.16  # [m], (0, inf)
    command_delay: 0.0  # [s], [0, 10]; commands take effect this late
    noise_position_std: 0.0  # [m], [0, 10]; Gaussian noise on reported x, y (sets the pose covariance)
    noise_heading_std: 0.0  # [rad], [0, 3.2]; Gaussian noise on reported yaw
    noise_seed: 0  # [0, 2147483647]
    # A real base (every value below is ideal; config/base_*.yaml sets them for real bases).
    # Speed limiter as diff_drive_controller's linear.x / angular.z: v and omega limited
    # separately (changes the curvature), jerk, then acceleration, then velocity; .inf = off.
    linear_limiter:
      max_velocity: .inf  # [m/s], [0, inf]; min_velocity <= 0 <= max_velocity: the base can stand still
      min_velocity: -.inf  # [m/s], [-inf, 0]; min_velocity <= 0 <= max_velocity: the base can stand still
      max_acceleration: .inf  # [m/s^2], (0, inf]; min_acceleration < 0 < max_acceleration: the base can start and stop
      min_acceleration: -.inf  # [m/s^2], [-inf, 0); min_acceleration < 0 < max_acceleration: the base can start and stop
      max_jerk: .inf  # [m/s^3], (0, inf]; min_jerk < 0 < max_jerk: the base can start and stop
      min_jerk: -.inf  # [m/s^3], [-inf, 0); min_jerk < 0 < max_jerk: the base can start and stop
    angular_limiter:
      max_velocity: .inf  # [rad/s], [0, inf]; min_velocity <= 0 <= max_velocity: the base can stand still
      min_velocity: -.inf  # [rad/s], [-inf, 0]; min_velocity <= 0 <= max_velocity: the base can stand still
      max_acceleration: .inf  # [rad/s^2], (0, inf]; min_acceleration < 0 < max_acceleration: the base can start and stop
      min_acceleration: -.inf  # [rad/s^2], [-inf, 0); min_acceleration < 0 < max_acceleration: the base can start and stop
      max_jerk: .inf  # [rad/s^3], (0, inf]; min_jerk < 0 < max_jerk: the base can start and stop
      min_jerk: -.inf  # [rad/s^3], [-inf, 0); min_jerk < 0 < max_jerk: the base can start and stop
    motor_time_constant: 0.0  # [s], [0, 10]; first-order lag per wheel, 0 = ideal
    motor_substeps: 4  # [1, 1000]; arcs per step while the wheel speeds change
    calibration_error:  # true = nominal * (1 + error); the odometry uses the nominal geometry
      left_radius: 0.0  # [1], [-0.5, 0.5]
      right_radius: 0.0  # [1], [-0.5, 0.5]
      separation: 0.0  # [1], [-0.5, 0.5]
    odometry:
      ticks_per_rev: 0  # [1/rev], [0, 2147483647]; encoder ticks per wheel revolution, 0 = continuous
      rate_hz: 0.0  # [Hz], [0, 1e4]; publication rate, 0 = every plant step
      latency: 0.0  # [s], [0, 10]; odom is published this long after its stamp
