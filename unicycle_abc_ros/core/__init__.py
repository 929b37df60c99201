"""The paper's mathematics: error transform, laws, kinematics, limits, references.

numpy and the standard library only; never imports rclpy or message packages.
"""

from unicycle_abc_ros.core.controller import (
    ControllerConfig,
    ControlStep,
    TrackingController,
    config_from_dict,
    config_to_dict,
    make_law,
)
from unicycle_abc_ros.core.geometry import error_dynamics, robot_pose_from_error, tracking_error, wrap_angle
from unicycle_abc_ros.core.kinematics import (
    SaturatedTwist,
    integrate_unicycle,
    motion_residual,
    saturate,
    twist_from_wheels,
    wheel_speeds,
)
from unicycle_abc_ros.core.laws import (
    LAW_NAMES,
    AdaptiveBacksteppingLaw,
    Estimates,
    KanayamaLaw,
    LawOutput,
    safe_inverse,
)
from unicycle_abc_ros.core.loop import ControlLoop, StepOutcome, Tracked, track
from unicycle_abc_ros.core.reference import (
    REFERENCE_KINDS,
    CircleReference,
    FigureEightReference,
    ReferenceSample,
    make_reference,
)
from unicycle_abc_ros.core.types import (
    EstimatorConfig,
    Gains,
    KanayamaGains,
    Limits,
    Pose2D,
    TrackingError,
    Twist2D,
    WheelGeometry,
    WheelSpeeds,
)

__all__ = [
    'LAW_NAMES',
    'REFERENCE_KINDS',
    'AdaptiveBacksteppingLaw',
    'CircleReference',
    'ControlLoop',
    'ControlStep',
    'ControllerConfig',
    'Estimates',
    'EstimatorConfig',
    'FigureEightReference',
    'Gains',
    'KanayamaGains',
    'KanayamaLaw',
    'LawOutput',
    'Limits',
    'Pose2D',
    'ReferenceSample',
    'SaturatedTwist',
    'StepOutcome',
    'Tracked',
    'TrackingController',
    'TrackingError',
    'Twist2D',
    'WheelGeometry',
    'WheelSpeeds',
    'config_from_dict',
    'config_to_dict',
    'error_dynamics',
    'integrate_unicycle',
    'make_law',
    'make_reference',
    'motion_residual',
    'robot_pose_from_error',
    'safe_inverse',
    'saturate',
    'track',
    'tracking_error',
    'twist_from_wheels',
    'wheel_speeds',
    'wrap_angle',
]
