"""The parameters a node has beyond its core config: rates, topics, executors. Declared like core's.

Each node's own values are a frozen dataclass, declared with :func:`~unicycle_abc_ros.core.schema.param`
and range-checked by :func:`~unicycle_abc_ros.core.schema.check_ranges`, exactly as the core
configs are; the whole-set check (:mod:`.specs`) builds it beside the core config.
"""

from __future__ import annotations

from dataclasses import dataclass

from unicycle_abc_ros.contract import ODOM_FRAME, WHEEL_JOINTS
from unicycle_abc_ros.core.reference import REFERENCE_KINDS
from unicycle_abc_ros.core.schema import check_ranges, param

__all__ = ['EXECUTORS', 'REFERENCE_TYPES', 'ControllerShell', 'PlantShell', 'ReferenceShell']

#: Values of the controller's ``executor`` parameter.
EXECUTORS = ('single_threaded', 'events')
#: Values of the controller's ``reference_type`` parameter: the message type of its reference input.
REFERENCE_TYPES = ('odometry', 'pose')


@dataclass(frozen=True)
class ControllerShell:
    """The controller node's own parameters (its timing model is :class:`~unicycle_abc_ros.core.TimingConfig`)."""

    rate_hz: float = param(
        100.0,
        unit='Hz',
        range='[1, 1000]',
        read_only=True,
        note="equal to the plant's rate_hz in lockstep sim time",
        doc='Control rate [Hz]; the law is integrated with dt = 1/rate_hz. In lockstep simulated time it must '
        "equal the plant rate_hz, or time advances only on the plant's wall-clock timeout.",
    )
    warning_period_s: float = param(
        2.0,
        unit='s',
        range='(0, 3600]',
        note='least wall time between two warnings of one fault',
        doc='Least wall time between two warnings of one fault [s] (each fault has its own throttle, and a '
        'warning counts the occurrences it held back). Too short: a lasting fault floods the log; too long: a '
        'fault that recurs is reported late.',
    )
    expected_frame_id: str = param(
        ODOM_FRAME,
        note="header.frame_id of odom and reference; others are rejected; '' = no check",
        doc='header.frame_id that odom and reference must carry; other messages are rejected with a warning. '
        'Wrong: every message is rejected and the robot never moves. Empty: no check, and a pose in another '
        'frame is tracked as if it were in this one.',
    )
    quaternion_tolerance: float = param(
        0.01,
        range='(0, 1]',
        note='reject | |q| - 1 | above this; normalise below',
        doc='odom or reference whose orientation quaternion norm differs from 1 by more than this is rejected; '
        'within it the quaternion is normalised. Too large: a corrupted orientation is used; too small: float32 '
        'round-off in a driver rejects good messages.',
    )
    jump_warn_distance_m: float = param(
        0.25,
        unit='m',
        range='(0, 1e6]',
        note="warn 'odom jumped' beyond this from the twist's prediction",
        doc='Warn that odom (or reference) jumped when a message lies farther than this [m] from where the '
        'previous one, driven with its twist, predicts. Warning only: the message is used. Too small: warnings '
        'on noisy odometry; too large: a relocalisation goes unreported.',
    )
    jump_warn_angle_rad: float = param(
        0.5,
        unit='rad',
        range='(0, 3.2]',
        note='the same for yaw',
        doc='Warn that odom (or reference) jumped when its yaw differs by more than this [rad] from the '
        'prediction of the previous message. Warning only, as jump_warn_distance_m.',
    )
    reference_type: str = param(
        'odometry',
        choices=REFERENCE_TYPES,
        read_only=True,
        note='odometry (nav_msgs/Odometry) | pose (geometry_msgs/PoseStamped: a target seen by a sensor)',
        doc='Message type on reference. odometry: nav_msgs/Odometry (the reference node, a leader robot). pose: '
        'geometry_msgs/PoseStamped, a target whose velocity nobody publishes (mocap, a fiducial, a tracker); '
        'it has no twist, so law kanayama needs reference_twist: estimated. Checked like odom: stamps, NaN, '
        "quaternion, and its header.frame_id against odom's.",
    )
    stamped_cmd_vel: bool = param(
        False,
        read_only=True,
        note="true for Jazzy's diff_drive_controller (TwistStamped)",
        doc='Publish cmd_vel as TwistStamped (stamped with the node clock) instead of Twist. Jazzy '
        'diff_drive_controller needs true; a Twist-only base ignores every command when true.',
    )
    wheel_joint_names: tuple[str, ...] = param(
        tuple(WHEEL_JOINTS),
        read_only=True,
        note='(left, right)',
        doc='Names of the (left, right) wheel joints in wheel_speeds. Wrong: consumers that look joints up by '
        'name drive nothing.',
    )
    joint_group_topic: str = param(
        '',
        read_only=True,
        note='e.g. wheel_velocity_controller/commands; empty = off',
        doc='If set, also publish [left, right] wheel speeds [rad/s] as std_msgs/Float64MultiArray on this topic, '
        "for a JointGroupVelocityController (e.g. 'wheel_velocity_controller/commands'). Empty: off.",
    )
    path_rate_hz: float = param(
        5.0,
        unit='Hz',
        range='[0, 50]',
        read_only=True,
        note='robot_path, reference_path, reference_future, prediction/*; 0 = off',
        doc='Rate [Hz, node clock] of the paths for RViz and Foxglove (robot_path, reference_path, '
        'reference_future, prediction/robot, prediction/reference); 0 = off. They are built off the control '
        'step, each bounded in length; too high only costs CPU that the control rate competes for.',
    )
    executor: str = param(
        'single_threaded',
        choices=EXECUTORS,
        read_only=True,
        note='single_threaded | events (EventsExecutor: 25-50 % less CPU)',
        doc='rclpy executor that spins the node: single_threaded (SingleThreadedExecutor) or events '
        '(rclpy.experimental.events_executor.EventsExecutor, rclpy >= 7.1.4; experimental in Jazzy). events '
        'costs 25-50 % less CPU at the same rate and has lower latency (BENCHMARKS.md); with single_threaded a '
        'busy machine makes the controller fall behind its rate sooner.',
    )

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class PlantShell:
    """The plant node's own parameters: its rate, its input type and the lockstep clock."""

    rate_hz: float = param(
        100.0,
        unit='Hz',
        range='[1, 10000]',
        note='in lockstep each step advances /clock by 1/rate_hz',
        doc='Integration rate [Hz]. In lockstep simulated time each step advances /clock by 1/rate_hz.',
    )
    stamped_cmd_vel: bool = param(
        False,
        note='TwistStamped in, checked for freshness like diff_drive_controller',
        doc='Subscribe cmd_vel as TwistStamped instead of Twist. Stamped commands older than command_timeout are '
        'dropped, as diff_drive_controller does; a mismatch with the controller means no command is ever received.',
    )
    publish_clock: bool = param(
        False,
        doc='Be the clock master: publish /clock and step in lockstep with the controller, so a loop with '
        'use_sim_time on every other node steps as soon as the controller answers, not on a timer. Only one node per domain may.',
    )
    lockstep_wait_for_reference: bool = param(
        False,
        note="also wait for the reference's sample of each step",
        doc='In lockstep, also wait for the reference sample of the current step before stepping, so that a busy '
        'reference node cannot fall behind the loop. true without a reference node: time advances only on '
        'lockstep_timeout_s.',
    )
    lockstep_min_subscribers: int = param(
        0,
        range='[0, 1000]',
        note='hold time at 0 until odom has this many subscribers',
        doc='In lockstep, hold simulated time at 0 until odom has this many matched subscribers (e.g. 2: the '
        'controller and a recorder), so that nobody misses the start. Too high: time never starts.',
    )
    lockstep_timeout_s: float = param(
        0.1,
        unit='s',
        range='(0, 10]',
        note='wall clock; step anyway when no command comes',
        doc='Wall-clock seconds the lockstep waits for a command before it steps anyway, so that time never '
        "stops. Too short: steps without the controller's command on a busy machine.",
    )

    def __post_init__(self) -> None:
        check_ranges(self)


@dataclass(frozen=True)
class ReferenceShell:
    """The reference node's own parameters: which generator, and when and how often it publishes."""

    kind: str = param(
        REFERENCE_KINDS[0],
        choices=REFERENCE_KINDS,
        doc='Reference trajectory. circle: constant v_r, omega_r (the paper). line: omega_r = 0, which breaks '
        'Assumption 1 (the adaptive law stays bounded but w_bar sits in the singularity band). figure_eight: '
        'time-varying v_r, omega_r, a stress test. maneuvers: straight runs, turns both ways, speed changes and a '
        'stop (core.reference.MANEUVERS), for velocity-free tracking (law composite). file: the CSV trajectory '
        '`file`. path: the latest stamped nav_msgs/Path on reference_trajectory, played on its own stamps.',
    )
    rate_hz: float = param(
        100.0,
        unit='Hz',
        range='[0.1, 1000]',
        doc='Publish rate [Hz]. Below the controller rate the controller holds stale samples.',
    )
    min_subscribers: int = param(
        0,
        range='[0, 1000]',
        note='publish nothing and hold t = 0 until reference has this many subscribers',
        doc='Publish nothing, and do not start the reference time, until reference has this many matched '
        'subscribers (e.g. 1: the controller), so that discovery delays do not make the reference run ahead of '
        'the robot. Too high: the reference never starts.',
    )
    drive_topic: str = param(
        '',
        read_only=True,
        note='also publish the twist as geometry_msgs/Twist here (a leader driven open loop); empty = off',
        doc="If set, each sample's twist is also published as geometry_msgs/Twist on this topic, so the reference "
        "drives a base open loop along its profile: a leader for the follow demo (the base's limits shape it). "
        'Empty: off.',
    )

    def __post_init__(self) -> None:
        check_ranges(self)
