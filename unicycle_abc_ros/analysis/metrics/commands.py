"""Commands, wheels and saturation: control effort, peaks, and the share of saturated and braking steps.

Effort is ``int u1^2 dt`` [m^2/s] and ``int u2^2 dt`` [rad^2/s] with each command held until the
next one (zero-order hold, as the robot applies it), on the loop clock. A TwistStamped is timed
by its stamp; a plain Twist has only its receive time, in the recorder's clock, so its loop time
is interpolated through the odom (receive time -> stamp) relation (:meth:`CommandStats.time_pending`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from unicycle_abc_ros.analysis.metrics.stats import PENDING_CAP, Decimator, LoopClock
from unicycle_abc_ros.bags import CommandRecord, OdomRecord, WheelRecord
from unicycle_abc_ros.core.loop import ControllerState
from unicycle_abc_ros.core.types import Twist2D

__all__ = ['CommandStats', 'Effort', 'StepStats', 'WheelStats', 'Wheels']


@dataclass(frozen=True)
class Effort:
    """Control effort and peak commands (all None without cmd_vel)."""

    u1_sq_integral: float | None  # [m^2/s], int u1^2 dt
    u2_sq_integral: float | None  # [rad^2/s], int u2^2 dt
    u1_peak: float | None  # [m/s], max |u1|
    u2_peak: float | None  # [rad/s], max |u2|


@dataclass(frozen=True)
class Wheels:
    """Wheel-speed peaks (None without wheel_speeds), and how often the controller saturated or braked."""

    left_peak: float | None  # [rad/s], max |left wheel speed|
    right_peak: float | None  # [rad/s]
    saturated_fraction: float | None  # [1], share of fresh-input steps with saturation_scale < 1
    braking_fraction: float | None  # [1], share of all steps with stale inputs


class CommandStats:
    """Effort, peaks and the plotted commands (t [s], u1 [m/s], u2 [rad/s] on the loop clock)."""

    def __init__(self, clock: LoopClock, expected: int, max_points: int) -> None:
        self._t = clock
        self.n = 0
        self._prev: tuple[float, Twist2D] | None = None  # (loop time [s], command)
        self._pending: deque[CommandRecord] = deque()  # Twists waiting for the next odom, to be timed
        self._odom_clock: tuple[int, int] | None = None  # (log_ns, stamp_ns) of the latest odom
        self._effort = [0.0, 0.0]
        self._peak = [0.0, 0.0]
        self._series = Decimator(3, expected, max_points)

    def add(self, rec: CommandRecord) -> None:
        self.n += 1
        if rec.stamp_ns is not None:
            self._command_at(rec.stamp_ns, rec.command)
        else:
            self._pending.append(rec)
            if len(self._pending) > PENDING_CAP:
                self.time_pending(None)

    def time_pending(self, odom: OdomRecord | None) -> None:
        """Put unstamped commands on the loop clock, by interpolating the odom (log -> stamp) relation.

        A Twist has only its receive time, in the recorder's clock, which need not be the loop's
        (a wall-clock recorder of a simulated-time loop). Odometry is received all along with its
        stamp, so the loop time of a command is interpolated between the odom received just before
        and just after it (extrapolated at the ends with the nearest one's offset). ``odom`` is the
        odom just received, or None at the end of the run.
        """
        prev = self._odom_clock
        nxt = (odom.log_ns, odom.stamp_ns) if odom is not None else None
        while self._pending:
            rec = self._pending[0]
            if nxt is not None and rec.log_ns > nxt[0]:
                break
            self._pending.popleft()
            if prev is not None and nxt is not None and nxt[0] > prev[0]:
                a = (rec.log_ns - prev[0]) / (nxt[0] - prev[0])
                stamp = round(prev[1] + a * (nxt[1] - prev[1]))
            else:
                ref = nxt or prev
                stamp = rec.log_ns if ref is None else ref[1] + (rec.log_ns - ref[0])
            self._command_at(stamp, rec.command)
        if nxt is not None:
            self._odom_clock = nxt

    def _command_at(self, stamp_ns: int, u: Twist2D) -> None:
        t = self._t(stamp_ns)
        if self._prev is not None:
            t_prev, u_prev = self._prev
            dt = t - t_prev
            if dt > 0:
                self._effort[0] += u_prev.v * u_prev.v * dt
                self._effort[1] += u_prev.omega * u_prev.omega * dt
        self._prev = (t, u)
        self._peak[0] = max(self._peak[0], abs(u.v))
        self._peak[1] = max(self._peak[1], abs(u.omega))
        self._series.add((t, u.v, u.omega))

    def result(self) -> Effort:
        if not self.n:
            return Effort(None, None, None, None)
        return Effort(self._effort[0], self._effort[1], self._peak[0], self._peak[1])

    def series(self) -> np.ndarray:
        return self._series.array()


class StepStats:
    """The controller's steps from controller_state: with fresh inputs, saturated among those, stale."""

    def __init__(self) -> None:
        self.fresh = 0
        self.stale = 0
        self.saturated = 0

    def add(self, s: ControllerState) -> None:
        if s.inputs_fresh == 1.0:
            self.fresh += 1
            if s.saturation_scale < 1.0 - 1e-12:
                self.saturated += 1
        else:
            self.stale += 1


class WheelStats:
    """Wheel-speed peaks and the plotted wheel speeds (t [s], left [rad/s], right [rad/s])."""

    def __init__(self, clock: LoopClock, expected: int, max_points: int) -> None:
        self._t = clock
        self.n = 0
        self._peak = [0.0, 0.0]
        self._series = Decimator(3, expected, max_points)

    def add(self, rec: WheelRecord) -> None:
        self.n += 1
        w = rec.wheels
        self._peak[0] = max(self._peak[0], abs(w.left))
        self._peak[1] = max(self._peak[1], abs(w.right))
        self._series.add((self._t(rec.stamp_ns), w.left, w.right))

    def result(self, steps: StepStats) -> Wheels:
        total = steps.fresh + steps.stale
        return Wheels(
            self._peak[0] if self.n else None,
            self._peak[1] if self.n else None,
            steps.saturated / steps.fresh if steps.fresh else None,
            steps.stale / total if total else None,
        )

    def series(self) -> np.ndarray:
        return self._series.array()
