"""The topic contract shared by the nodes, the simulator, the recorder and the analysis.

Names are relative, so that one namespace moves them all.
"""

from __future__ import annotations

from unicycle_abc_ros.core.loop import ControllerState

__all__ = [
    'CHILD_FRAME',
    'CONTROLLER_STATE_FIELDS',
    'DEFAULT_RECORD_TOPICS',
    'MIN_VARIANCE',
    'ODOM_FRAME',
    'PATH_FUTURE_S',
    'PATH_HISTORY_S',
    'PATH_SPACING_S',
    'REFERENCE_CHILD_FRAME',
    'TOPIC_CMD_VEL',
    'TOPIC_CONTROLLER_CONFIG',
    'TOPIC_CONTROLLER_STATE',
    'TOPIC_GROUND_TRUTH',
    'TOPIC_ODOM',
    'TOPIC_PREDICTED_REFERENCE',
    'TOPIC_PREDICTED_ROBOT',
    'TOPIC_REFERENCE',
    'TOPIC_REFERENCE_TRAJECTORY',
    'TOPIC_REFERENCE_FUTURE',
    'TOPIC_REFERENCE_PATH',
    'TOPIC_ROBOT_PATH',
    'TOPIC_TYPES',
    'TOPIC_WHEEL_SPEEDS',
    'UNMEASURED_VARIANCE',
    'VISUALISATION_TOPIC_TYPES',
    'WHEEL_JOINTS',
    'pose_covariance',
    'twist_covariance',
]

TOPIC_ODOM = 'odom'  # nav_msgs/msg/Odometry, odom -> base_link
TOPIC_REFERENCE = 'reference'  # nav_msgs/msg/Odometry of the virtual reference robot
TOPIC_CMD_VEL = 'cmd_vel'  # geometry_msgs/msg/Twist (TwistStamped by parameter)
TOPIC_WHEEL_SPEEDS = 'wheel_speeds'  # sensor_msgs/msg/JointState, velocity [rad/s]
TOPIC_CONTROLLER_STATE = 'controller_state'  # sensor_msgs/msg/JointState, see below
#: std_msgs/msg/String holding the JSON of the controller's ControllerConfig plus 'rate_hz',
#: published transient-local on start and on every accepted change; replay reads it.
TOPIC_CONTROLLER_CONFIG = 'controller_config'
#: nav_msgs/msg/Odometry, odom -> base_link: the simulated robot's true pose and twist (the plant
#: node, every step, stamped like the step), beside the odometry the base reports on ``odom``.
TOPIC_GROUND_TRUTH = 'ground_truth'

# For RViz and Foxglove: nav_msgs/msg/Path in frame odom, published by the controller at its
# path_rate_hz (a few Hz), each bounded in length. Derived from the inputs, so not recorded.
TOPIC_ROBOT_PATH = 'robot_path'  # odom poses received, the last PATH_HISTORY_S
TOPIC_REFERENCE_PATH = 'reference_path'  # reference poses received, the last PATH_HISTORY_S
#: nav_msgs/msg/Path, stamped poses: the trajectory the reference node plays (kind path), transient local
TOPIC_REFERENCE_TRAJECTORY = 'reference_trajectory'
#: The reference as the controller predicts it, from the last step's instant PATH_FUTURE_S ahead:
#: carried by the estimates (v_hat, omega_hat; the baseline: the reference's twist). Empty while braking.
TOPIC_REFERENCE_FUTURE = 'reference_future'
#: The prediction of the last step: the odom pose at its stamp, then the pose at the step's instant.
TOPIC_PREDICTED_ROBOT = 'prediction/robot'
TOPIC_PREDICTED_REFERENCE = 'prediction/reference'  # the same for the reference
PATH_HISTORY_S = 20.0  # [s] of stamps kept in robot_path and reference_path
PATH_SPACING_S = 0.1  # [s] between two kept poses (by stamp)
PATH_FUTURE_S = 2.0  # [s] ahead in reference_future, poses PATH_SPACING_S apart

ODOM_FRAME = 'odom'
CHILD_FRAME = 'base_link'
REFERENCE_CHILD_FRAME = 'reference_link'
WHEEL_JOINTS = ('wheel_left_joint', 'wheel_right_joint')  # TurtleBot3 names

#: Controller diagnostics, the field names of :class:`unicycle_abc_ros.core.loop.ControllerState`
#: (order, units and meaning are declared there, once), published as a stamped sensor_msgs/JointState.
CONTROLLER_STATE_FIELDS = ControllerState._fields

TOPIC_TYPES = {
    TOPIC_ODOM: 'nav_msgs/msg/Odometry',
    TOPIC_REFERENCE: 'nav_msgs/msg/Odometry',
    TOPIC_CMD_VEL: 'geometry_msgs/msg/Twist',
    TOPIC_WHEEL_SPEEDS: 'sensor_msgs/msg/JointState',
    TOPIC_CONTROLLER_STATE: 'sensor_msgs/msg/JointState',
    TOPIC_CONTROLLER_CONFIG: 'std_msgs/msg/String',
    TOPIC_GROUND_TRUTH: 'nav_msgs/msg/Odometry',
}

VISUALISATION_TOPIC_TYPES = dict.fromkeys(
    (TOPIC_ROBOT_PATH, TOPIC_REFERENCE_PATH, TOPIC_REFERENCE_FUTURE, TOPIC_PREDICTED_ROBOT, TOPIC_PREDICTED_REFERENCE),
    'nav_msgs/msg/Path',
)

DEFAULT_RECORD_TOPICS = (
    TOPIC_ODOM,
    TOPIC_REFERENCE,
    TOPIC_CMD_VEL,
    TOPIC_WHEEL_SPEEDS,
    TOPIC_CONTROLLER_STATE,
    TOPIC_CONTROLLER_CONFIG,
    TOPIC_GROUND_TRUTH,
)


# --- the covariances an odometry message reports (the plant node and simulated bags alike) -------

#: Variance reported for the three axes a planar robot does not measure (z, roll, pitch): large, so
#: that a fusing filter such as robot_localization ignores them.
UNMEASURED_VARIANCE = 1.0e6
#: Floor on the variances the plant does measure: exactly zero makes some filters singular.
MIN_VARIANCE = 1.0e-9


def pose_covariance(position_std: float, heading_std: float) -> list[float]:
    """Row-major 6x6 covariance of (x, y, z, roll, pitch, yaw) for planar odometry."""
    pos = max(position_std * position_std, MIN_VARIANCE)
    yaw = max(heading_std * heading_std, MIN_VARIANCE)
    return _diagonal((pos, pos, UNMEASURED_VARIANCE, UNMEASURED_VARIANCE, UNMEASURED_VARIANCE, yaw))


def twist_covariance(linear_std: float, angular_std: float) -> list[float]:
    """Row-major 6x6 covariance of (vx, vy, vz, wx, wy, wz); vy is zero by construction."""
    lin = max(linear_std * linear_std, MIN_VARIANCE)
    ang = max(angular_std * angular_std, MIN_VARIANCE)
    return _diagonal((lin, MIN_VARIANCE, UNMEASURED_VARIANCE, UNMEASURED_VARIANCE, UNMEASURED_VARIANCE, ang))


def _diagonal(diag: tuple[float, ...]) -> list[float]:
    out = [0.0] * 36
    for i, val in enumerate(diag):
        out[7 * i] = float(val)
    return out
