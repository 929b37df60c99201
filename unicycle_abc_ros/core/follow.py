r"""Follow a leader: its own path, a time gap behind, from its stamped poses alone.

The follower's reference at the step instant ``t`` is the leader's pose at the *follow time*
``s(t)``, which runs ``time_gap_s`` (τ) behind ``t``:

    s(t) = t - τ    in steady following, so the reference is a pose the leader really drove, and
                    its path is one a unicycle can drive (the leader's own).

Because ``s`` lies τ in the past, the leader's samples on both sides of it are known: the pose and
the twist at ``s`` come from a least-squares cubic in time over the samples within ``window_s / 2``
of ``s``, a centred (fixed-lag) smoother. A centred fit has no lag (it is exact on any cubic
motion) and averages the sensor's noise over the window; a causal estimator of the newest pose
(``core.reference_estimation``) must trade lag for noise instead. A cubic rather than a quadratic:
the slope of a centred quadratic is biased by the third derivative (a speed change's jerk), so it
needs a short window and gets more noise; the cubic takes a window three times as long for the
same bias (on the follow scenario, 1.24 mm mean against 1.54 mm at the quadratic's best window). The twist is
``v = ẋ cos θ + ẏ sin θ`` (signed: a reversing leader has ``v < 0``) and ``ω = θ̇``.

``s`` never goes back, and advances by at most ``(1 + catch_up)`` times the step's interval:

- **stand-off**: ``s`` slows down linearly over the last ``slow_down_m`` before a pose
  ``standoff_m`` from the leader's newest position, and halts there. A leader that stops is followed to the stand-off and held there; one that turns on
  the spot is turned with, on the spot, once the follower reaches that point of its path (or,
  held at the stand-off, when it drives on); one that reverses toward the follower stops it at
  the stand-off: the follower holds, it never backs away.
- **a lost target**: the loop brakes (no pose stamped within ``target_timeout_s``, or
  ``input_timeout_s``) and ``s`` is held, as are the estimates. When poses return, ``s`` moves on from where it was, with the leader's twist, and
  gains on ``t - τ`` at ``catch_up``: the reference pose never jumps. Across the gap in the
  samples it is interpolated (a straight segment at the mean twist).
- ``s`` stays ``window_s / 2`` behind the newest sample, so the fit is always centred.
- **the start**: ``s`` starts at the leader's first sample once the leader is ``standoff_m`` from
  it; until then there is no reference, and the loop holds the robot still.

The reference twist is the leader's at ``s`` times ``ds/dt`` (0 while held). With ``twist:
message`` (the baseline told the twist), the samples' own twist is interpolated at ``s`` instead.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from unicycle_abc_ros.core.schema import check_ranges, param
from unicycle_abc_ros.core.types import Pose2D, Twist2D

__all__ = ['FollowConfig', 'FollowReference', 'LeaderFollower']


@dataclass(frozen=True)
class FollowConfig:
    """Following a leader whose pose is the reference input (its velocity is never needed)."""

    enabled: bool = param(
        False,
        doc='true: the reference input is a leader to follow (an Odometry or a PoseStamped, reference_type): the '
        "follower drives the leader's own path time_gap_s behind it, keeping standoff_m. false: the reference is "
        'tracked where it is now.',
    )
    time_gap_s: float = param(
        1.5,
        unit='s',
        range='[0.05, 60]',
        doc="Time gap τ [s]: the follower's reference is the leader's pose τ ago. Must exceed the target's "
        'latency plus window_s / 2 for a centred fit; longer: more distance kept at speed.',
    )
    standoff_m: float = param(
        0.3,
        unit='m',
        range='[0, 100]',
        doc="Smallest distance [m] from the leader's newest position to the follower's reference: a stopped or "
        'reversing leader is waited for there.',
    )
    slow_down_m: float = param(
        0.2,
        unit='m',
        range='[0.01, 100]',
        doc='Distance [m] before the stand-off over which the follow time slows down linearly to a halt: a '
        "stopping leader is approached smoothly, and its pose noise moves the follower's speed by only "
        'noise / slow_down_m.',
    )
    window_s: float = param(
        1.2,
        unit='s',
        range='[0.02, 10]',
        doc='Width [s] of the centred least-squares fit of the leader poses around the follow time: wider averages '
        'more noise, narrower follows quicker changes of the twist.',
    )
    target_timeout_s: float = param(
        0.5,
        unit='s',
        range='(0, 60]',
        doc='A target whose newest pose is stamped longer ago than this [s] is lost: the robot brakes to rest within '
        "the base's limits, the estimates and the follow time are held, and no command goes toward that pose. "
        'input_timeout_s applies too; the shorter one acts.',
    )
    catch_up: float = param(
        0.2,
        unit='1',
        range='[0, 1]',
        doc='After a hold or a lost target, the follow time runs up to (1 + catch_up) times as fast as the clock '
        'until it is time_gap_s behind again.',
    )

    def __post_init__(self) -> None:
        check_ranges(self)


class FollowReference(NamedTuple):
    """The follower's reference at one step."""

    pose: Pose2D  # the leader's pose at the follow time
    twist: Twist2D  # the leader's twist there, times the follow time's rate
    follow_time_ns: int  # s(t) [ns]
    rate: float  # ds/dt [1]


class _Sample(NamedTuple):
    t: float  # [s], relative to the follower's origin
    x: float
    y: float
    theta: float  # [rad], unwrapped along the samples
    v: float  # the message's twist (the baseline told it)
    omega: float


class LeaderFollower:
    """The leader's samples and the follow time; :meth:`reference` is the step's reference."""

    def __init__(self, config: FollowConfig, told_twist: bool = False) -> None:
        self.config = config
        self._told = told_twist
        self.reset()

    def reconfigure(self, config: FollowConfig, told_twist: bool = False) -> None:
        """New settings from the next step on; the samples and the follow time are kept."""
        self.config, self._told = config, told_twist

    def reset(self) -> None:
        self._samples: deque[_Sample] = deque()
        self._times: list[float] = []  # the samples' t, for bisection (rebuilt on pruning)
        self._origin_ns: int | None = None
        self._s: float | None = None  # the follow time [s from origin]
        self._last_step_s: float | None = None

    @property
    def follow_time_ns(self) -> int | None:
        return None if self._s is None or self._origin_ns is None else self._origin_ns + round(self._s * 1e9)

    @property
    def started(self) -> bool:
        """Whether the follow time has started (:meth:`ready` said so once)."""
        return self._s is not None

    def ready(self) -> bool:
        """Whether there is a reference: the leader is ``standoff_m`` from its first sample (or was)."""
        if self._s is not None:
            return True
        if not self._samples:
            return False
        start, newest = self._samples[0], self._samples[-1]
        if self.config.standoff_m > 0.0 and math.hypot(start.x - newest.x, start.y - newest.y) < self.config.standoff_m:
            return False  # no path yet that is standoff_m behind the leader: the loop waits
        self._s = start.t
        return True

    def observe(self, pose: Pose2D, twist: Twist2D, stamp_ns: int) -> None:
        """Add a leader sample (one not newer than the newest is ignored; the loop feeds each once)."""
        if self._origin_ns is None:
            self._origin_ns = stamp_ns
        t = (stamp_ns - self._origin_ns) * 1e-9
        if self._samples and t <= self._samples[-1].t:
            if t < self._samples[-1].t - 1.0:  # a new time line (a restarted simulation or bag)
                self.reset()
                self.observe(pose, twist, stamp_ns)
            return
        theta = pose.theta
        if self._samples:  # unwrapped, so the fit sees a continuous heading
            prev = self._samples[-1].theta
            theta = prev + math.remainder(theta - prev, math.tau)
        self._samples.append(_Sample(t, pose.x, pose.y, theta, twist.v, twist.omega))
        self._times.append(t)

    def reference(self, t_ns: int, period_s: float) -> FollowReference | None:
        """The reference at the step instant ``t_ns``; None before the leader is ``standoff_m`` from its start."""
        if not self._samples or self._origin_ns is None:
            return None
        cfg = self.config
        t = (t_ns - self._origin_ns) * 1e-9
        newest = self._samples[-1]
        half = 0.5 * cfg.window_s
        if not self.ready():
            return None
        s_prev = self._s
        assert s_prev is not None  # ready() starts it
        # The interval since the last step, capped: after a brake (no steps), s moves on from where it was.
        dt = period_s if self._last_step_s is None else min(max(t - self._last_step_s, 0.0), 2.0 * period_s)
        self._last_step_s = t
        upper = min(t - cfg.time_gap_s, newest.t - half)
        scale = 1.0
        if cfg.standoff_m > 0.0:  # slowing down linearly to a halt at the stand-off
            here = self._at(s_prev)[0]
            gap = math.hypot(here.x - newest.x, here.y - newest.y) - cfg.standoff_m
            scale = min(max(gap / cfg.slow_down_m, 0.0), 1.0)
        s_new = max(min(s_prev + (1.0 + cfg.catch_up) * scale * dt, upper), s_prev)
        pose, twist = self._at(s_new)
        rate = (s_new - s_prev) / dt if dt > 0.0 else 0.0
        self._s = s_new
        self._prune(s_new - cfg.window_s)
        return FollowReference(
            pose, Twist2D(rate * twist.v, rate * twist.omega), self._origin_ns + round(s_new * 1e9), rate
        )

    def _prune(self, before: float) -> None:
        # Keep two samples before the window, for the interpolation across a gap.
        i = bisect_left(self._times, before) - 2
        if i > 0:
            for _ in range(i):
                self._samples.popleft()
            del self._times[:i]

    def _at(self, s: float) -> tuple[Pose2D, Twist2D]:
        """The leader's pose and twist at ``s``: the centred fit, or across a gap the straight interpolation."""
        samples, times = self._samples, self._times
        half = 0.5 * self.config.window_s
        lo, hi = bisect_left(times, s - half), bisect_right(times, s + half)
        window = [samples[i] for i in range(lo, hi)]
        before = sum(w.t <= s for w in window)
        if len(window) >= 5 and 0 < before < len(window):
            pose, twist = _fit(window, s)
        else:
            pose, twist = self._interpolate(s)
        if self._told:
            twist = self._told_twist(s)
        return pose, twist

    def _interpolate(self, s: float) -> tuple[Pose2D, Twist2D]:
        samples, times = self._samples, self._times
        j = bisect_right(times, s)
        if j == 0:
            a = samples[0]
            return Pose2D(a.x, a.y, math.remainder(a.theta, math.tau)), Twist2D(0.0, 0.0)
        if j >= len(samples):
            a = samples[-1]
            return Pose2D(a.x, a.y, math.remainder(a.theta, math.tau)), Twist2D(0.0, 0.0)
        a, b = samples[j - 1], samples[j]
        h = b.t - a.t
        f = (s - a.t) / h
        theta = a.theta + f * (b.theta - a.theta)
        mid = 0.5 * (a.theta + b.theta)
        v = ((b.x - a.x) * math.cos(mid) + (b.y - a.y) * math.sin(mid)) / h
        pose = Pose2D(a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), math.remainder(theta, math.tau))
        return pose, Twist2D(v, (b.theta - a.theta) / h)

    def _told_twist(self, s: float) -> Twist2D:
        samples, times = self._samples, self._times
        j = min(max(bisect_right(times, s), 1), len(samples) - 1)
        if len(samples) == 1:
            return Twist2D(samples[0].v, samples[0].omega)
        a, b = samples[j - 1], samples[j]
        f = min(max((s - a.t) / (b.t - a.t), 0.0), 1.0)
        return Twist2D(a.v + f * (b.v - a.v), a.omega + f * (b.omega - a.omega))


def _fit(window: list[_Sample], s: float) -> tuple[Pose2D, Twist2D]:
    """Least-squares cubics in ``t - s`` of x, y, theta over ``window``: their values and slopes at ``s``."""
    data = np.array(window, dtype=np.float64)
    tau = data[:, 0] - s
    basis = np.stack((np.ones_like(tau), tau, tau * tau, tau * tau * tau), axis=1)
    coef, *_ = np.linalg.lstsq(basis, data[:, 1:4], rcond=None)
    (x, y, theta), (dx, dy, dtheta) = coef[0], coef[1]
    v = dx * math.cos(theta) + dy * math.sin(theta)
    return Pose2D(float(x), float(y), math.remainder(float(theta), math.tau)), Twist2D(float(v), float(dtheta))
