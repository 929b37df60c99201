"""Replay: run the recorded inputs through the core law offline and compare with what the node sent.

The command line is :mod:`unicycle_abc_ros.cli.replay`.

It rebuilds the controller and its timing model from the bag's ``controller_config``
(``core.config_from_dict``; ``rate_hz``, ``trigger``, ``latency_compensation``) and, for every
``controller_state`` step, picks the exact odom and reference messages that step used (its
``odom_stamp`` and ``reference_stamp``), carries both to the step's instant (its stamp) with
:func:`~unicycle_abc_ros.core.timing.predict` over the commands that replay itself recomputed,
runs one :meth:`~unicycle_abc_ros.core.TrackingController.step` (so the estimates integrate from
step to step as in the node, over the same ``dt``) and compares the command with the recorded ``cmd_vel`` of that step (a
TwistStamped by its stamp, which equals the step's; a Twist as the last one received before the
step's controller_state, which the node publishes right after it). A step whose inputs were
stale (``inputs_fresh = 0``) must have sent zero and left the estimates alone.

A bag that begins after the controller started lacks the commands its first predictions used:
steps whose odometry is older than the first recorded step are replayed but not compared
(``warm_up``), and the next step restarts from the recorded estimates.

A maximum deviation of about 0 shows that the node computed exactly what the law says. The exit
code is 1 when it exceeds ``--tolerance``, or when a step's input or command is missing from the
middle of the bag (the last steps, whose input arrived after the recording stopped, are only
reported).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from pathlib import Path
from typing import NamedTuple

from unicycle_abc_ros.analysis.align import StampIndex, seconds_to_ns
from unicycle_abc_ros.bags import ConfigRecord, StateRecord, TopicNames, open_run, read_configs
from unicycle_abc_ros.core.controller import TrackingController
from unicycle_abc_ros.core.loop import track
from unicycle_abc_ros.core.timing import (
    CommandHistory,
    InputSample,
    TimingConfig,
    timing_from_record,
)
from unicycle_abc_ros.core.types import Twist2D
from unicycle_abc_ros.errors import BagError

#: Unstamped cmd_vel read before and after a step's controller_state among which its own is looked for.
_PAIR_SPAN = 16
_PAIR_EXACT = 1e-9  # [m/s, rad/s], a command this close to the replayed one is taken at once

__all__ = ['ReplayResult', 'replay_bag']

_ZERO = Twist2D(0.0, 0.0)


class ReplayResult(NamedTuple):
    steps: int  # controller_state steps replayed
    tracking_steps: int  # steps with fresh inputs, run through the law
    braking_steps: int  # steps with stale inputs, which must have sent zero
    inputs_missing: int  # fresh steps whose odom or reference message is not in the bag (the next step
    # then restarts from the recorded estimates, so that one lost message does not spoil the rest)
    cut_off: int  # last steps whose input came after the recording stopped (not replayed, not an error)
    warm_up: int  # first steps predicted over commands sent before the recording began (replayed, not compared)
    commands_unpaired: int  # steps without a cmd_vel message to compare with
    config_changes: int  # controller_config changes applied during the run
    max_cmd_deviation: tuple[float, float]  # [m/s, rad/s], max |u_replayed - cmd_vel| of (u1, u2)
    max_estimate_deviation: tuple[float, float]  # [m/s, rad/s], of (v_hat, omega_hat) vs the diagnostics
    max_raw_deviation: tuple[float, float]  # [m/s, rad/s], of the law's raw (u1, u2) vs the diagnostics
    max_dt_deviation: float  # [s], of the integration step vs the recorded step_dt (NaN: not recorded)
    law: str
    rate_hz: float
    trigger: str = 'timer'
    latency_compensation: bool = False

    @property
    def max_deviation(self) -> float:
        return max(*self.max_cmd_deviation, *self.max_estimate_deviation)

    def ok(self, tolerance: float) -> bool:
        return self.max_deviation <= tolerance and not self.inputs_missing and not self.commands_unpaired

    def lines(self, tolerance: float) -> list[str]:
        within = self.max_deviation <= tolerance
        verdict = 'OK' if self.ok(tolerance) else ('MISMATCH' if not within else 'INCOMPLETE')
        du1, du2 = self.max_cmd_deviation
        dv, dw = self.max_estimate_deviation
        r1, r2 = self.max_raw_deviation
        return [
            f'law {self.law} at {self.rate_hz:g} Hz, trigger {self.trigger}, latency compensation '
            f'{"on" if self.latency_compensation else "off"}; {self.steps} steps: {self.tracking_steps} tracking, '
            f'{self.braking_steps} braking; {self.config_changes} config changes',
            f'max |u1 - cmd_vel.linear.x|  = {du1:.3e} m/s',
            f'max |u2 - cmd_vel.angular.z| = {du2:.3e} rad/s',
            f'max |v_hat - recorded|       = {dv:.3e} m/s',
            f'max |omega_hat - recorded|   = {dw:.3e} rad/s',
            f'max |raw law output - recorded u1_raw, u2_raw| = {r1:.3e} m/s, {r2:.3e} rad/s',
            *(
                [f'{self.inputs_missing} steps used an odom or reference message that is not in the bag']
                if self.inputs_missing
                else []
            ),
            *(
                [f'{self.commands_unpaired} steps have no cmd_vel message to compare with']
                if self.commands_unpaired
                else []
            ),
            *(
                [f'{self.cut_off} last steps not replayed: their input arrived after the recording stopped']
                if self.cut_off
                else []
            ),
            *(
                [
                    f'{self.warm_up} first steps not compared: their prediction used commands sent before the '
                    'recording began'
                ]
                if self.warm_up
                else []
            ),
            *(
                [f'max |dt - recorded step_dt|    = {self.max_dt_deviation:.3e} s']
                if math.isfinite(self.max_dt_deviation)
                else []
            ),
            f'{verdict}: max deviation {self.max_deviation:.3e} {"<=" if within else ">"} tolerance {tolerance:g}',
        ]


class _Replayer:
    """Streams a run and replays each controller step once its inputs and its command have been read."""

    def __init__(self, configs: list[ConfigRecord], tol_ns: int) -> None:
        self._configs = configs
        self._next_cfg = 1
        first = configs[0]
        if not (math.isfinite(first.rate_hz) and first.rate_hz > 0):
            msg = f'controller_config has no valid rate_hz ({first.rate_hz!r}); replay needs dt = 1/rate_hz'
            raise BagError(msg)
        self.rate_hz = first.rate_hz
        self.timing = _timing_of(first)
        self.config = first.config  # the recorded config in force
        self.controller = TrackingController(first.config)
        self.history = CommandHistory()  # the commands replay recomputed, for the odometry prediction
        self._previous_odom_ns: int | None = None  # odometry stamp of the last tracking step
        self._first_step_ns: int | None = None
        self.warm_up = 0
        self.dev_dt = math.nan
        self._resync = False  # after a step that could not be replayed, restart from the recorded estimates
        self._tol = tol_ns
        self.odom = StampIndex()
        self.ref = StampIndex()
        self.cmd_by_stamp = StampIndex()
        # Unstamped cmd_vel (Twist), in reading order: [index, command, taken]; see _pair_unstamped.
        self._unstamped: deque[list] = deque()
        self._n_unstamped = 0
        self.pending: deque[tuple[StateRecord, Twist2D | None]] = deque()
        self.steps = self.tracking = self.braking = self.missing = self.unpaired = self.changes = 0
        self.cut_off = 0
        self.dev_cmd = [0.0, 0.0]
        self.dev_est = [0.0, 0.0]
        self.dev_raw = [0.0, 0.0]

    def feed(self, role: str, rec) -> None:
        if role in ('odom', 'reference'):
            (self.odom if role == 'odom' else self.ref).add(
                rec.stamp_ns, InputSample(rec.pose, rec.twist, rec.stamp_ns)
            )
        elif role == 'cmd_vel':
            if rec.stamp_ns is not None:
                self.cmd_by_stamp.add(rec.stamp_ns, rec.command)
            else:
                self._unstamped.append([self._n_unstamped, rec.command, False])
                self._n_unstamped += 1
        elif role == 'controller_state':
            self.pending.append((rec, self._n_unstamped))  # how many unstamped commands came before it
        self._drain(final=False)

    def _pair_unstamped(self, index: int, expected: Twist2D) -> Twist2D | None:
        """The recorded Twist to compare with the command replay computed for the step whose
        controller_state came after the ``index``-th unstamped cmd_vel; None if there is none near.

        The node publishes cmd_vel, then controller_state, in one callback, but a Twist has no stamp,
        and the recorder can take the two topics of a step far apart (80 ms seen) or those of several
        steps out of order (nine steps' commands, then their nine states). Each step publishes one of
        each, so its command is among the _PAIR_SPAN commands read before and after its state: it
        takes the nearest of those (in reading order) not taken yet that equals the replayed one
        (within _PAIR_EXACT), its own when replay is right. With none equal, replay is wrong or the
        command was lost: the nearest in value is compared, which reports the difference, and is left
        for the step it belongs to.
        """
        q = self._unstamped
        while q and q[0][0] < index - _PAIR_SPAN:
            q.popleft()
        near = [e for e in q if e[0] < index + _PAIR_SPAN and not e[2]]
        if not near:
            return None
        near.sort(key=lambda e: abs(e[0] + 0.5 - index))  # the one just before the state first
        devs = [max(abs(e[1].v - expected.v), abs(e[1].omega - expected.omega)) for e in near]
        for e, dev in zip(near, devs, strict=True):
            if dev <= _PAIR_EXACT:
                e[2] = True
                return e[1]
        return near[min(range(len(near)), key=devs.__getitem__)][1]

    def _keys(self, rec: StateRecord) -> tuple[int, int]:
        # simulate stamps its first step at t = 0, which the contract writes as "no stamp": use the step's own.
        s = rec.state
        return seconds_to_ns(s.odom_stamp) or rec.stamp_ns, seconds_to_ns(s.reference_stamp) or rec.stamp_ns

    def _ready(self, rec: StateRecord) -> bool:
        odom_ns, ref_ns = self._keys(rec)
        lo, lr, lc = self.odom.latest_key, self.ref.latest_key, self.cmd_by_stamp.latest_key
        stamped_ok = not len(self.cmd_by_stamp) or (lc is not None and lc >= rec.stamp_ns)
        return lo is not None and lo >= odom_ns and lr is not None and lr >= ref_ns and stamped_ok

    def _drain(self, final: bool) -> None:
        def ready(rec: StateRecord, index: int) -> bool:
            # Unstamped: every command that may be this step's has been read (see _pair_unstamped).
            unstamped_ok = not self._n_unstamped or self._n_unstamped >= index + _PAIR_SPAN
            return self._ready(rec) and unstamped_ok

        while self.pending and (final or ready(*self.pending[0]) or len(self.pending) > 20_000):
            self._replay(*self.pending.popleft())

    def finish(self) -> None:
        self._drain(final=True)

    def _apply_configs(self, log_ns: int) -> None:
        while self._next_cfg < len(self._configs) and self._configs[self._next_cfg].log_ns <= log_ns:
            cfg = self._configs[self._next_cfg]
            self._next_cfg += 1
            timing = _timing_of(cfg)
            if cfg.config != self.config or timing != self.timing:
                self.config, self.timing = cfg.config, timing
                self.controller.reconfigure(cfg.config)
                self.changes += 1

    def _restart_from(self, v_hat: float, omega_hat: float) -> None:
        """A controller in the recorded config whose estimates start at the recorded ones."""
        est = dataclasses.replace(self.config.estimator, v_hat0=v_hat, omega_hat0=omega_hat)
        self.controller = TrackingController(dataclasses.replace(self.config, estimator=est))
        self._resync = False

    def _replay(self, rec: StateRecord, index: int) -> None:
        self._apply_configs(rec.log_ns)
        self.steps += 1
        if self._first_step_ns is None:
            self._first_step_ns = rec.stamp_ns
        s = rec.state
        expected = _ZERO
        tracked = False
        if s.inputs_fresh == 1.0:
            self.tracking += 1
            odom_ns, ref_ns = self._keys(rec)
            odom = self.odom.nearest(odom_ns, self._tol)
            ref = self.ref.nearest(ref_ns, self._tol)
            if odom is None or ref is None:
                if _beyond(self.odom.latest_key, odom_ns) or _beyond(self.ref.latest_key, ref_ns):
                    self.cut_off += 1  # the recording ended before this step's input arrived
                else:
                    self.missing += 1
                self._resync = True
                return
            warm_up = self.timing.latency_compensation and odom.stamp_ns < self._first_step_ns < rec.stamp_ns
            if self._resync:
                self._restart_from(s.v_hat, s.omega_hat)
            ctl = self.controller
            # The node's own step (core.loop.track) on the inputs this step used.
            tracked = track(ctl, self.timing, self.history, rec.stamp_ns, odom, ref, self._previous_odom_ns)
            dt, step = tracked.dt, tracked.step
            if math.isfinite(s.step_dt) and not warm_up:
                self.dev_dt = abs(dt - s.step_dt) if math.isnan(self.dev_dt) else max(self.dev_dt, abs(dt - s.step_dt))
            if step is None:  # singular: the node brakes here, and then reports inputs_fresh = 0
                self._deviate(self.dev_raw, (math.inf, math.inf))
            if step is not None:
                expected = step.command
                est = step.estimates
                tracked = True
                if not warm_up:
                    self._deviate(self.dev_raw, (step.law.v - s.u1_raw, step.law.omega - s.u2_raw))
            else:
                est = ctl.estimates
            if warm_up:
                self.warm_up += 1
                self._resync = True
        else:
            self.braking += 1
            est = self.controller.estimates
            warm_up = False
        self.history.add(rec.stamp_ns, expected)  # pruned by track(), to the timing model's horizon
        self._previous_odom_ns = odom.stamp_ns if tracked else None
        if warm_up:
            return
        self._deviate(self.dev_est, (est.v_hat - s.v_hat, est.omega_hat - s.omega_hat))
        if len(self.cmd_by_stamp):  # TwistStamped: the node stamps cmd_vel and controller_state alike
            cmd = self.cmd_by_stamp.nearest(rec.stamp_ns, 0)
        else:
            cmd = self._pair_unstamped(index, expected)
        if cmd is None:
            self.unpaired += 1
            return
        self._deviate(self.dev_cmd, (expected.v - cmd.v, expected.omega - cmd.omega))

    @staticmethod
    def _deviate(acc: list[float], diff: tuple[float, float]) -> None:
        for i, d in enumerate(diff):
            d = abs(d)
            acc[i] = max(acc[i], d if math.isfinite(d) else math.inf)


def _beyond(latest: int | None, key: int) -> bool:
    return latest is None or key > latest


def _timing_of(cfg: ConfigRecord) -> TimingConfig:
    return timing_from_record(cfg.extra, 1.0 / cfg.rate_hz)


def replay_bag(path: Path | str, names: TopicNames | None = None, stamp_tolerance_s: float = 5e-6) -> ReplayResult:
    """Replay every controller step of the bag at ``path``; see the module docstring."""
    require = ('odom', 'reference', 'cmd_vel', 'controller_state', 'controller_config')
    with open_run(path, names, require=require) as run:
        configs = read_configs(run)
        if not configs:
            msg = f'{path}: no controller_config message, so the recorded parameters are unknown'
            raise BagError(msg)
        rp = _Replayer(configs, round(stamp_tolerance_s * 1e9))
        for role, rec in run.records(['odom', 'reference', 'cmd_vel', 'controller_state']):
            rp.feed(role, rec)
        rp.finish()
    if rp.steps == 0:
        msg = f'{path}: no controller_state steps to replay'
        raise BagError(msg)
    return ReplayResult(
        rp.steps,
        rp.tracking,
        rp.braking,
        rp.missing,
        rp.cut_off,
        rp.warm_up,
        rp.unpaired,
        rp.changes,
        tuple(rp.dev_cmd),
        tuple(rp.dev_est),
        tuple(rp.dev_raw),
        rp.dev_dt,
        rp.config.law,
        rp.rate_hz,
        rp.timing.trigger,
        rp.timing.latency_compensation,
    )
