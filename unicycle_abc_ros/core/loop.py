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

from typing import NamedTuple

from unicycle_abc_ros.core.controller import ControlStep, TrackingController
from unicycle_abc_ros.core.geometry import tracking_error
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
from unicycle_abc_ros.core.types import TrackingError, Twist2D
from unicycle_abc_ros.errors import SingularityError

__all__ = ['ControlLoop', 'StepOutcome', 'Tracked', 'history_horizon_ns', 'track']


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
    told = controller.needs_reference_twist
    # The adaptive law carries the reference with its own estimates: v_r, omega_r stay unknown to it.
    carry = reference.twist if told else Twist2D(*controller.estimates)
    pred = predict(t_ns, odom, reference, history, carry, timing.latency_compensation)
    error = tracking_error(pred.robot, pred.reference)
    dt = step_dt(timing, previous_odom_ns, odom.stamp_ns)
    try:
        step = controller.step(error, dt, reference.twist if told else None)
    except SingularityError as exc:
        return Tracked(error, pred, dt, None, str(exc))
    return Tracked(error, pred, dt, step)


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
        tracked = track(self.controller, t.config, t.commands, t_ns, odom, reference, t.previous_odom_ns)
        return StepOutcome(t_ns, (), tracked)

    def sent(self, t_ns: int, command: Twist2D, tracking: bool) -> None:
        """Note the command published at ``t_ns``; ``tracking`` is false for a brake."""
        self.timing.sent(t_ns, command, tracking)
