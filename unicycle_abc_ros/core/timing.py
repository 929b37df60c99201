"""The timing model of a control step: which input is fresh, how old it is, and what is predicted.

On a robot, odometry, reference and commands each have their own age and rate: a pose 10 ms old
is 5 mm wrong at 0.5 m/s. Each step therefore compares robot and reference at **one instant**
``t*`` (the step time, see :meth:`InputTiming.step_time`):

- the **robot** at ``t*`` is the last odometry pose, carried from its stamp to ``t*`` by the
  commands this controller sent over that interval (:class:`CommandHistory`; the odometry's own
  twist before the first command it knows of, and for carrying a pose back in time);
- the **reference** at ``t*`` is the last reference pose, carried from its stamp to ``t*`` as a
  unicycle arc at the controller's estimates ``(v_hat, omega_hat)``: the adaptive law never reads
  the reference's twist. The Kanayama baseline, which is told the twist, may use it.

Both predictions are the identity when both ages are zero, so the headless simulator, where
stamps equal the step time, stays bit for bit what it was. Time enters as integer nanoseconds
(stamps, clock readings); nothing here reads a clock, so the node, the simulator and ``replay``
run the same code.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

from unicycle_abc_ros.core.kinematics import integrate_unicycle
from unicycle_abc_ros.core.schema import check_ranges, param
from unicycle_abc_ros.core.types import Pose2D, Twist2D
from unicycle_abc_ros.errors import ConfigError

__all__ = [
    'INPUTS',
    'TRIGGERS',
    'CommandHistory',
    'InputSample',
    'InputTiming',
    'Prediction',
    'TimingConfig',
    'predict',
    'step_dt',
    'timing_from_record',
    'timing_record',
]

ODOM = 'odom'
REFERENCE = 'reference'
#: The two inputs of a step, by the names the controller's topics have.
INPUTS = (ODOM, REFERENCE)
#: What starts a control step: a timer at rate_hz, or the arrival of odometry.
TRIGGERS = ('timer', 'odom')


class InputSample(NamedTuple):
    """One accepted input: the planar content of an odometry (or reference) message."""

    pose: Pose2D
    twist: Twist2D  # body frame, as the message reports it
    stamp_ns: int  # [ns], header stamp: the instant the pose refers to


@dataclass(frozen=True)
class TimingConfig:
    """How a controller treats time. ``step_s`` is the nominal period ``1 / rate_hz``."""

    step_s: float = param(
        0.01,
        unit='s',
        range='(0, inf)',
        doc='Nominal period of a step [s]; the controller node sets it to 1 / rate_hz, so it is no parameter.',
    )
    input_timeout_s: float = param(
        0.5,
        unit='s',
        range='(0, 60]',
        note='older odom or reference brakes to zero',
        doc='odom or reference older than this on the node clock [s], by receipt or by header stamp, brakes to '
        'zero and freezes adaptation; also the wall-clock time without a control step (a stalled clock) after '
        'which zeros are published. Too short: braking on normal jitter; too long: driving blind after a sensor '
        "dies. Stamp ages need the publishers' clocks in sync.",
    )
    latency_compensation: bool = param(
        True,
        note='carry odom (by the commands sent) and reference (by the estimates) to the step time',
        doc='Compare robot and reference at one instant, the step time: the odom pose is carried from its stamp '
        'by the commands this controller sent since, the reference pose by the estimates (v_hat, omega_hat; the '
        "baseline uses the reference's twist). false: both are used as if current, which biases tracking by "
        "about v_r x age (a 0.2 s old odom: about 0.1 m). Needs the publishers' clocks in sync with this node "
        '(chrony, PTP); turn it off when they are not.',
    )
    max_prediction_s: float = param(
        0.5,
        unit='s',
        range='(0, 60]',
        note='with compensation, an input stamped longer ago brakes; capped at input_timeout_s',
        doc='With latency_compensation, an odom or reference stamped longer ago than this [s] is not predicted '
        'but stale: the controller brakes to zero. Capped at input_timeout_s. Too short: braking on a slow '
        'odometry or a late reference; too long: driving on a long dead-reckoning.',
    )
    trigger: str = param(
        'timer',
        choices=TRIGGERS,
        read_only=True,
        note='timer (a step every 1/rate_hz) | odom (a step per odom message, sent at once)',
        doc='What runs a control step. timer: a timer at rate_hz, dt = 1/rate_hz. odom: each accepted odom '
        'message, publishing at once (no wait for the next tick: lowest latency) and integrating the estimates '
        'over the interval between odometry stamps; the rate_hz timer then only brakes when an input goes stale. '
        'With odom, commands come at the odometry rate: a slow or bursty odometry gives a slow or bursty command '
        'stream.',
    )

    def __post_init__(self) -> None:
        check_ranges(self)
        if self.trigger not in TRIGGERS:
            msg = f'trigger must be one of {", ".join(TRIGGERS)}; got {self.trigger!r}'
            raise ConfigError(msg)

    @property
    def max_age_s(self) -> float:
        """Stamp age [s] beyond which an input is stale: never more than ``input_timeout_s``."""
        if self.latency_compensation:
            return min(self.max_prediction_s, self.input_timeout_s)
        return self.input_timeout_s


class Prediction(NamedTuple):
    """Both inputs carried to the step's instant, and what that took."""

    robot: Pose2D
    reference: Pose2D
    odom_age_s: float  # [s], step instant minus the odometry stamp
    reference_age_s: float  # [s]
    odom_shift_m: float  # [m], how far the prediction moved the odometry pose
    reference_shift_m: float  # [m]


class CommandHistory:
    """The commands a controller sent, each in effect from its time until the next one.

    It is what the controller knows of how the robot moved since its last odometry. A base that
    applies commands later than they were sent (transport, its own update period) makes the
    prediction lag by that much; on a smooth trajectory consecutive commands differ little.
    """

    def __init__(self) -> None:
        self._times: deque[int] = deque()  # [ns], increasing
        self._twists: deque[Twist2D] = deque()

    def __len__(self) -> int:
        return len(self._times)

    def clear(self) -> None:
        self._times.clear()
        self._twists.clear()

    def add(self, t_ns: int, twist: Twist2D) -> None:
        """Record ``twist`` sent at ``t_ns``; it supersedes any command recorded at or after that time."""
        while self._times and self._times[-1] >= t_ns:
            self._times.pop()
            self._twists.pop()
        self._times.append(t_ns)
        self._twists.append(twist)

    def prune(self, before_ns: int) -> None:
        """Forget commands superseded before ``before_ns``; the one in effect then is kept."""
        times = self._times
        while len(times) > 1 and times[1] <= before_ns:
            times.popleft()
            self._twists.popleft()

    def first_ns(self) -> int | None:
        return self._times[0] if self._times else None

    def advance(self, pose: Pose2D, from_ns: int, to_ns: int, fallback: Twist2D) -> Pose2D:
        """``pose`` at ``from_ns`` carried to ``to_ns`` along the commands in effect meanwhile (exact arcs).

        Before the first recorded command, and when ``to_ns`` lies before ``from_ns`` (a pose newer
        than the step), ``fallback`` is used: the odometry's own twist, the one that brought it there.
        """
        if to_ns == from_ns:
            return pose
        if to_ns < from_ns or not self._times:
            return integrate_unicycle(pose, fallback, (to_ns - from_ns) * 1e-9)
        times, twists = self._times, self._twists
        t, twist = from_ns, fallback
        i = 0
        n = len(times)
        while i < n and times[i] <= from_ns:  # the command in effect at from_ns
            twist = twists[i]
            i += 1
        while i < n and times[i] < to_ns:
            pose = integrate_unicycle(pose, twist, (times[i] - t) * 1e-9)
            t, twist = times[i], twists[i]
            i += 1
        return integrate_unicycle(pose, twist, (to_ns - t) * 1e-9)


def _shift(a: Pose2D, b: Pose2D) -> float:
    return math.hypot(b.x - a.x, b.y - a.y)


def predict(
    t_ns: int,
    odom: InputSample,
    reference: InputSample,
    commands: CommandHistory,
    reference_twist: Twist2D,
    compensate: bool,
) -> Prediction:
    """Robot and reference at ``t_ns``; see the module docstring.

    ``reference_twist`` is what the reference is carried with: the estimates ``(v_hat, omega_hat)``
    for the adaptive laws, the reference's own twist for the baseline. Without ``compensate`` both
    poses are used as they are, and only the ages are reported.
    """
    odom_age_s = (t_ns - odom.stamp_ns) * 1e-9
    ref_age_s = (t_ns - reference.stamp_ns) * 1e-9
    if not compensate:
        return Prediction(odom.pose, reference.pose, odom_age_s, ref_age_s, 0.0, 0.0)
    robot = commands.advance(odom.pose, odom.stamp_ns, t_ns, odom.twist)
    ref = reference.pose
    if reference.stamp_ns != t_ns:
        ref = integrate_unicycle(ref, reference_twist, ref_age_s)
    return Prediction(robot, ref, odom_age_s, ref_age_s, _shift(odom.pose, robot), _shift(reference.pose, ref))


def timing_record(config: TimingConfig) -> dict:
    """The settings ``controller_config`` carries beside the controller's (``step_s`` is ``rate_hz``'s)."""
    return {
        'trigger': config.trigger,
        'latency_compensation': config.latency_compensation,
        'max_prediction_s': config.max_prediction_s,
        'input_timeout_s': config.input_timeout_s,
    }


def timing_from_record(record: dict, step_s: float) -> TimingConfig:
    """Inverse of :func:`timing_record`. A record from before these settings existed describes a
    controller that ran uncompensated on a timer."""
    d = TimingConfig  # the defaults, except compensation (which old controllers did not have)
    return TimingConfig(
        step_s=step_s,
        input_timeout_s=float(record.get('input_timeout_s', d.input_timeout_s)),
        latency_compensation=bool(record.get('latency_compensation', False)),
        max_prediction_s=float(record.get('max_prediction_s', d.max_prediction_s)),
        trigger=str(record.get('trigger', d.trigger)),
    )


def step_dt(config: TimingConfig, previous_odom_ns: int | None, odom_ns: int) -> float:
    """The interval [s] over which a step integrates the estimates.

    ``timer``: the period. ``odom``: the measured interval between the odometry stamps of this step
    and of the previous tracking step, capped at :attr:`TimingConfig.max_age_s` (a tracking step never
    uses an input older than that, so a longer interval can only follow lost messages); the first step
    after a start or a brake, which has no previous one, integrates one nominal period.
    """
    if config.trigger == 'timer' or previous_odom_ns is None or odom_ns <= previous_odom_ns:
        return config.step_s
    return min((odom_ns - previous_odom_ns) * 1e-9, config.max_age_s)


class _Held(NamedTuple):
    sample: InputSample
    received_ns: int  # node clock at receipt, or the stamp if up to one step later [ns]


class InputTiming:
    """The timing decisions of a controller, fed with stamps and clock readings.

    The shell converts messages to :class:`InputSample` and calls, in order: :meth:`observe_clock`
    on every clock reading, :meth:`accept` per message, and per step (through
    :class:`~unicycle_abc_ros.core.loop.ControlLoop`) :meth:`step_time`, :meth:`stale_reasons`, then
    the step itself when fresh, and :meth:`sent`.
    """

    def __init__(self, config: TimingConfig) -> None:
        self.reconfigure(config)
        self._inputs: dict[str, _Held | None] = dict.fromkeys(INPUTS)
        self.commands = CommandHistory()
        self._latest_ns: int | None = None
        self._previous_odom_ns: int | None = None  # odometry stamp of the last tracking step

    def reconfigure(self, config: TimingConfig) -> None:
        self.config = config
        # The same settings in ns, once: every message and every step compares against them.
        self._timeout_ns = _ns(config.input_timeout_s)
        self._max_age_ns = _ns(config.max_age_s)
        self._step_ns = _ns(config.step_s)
        self._limit = 'max_prediction_s' if config.max_age_s < config.input_timeout_s else 'input_timeout_s'

    def last(self, name: str) -> InputSample | None:
        held = self._inputs[name]
        return None if held is None else held.sample

    def observe_clock(self, now_ns: int) -> float:
        """Note a clock reading; returns how far [s] it jumped back (0.0 if it did not).

        A backward jump (a restarted simulation or bag) drops the inputs and the command history:
        they belong to the old time line.
        """
        back_s = 0.0
        if self._latest_ns is not None and now_ns < self._latest_ns:
            back_s = (self._latest_ns - now_ns) * 1e-9
            self._inputs = dict.fromkeys(INPUTS)
            self.commands.clear()
            self._previous_odom_ns = None
        self._latest_ns = now_ns
        return back_s

    def accept(self, name: str, sample: InputSample, now_ns: int) -> tuple[str, str] | None:
        """Keep ``sample`` as the newest ``name`` input, or say why not: ``(fault, detail)``."""
        held = self._inputs[name]
        if held is not None and sample.stamp_ns <= held.sample.stamp_ns:
            return 'out-of-order or duplicate stamp', (
                f'stamp {sample.stamp_ns * 1e-9:.3f} s is not newer than the last accepted '
                f'{held.sample.stamp_ns * 1e-9:.3f} s'
            )
        if sample.stamp_ns - now_ns > self._timeout_ns:
            return 'stamp in the future', (
                f'stamp {sample.stamp_ns * 1e-9:.3f} s is {(sample.stamp_ns - now_ns) * 1e-9:.3f} s ahead '
                'of the node clock (> input_timeout_s)'
            )
        # Under lockstep sim time a message can arrive just before the /clock tick that it is stamped
        # for; counting its age from the stale clock would brake one step early. Credit at most one step.
        self._inputs[name] = _Held(sample, max(now_ns, min(sample.stamp_ns, now_ns + self._step_ns)))
        return None

    def step_time(self, now_ns: int) -> int:
        """The step's instant ``t*`` [ns].

        ``timer``: the clock. ``odom``: the clock, or the odometry's stamp where that is later (in
        lockstep the odometry of ``t_k`` can arrive while the clock still reads ``t_(k-1)``): the
        command acts from now on, so the error that matters is the one of now, and the odometry is
        carried over its transport delay by the commands, which this controller knows exactly.
        """
        odom = self._inputs[ODOM]
        if self.config.trigger == 'odom' and odom is not None:
            return max(now_ns, odom.sample.stamp_ns)
        return now_ns

    def stale_reasons(self, t_ns: int) -> list[str]:
        """Why the inputs cannot be used at ``t_ns``; empty when both are fresh."""
        timeout_ns, max_age_ns, limit = self._timeout_ns, self._max_age_ns, self._limit
        reasons = []
        for name, held in self._inputs.items():
            if held is None:
                reasons.append(f'no {name} received yet')
                continue
            age_ns = t_ns - held.received_ns
            stamp_age_ns = t_ns - held.sample.stamp_ns
            if age_ns > timeout_ns:
                reasons.append(f'{name} is stale (last accepted {age_ns * 1e-9:.2f} s ago > input_timeout_s)')
            elif stamp_age_ns > max_age_ns:
                reasons.append(f'{name} is delayed (its stamp is {stamp_age_ns * 1e-9:.2f} s old > {limit})')
        return reasons

    @property
    def previous_odom_ns(self) -> int | None:
        """The odometry stamp of the last tracking step; None after a brake (see :func:`step_dt`)."""
        return self._previous_odom_ns

    def sent(self, t_ns: int, twist: Twist2D, tracking: bool) -> None:
        """Note the command published at ``t_ns``; ``tracking`` is false for a brake."""
        self.commands.add(t_ns, twist)
        odom = self._inputs[ODOM]
        self._previous_odom_ns = odom.sample.stamp_ns if tracking and odom is not None else None


def _ns(seconds: float) -> int:
    return int(round(seconds * 1e9))
