"""The headless closed loop: reference, controller at a fixed rate with zero-order hold, exact plant.

It is the loop a node runs, minus DDS: at each tick ``t_k = k dt`` the controller is handed the
odometry and reference samples that have reached it (a sample arrives when it is published plus
the scenario's injected ``timing`` delay), runs the node's timing model on them
(:class:`~unicycle_abc_ros.core.timing.InputTiming`: staleness, prediction to ``t_k``), computes
one command, and the plant model (:class:`~unicycle_abc_ros.sim.plant.UnicyclePlant`, the one the
plant node steps) drives it for ``dt``. The ideal base drives an exact arc (Eq. 1) and reports its
true pose at every step; without delays every prediction is then the identity.

That case (:func:`takes_fast_path`) runs a loop without the machinery that is the identity there:
the message queues, the timing model's acceptance, staleness and prediction, and the plant's
command queue; the timing columns and the message tables are filled afterwards from what they
provably hold. Its result equals the general loop's bit for bit (``simulate(s, fast_path=False)``
forces the general one; the tests compare them).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from unicycle_abc_ros.core.controller import TrackingController, config_to_dict
from unicycle_abc_ros.core.geometry import tracking_error
from unicycle_abc_ros.core.kinematics import integrate_unicycle, saturate
from unicycle_abc_ros.core.loop import ControllerState, ControlLoop, controller_state
from unicycle_abc_ros.core.timing import INPUTS, ODOM, REFERENCE, InputSample, InputTiming, timing_record
from unicycle_abc_ros.core.types import Pose2D, Twist2D, WheelSpeeds
from unicycle_abc_ros.errors import SingularityError
from unicycle_abc_ros.sim.plant import OdometryReading, UnicyclePlant, is_exact_base, stamps_fall_on_ticks
from unicycle_abc_ros.sim.scenario import Scenario

__all__ = [
    'LOOP_SIGNALS',
    'MESSAGE_COLUMNS',
    'SIGNALS',
    'STEADY_WINDOW_S',
    'SimResult',
    'Summary',
    'simulate',
    'steady_rms_position',
    'summarize',
    'takes_fast_path',
    'write_bag',
]

#: The columns of :attr:`SimResult.data` before the controller state: the true robot, the
#: reference, the command sent and its wheel speeds.
LOOP_SIGNALS = ('t', 'x', 'y', 'theta', 'x_r', 'y_r', 'theta_r', 'v_r', 'omega_r', 'v', 'omega',
                'wheel_left', 'wheel_right')  # fmt: skip
#: Columns of :attr:`SimResult.data`, one row per control step: the loop's, then the controller
#: state as the node publishes it (:class:`~unicycle_abc_ros.core.loop.ControllerState`, same names
#: and order), so a field added there is a column here.
SIGNALS = LOOP_SIGNALS + ControllerState._fields
_COL = {name: i for i, name in enumerate(SIGNALS)}
_STATE = slice(len(LOOP_SIGNALS), len(SIGNALS))
# The fast path's row, before its timing columns (filled afterwards) and the twist applied.
_FAST_COLUMNS = ('t', 'x', 'y', 'theta', 'x_r', 'y_r', 'theta_r', 'v_r', 'omega_r', 'x_e', 'y_e', 'theta_e',
                 'v', 'omega', 'wheel_left', 'wheel_right', 'u1_raw', 'u2_raw', 'z', 'w_bar', 'phi', 'v_hat',
                 'omega_hat', 'lyapunov', 'saturation_scale', 'adapting')  # fmt: skip
#: Columns of :attr:`SimResult.odometry` and :attr:`SimResult.references`: one row per message.
MESSAGE_COLUMNS = ('stamp', 'arrival', 'x', 'y', 'theta', 'v', 'omega')
_ZERO = Twist2D(0.0, 0.0)
_ZERO_WHEELS = WheelSpeeds(0.0, 0.0)


@dataclass(frozen=True)
class SimResult:
    scenario: Scenario
    data: np.ndarray  # shape (steps, len(SIGNALS)); units as in contract
    stopped: str = ''  # why the run ended early, or '' if it ran to the end
    odometry: np.ndarray | None = None  # (n, len(MESSAGE_COLUMNS)): the odometry messages, as they arrived
    references: np.ndarray | None = None  # the same for the reference
    #: (steps, len(MESSAGE_COLUMNS)): the plant's truth at each step time t_k, as the plant node
    #: publishes it on ``ground_truth``: stamp = arrival = t_k, the true pose (the columns x, y,
    #: theta) and the true body twist over the step that ended at t_k (zero at t = 0).
    ground_truth: np.ndarray | None = None

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, _COL[name]]

    def true_error(self) -> np.ndarray:
        """(steps, 3): x_e, y_e, theta_e of the true robot against the true reference at each step time.

        The columns ``x_e, y_e, theta_e`` are the error the law used, after prediction; with delays
        the two differ by what the prediction could not know.
        """
        robot = Pose2D(self['x'], self['y'], self['theta'])
        return np.column_stack(tracking_error(robot, Pose2D(self['x_r'], self['y_r'], self['theta_r'])))


def takes_fast_path(scenario: Scenario) -> bool:
    """Whether :func:`simulate` runs ``scenario`` on its fast path: an exact base
    (:func:`~unicycle_abc_ros.sim.plant.is_exact_base`), no link delay, and stamps on the ticks."""
    tm = scenario.timing
    return (
        is_exact_base(scenario.plant)
        and scenario.perception.ideal
        and not scenario.controller.estimates_reference
        and not scenario.controller.follow.enabled
        and tm.odom_delay_s == 0.0
        and tm.reference_delay_s == 0.0
        and stamps_fall_on_ticks(scenario.rate_hz, _steps(scenario))
    )


def _steps(scenario: Scenario) -> int:
    return int(round(scenario.duration_s * scenario.rate_hz)) + 1


def simulate(scenario: Scenario, *, fast_path: bool = True) -> SimResult:
    """Run ``scenario`` and return every signal at every control step.

    ``fast_path=False`` runs the general loop even where :func:`takes_fast_path` holds.
    """
    if fast_path and takes_fast_path(scenario):
        return _simulate_exact(scenario)
    dt = 1.0 / scenario.rate_hz
    steps = _steps(scenario)
    reference = scenario.make_reference()
    controller = TrackingController(scenario.controller)
    timing = InputTiming(scenario.timing.config(dt))
    loop = ControlLoop(controller, timing)
    delay_ns = {ODOM: _ns(scenario.timing.odom_delay_s), REFERENCE: _ns(scenario.timing.reference_delay_s)}
    in_flight: dict[str, deque] = {ODOM: deque(), REFERENCE: deque()}  # (arrival [ns], InputSample)
    messages: dict[str, list] = {ODOM: [], REFERENCE: []}
    plant = UnicyclePlant(dataclasses.replace(scenario.plant, initial_pose=scenario.robot_start()))
    sensor = _Sensor(scenario.perception, reference)
    follower = controller.follower
    # Before its first step the base reports where it stands, at rest.
    readings = [OdometryReading(0.0, scenario.plant.odometry.latency, plant.pose, _ZERO)]
    rows = []
    truth = []
    stopped = ''
    for k in range(steps):
        t = k * dt
        t_ns = _ns(t)
        ref = reference.sample(t)
        sent = [(ODOM, InputSample(r.pose, r.twist, _ns(r.stamp_s)), _ns(r.publish_s)) for r in readings]
        sent += [(REFERENCE, sample, sample.stamp_ns) for sample in sensor.samples(k, dt, ref, t_ns)]
        for name, sample, published in sent:
            arrival = published + delay_ns[name]
            in_flight[name].append((arrival, sample))
            messages[name].append((sample.stamp_ns * 1e-9, arrival * 1e-9, *sample.pose, *sample.twist))
        for name in INPUTS:
            while in_flight[name] and in_flight[name][0][0] <= t_ns:
                timing.accept(name, in_flight[name].popleft()[1], t_ns)
        out = loop.step(t_ns)
        held = timing.last(ODOM), timing.last(REFERENCE)
        if out.tracked is None:  # braking: to rest within the limits, estimates frozen, as the node does
            cmd, wheels = loop.brake()
            state = controller_state(controller.estimates, None, None, None, 0.0, *held)
        else:
            err, pred, step_dt, st, singular = out.tracked
            if st is None:
                stopped = f't = {t:.2f} s: {singular}'
                break
            cmd, wheels = st.command, st.wheels
            state = controller_state(st.estimates, err, st, pred, step_dt, *held)
        loop.sent(t_ns, cmd, out.tracked is not None)
        if follower is not None:  # the yardstick: the leader's true pose at the follow time
            s_ns = follower.follow_time_ns
            ref = reference.sample(0.0 if s_ns is None else s_ns * 1e-9)
        rows.append((t, *plant.pose, *ref.pose, *ref.twist, *cmd, *wheels, *state))
        truth.append((t, t, *plant.pose, *plant.twist))
        plant.command(cmd, t)
        plant.step(t, dt)
        readings = plant.take_odometry()
    data = np.array(rows, dtype=np.float64).reshape(-1, len(SIGNALS))
    odometry, references = (np.array(messages[n], dtype=np.float64).reshape(-1, len(MESSAGE_COLUMNS)) for n in INPUTS)
    ground_truth = np.array(truth, dtype=np.float64).reshape(-1, len(MESSAGE_COLUMNS))
    return SimResult(scenario, data, stopped, odometry, references, ground_truth)


class _Sensor:
    """The reference as the controller sees it (:class:`~unicycle_abc_ros.sim.scenario.Perception`)."""

    def __init__(self, perception, reference) -> None:
        self._p = perception
        self._ideal = perception.ideal  # once: every step asks
        self._reference = reference
        self._rng = np.random.default_rng(perception.seed)
        self._next = 0  # index of the next sample at rate_hz

    def samples(self, k: int, dt: float, ref, t_ns: int) -> list[InputSample]:
        if self._ideal:
            return [InputSample(*ref, t_ns)]
        p = self._p
        if p.rate_hz == 0.0:
            instants = [(k * dt, ref)]
        else:  # every sample instant j / rate_hz up to this tick
            instants = []
            while self._next / p.rate_hz <= k * dt + 1e-12:
                t = self._next / p.rate_hz
                instants.append((t, self._reference.sample(t)))
                self._next += 1
        out = []
        for t, sample in instants:
            pose = p.observe(self._rng, t, sample.pose)
            if pose is not None:
                out.append(InputSample(pose, sample.twist, _ns(t)))
        return out


def _simulate_exact(scenario: Scenario) -> SimResult:
    """:func:`simulate` on an exact base without link delays, with what is the identity there skipped.

    At tick ``t_k`` the controller then holds the odometry stamped ``t_k`` (the plant's true pose,
    published by the step that ended there) and the reference sampled at ``t_k``: both fresh, ages
    zero, the prediction the identity (``CommandHistory.advance`` with ``from == to`` returns the
    pose itself), the step's dt the period. The base takes each command at once (no delay, never
    timed out) and reports the truth, so one exact arc of the clipped command is its whole step.
    """
    dt = 1.0 / scenario.rate_hz
    steps = _steps(scenario)
    reference = scenario.make_reference()
    controller = TrackingController(scenario.controller)
    give_twist = controller.needs_reference_twist
    pc = scenario.plant
    clips = any(map(math.isfinite, (pc.limits.max_linear, pc.limits.max_angular, pc.limits.max_wheel)))
    sample, step, error, drive = reference.sample, controller.step, tracking_error, integrate_unicycle
    cc = scenario.controller
    shapes = cc.linear_limiter.active or cc.angular_limiter.active
    pose = scenario.robot_start()
    rows = []
    append = rows.append
    stopped = ''
    last = None  # the pose and reference of a step that stopped the run: its messages were sent
    for k in range(steps):
        t = k * dt
        ref = sample(t)
        err = error(pose, ref.pose)
        try:
            st = step(err, dt, ref.twist if give_twist else None)
        except SingularityError as exc:
            stopped = f't = {t:.2f} s: {exc}'
            last = (pose, ref)
            break
        out, cmd = st.law, st.command
        if shapes:  # the controller's speed limiter shapes against what it sent
            controller.sent(cmd)
        applied = saturate(cmd, pc.limits, pc.geometry).twist if clips else cmd
        append(
            (
                t,
                *pose,
                *ref.pose,
                *ref.twist,
                *err,
                *cmd,
                *st.wheels,
                out.v,
                out.omega,
                out.z,
                out.w_bar,
                out.phi,
                *st.estimates,
                out.lyapunov,
                st.scale,
                float(st.adapted),
                *applied,
            )
        )
        pose = drive(pose, applied, dt)
    m = len(rows)
    table = np.array(rows, dtype=np.float64).reshape(m, 28)
    data = np.zeros((m, len(SIGNALS)))  # a state field not set below stays at its default, 0
    c = _COL
    data[:, [c[name] for name in _FAST_COLUMNS]] = table[:, :26]
    # The timing columns: fresh, both stamps the tick (in ns, as the general loop stores them),
    # ages zero, the prediction's shift hypot(x - x, y - y) (zero for a finite pose), dt the period.
    t_ns = np.rint(np.arange(m + (last is not None), dtype=np.float64) * dt * 1e9) * 1e-9
    data[:, c['inputs_fresh']] = 1.0
    data[:, c['odom_stamp']] = data[:, c['reference_stamp']] = t_ns[:m]
    data[:, c['odom_age']] = data[:, c['reference_age']] = 0.0
    x, y = data[:, c['x']], data[:, c['y']]
    data[:, c['odom_prediction']] = np.hypot(x - x, y - y)
    xr, yr = data[:, c['x_r']], data[:, c['y_r']]
    data[:, c['reference_prediction']] = np.hypot(xr - xr, yr - yr)
    data[:, c['step_dt']] = dt
    state = data[:, _STATE]
    state[~np.isfinite(state)] = 0.0  # as core.loop.controller_state: the published state is finite
    # Messages: the truth at each tick with the twist of the step before (zero at t = 0), and the
    # reference samples; a step that stopped the run had received both.
    twist = np.vstack([np.zeros((1, 2)), table[:, 26:28]])
    poses = data[:, [c['x'], c['y'], c['theta']]]
    refs = data[:, [c['x_r'], c['y_r'], c['theta_r'], c['v_r'], c['omega_r']]]
    if last is not None:
        poses = np.vstack([poses, [last[0]]])
        refs = np.vstack([refs, [(*last[1].pose, *last[1].twist)]])
    k_all = len(poses)
    odometry = np.column_stack([t_ns, t_ns, poses, twist[:k_all]])
    references = np.column_stack([t_ns, t_ns, refs])
    ground_truth = np.column_stack([data[:, c['t']], data[:, c['t']], poses[:m], twist[:m]])
    return SimResult(scenario, data, stopped, odometry, references, ground_truth)


def _ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


@dataclass(frozen=True)
class Summary:
    """The figures the paper's Simulation Studies section is judged by."""

    settle_from_s: float  # [s]
    max_abs_error_after: tuple[float, float, float]  # [m, m, rad], max |x_e|, |y_e|, |theta_e| from settle_from_s
    final_estimates: tuple[float, float]  # (v_hat, omega_hat) at the end
    true_velocities: tuple[float, float]  # (v_r, omega_r) of the reference at the end
    v_range: tuple[float, float]  # [m/s], min/max of u1 sent
    omega_range: tuple[float, float]  # [rad/s], min/max of u2 sent
    duration_s: float
    stopped: str
    steady_rms_position_m: float = float('nan')  # [m], RMS true position error over the last STEADY_WINDOW_S

    def lines(self) -> list[str]:
        ex, ey, et = self.max_abs_error_after
        vh, wh = self.final_estimates
        vr, wr = self.true_velocities
        out = [
            f'ran {self.duration_s:.2f} s' + (f'  (STOPPED: {self.stopped})' if self.stopped else ''),
            f'max |x_e|, |y_e|, |theta_e| from {self.settle_from_s:g} s: {ex:.4f} m, {ey:.4f} m, {et:.4f} rad',
            f'final v_hat = {vh:.4f} m/s (v_r = {vr:g}), omega_hat = {wh:.4f} rad/s (omega_r = {wr:g})',
            f'u1 in [{self.v_range[0]:.3f}, {self.v_range[1]:.3f}] m/s, '
            f'u2 in [{self.omega_range[0]:.3f}, {self.omega_range[1]:.3f}] rad/s',
            f'steady state (last {STEADY_WINDOW_S:g} s): true position error {1e3 * self.steady_rms_position_m:.3f} mm RMS',
        ]
        return out


def summarize(result: SimResult, settle_from_s: float = 8.0) -> Summary:
    t = result['t']
    late = t >= settle_from_s
    if not late.any():
        late = slice(-1, None)

    def amax(name):
        return float(np.max(np.abs(result[name][late]))) if len(t) else float('nan')

    last = result.data[-1] if len(t) else np.full(len(SIGNALS), np.nan)
    return Summary(
        settle_from_s,
        (amax('x_e'), amax('y_e'), amax('theta_e')),
        (float(last[_COL['v_hat']]), float(last[_COL['omega_hat']])),
        (float(last[_COL['v_r']]), float(last[_COL['omega_r']])),
        (float(result['v'].min()), float(result['v'].max())),
        (float(result['omega'].min()), float(result['omega'].max())),
        float(t[-1]) if len(t) else 0.0,
        result.stopped,
        steady_rms_position(result),
    )


#: The window of the steady-state figure: the last 10 s of a run [s].
STEADY_WINDOW_S = 10.0


def steady_rms_position(result: SimResult, window_s: float = STEADY_WINDOW_S) -> float:
    """RMS [m] of the true position error (true robot against true reference) over the last ``window_s``."""
    t = result['t']
    if not len(t):
        return float('nan')
    late = t >= t[-1] - window_s + 1e-9
    e = result.true_error()[late]
    return float(np.sqrt(np.mean(e[:, 0] ** 2 + e[:, 1] ** 2)))


def write_bag(result: SimResult, path: Path | str, *, compress: bool = False) -> Path:
    """Write ``result`` as a rosbag2/MCAP run, stamped in simulated time from t = 0.

    Odometry and reference messages are logged at their arrival (their stamp plus the injected delay),
    every step's outputs at the step time, so the bag reads like a recording of the live loop.
    ``/odom`` holds the odometry messages as the base reported them (:attr:`SimResult.odometry`),
    ``/ground_truth`` the plant's truth at every step (:attr:`SimResult.ground_truth`; not written
    when it is None). On an ideal base the two are equal.
    """
    from unicycle_abc_ros.bags.writer import RunBagWriter

    sc = result.scenario
    noise = (sc.plant.noise_position_std, sc.plant.noise_heading_std)
    writer = RunBagWriter(path, compress=compress, odom_noise=noise)
    try:
        cfg = config_to_dict(sc.controller) | {'rate_hz': sc.rate_hz, 'stamped_cmd_vel': False, 'source': 'simulate'}
        cfg |= timing_record(sc.timing.config(1.0 / sc.rate_hz))
        writer.controller_config(0, cfg)
        c = _COL
        streams = [(writer.odom, result.odometry), (writer.reference, result.references)]
        heads = [0, 0]

        def messages_until(t_ns: int) -> None:
            for i, (write, rows) in enumerate(streams):
                while heads[i] < len(rows) and _ns(rows[heads[i]][1]) <= t_ns:
                    m = rows[heads[i]]
                    write(_ns(m[0]), Pose2D(m[2], m[3], m[4]), Twist2D(m[5], m[6]), log_ns=_ns(m[1]))
                    heads[i] += 1

        truth = result.ground_truth if result.ground_truth is not None else ()
        for k, row in enumerate(result.data):
            t_ns = _ns(row[c['t']])
            messages_until(t_ns)
            if k < len(truth):
                g = truth[k]
                writer.ground_truth(_ns(g[0]), Pose2D(g[2], g[3], g[4]), Twist2D(g[5], g[6]), log_ns=_ns(g[1]))
            writer.cmd_vel(t_ns, Twist2D(row[c['v']], row[c['omega']]))
            writer.wheel_speeds(t_ns, WheelSpeeds(row[c['wheel_left']], row[c['wheel_right']]))
            writer.controller_state(t_ns, row[_STATE].tolist())
        messages_until(2**62)
    finally:
        writer.close()
    return Path(path)
