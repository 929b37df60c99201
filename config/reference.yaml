# Reference node defaults: the paper's circle. Every parameter is read-only: set it at start.
#   reference --ros-args --params-file config/reference.yaml
# t = 0 is the node clock at the first timer tick (with use_sim_time: the first /clock reading;
# with min_subscribers: the first tick with that many subscribers).
# Generated from the declarations: python -m unicycle_abc_ros.parameters --write (do not edit).
/**:
  ros__parameters:
    kind: circle  # circle | line | figure_eight | maneuvers | file | path
    rate_hz: 100.0  # [Hz], [0.1, 1000]
    min_subscribers: 0  # [0, 1000]; publish nothing and hold t = 0 until reference has this many subscribers
    drive_topic: ''  # also publish the twist as geometry_msgs/Twist here (a leader driven open loop); empty = off
    v_r: 0.5  # [m/s], [-10, 10]; circle, line; maneuvers: cruise speed
    omega_r: 0.6  # [rad/s], [-10, 10]; circle (line forces 0); maneuvers: peak
    start:  # start pose in odom
      x: 0.0  # [m], [-1e6, 1e6]
      y: 0.0  # [m], [-1e6, 1e6]
      theta: 0.0  # [rad], [-pi, pi]
    start_time: 0.0  # [s], [0, 1e6]; after t = 0 during which the reference rests at its start pose
    amplitude: 2.0  # [m], (0, 1000]; figure_eight
    period: 40.0  # [s], (0, 1e4]; figure_eight
    ramp_s: 1.0  # [s], [0.01, 5]; maneuvers
    file: ''  # kind file: t,x,y[,theta] rows
