"""The control step, written once: the node, ``simulate`` and ``replay`` all run it.

:func:`track` is one step with fresh inputs: the inputs carried to the step's instant
(:func:`~unicycle_abc_ros.core.timing.predict`: the robot by the commands sent, the reference by
an arc at the estimates, or at its own twist for a law that is told it), Kanayama's error
there, the integration interval, the law with its limits and adaptation. A law that meets its
singularity gives no command: the caller brakes.

:class:`ControlLoop` adds where the inputs come from and when they are stale
(:class:`~unicycle_abc_ros.core.timing.InputTiming`): :meth:`ControlLoop.step` brakes or tracks,
and :meth:`ControlLoop.sent` notes what the shell published. ``replay`` feeds :func:`track` the
recorded inputs of each step and keeps its own command history.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from unicycle_abc_ros.core.controller import ControlStep, TrackingController
from unicycle_abc_ros.core.follow import LeaderFollower
from unicycle_abc_ros.core.geometry import tracking_error
from unicycle_abc_ros.core.laws import Estimates
from unicycle_abc_ros.core.timing import (
    ODOM,
    REFERENCE,
    CommandHistory,
    InputSample,
    InputTiming,
    Prediction,
    TimingConfig,
    predict,
    step_dt,
)
from unicycle_abc_ros.core.types import TrackingError, Twist2D, WheelSpeeds
from unicycle_abc_ros.errors import SingularityError

__all__ = [
    'ControlLoop',
    'ControllerState',
    'StepOutcome',
    'Tracked',
    'controller_state',
    'history_horizon_ns',
    'target_lost',
    'track',
]


class ControllerState(NamedTuple):
    """What one step computed: the ``controller_state`` vector, in the order it is published.

    Published as a stamped ``sensor_msgs/JointState`` whose ``name[i]`` labels ``position[i]``
    (:data:`unicycle_abc_ros.contract.CONTROLLER_STATE_FIELDS` is this tuple's field names), so
    Foxglove plots ``/controller_state.position[2]`` (theta_e) and a reader can look a value up by
    name. New fields are only ever appended, so that indices stay valid across versions.
    """

    x_e: float = 0.0  # [m]
    y_e: float = 0.0  # [m]
    theta_e: float = 0.0  # [rad]
    z: float = 0.0  # [m], x_e - phi
    w_bar: float = 0.0  # [rad/s], k1 theta_e + omega_hat
    phi: float = 0.0  # [m], virtual control, Eq. 12
    v_hat: float = 0.0  # [m/s], estimate used for this command
    omega_hat: float = 0.0  # [rad/s], estimate used for this command
    lyapunov: float = 0.0  # [1], (theta_e^2 + y_e^2 + z^2) / 2, the part of V the controller can compute
    u1_raw: float = 0.0  # [m/s], law output before limits
    u2_raw: float = 0.0  # [rad/s], law output before limits
    saturation_scale: float = 0.0  # [1], 1 = unsaturated
    adapting: float = 0.0  # [1], 1 when the estimates were integrated this step
    inputs_fresh: float = 0.0  # [1], 0 while braking on stale or missing input
    odom_stamp: float = 0.0  # [s], header stamp of the odom message this step used (0 if none)
    reference_stamp: float = 0.0  # [s], header stamp of the reference message this step used (0 if none)
    odom_age: float = 0.0  # [s], step instant (the message stamp) minus odom_stamp
    reference_age: float = 0.0  # [s], step instant minus reference_stamp
    odom_prediction: float = 0.0  # [m], how far latency compensation moved the odom pose to the step instant
    reference_prediction: float = 0.0  # [m], the same for the reference pose
    step_dt: float = 0.0  # [s], interval the estimates were integrated over (0 while braking)


def controller_state(
    estimates: Estimates,
    error: TrackingError | None = None,
    step: ControlStep | None = None,
    prediction: Prediction | None = None,
    dt: float = 0.0,
    odom: InputSample | None = None,
    reference: InputSample | None = None,
) -> ControllerState:
    """The state of a step: its error, the law's terms and the timing (each where there is one);
    ``estimates`` those it used; ``odom``, ``reference`` the newest inputs held. Every value is
    finite (the raw law output can be inf, and diagnostics are plotted and recorded)."""
    values: dict[str, float] = {'v_hat': estimates.v_hat, 'omega_hat': estimates.omega_hat, 'step_dt': dt}
    if error is not None:
        values.update(x_e=error.x_e, y_e=error.y_e, theta_e=error.theta_e)
    if step is not None:
        law = step.law
        values.update(
            z=law.z,
            w_bar=law.w_bar,
            phi=law.phi,
            lyapunov=law.lyapunov,
            u1_raw=law.v,
            u2_raw=law.omega,
            saturation_scale=step.scale,
            adapting=float(step.adapted),
            inputs_fresh=1.0,
        )
    if prediction is not None:
        values.update(
            odom_age=prediction.odom_age_s,
            reference_age=prediction.reference_age_s,
            odom_prediction=prediction.odom_shift_m,
            reference_prediction=prediction.reference_shift_m,
        )
    if odom is not None:
        values['odom_stamp'] = odom.stamp_ns * 1e-9
    if reference is not None:
        values['reference_stamp'] = reference.stamp_ns * 1e-9
    return ControllerState(**{k: (v if math.isfinite(v) else 0.0) for k, v in values.items()})


class Tracked(NamedTuple):
    """One step with fresh inputs."""

    error: TrackingError  # Kanayama's error at the step's instant
    prediction: Prediction  # both inputs carried to that instant
    dt: float  # [s], the integration interval
    step: ControlStep | None  # None: the law met its singularity (see ``singular``)
    singular: str = ''  # the SingularityError's message


class StepOutcome(NamedTuple):
    """What :meth:`ControlLoop.step` decided at ``t_ns``: brake (``reasons``) or track."""

    t_ns: int  # [ns], the step's instant
    reasons: tuple[str, ...]  # why the inputs cannot be used; empty: ``tracked`` holds the step
    tracked: Tracked | None


def history_horizon_ns(timing: TimingConfig, t_ns: int) -> int:
    """Commands older than this are never used by a prediction at ``t_ns``: the oldest usable input
    is ``max_age_s`` old, and the command in force at its stamp may be one step older."""
    return t_ns - round(timing.max_age_s * 1e9) - round(timing.step_s * 1e9)


def track(
    controller: TrackingController,
    timing: TimingConfig,
    history: CommandHistory,
    t_ns: int,
    odom: InputSample,
    reference: InputSample,
    previous_odom_ns: int | None,
) -> Tracked:
    """The control step at ``t_ns`` [ns] from ``odom`` and ``reference`` (both fresh).

    ``history`` holds the commands sent (pruned here to what a prediction can use);
    ``previous_odom_ns`` is the odometry stamp of the previous tracking step, None after a brake
    (:func:`~unicycle_abc_ros.core.timing.step_dt`).
    """
    history.prune(history_horizon_ns(timing, t_ns))
    given: Twist2D | None = None
    follower = controller.follower
    if follower is not None:
        # The reference is a leader: the step's reference is its pose a time gap ago (core.follow), for now.
        follower.observe(reference.pose, reference.twist, reference.stamp_ns)
        target = follower.reference(t_ns, timing.step_s)
        assert target is not None  # ControlLoop.step waits until there is one
        reference = InputSample(target.pose, target.twist, t_ns)
        if controller.takes_twist:
            given = target.twist
        carry = target.twist  # the reference is at t_ns already: nothing to carry
    elif controller.estimates_reference:
        # The newest reference pose feeds the estimator (one it has seen already is ignored): the law gets
        # its twist, and the composite law its filtered pose, never the message's twist.
        belief = controller.observe_reference(reference.pose, reference.stamp_ns)
        assert belief is not None  # it has just taken a sample (or holds a newer one)
        if controller.filters_reference:
            reference = InputSample(belief.pose, belief.twist, belief.stamp_ns)
        given = carry = belief.twist
        if timing.latency_compensation and reference.stamp_ns != t_ns:
            # To the step's instant: the twist by its estimated rates, the pose along the mid twist's arc.
            given = belief.twist_at(t_ns)
            carry = belief.carry_twist(t_ns)
    elif controller.needs_reference_twist:
        given = carry = reference.twist
    else:
        # The adaptive law carries the reference with its own estimates: v_r, omega_r stay unknown to it.
        carry = Twist2D(*controller.estimates)
    pred = predict(t_ns, odom, reference, history, carry, timing.latency_compensation)
    error = tracking_error(pred.robot, pred.reference)
    dt = step_dt(timing, previous_odom_ns, odom.stamp_ns)
    try:
        step = controller.step(error, dt, given, timing.step_s)
    except SingularityError as exc:
        return Tracked(error, pred, dt, None, str(exc))
    return Tracked(error, pred, dt, step)


def target_lost(follower: LeaderFollower, reference: InputSample, t_ns: int) -> str:
    """Why a followed target is lost at ``t_ns`` (its newest pose stamped over ``target_timeout_s`` ago), or ''."""
    age_s = (t_ns - reference.stamp_ns) * 1e-9
    limit = follower.config.target_timeout_s
    return f'target lost (its newest pose is {age_s:.2f} s old > follow.target_timeout_s)' if age_s > limit else ''


class ControlLoop:
    """A controller and the timing of its inputs: per step, brake or :func:`track`.

    The shell feeds :attr:`timing` (``observe_clock``, ``accept``), calls :meth:`step` at its
    trigger, publishes, then calls :meth:`sent` with what it published.
    """

    def __init__(self, controller: TrackingController, timing: InputTiming) -> None:
        self.controller = controller
        self.timing = timing

    def step(self, now_ns: int) -> StepOutcome:
        t = self.timing
        t_ns = t.step_time(now_ns)
        reasons = t.stale_reasons(t_ns)
        if reasons:
            return StepOutcome(t_ns, tuple(reasons), None)
        odom, reference = t.last(ODOM), t.last(REFERENCE)
        assert odom is not None and reference is not None  # stale_reasons() is empty
        follower = self.controller.follower
        if follower is not None:
            lost = target_lost(follower, reference, t_ns)
            if lost:
                return StepOutcome(t_ns, (lost,), None)
            if not follower.started:
                follower.observe(reference.pose, reference.twist, reference.stamp_ns)
                if not follower.ready():
                    return StepOutcome(t_ns, ('waiting for the leader to be follow.standoff_m from its start',), None)
        tracked = track(self.controller, t.config, t.commands, t_ns, odom, reference, t.previous_odom_ns)
        return StepOutcome(t_ns, (), tracked)

    def sent(self, t_ns: int, command: Twist2D, tracking: bool) -> None:
        """Note the command published at ``t_ns``; ``tracking`` is false for a brake."""
        self.timing.sent(t_ns, command, tracking)
        self.controller.sent(command)

    def brake(self) -> tuple[Twist2D, WheelSpeeds]:
        """The braking command of a step: to rest within the base's limits (zero on a base without)."""
        return self.controller.brake(self.timing.config.step_s)
