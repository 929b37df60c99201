"""The parameter schema of every node, ROS-free: generated from the core dataclasses, and whole-set
validation through core. :mod:`unicycle_abc_ros.ros.params` turns it into ROS declarations.

The core dataclasses are the one source of truth for names, types and defaults: a parameter
``gains.k1`` exists because :class:`~unicycle_abc_ros.core.Gains` has a field ``k1`` and
:class:`~unicycle_abc_ros.core.ControllerConfig` has a field ``gains``. This module adds what a
dataclass cannot say: a description of what breaks when the value is wrong, a range, and
whether the value may change at run time. A field without a description here is an error at
declaration time, so the two cannot drift apart silently.

Infinite limits and estimator bounds are written as ``.inf`` / ``-.inf`` in YAML, exactly as core
spells "unlimited"; there is no magic zero.

Ranges are the coarse, per-value check that rclpy applies before any callback; the authority is
the whole-set check, which builds the core config (``__post_init__`` validates it) and turns a
:class:`~unicycle_abc_ros.errors.ConfigError` into a rejection with its message.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any, NamedTuple

from unicycle_abc_ros.contract import ODOM_FRAME, WHEEL_JOINTS
from unicycle_abc_ros.core.controller import ControllerConfig
from unicycle_abc_ros.core.laws import LAW_NAMES
from unicycle_abc_ros.core.reference import (
    REFERENCE_KINDS,
    CircleReference,
    FigureEightReference,
    make_reference,
)
from unicycle_abc_ros.core.timing import TimingConfig
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.sim.plant import PlantConfig

_TIMING = TimingConfig()  # the timing defaults, declared once in core.timing

__all__ = [
    'EXECUTORS',
    'ParamSpec',
    'build_config',
    'controller_config_from_values',
    'controller_shell_specs',
    'controller_specs',
    'flatten_defaults',
    'plant_config_from_values',
    'plant_shell_specs',
    'plant_specs',
    'reference_from_values',
    'reference_shell_specs',
    'reference_specs',
    'timing_config_from_values',
    'unknown_parameters_message',
]

_INF = math.inf


class ParamSpec(NamedTuple):
    """One ROS parameter: its name, default (which fixes its type), description and range."""

    name: str
    default: Any  # bool | int | float | str | list[str]
    description: str
    range: tuple[float, float] | None = None  # inclusive [from, to]; None: unconstrained
    read_only: bool = False
    constraints: str = ''  # ParameterDescriptor.additional_constraints


class _Doc(NamedTuple):
    description: str
    range: tuple[float, float] | None = None
    constraints: str = ''


# --- descriptions of the core dataclass fields, keyed by the flattened parameter name ----------

_GEOMETRY_DOCS = {
    'geometry.wheel_radius': _Doc(
        'Wheel radius [m]. Wrong: wheel_speeds (and the wheel limit) are off by the same factor, '
        'so a real base drives too fast or too slow.',
        (1e-4, 1.0),
    ),
    'geometry.wheel_separation': _Doc(
        'Distance between the wheel contact points [m]. Wrong: every turn is under- or '
        'over-steered in wheel_speeds, and the wheel limit binds at the wrong turn rate.',
        (1e-3, 5.0),
    ),
}

_LIMIT_DOCS = {
    'limits.max_linear': _Doc(
        'Body speed limit |v| [m/s]; .inf = unlimited. Too high: the command exceeds what the base '
        'can do and the base clips it, which bends the path. Too low: tracking lags and, while '
        'saturated, adaptation freezes.',
        (1e-6, _INF),
    ),
    'limits.max_angular': _Doc(
        'Body turn-rate limit |omega| [rad/s]; .inf = unlimited. Wrong for the same reasons as '
        'max_linear; both wheels are scaled by one factor so the commanded curvature is kept.',
        (1e-6, _INF),
    ),
    'limits.max_wheel': _Doc(
        'Per-wheel speed limit [rad/s]; .inf = unlimited. Too high: a real wheel saturates on its own '
        'and the robot leaves the commanded arc.',
        (1e-6, _INF),
    ),
}

_CONTROLLER_DOCS: dict[str, _Doc] = {
    'law': _Doc(
        'Control law. adaptive: the derived law, singularity-safe (default). adaptive_unguarded: '
        'exact 1/w_bar, raises at w_bar = 0 and the node brakes. kanayama: baseline that reads the '
        "reference's twist, so it needs v_r and omega_r on the reference topic. paper_printed: Eq. 10 "
        'as printed, for comparison only; it violates the Lyapunov identity.',
        None,
        'one of: ' + ', '.join(LAW_NAMES),
    ),
    'gains.k1': _Doc(
        'Orientation gain k1 [1/s], Eq. 6. Too low: theta_e decays slowly; too high: large turn '
        'rates and early saturation.',
        (1e-6, 100.0),
    ),
    'gains.k2': _Doc(
        'Backstepping gain k2 [1/s], Eq. 10. Too low: z = x_e - phi decays slowly; too high: large, '
        'noise-sensitive forward commands.',
        (1e-6, 100.0),
    ),
    'gains.gamma_omega': _Doc(
        'Adaptation gain of omega_hat [1/s^2], Eq. 7. Too high: omega_hat overshoots and oscillates; '
        'too low: omega_hat converges slowly.',
        (1e-6, 100.0),
    ),
    'gains.gamma_v': _Doc(
        'Adaptation gain of v_hat [1/(s^2 m)], Eq. 11. Too high: v_hat oscillates; too low: v_hat '
        'converges slowly and x_e lingers.',
        (1e-6, 100.0),
    ),
    'kanayama.kx': _Doc('Kanayama kx [1/s]. Too low: x_e decays slowly (law=kanayama only).', (1e-6, 100.0)),
    'kanayama.ky': _Doc(
        'Kanayama ky [1/m^2]. Too high: the robot weaves onto the path (law=kanayama only).', (1e-6, 100.0)
    ),
    'kanayama.ktheta': _Doc(
        'Kanayama ktheta [1/m]. Below 2 sqrt(ky): under-damped heading (law=kanayama only).', (1e-6, 100.0)
    ),
    'singularity_threshold': _Doc(
        '|w_bar| [rad/s] below which 1/w_bar is replaced by a bounded C^1 cubic (law=adaptive). Above '
        "|omega_r|: the law never becomes the paper's law and the Lyapunov identity gains an extra "
        'term; too small: huge transient commands while w_bar crosses zero.',
        (1e-6, 10.0),
    ),
    'estimator.v_hat0': _Doc(
        'Initial estimate of v_r [m/s], also the value the reset service restores. Far off: a larger '
        'transient. Must lie within [v_hat_min, v_hat_max].',
        (-100.0, 100.0),
    ),
    'estimator.omega_hat0': _Doc(
        'Initial estimate of omega_r [rad/s], also restored by reset. Starting at 0 puts w_bar near '
        'zero, into the singularity band. Must lie within [omega_hat_min, omega_hat_max].',
        (-100.0, 100.0),
    ),
    'estimator.v_hat_min': _Doc(
        'Lower bound of v_hat [m/s]; -.inf = unbounded. Above the true v_r: v_hat can never converge.'
    ),
    'estimator.v_hat_max': _Doc(
        'Upper bound of v_hat [m/s]; .inf = unbounded. Below the true v_r: v_hat can never converge.'
    ),
    'estimator.omega_hat_min': _Doc(
        'Lower bound of omega_hat [rad/s]; -.inf = unbounded. Above the true omega_r: no convergence.'
    ),
    'estimator.omega_hat_max': _Doc(
        'Upper bound of omega_hat [rad/s]; .inf = unbounded. Below the true omega_r: no convergence.'
    ),
    'estimator.freeze_when_saturated': _Doc(
        'Hold the estimates while the command is scaled down by the limits. false: the estimates wind '
        'up while the base cannot follow, and overshoot when it can again.'
    ),
    **_LIMIT_DOCS,
    **_GEOMETRY_DOCS,
}


def _limiter_docs(prefix: str, what: str, unit: str) -> dict[str, _Doc]:
    """Descriptions of one SpeedLimits block (diff_drive_controller's linear.x / angular.z limits)."""
    kinds = {
        'velocity': (unit, 'the base never exceeds it, so the law sees a smaller twist than it asked'),
        'acceleration': (f'{unit}/s', 'the base answers a step in the command over several steps'),
        'jerk': (
            f'{unit}/s^2',
            'the acceleration itself ramps (as diff_drive_controller: the per-step bound is 2 dt^2 jerk)',
        ),
    }
    docs = {}
    for kind, (u, effect) in kinds.items():
        for side, inf, rng in (('max', '.inf', (0.0, _INF)), ('min', '-.inf', (-_INF, 0.0))):
            docs[f'{prefix}.{side}_{kind}'] = _Doc(
                f"{side.capitalize()} {kind} of {what} [{u}] in the base's speed limiter, applied to {what} alone "
                f'(the curvature changes when only one axis is limited); {inf} = no limit. Set: {effect}. '
                f'Wrong: the simulated base is more or less agile than the real one.',
                rng,
            )
    return docs


_PLANT_DOCS: dict[str, _Doc] = {
    'initial_pose.x': _Doc('Start x of the simulated robot in odom [m].', (-1e6, 1e6)),
    'initial_pose.y': _Doc('Start y of the simulated robot in odom [m].', (-1e6, 1e6)),
    'initial_pose.theta': _Doc('Start yaw of the simulated robot [rad].', (-math.pi, math.pi)),
    'command_timeout': _Doc(
        'The robot stops when the last command is older than this [s]. Too short: the robot stutters '
        'on a late command; too long: it drives on blind after the controller dies.',
        (1e-3, 60.0),
    ),
    'command_delay': _Doc(
        'Commands take effect this late [s], to model a slow base. Large delays can destabilise the '
        'loop; keep it below command_timeout.',
        (0.0, 10.0),
    ),
    'noise_position_std': _Doc(
        'Gaussian noise on the reported x and y [m] (the true pose is integrated without it). It also '
        'sets the reported pose covariance.',
        (0.0, 10.0),
    ),
    'noise_heading_std': _Doc('Gaussian noise on the reported yaw [rad]; sets the yaw covariance.', (0.0, 3.2)),
    'noise_seed': _Doc('Seed of the noise generator; the same seed gives the same noise sequence.', (0, 2**31 - 1)),
    **_LIMIT_DOCS,
    **_GEOMETRY_DOCS,
    **_limiter_docs('linear_limiter', 'v', 'm/s'),
    **_limiter_docs('angular_limiter', 'omega', 'rad/s'),
    'motor_time_constant': _Doc(
        'First-order lag of each wheel motor [s] (63 % of a speed step after one time constant); 0 = the '
        'wheels follow at once. Too small: the simulated base answers faster than the real one and the '
        'loop looks better damped than it is; too large: lag the real base does not have.',
        (0.0, 10.0),
    ),
    'motor_substeps': _Doc(
        'Arcs per plant step while a motor lag changes the wheel speeds. Too few: the true pose drifts '
        'by up to (|dv/dt| |omega| + |v| |domega/dt|) h^3 / 12 per arc of length h; more costs time.',
        (1, 1000),
    ),
    'calibration_error.left_radius': _Doc(
        'Relative error of the nominal left wheel radius: the true radius is geometry.wheel_radius * (1 + '
        'this). Nonzero: the base drives a different speed and arc than commanded and its odometry '
        'drifts from the truth (ground_truth shows by how much).',
        (-0.5, 0.5),
    ),
    'calibration_error.right_radius': _Doc(
        'Relative error of the nominal right wheel radius (as left_radius). Unequal left and right '
        'errors: a straight command drives an arc while odometry reports a line.',
        (-0.5, 0.5),
    ),
    'calibration_error.separation': _Doc(
        'Relative error of the nominal wheel separation: the true one is geometry.wheel_separation * (1 + '
        'this). Nonzero: the base turns slower (> 0) or faster (< 0) than commanded and odometry '
        'heading drifts.',
        (-0.5, 0.5),
    ),
    'odometry.ticks_per_rev': _Doc(
        'Encoder ticks per wheel revolution; 0 = continuous. Odometry integrates whole ticks, so the '
        'pose is off by up to one tick of wheel travel and the twist estimate is noisy at low speed; '
        'too high a value hides the quantisation a real base has.',
        (0, 2**31 - 1),
    ),
    'odometry.rate_hz': _Doc(
        'Odometry publication rate [Hz] (diff_drive_controller publish_rate); 0 = every plant step. '
        'Below the controller rate the controller reuses old poses, as on a real base.',
        (0.0, 1e4),
    ),
    'odometry.latency': _Doc(
        'Odometry reaches the controller this long after the instant it describes [s]. Large: the '
        'loop acts on old poses and may oscillate; keep it well below input_timeout_s.',
        (0.0, 10.0),
    ),
}

_REFERENCE_DOCS: dict[str, _Doc] = {
    'kind': _Doc(
        'Reference trajectory. circle: constant v_r, omega_r (the paper). line: omega_r = 0, which '
        'breaks Assumption 1 (the adaptive law stays bounded but w_bar sits in the singularity band). '
        'figure_eight: time-varying v_r, omega_r, a stress test.',
        None,
        'one of: ' + ', '.join(REFERENCE_KINDS),
    ),
    'v_r': _Doc('Reference speed [m/s] (circle, line). 0 breaks Assumption 1.', (-10.0, 10.0)),
    'omega_r': _Doc('Reference turn rate [rad/s] (circle). 0 breaks Assumption 1.', (-10.0, 10.0)),
    'start.x': _Doc('Start x of the reference in odom [m].', (-1e6, 1e6)),
    'start.y': _Doc('Start y of the reference in odom [m].', (-1e6, 1e6)),
    'start.theta': _Doc('Start yaw of the reference [rad].', (-math.pi, math.pi)),
    'start_time': _Doc(
        'Seconds after the first clock reading during which the reference rests at its start pose with zero twist [s].',
        (0.0, 1e6),
    ),
    'amplitude': _Doc('Figure-eight half-width [m] (figure_eight only).', (1e-3, 1e3)),
    'period': _Doc('Figure-eight period [s] (figure_eight only). Short periods exceed any limits.', (1e-3, 1e4)),
}


# --- parameters that belong to the shells, not to a core dataclass ----------------------------

#: Values of the controller's ``executor`` parameter.
EXECUTORS = ('single_threaded', 'events')


def controller_shell_specs() -> list[ParamSpec]:
    return [
        ParamSpec(
            'rate_hz',
            100.0,
            'Control rate [Hz]; the law is integrated with dt = 1/rate_hz. In lockstep simulated time it '
            "must equal the plant rate_hz, or time advances only on the plant's wall-clock timeout.",
            (1.0, 1000.0),
            read_only=True,
        ),
        ParamSpec(
            'input_timeout_s',
            _TIMING.input_timeout_s,
            'odom or reference older than this on the node clock [s], by receipt or by header stamp, brakes '
            'to zero and freezes adaptation; also the wall-clock time without a control step (a stalled '
            'clock) after which zeros are published. Too short: braking on normal jitter; too long: '
            "driving blind after a sensor dies. Stamp ages need the publishers' clocks in sync.",
            (1e-3, 60.0),
        ),
        ParamSpec(
            'latency_compensation',
            _TIMING.latency_compensation,
            'Compare robot and reference at one instant, the step time: the odom pose is carried from its '
            'stamp by the commands this controller sent since, the reference pose by the estimates (v_hat, '
            "omega_hat; the baseline uses the reference's twist). false: both are used as if current, which "
            "biases tracking by about v_r x age (a 0.2 s old odom: about 0.1 m). Needs the publishers' "
            'clocks in sync with this node (chrony, PTP); turn it off when they are not.',
        ),
        ParamSpec(
            'max_prediction_s',
            _TIMING.max_prediction_s,
            'With latency_compensation, an odom or reference stamped longer ago than this [s] is not '
            'predicted but stale: the controller brakes to zero. Capped at input_timeout_s. Too short: '
            'braking on a slow odometry or a late reference; too long: driving on a long dead-reckoning.',
            (1e-3, 60.0),
        ),
        ParamSpec(
            'trigger',
            _TIMING.trigger,
            'What runs a control step. timer: a timer at rate_hz, dt = 1/rate_hz. odom: each accepted odom '
            'message, publishing at once (no wait for the next tick: lowest latency) and integrating the '
            'estimates over the interval between odometry stamps; the rate_hz timer then only brakes when '
            'an input goes stale. With odom, commands come at the odometry rate: a slow or bursty odometry '
            'gives a slow or bursty command stream.',
            read_only=True,
            constraints='one of: timer, odom',
        ),
        ParamSpec(
            'warning_period_s',
            2.0,
            'Least wall time between two warnings of one fault [s] (each fault has its own throttle, and '
            'a warning counts the occurrences it held back). Too short: a lasting fault floods the log; '
            'too long: a fault that recurs is reported late.',
            (1e-3, 3600.0),
        ),
        ParamSpec(
            'expected_frame_id',
            ODOM_FRAME,
            'header.frame_id that odom and reference must carry; other messages are rejected with a '
            'warning. Wrong: every message is rejected and the robot never moves. Empty: no check, and a '
            'pose in another frame is tracked as if it were in this one.',
        ),
        ParamSpec(
            'quaternion_tolerance',
            0.01,
            'odom or reference whose orientation quaternion norm differs from 1 by more than this is '
            'rejected; within it the quaternion is normalised. Too large: a corrupted orientation is '
            'used; too small: float32 round-off in a driver rejects good messages.',
            (1e-9, 1.0),
        ),
        ParamSpec(
            'jump_warn_distance_m',
            0.25,
            'Warn that odom (or reference) jumped when a message lies farther than this [m] from where the '
            'previous one, driven with its twist, predicts. Warning only: the message is used. Too small: '
            'warnings on noisy odometry; too large: a relocalisation goes unreported.',
            (1e-6, 1e6),
        ),
        ParamSpec(
            'jump_warn_angle_rad',
            0.5,
            'Warn that odom (or reference) jumped when its yaw differs by more than this [rad] from the '
            'prediction of the previous message. Warning only, as jump_warn_distance_m.',
            (1e-6, 3.2),
        ),
        ParamSpec(
            'stamped_cmd_vel',
            False,
            'Publish cmd_vel as TwistStamped (stamped with the node clock) instead of Twist. Jazzy '
            'diff_drive_controller needs true; a Twist-only base ignores every command when true.',
            read_only=True,
        ),
        ParamSpec(
            'wheel_joint_names',
            list(WHEEL_JOINTS),
            'Names of the (left, right) wheel joints in wheel_speeds. Wrong: consumers that look joints up '
            'by name drive nothing.',
            read_only=True,
        ),
        ParamSpec(
            'joint_group_topic',
            '',
            'If set, also publish [left, right] wheel speeds [rad/s] as std_msgs/Float64MultiArray on this '
            "topic, for a JointGroupVelocityController (e.g. 'wheel_velocity_controller/commands'). "
            'Empty: off.',
            read_only=True,
        ),
        ParamSpec(
            'path_rate_hz',
            5.0,
            'Rate [Hz, node clock] of the paths for RViz and Foxglove (robot_path, reference_path, '
            'reference_future, prediction/robot, prediction/reference); 0 = off. They are built off the '
            'control step, each bounded in length; too high only costs CPU that the control rate competes for.',
            (0.0, 50.0),
            read_only=True,
        ),
        ParamSpec(
            'executor',
            'single_threaded',
            'rclpy executor that spins the node: single_threaded (SingleThreadedExecutor) or events '
            '(rclpy.experimental.events_executor.EventsExecutor, rclpy >= 7.1.4; experimental in Jazzy). '
            'events costs 25-50 % less CPU at the same rate and has lower latency (BENCHMARKS.md); with '
            'single_threaded a busy machine makes the controller fall behind its rate sooner.',
            read_only=True,
            constraints='one of: ' + ', '.join(EXECUTORS),
        ),
    ]


def plant_shell_specs() -> list[ParamSpec]:
    return [
        ParamSpec(
            'rate_hz',
            100.0,
            'Integration rate [Hz]. In lockstep simulated time each step advances /clock by 1/rate_hz.',
            (1.0, 10000.0),
            read_only=True,
        ),
        ParamSpec(
            'stamped_cmd_vel',
            False,
            'Subscribe cmd_vel as TwistStamped instead of Twist. Stamped commands older than '
            'command_timeout are dropped, as diff_drive_controller does; a mismatch with the controller '
            'means no command is ever received.',
            read_only=True,
        ),
        ParamSpec(
            'publish_clock',
            False,
            'Be the clock master: publish /clock and step in lockstep with the controller, so a loop with '
            'use_sim_time on every other node runs faster than real time. Only one node per domain may.',
            read_only=True,
        ),
        ParamSpec(
            'lockstep_wait_for_reference',
            False,
            'In lockstep, also wait for the reference sample of the current step before stepping, so that '
            'a busy reference node cannot fall behind the loop. true without a reference node: time '
            'advances only on lockstep_timeout_s.',
            read_only=True,
        ),
        ParamSpec(
            'lockstep_min_subscribers',
            0,
            'In lockstep, hold simulated time at 0 until odom has this many matched subscribers (e.g. 2: '
            'the controller and a recorder), so that nobody misses the start. Too high: time never starts.',
            (0, 1000),
            read_only=True,
        ),
        ParamSpec(
            'lockstep_timeout_s',
            0.1,
            'Wall-clock seconds the lockstep waits for a command before it steps anyway, so that time '
            "never stops. Too short: steps without the controller's command on a busy machine.",
            (1e-3, 10.0),
            read_only=True,
        ),
    ]


def reference_shell_specs() -> list[ParamSpec]:
    return [
        ParamSpec(
            'rate_hz',
            100.0,
            'Publish rate [Hz]. Below the controller rate the controller holds stale samples.',
            (0.1, 1000.0),
            read_only=True,
        ),
        ParamSpec(
            'min_subscribers',
            0,
            'Publish nothing, and do not start the reference time, until reference has this many matched '
            'subscribers (e.g. 1: the controller), so that discovery delays do not make the reference run '
            'ahead of the robot. Too high: the reference never starts.',
            (0, 1000),
            read_only=True,
        ),
    ]


# --- generation from the dataclasses ----------------------------------------------------------


def _default_of(field: dataclasses.Field) -> Any:
    if field.default is not dataclasses.MISSING:
        return field.default
    return field.default_factory()  # type: ignore[misc]


def flatten_defaults(cls: type, prefix: str = '') -> Iterator[tuple[str, Any]]:
    """``(dotted name, default)`` for every leaf field of dataclass ``cls``, nested ones included."""
    for field in dataclasses.fields(cls):
        name = prefix + field.name
        default = _default_of(field)
        if dataclasses.is_dataclass(default):
            yield from flatten_defaults(type(default), name + '.')
        elif _is_namedtuple(default):
            for sub, val in zip(default._fields, default, strict=True):
                yield f'{name}.{sub}', val
        else:
            yield name, default


def _is_namedtuple(obj: object) -> bool:
    return isinstance(obj, tuple) and hasattr(obj, '_fields')


def _specs_from(
    names_defaults: Iterable[tuple[str, Any]], docs: Mapping[str, _Doc], read_only: bool
) -> list[ParamSpec]:
    specs = []
    for name, default in names_defaults:
        if name not in docs:
            msg = f'parameter {name!r} has no description in unicycle_abc_ros.parameters'
            raise ConfigError(msg)
        doc = docs[name]
        specs.append(ParamSpec(name, default, doc.description, doc.range, read_only, doc.constraints))
    return specs


def controller_specs() -> list[ParamSpec]:
    """Every controller parameter: the fields of ControllerConfig (dynamic) and the shell's own."""
    return _specs_from(flatten_defaults(ControllerConfig), _CONTROLLER_DOCS, False) + controller_shell_specs()


def plant_specs() -> list[ParamSpec]:
    """Every plant parameter, all read-only: the fields of PlantConfig and the shell's own."""
    return _specs_from(flatten_defaults(PlantConfig), _PLANT_DOCS, True) + plant_shell_specs()


_REFERENCE_CLASSES = {'circle': CircleReference, 'line': CircleReference, 'figure_eight': FigureEightReference}


def _reference_defaults() -> Iterator[tuple[str, Any]]:
    yield 'kind', REFERENCE_KINDS[0]
    seen = {'kind'}
    for cls in dict.fromkeys(_REFERENCE_CLASSES.values()):
        for name, default in flatten_defaults(cls):
            if name not in seen:
                seen.add(name)
                yield name, default


def reference_specs() -> list[ParamSpec]:
    """Every reference parameter, all read-only: the union of the generators' fields, and the shell's."""
    return _specs_from(_reference_defaults(), _REFERENCE_DOCS, True) + reference_shell_specs()


# --- declaration --------------------------------------------------------------------------------


def unknown_parameters_message(node_name: str, unknown: Sequence[tuple[str, str | None]]) -> str:
    """One line that names every unknown parameter with its nearest known one."""
    parts = [
        f'{name!r} (did you mean {near!r}?)' if near else f'{name!r} (nothing similar; `ros2 param list {node_name}`)'
        for name, near in unknown
    ]
    if len(unknown) == 1:
        return f'unknown parameter {parts[0]}: refused, since its default would run in its place'
    return f'unknown parameters {", ".join(parts)}: refused, since their defaults would run in their place'


# --- whole-set validation: flat values -> core objects ----------------------------------------


def build_config(cls: type, values: Mapping[str, Any], prefix: str = '') -> Any:
    """Build dataclass ``cls`` from flat dotted ``values``; its ``__post_init__`` validates it.

    Raises :class:`ConfigError` for a missing or invalid value.
    """
    kwargs = {}
    try:
        for field in dataclasses.fields(cls):
            name = prefix + field.name
            default = _default_of(field)
            if dataclasses.is_dataclass(default):
                kwargs[field.name] = build_config(type(default), values, name + '.')
            elif _is_namedtuple(default):
                kwargs[field.name] = type(default)(*(values[f'{name}.{sub}'] for sub in default._fields))
            else:
                kwargs[field.name] = values[name]
        return cls(**kwargs)
    except KeyError as err:
        msg = f'missing parameter {err.args[0]!r} for {cls.__name__}'
        raise ConfigError(msg) from err
    except TypeError as err:
        msg = f'invalid {cls.__name__}: {err}'
        raise ConfigError(msg) from err


def controller_config_from_values(values: Mapping[str, Any]) -> ControllerConfig:
    return build_config(ControllerConfig, values)


def timing_config_from_values(values: Mapping[str, Any]) -> TimingConfig:
    """The controller's timing model from its flat parameters (ConfigError if invalid)."""
    try:
        return TimingConfig(
            step_s=1.0 / float(values['rate_hz']),
            input_timeout_s=float(values['input_timeout_s']),
            latency_compensation=bool(values['latency_compensation']),
            max_prediction_s=float(values['max_prediction_s']),
            trigger=str(values['trigger']),
        )
    except KeyError as err:
        msg = f'missing parameter {err.args[0]!r} for TimingConfig'
        raise ConfigError(msg) from err
    except (TypeError, ZeroDivisionError) as err:
        msg = f'invalid TimingConfig: {err}'
        raise ConfigError(msg) from err


def plant_config_from_values(values: Mapping[str, Any]) -> PlantConfig:
    return build_config(PlantConfig, values)


def reference_from_values(values: Mapping[str, Any]) -> CircleReference | FigureEightReference:
    """The core generator that the reference parameters describe (ConfigError if invalid)."""
    kind = values['kind']
    cls = _REFERENCE_CLASSES.get(kind)
    if cls is None:
        return make_reference(kind)  # raises ConfigError naming the valid kinds
    params = {
        name: values[name]
        for name, _ in flatten_defaults(cls)
        if not name.startswith('start.') and not (kind == 'line' and name == 'omega_r')
    }
    return make_reference(
        kind,
        start_x=values['start.x'],
        start_y=values['start.y'],
        start_theta=values['start.theta'],
        **params,
    )
