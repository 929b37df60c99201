"""The batched plant: N differential-drive bases stepped at once with numpy.

:class:`BatchPlant` is the model that :mod:`unicycle_abc_ros.sim.plant` describes, step by step;
:class:`~unicycle_abc_ros.sim.plant.UnicyclePlant` is a batch of one. The body's arithmetic is
core's, on arrays: :func:`~unicycle_abc_ros.core.kinematics.saturate` (the base's hard limits),
:func:`~unicycle_abc_ros.core.limiter.limit_speed`, :func:`~unicycle_abc_ros.core.kinematics.
wheel_speeds` (the wheel targets) and :func:`~unicycle_abc_ros.core.kinematics.integrate_unicycle`
(each arc); the motors, encoders and odometry are the base's own and live here.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from unicycle_abc_ros.core.geometry import wrap_angle
from unicycle_abc_ros.core.kinematics import integrate_unicycle, saturate, wheel_speeds
from unicycle_abc_ros.core.limiter import limit_speed
from unicycle_abc_ros.core.types import Pose2D, Twist2D
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.sim.plant_config import PlantConfig

__all__ = ['BatchPlant']

_TWO_PI = 2.0 * math.pi
_NEVER_NS = -(2**62)  # [ns], seen_at_ns before a first delivery: older than any timeout
_RK2_BELOW = 1e-6  # [rad], Odometry::integrateExact switches to RK2 below this heading increment


def _arc(x: np.ndarray, y: np.ndarray, th: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> Pose2D:
    # The exact arc of each robot for its held twist.
    return integrate_unicycle(Pose2D(x, y, th), Twist2D(v, w), dt)


class _BodyLimits(NamedTuple):
    # Per-robot arrays with the attributes of core Limits, for core.kinematics.saturate.
    max_linear: np.ndarray
    max_angular: np.ndarray
    max_wheel: np.ndarray


class _Geometry(NamedTuple):
    # Per-robot arrays with the attributes of core WheelGeometry (the nominal one).
    wheel_radius: np.ndarray
    wheel_separation: np.ndarray


class _AxisLimits(NamedTuple):
    # Per-robot arrays with the attributes of SpeedLimits, for core.limiter.limit_speed.
    max_velocity: np.ndarray
    min_velocity: np.ndarray
    max_acceleration: np.ndarray
    min_acceleration: np.ndarray
    max_jerk: np.ndarray
    min_jerk: np.ndarray


def _stack(configs: Sequence[Any], get) -> np.ndarray:
    return np.array([get(c) for c in configs], dtype=float)


class BatchPlant:
    """N differential-drive bases stepped at once; robot ``i`` equals ``UnicyclePlant(configs[i])``.

    ``configs`` is one :class:`PlantConfig` for every robot or one per robot, so each effect's
    magnitude may differ across the batch (a robustness sweep). ``motor_substeps`` must be the same
    for all. ``initial_poses`` (N, 3) overrides the configs' ``initial_pose``.

    State arrays have shape (N,). The batch shares the time: every robot is commanded and stepped at
    the same ``t``. Use :meth:`command`, :meth:`step`, then :meth:`odometry_at` for what a
    controller has received by a given time.
    """

    def __init__(
        self,
        configs: PlantConfig | Sequence[PlantConfig],
        n: int | None = None,
        initial_poses: np.ndarray | None = None,
        *,
        _arc_fn=None,
    ) -> None:
        if isinstance(configs, PlantConfig):
            configs = [configs] * (n if n is not None else (len(initial_poses) if initial_poses is not None else 1))
        configs = list(configs)
        self.n = n = len(configs)
        if n == 0:
            msg = 'a batch needs at least one robot'
            raise ConfigError(msg)
        subs = {c.motor_substeps for c in configs}
        if len(subs) != 1:
            msg = f'motor_substeps must be the same for every robot of a batch, got {sorted(subs)}'
            raise ConfigError(msg)
        self.configs = configs
        self._substeps = subs.pop()
        self._arc = _arc_fn or _arc
        g = lambda fn: _stack(configs, fn)  # noqa: E731
        self._timeout = g(lambda c: c.command_timeout)
        self._delay = g(lambda c: c.command_delay)
        self._delay_uniform = bool((self._delay == self._delay[0]).all())
        self._all_waiting, self._none_waiting = np.ones(n, dtype=bool), np.zeros(n, dtype=bool)  # read-only
        self._limits = _BodyLimits(*(g(lambda c, f=f: getattr(c.limits, f)) for f in _BodyLimits._fields))
        # Without a finite limit the clip is the identity (every factor is 1).
        self._clips = bool(np.isfinite(np.concatenate(self._limits)).any())
        self._geometry = _Geometry(*(g(lambda c, f=f: getattr(c.geometry, f)) for f in _Geometry._fields))
        self._r, self._b = self._geometry
        self._r_left = self._r * (1.0 + g(lambda c: c.calibration_error.left_radius))
        self._r_right = self._r * (1.0 + g(lambda c: c.calibration_error.right_radius))
        self._b_true = self._b * (1.0 + g(lambda c: c.calibration_error.separation))
        self._calibrated = np.array([c.calibration_error.zero for c in configs])
        lims = lambda which: _AxisLimits(
            *(  # noqa: E731
                g(lambda c, f=f: getattr(getattr(c, which), f)) for f in _AxisLimits._fields
            )
        )
        self._lin_lim, self._ang_lim = lims('linear_limiter'), lims('angular_limiter')
        self._lin_active = any(c.linear_limiter.active for c in configs)
        self._ang_active = any(c.angular_limiter.active for c in configs)
        self._tau = g(lambda c: c.motor_time_constant)
        self._lagged = self._tau > 0.0
        ticks = np.array([c.odometry.ticks_per_rev for c in configs], dtype=float)
        self._quantised = ticks > 0
        self._rad_per_tick = np.where(self._quantised, _TWO_PI / np.where(self._quantised, ticks, 1.0), 0.0)
        self._exact_odom = ~self._quantised & self._calibrated
        self._all_exact, self._any_quantised = bool(self._exact_odom.all()), bool(self._quantised.any())
        self._period_ns = np.array(
            [round(1e9 / c.odometry.rate_hz) if c.odometry.rate_hz > 0 else 0 for c in configs], dtype=np.int64
        )
        self._every_step = bool((self._period_ns == 0).all())
        self._latency = g(lambda c: c.odometry.latency)
        self._noise_pos = g(lambda c: c.noise_position_std)
        self._noise_head = g(lambda c: c.noise_heading_std)
        self._noisy = np.flatnonzero((self._noise_pos > 0) | (self._noise_head > 0))
        self._rngs = {int(i): np.random.default_rng(configs[i].noise_seed) for i in self._noisy}

        p0 = (
            np.asarray(initial_poses, dtype=float).reshape(n, 3)
            if initial_poses is not None
            else np.array([tuple(c.initial_pose) for c in configs], dtype=float)
        )
        # Ground truth.
        self.x, self.y, self.theta = p0[:, 0].copy(), p0[:, 1].copy(), p0[:, 2].copy()
        self.v = np.zeros(n)  # [m/s], true body twist over the last step
        self.omega = np.zeros(n)  # [rad/s]
        self.wheel_left = np.zeros(n)  # [rad/s], true wheel speeds at the end of the last step
        self.wheel_right = np.zeros(n)
        self._phi_l = np.zeros(n)  # [rad], true wheel angles
        self._phi_r = np.zeros(n)
        # Commands.
        self._pending: deque[list[np.ndarray]] = deque()  # [due, v, omega, waiting mask]
        self._cmd_v = np.zeros(n)
        self._cmd_w = np.zeros(n)
        self._cmd_time = np.full(n, -math.inf)
        self._prev_v = [np.zeros(n), np.zeros(n)]  # limited commands: [last, second to last]
        self._prev_w = [np.zeros(n), np.zeros(n)]
        # Odometry (the base's estimate).
        self._ox, self._oy, self._oth = self.x.copy(), self.y.copy(), self.theta.copy()
        self._enc_l = np.zeros(n)  # [rad], measured wheel angles at the last update
        self._enc_r = np.zeros(n)
        self._acc_lin = np.zeros(n)  # [m], [rad], [s] since the last publication
        self._acc_ang = np.zeros(n)
        self._acc_dt = np.zeros(n)
        self._published_once = np.zeros(n, dtype=bool)
        self._last_pub_ns = np.zeros(n, dtype=np.int64)
        self.last_readings: tuple[np.ndarray, ...] | None = None  # (mask, stamp, publish, pose(N,3), twist(N,2))
        # Delivery to a consumer (odometry_at).
        self._in_flight: deque[list[np.ndarray]] = deque()  # [publish_ns, reading (6, N), waiting mask]
        # Newest delivered reading, rows (x, y, theta, v, omega, stamp); before any: the start pose at t = 0.
        # One (6, N) array, so that a delivery is one select (see seen_pose, seen_twist, seen_stamp).
        self._seen = np.vstack([p0.T, np.zeros((3, n))])
        # [s], when odometry_at first returned the newest reading; -inf: nothing delivered yet. Before
        # its first step a base reports where it stands, at rest, stamped 0 and delivered at its latency.
        self.seen_at_ns = np.full(n, _NEVER_NS, dtype=np.int64)
        self._in_flight.append(
            [np.round(self._latency * 1e9).astype(np.int64), self._seen.copy(), np.ones(n, dtype=bool)]
        )
        self._all_due = np.ones(n, dtype=bool)  # read-only

    # --- commands ----------------------------------------------------------------------------------

    def command(self, v: Any, omega: Any, t: float) -> None:
        """Receive commands (N,) at time ``t`` [s]; a robot whose command is not finite ignores it."""
        v, w = np.asarray(v, dtype=float), np.asarray(omega, dtype=float)
        if v.shape != (self.n,) or w.shape != (self.n,):
            v, w = np.broadcast_to(v, (self.n,)), np.broadcast_to(w, (self.n,))
        ok = np.isfinite(v) & np.isfinite(w)
        if ok.all():  # every robot takes it: no selects when it arrives
            self._pending.append([t + self._delay, v.copy(), w.copy(), None])
        elif ok.any():
            self._pending.append([t + self._delay, v.copy(), w.copy(), ok])

    def _take_commands(self, t: float) -> None:
        # Per robot, commands arrive in order of due time: the newest due one wins.
        for entry in self._pending:
            due, v, w, waiting = entry
            if waiting is None and self._delay_uniform:
                if due[0] > t:
                    break  # one delay for all: a later command is due later
                self._cmd_v, self._cmd_w, self._cmd_time = v, w, due
                entry[3] = self._none_waiting
                continue
            if waiting is None:
                waiting = self._all_waiting
            take = waiting & (due <= t)
            if take.any():
                self._cmd_v = np.where(take, v, self._cmd_v)
                self._cmd_w = np.where(take, w, self._cmd_w)
                self._cmd_time = np.where(take, due, self._cmd_time)
                waiting = waiting & ~take
            entry[3] = waiting
        while self._pending and self._pending[0][3] is not None and not self._pending[0][3].any():
            self._pending.popleft()

    # --- one step ----------------------------------------------------------------------------------

    def step(self, t: float, dt: float) -> np.ndarray:
        """Advance every robot from ``t`` to ``t + dt`` [s]; returns the true poses (N, 3)."""
        self.advance(t, dt)
        return np.column_stack([self.x, self.y, self.theta])

    def advance(self, t: float, dt: float) -> None:
        """:meth:`step` without building the poses (the truth is in ``x, y, theta``)."""
        # A limit of 0, an encoder's 0/0 before it moved: the selects below take the right branch.
        with np.errstate(divide='ignore', invalid='ignore'):
            self._advance(t, dt)

    def _advance(self, t: float, dt: float) -> None:
        self._take_commands(t)
        stale = (t - self._cmd_time) > self._timeout
        v = np.where(stale, 0.0, self._cmd_v)
        w = np.where(stale, 0.0, self._cmd_w)
        if self._clips:
            v, w = self._clip(v, w)
        if self._lin_active:
            v = limit_speed(v, self._prev_v[0], self._prev_v[1], dt, self._lin_lim)
        if self._ang_active:
            w = limit_speed(w, self._prev_w[0], self._prev_w[1], dt, self._ang_lim)
        self._prev_v = [v, self._prev_v[0]]
        self._prev_w = [w, self._prev_w[0]]
        self._drive(v, w, dt)
        self._odometry(t, dt)

    def _clip(self, v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # The base's hard limits: one factor for v and omega, so the curvature is kept.
        with np.errstate(divide='ignore', invalid='ignore'):  # x / 0 only in the discarded branches
            return saturate(Twist2D(v, w), self._limits, self._geometry).twist

    def step_exact(self, v: np.ndarray, omega: np.ndarray, dt: float) -> None:
        """:meth:`command` at ``t`` then :meth:`step` from ``t``, for a batch of exact bases only.

        Every robot must satisfy :func:`is_exact_base` and ``v``, ``omega`` (N,) must be finite. The
        command then takes effect at once and never times out, and the truth is the odometry, so
        this computes only the clip and the one arc of :meth:`step`, bit for bit, and no readings:
        the caller reads the truth (``x, y, theta``). Do not mix it with :meth:`step` on one batch.
        """
        if self._clips:
            v, omega = self._clip(v, omega)
        self.wheel_left, self.wheel_right = self._targets(v, omega)
        self.x, self.y, self.theta = self._arc(self.x, self.y, self.theta, v, omega, dt)
        self.v, self.omega = v, omega

    def _targets(self, v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Wheel targets from the nominal geometry (the base's inverse kinematics).
        return wheel_speeds(Twist2D(v, w), self._geometry)

    def _drive(self, v: np.ndarray, w: np.ndarray, dt: float) -> None:
        tl, tr = self._targets(v, w)
        x0, y0, th0 = self.x, self.y, self.theta
        if self._lagged.any():
            m = self._substeps
            h = dt / m
            tau = np.where(self._lagged, self._tau, 1.0)
            decay = np.where(self._lagged, np.exp(-h / tau), 0.0)
            gain = np.where(self._lagged, tau * (1.0 - decay), 0.0)  # integral of e^{-s/tau} over h
            wl, wr = self.wheel_left, self.wheel_right
            x, y, th = x0, y0, th0
            dphil = np.zeros(self.n)
            dphir = np.zeros(self.n)
            for _ in range(m):
                inc_l = tl * h + (wl - tl) * gain  # exact wheel-angle increments over the sub-step
                inc_r = tr * h + (wr - tr) * gain
                wl = tl + (wl - tl) * decay
                wr = tr + (wr - tr) * decay
                sv, sw = self._true_twist(inc_l / h, inc_r / h)
                x, y, th = self._arc(x, y, th, sv, sw, h)
                dphil = dphil + inc_l
                dphir = dphir + inc_r
            lag_v, lag_w = self._true_twist(dphil / dt, dphir / dt)
        # Without a lag the wheels hold the targets for the whole step: one arc.
        ideal = ~self._lagged & self._calibrated
        tv, tw = self._true_twist(tl, tr)
        one_v, one_w = np.where(ideal, v, tv), np.where(ideal, w, tw)
        ax, ay, ath = self._arc(x0, y0, th0, one_v, one_w, dt)
        if self._lagged.any():
            self.x, self.y, self.theta = (np.where(self._lagged, a, b) for a, b in ((x, ax), (y, ay), (th, ath)))
            self.v, self.omega = np.where(self._lagged, lag_v, one_v), np.where(self._lagged, lag_w, one_w)
            self.wheel_left, self.wheel_right = np.where(self._lagged, wl, tl), np.where(self._lagged, wr, tr)
            self._phi_l = self._phi_l + np.where(self._lagged, dphil, tl * dt)
            self._phi_r = self._phi_r + np.where(self._lagged, dphir, tr * dt)
        else:
            self.x, self.y, self.theta = ax, ay, ath
            self.v, self.omega = one_v, one_w
            self.wheel_left, self.wheel_right = tl, tr
            self._phi_l = self._phi_l + tl * dt
            self._phi_r = self._phi_r + tr * dt

    def _true_twist(self, wl: np.ndarray, wr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Body twist of the true wheels (core.kinematics.twist_from_wheels with r_left != r_right).
        sl, sr = self._r_left * wl, self._r_right * wr
        return 0.5 * (sl + sr), (sr - sl) / self._b_true

    # --- odometry ----------------------------------------------------------------------------------

    def _odometry(self, t: float, dt: float) -> None:
        # A branch that no robot of the batch needs is skipped (where it would select nothing).
        exact = self._exact_odom
        if self._all_exact:  # the odometry is the truth: no encoders to integrate
            self._ox, self._oy, self._oth = self.x, self.y, self.theta
        else:
            # Encoders: true angles quantised down to whole ticks.
            ql, qr = self._phi_l, self._phi_r
            if self._any_quantised:
                with np.errstate(divide='ignore', invalid='ignore'):
                    ql = np.where(self._quantised, np.floor(ql / self._rad_per_tick) * self._rad_per_tick, ql)
                    qr = np.where(self._quantised, np.floor(qr / self._rad_per_tick) * self._rad_per_tick, qr)
            # Odometry::updateFromPosition with the nominal geometry.
            dl = self._r * (ql - self._enc_l)
            dr = self._r * (qr - self._enc_r)
            self._enc_l, self._enc_r = ql, qr
            lin = 0.5 * (dl + dr)
            ang = (dr - dl) / self._b
            # integrateExact's r (sin th1 - sin th0) is lin cos(mid) sin(a/2)/(a/2); RK2 drops the last factor.
            half = 0.5 * ang
            th1 = self._oth + ang
            mid = self._oth + half
            chord = np.where(np.abs(ang) < _RK2_BELOW, lin, lin * (np.sin(half) / half))
            ox = self._ox + chord * np.cos(mid)
            oy = self._oy + chord * np.sin(mid)
            self._ox = np.where(exact, self.x, ox)
            self._oy = np.where(exact, self.y, oy)
            self._oth = np.where(exact, self.theta, wrap_angle(th1))
            self._acc_lin = self._acc_lin + lin
            self._acc_ang = self._acc_ang + ang
            self._acc_dt = self._acc_dt + dt
        # Publication: diff_drive_controller's publish_rate, in integer nanoseconds.
        stamp = t + dt
        now_ns = round(stamp * 1e9)
        if self._every_step:  # _last_pub_ns is read only by the branch below
            due = self._all_due
        else:
            every = self._period_ns == 0
            due = every | ~self._published_once | (self._last_pub_ns + self._period_ns < now_ns)
            self._last_pub_ns = np.where(
                due,
                np.where(self._published_once & ~every, self._last_pub_ns + self._period_ns, now_ns),
                self._last_pub_ns,
            )
        self._published_once |= due
        if self._all_exact:
            tv, tw = self.v, self.omega
        else:
            tv = np.where(exact, self.v, self._acc_lin / self._acc_dt)
            tw = np.where(exact, self.omega, self._acc_ang / self._acc_dt)
        reading = np.array([self._ox, self._oy, self._oth, tv, tw, np.full(self.n, stamp)])  # (6, N), a copy
        for i in self._noisy:
            if due[i]:
                nrm = self._rngs[int(i)].standard_normal(3)
                reading[:3, i] += (
                    self._noise_pos[i] * nrm[0],
                    self._noise_pos[i] * nrm[1],
                    self._noise_head[i] * nrm[2],
                )
        if not self._all_exact:
            if self._every_step:
                for acc in (self._acc_lin, self._acc_ang, self._acc_dt):
                    acc.fill(0.0)
            else:
                for acc in (self._acc_lin, self._acc_ang, self._acc_dt):
                    acc[due] = 0.0
        publish = stamp + self._latency
        self.last_readings = (due, reading[5], publish, reading[:3].T, reading[3:5].T)
        if self._every_step or due.any():
            publish_ns = np.round(publish * 1e9).astype(np.int64)
            self._in_flight.append([publish_ns, reading, due if self._every_step else due.copy()])

    def odometry_at(self, t: float) -> np.ndarray:
        """The newest reading each robot has delivered by time ``t`` [s] (its ``publish_s <= t``).

        Returns the poses (N, 3); :attr:`seen_twist`, :attr:`seen_stamp` and :attr:`seen_at` (when it
        was delivered to this consumer) hold the rest. The first reading is the start pose at rest,
        stamped 0 and delivered at ``odometry.latency``; before it :attr:`seen_at` is ``-inf`` (a
        controller has nothing yet) and the pose is the start pose. Times compare in integer nanoseconds.
        """
        t_ns = round(t * 1e9)
        for entry in self._in_flight:
            publish_ns, reading, waiting = entry
            take = waiting & (publish_ns <= t_ns)
            if take.any():
                self._seen = np.where(take, reading, self._seen)
                self.seen_at_ns = np.where(take, t_ns, self.seen_at_ns)
                entry[2] = waiting & ~take
        while self._in_flight and not self._in_flight[0][2].any():
            self._in_flight.popleft()
        return self.seen_pose

    @property
    def seen_pose(self) -> np.ndarray:
        """(N, 3) [m, m, rad], the pose of the newest reading delivered to :meth:`odometry_at`."""
        return self._seen[:3].T

    @property
    def seen_twist(self) -> np.ndarray:
        """(N, 2) [m/s, rad/s], its twist."""
        return self._seen[3:5].T

    @property
    def seen_at(self) -> np.ndarray:
        """(N,) [s], when :meth:`odometry_at` first returned it; ``-inf`` before any delivery."""
        return np.where(self.seen_at_ns == _NEVER_NS, -math.inf, self.seen_at_ns * 1e-9)

    @property
    def seen_stamp(self) -> np.ndarray:
        """(N,) [s], its stamp."""
        return self._seen[5]
