# Reference node defaults: the paper's circle. Every parameter is read-only: set it at start.
#   reference --ros-args --params-file config/reference.yaml
# t = 0 is the node clock at the first timer tick (with use_sim_time: the first /clock reading;
# with min_subscribers: the first tick with that many subscribers).
/**:
  ros__parameters:
    kind: circle  # circle | line | figure_eight
    rate_hz: 100.0  # [Hz]
    min_subscribers: 0  # publish nothing and hold t = 0 until reference has this many subscribers
    v_r: 0.5  # [m/s], circle and line
    omega_r: 0.6  # [rad/s], circle (line forces 0)
    amplitude: 2.0  # [m], figure_eight
    period: 40.0  # [s], figure_eight
    start:  # start pose in odom
      x: 0.0  # [m]
      y: 0.0  # [m]
      theta: 0.0  # [rad]
    start_time: 0.0  # [s] after t = 0 during which the reference rests at its start pose
