# Controller node defaults: the paper's scenario (gains k1 = 1.25, k2 = 3.5, estimates from 0).
#   controller --ros-args --params-file config/controller.yaml
#   ros2 run unicycle_abc_ros controller --ros-args --params-file $(ros2 pkg prefix unicycle_abc_ros)/share/unicycle_abc_ros/config/controller.yaml
# Every value here is also the built-in default; the descriptions (what breaks when a value is
# wrong) are in the parameter descriptors: ros2 param describe /controller gains.k1.
# Write floats with a decimal point: a parameter declared as double rejects an integer.
# Unlimited and unbounded are spelled .inf / -.inf, as in core. A range (0, 1] excludes 0.
# Dynamic: everything except the parameters marked read-only. A change is validated as a whole
# set through core and applied between two control steps; an invalid set is rejected with its reason.
# Generated from the declarations: python -m unicycle_abc_ros.parameters --write (do not edit).
/**:
  ros__parameters:
    law: adaptive  # adaptive | adaptive_unguarded | composite | kanayama | paper_printed
    reference_twist: message  # message | estimated
    gains:  # adaptive laws, paper Eqs. 6, 7, 10, 11
      k1: 1.25  # [1/s], [1e-6, 100]
      k2: 3.5  # [1/s], [1e-6, 100]
      gamma_omega: 1.0  # [1/s^2], [1e-6, 100]
      gamma_v: 1.0  # [1/(s^2 m)], [1e-6, 100]
    kanayama:  # laws kanayama and composite
      kx: 1.0  # [1/s], [1e-6, 100]
      ky: 4.0  # [1/m^2], [1e-6, 100]
      ktheta: 4.0  # [1/m], [1e-6, 100]
    composite:  # law: composite only
      gamma_v: 3.0  # [1/s], [0, 100]
      gamma_omega: 0.3  # [1/s], [0, 100]
      leak: 2.0  # [1/s], [0.001, 100]
    reference_estimator:  # the reference's twist from its poses: law composite, kanayama estimated
      method: kalman_accel  # kalman | kalman_accel | window
      position_noise: 0.001  # [m], [1e-5, 10]
      heading_noise: 0.001  # [rad], [1e-5, 10]
      speed_change: 3.0  # [m/s^2], [1e-6, 1000]
      turn_change: 3.0  # [rad/s^2], [1e-6, 1000]
      window_s: 0.3  # [s], [0.01, 10]
      restart_after_s: 1.0  # [s], (0, 1000]
    follow:  # the reference is a leader: its path, a time gap behind
      enabled: false
      time_gap_s: 1.5  # [s], [0.05, 60]
      standoff_m: 0.3  # [m], [0, 100]
      slow_down_m: 0.2  # [m], [0.01, 100]
      window_s: 1.2  # [s], [0.02, 10]
      target_timeout_s: 0.5  # [s], (0, 60]
      catch_up: 0.2  # [1], [0, 1]
    singularity_threshold: 0.1  # [rad/s], [1e-6, 10]; keep below |omega_r|
    estimator:
      v_hat0: 0.0  # [m/s], [-100, 100]; initial v_hat and the value reset restores
      omega_hat0: 0.0  # [rad/s], [-100, 100]
      v_hat_min: -.inf  # [m/s]
      v_hat_max: .inf  # [m/s]
      omega_hat_min: -.inf  # [rad/s]
      omega_hat_max: .inf  # [rad/s]
      anti_windup: hedge  # hedge | freeze | off
    # Permissive by default: from the paper's initial error the law asks for about 0.9 m/s and
    # 0.85 rad/s at its peak (and more from worse starts), which a TurtleBot3 cannot do.
    limits:
      max_linear: .inf  # [m/s], (0, inf]
      max_angular: .inf  # [rad/s], (0, inf]
      max_wheel: .inf  # [rad/s], (0, inf]; per wheel
    geometry:  # TurtleBot3 Burger
      wheel_radius: 0.033  # [m], (0, inf)
      wheel_separation: 0.16  # [m], (0, inf)
    linear_limiter:  # the base's, as in its profile; the command is shaped by it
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
    input_timeout_s: 0.5  # [s], (0, 60]; older odom or reference brakes to zero
    latency_compensation: true  # carry odom (by the commands sent) and reference (by the estimates) to the step time
    max_prediction_s: 0.5  # [s], (0, 60]; with compensation, an input stamped longer ago brakes; capped at input_timeout_s
    trigger: timer  # read-only; timer (a step every 1/rate_hz) | odom (a step per odom message, sent at once)
    rate_hz: 100.0  # [Hz], [1, 1000], read-only; equal to the plant's rate_hz in lockstep sim time
    warning_period_s: 2.0  # [s], (0, 3600]; least wall time between two warnings of one fault
    expected_frame_id: odom  # header.frame_id of odom and reference; others are rejected; '' = no check
    quaternion_tolerance: 0.01  # (0, 1]; reject | |q| - 1 | above this; normalise below
    jump_warn_distance_m: 0.25  # [m], (0, 1e6]; warn 'odom jumped' beyond this from the twist's prediction
    jump_warn_angle_rad: 0.5  # [rad], (0, 3.2]; the same for yaw
    reference_type: odometry  # read-only; odometry (nav_msgs/Odometry) | pose (geometry_msgs/PoseStamped: a target seen by a sensor)
    stamped_cmd_vel: false  # read-only; true for Jazzy's diff_drive_controller (TwistStamped)
    wheel_joint_names: [wheel_left_joint, wheel_right_joint]  # read-only; (left, right)
    joint_group_topic: ''  # read-only; e.g. wheel_velocity_controller/commands; empty = off
    path_rate_hz: 5.0  # [Hz], [0, 50], read-only; robot_path, reference_path, reference_future, prediction/*; 0 = off
    executor: single_threaded  # read-only; single_threaded | events (EventsExecutor: 25-50 % less CPU)
    # A real TurtleBot3 Burger (its datasheet: 0.22 m/s, 2.84 rad/s; wheel 61 rpm = 6.4 rad/s),
    # driven through Jazzy's diff_drive_controller:
    # stamped_cmd_vel: true
    # limits:
    #   max_linear: 0.22
    #   max_angular: 2.84
    #   max_wheel: 6.4
    # linear_limiter: {max_velocity: 0.22, min_velocity: -0.22}  # its speed limiter: the command is shaped by it
    # angular_limiter: {max_velocity: 2.84, min_velocity: -2.84}
    # (`ros2 launch unicycle_abc_ros controller.launch.py base:=turtlebot3_burger` sets all of these
    # from config/base_turtlebot3_burger.yaml)
