"""The simulated robot: a differential-drive base with the limits, lags and odometry of a real one.

One model, two faces: :class:`BatchPlant` steps N robots at once with numpy, and
:class:`UnicyclePlant` is a batch of one with the interface that the plant node and the
simulator use. Both run the same arithmetic (the scalar plant *is* a one-robot batch), except
that the scalar plant integrates each arc with :func:`~unicycle_abc_ros.core.kinematics.
integrate_unicycle` (``math``), so that with the ideal default configuration it reproduces, bit for
bit, the ideal unicycle that this module simulated before it modelled a real base.

One plant step from ``t`` to ``t + dt``, in the order a ROS 2 base runs it
(``diff_drive_controller::DiffDriveController::update``, then the motors, then the encoders):

1. **command**: the newest command whose (delayed) arrival time ``t_cmd + command_delay <= t``;
   zero when it is older than ``command_timeout`` (diff_drive_controller's ``cmd_vel_timeout``);
2. **limits**: :func:`~unicycle_abc_ros.core.kinematics.saturate`-style clip by one common factor
   (curvature kept), the base's hard limits;
3. **speed limiter**: :func:`~unicycle_abc_ros.core.limiter.limit_speed` on v and on omega
   separately, against the two previous limited commands (changes the curvature, see there);
4. **wheel targets** from the *nominal* ``geometry`` (what the base believes):
   ``w_{l,r} = (v -+ omega b / 2) / r``;
5. **motors**: a first-order lag per wheel, ``dw/dt = (w_target - w) / tau``, solved exactly for the
   target held over the step: ``w(s) = w_t + (w_0 - w_t) e^{-s/tau}``, wheel angle increment
   ``w_t s + (w_0 - w_t) tau (1 - e^{-s/tau})``. ``tau = 0``: the wheels follow at once;
6. **truth**: the body moves with the *true* wheels, ``r_true = r (1 + e_r)``, ``b_true = b (1 + e_b)``
   (``calibration_error``). With a lag the twist varies within the step, so the step is cut into
   ``motor_substeps`` equal sub-steps ``h``, each an exact arc with the sub-step's mean twist
   (exact wheel-angle increments / h). The heading is exact; the position error per sub-step is at
   most ``(|v'| |omega| + |v| |omega'|) h^3 / 12`` (the first term of the difference between the
   arc with the mean twist and the true path), with ``|v'| <= |v_t - v_0| / tau``, decaying with
   ``e^{-t/tau}`` after a change of command. Measured against an RK4 reference (h = 50 us) for 1 s
   of TurtleBot3 extremes (0.22 m/s and 2.84 rad/s, then a turn reversal; tau = 0.2 s, dt = 10 ms):
   3.2e-7 m with the default 4 sub-steps, 5.1e-6 m with 1, 2.0e-8 m with 16 (the error falls
   like h^2); the heading is exact to 1e-10 rad (``test_motor_lag_pose_matches_a_fine_reference_integration``);
7. **encoders**: each wheel's true angle, quantised down to whole ticks (``odometry.ticks_per_rev``;
   0: continuous);
8. **odometry**: the increments of the measured angles, with the *nominal* geometry, integrated
   as ``diff_drive_controller::Odometry::updateFromPosition`` does (``integrateExact``: an exact arc,
   second-order Runge-Kutta below 1e-6 rad per update), every step. It is *published* every step
   (``odometry.rate_hz = 0``) or when its period has elapsed, as diff_drive_controller's
   ``publish_rate``: the first update publishes, then each one at which
   ``previous_publish + period < now``, with ``previous_publish += period`` (times in integer
   nanoseconds, as rclcpp's). The reported twist is the encoder increments over the interval since
   the previous publication divided by its length (diff_drive_controller's rolling mean of
   per-update velocities over as many updates). Gaussian noise (``noise_*_std``, seeded) is added to
   the published pose; the reading is delivered ``odometry.latency`` [s] after its stamp.

With continuous encoders and no calibration error the encoders measure the true wheel motion
exactly, and the odometry reports the true pose and twist (dead reckoning would only add
round-off, and, with a motor lag, the arc-per-update error that the sub-steps avoid).

Noise in a batch: each robot draws from its own ``numpy.random.default_rng(noise_seed)``, three
normals per published reading, exactly as a scalar plant with that seed does; a batch robot is
therefore equal to its scalar plant even with noise on, and a test checks it. (A single batch
stream would be faster, but then equality would hold only in distribution.)
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from unicycle_abc_ros.core.kinematics import integrate_unicycle, saturate, wheel_speeds
from unicycle_abc_ros.core.limiter import limit_speed
from unicycle_abc_ros.core.types import Pose2D, Twist2D
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.sim.plant_config import (  # the configuration, re-exported
    CalibrationError,
    OdometryConfig,
    PlantConfig,
    ideal_base,
    is_exact_base,
    plant_config_from_mapping,
    stamps_fall_on_ticks,
)

__all__ = [
    'BatchPlant',
    'CalibrationError',
    'OdometryConfig',
    'OdometryReading',
    'PlantConfig',
    'UnicyclePlant',
    'is_exact_base',
    'plant_config_from_mapping',
    'stamps_fall_on_ticks',
]

_TWO_PI = 2.0 * math.pi
_NEVER_NS = -(2**62)  # [ns], seen_at_ns before a first delivery: older than any timeout
_RK2_BELOW = 1e-6  # [rad], Odometry::integrateExact switches to RK2 below this heading increment


class OdometryReading(NamedTuple):
    """One odometry message as the base reports it."""

    stamp_s: float  # [s], the instant the pose refers to (a plant step boundary)
    publish_s: float  # [s], stamp_s + latency: when it is published / delivered
    pose: Pose2D  # as reported: dead-reckoned from the encoders, with noise
    twist: Twist2D  # the base's estimate from the encoders over the odometry interval


# --- the batched model ----------------------------------------------------------------------------


def _arc(x: np.ndarray, y: np.ndarray, th: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float):
    # Exact arc for a held twist (core.kinematics.integrate_unicycle, vectorised).
    half = 0.5 * w * dt
    with np.errstate(divide='ignore', invalid='ignore'):  # sin(h)/h, 1 at 0 (np.sinc costs six calls)
        chord = v * dt * np.where(half == 0.0, 1.0, np.sin(half) / half)
    mid = th + half
    return x + chord * np.cos(mid), y + chord * np.sin(mid), _wrap(th + 2.0 * half)


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.pi - np.mod(np.pi - a, _TWO_PI)  # (-pi, pi], like core.wrap_angle


class _Limits(NamedTuple):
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
        self._max_linear = g(lambda c: c.limits.max_linear)
        self._max_angular = g(lambda c: c.limits.max_angular)
        self._max_wheel = g(lambda c: c.limits.max_wheel)
        # Without a finite limit the clip is the identity (every factor is 1).
        self._clips = bool(np.isfinite(np.concatenate([self._max_linear, self._max_angular, self._max_wheel])).any())
        self._r = g(lambda c: c.geometry.wheel_radius)
        self._b = g(lambda c: c.geometry.wheel_separation)
        self._r_left = self._r * (1.0 + g(lambda c: c.calibration_error.left_radius))
        self._r_right = self._r * (1.0 + g(lambda c: c.calibration_error.right_radius))
        self._b_true = self._b * (1.0 + g(lambda c: c.calibration_error.separation))
        self._calibrated = np.array([c.calibration_error.zero for c in configs])
        lims = lambda which: _Limits(
            *(  # noqa: E731
                g(lambda c, f=f: getattr(getattr(c, which), f)) for f in _Limits._fields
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
        self._in_flight.append([np.round(self._latency * 1e9).astype(np.int64), self._seen.copy(),
                                np.ones(n, dtype=bool)])  # fmt: skip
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
        # core.kinematics.saturate, vectorised: one factor for v and omega, so the curvature is kept.
        av, aw = np.abs(v), np.abs(w)
        half = 0.5 * self._b * w
        aq = np.maximum(np.abs(v - half), np.abs(v + half)) / self._r
        with np.errstate(divide='ignore', invalid='ignore'):
            scale = np.minimum.reduce([
                np.ones(self.n),
                np.where(av > self._max_linear, self._max_linear / av, 1.0),
                np.where(aw > self._max_angular, self._max_angular / aw, 1.0),
                np.where(aq > self._max_wheel, self._max_wheel / aq, 1.0),
            ])  # fmt: skip
        clipped = scale < 1.0
        return np.where(clipped, v * scale, v), np.where(clipped, w * scale, w)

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
        half = 0.5 * self._b * w
        return (v - half) / self._r, (v + half) / self._r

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
            self._oth = np.where(exact, self.theta, _wrap(th1))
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
                due, np.where(self._published_once & ~every, self._last_pub_ns + self._period_ns, now_ns),
                self._last_pub_ns,
            )  # fmt: skip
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


# --- the scalar model: a batch of one ------------------------------------------------------------


def _scalar_arc(x, y, th, v, w, dt):
    # The batch arc, for one robot, through core.kinematics.integrate_unicycle (math, not numpy).
    p = integrate_unicycle(Pose2D(float(x[0]), float(y[0]), float(th[0])), Twist2D(float(v[0]), float(w[0])), dt)
    return np.array([p.x]), np.array([p.y]), np.array([p.theta])


class UnicyclePlant:
    """One simulated base (see the module docstring); the plant node and the simulator step it.

    ``command(twist, t)`` receives a command at ``t`` [s]; ``step(t, dt)`` advances the truth to
    ``t + dt`` and returns the true pose; ``pose`` / ``twist`` are the ground truth;
    ``take_odometry()`` returns the readings the steps produced since the last call, oldest first.
    With the default (ideal) configuration each step produces exactly one reading, stamped and
    published at ``t + dt``, whose pose and twist are the true ones.
    """

    def __init__(self, config: PlantConfig) -> None:
        self.config = config
        self.pose = config.initial_pose
        self.twist = Twist2D(0.0, 0.0)  # true body twist over the last step
        self._readings: list[OdometryReading] = []
        # An ideal base (what every effect defaults to) runs the same steps on floats: ~30x faster,
        # for the plant node and the simulator. The batch of one is the general path.
        self._ideal = ideal_base(config)
        if self._ideal:
            self._pending: deque[tuple[float, Twist2D]] = deque()
            self._command = Twist2D(0.0, 0.0)
            self._command_time = -math.inf
            noisy = config.noise_position_std > 0.0 or config.noise_heading_std > 0.0
            self._rng = np.random.default_rng(config.noise_seed) if noisy else None
        else:
            self._batch = BatchPlant([config], _arc_fn=_scalar_arc)

    def command(self, twist: Twist2D, t: float) -> None:
        """Receive a command at time ``t`` [s]. Non-finite commands are ignored."""
        if math.isfinite(twist.v) and math.isfinite(twist.omega):
            if self._ideal:
                self._pending.append((t + self.config.command_delay, twist))
            else:
                self._batch.command(twist.v, twist.omega, t)

    def step(self, t: float, dt: float) -> Pose2D:
        """Advance from ``t`` to ``t + dt`` and return the true pose."""
        if self._ideal:
            return self._step_ideal(t, dt)
        b = self._batch
        b.step(t, dt)
        b._in_flight.clear()  # the scalar plant hands readings out by take_odometry(), never by odometry_at()
        self.pose = Pose2D(float(b.x[0]), float(b.y[0]), float(b.theta[0]))
        self.twist = Twist2D(float(b.v[0]), float(b.omega[0]))
        due, stamps, publish, pose, twist = b.last_readings
        if due[0]:
            self._readings.append(
                OdometryReading(
                    float(stamps[0]),
                    float(publish[0]),
                    Pose2D(float(pose[0, 0]), float(pose[0, 1]), float(pose[0, 2])),
                    Twist2D(float(twist[0, 0]), float(twist[0, 1])),
                )
            )
        return self.pose

    def _step_ideal(self, t: float, dt: float) -> Pose2D:
        # BatchPlant.step for an ideal base: timeout, clip, exact arc, the truth as odometry.
        cfg = self.config
        while self._pending and self._pending[0][0] <= t:
            self._command_time, self._command = self._pending.popleft()
        if t - self._command_time > cfg.command_timeout:
            applied = Twist2D(0.0, 0.0)
        else:
            applied = saturate(self._command, cfg.limits, cfg.geometry).twist
        self.twist = applied
        self.pose = pose = integrate_unicycle(self.pose, applied, dt)
        if self._rng is not None:
            n = self._rng.standard_normal(3)
            pose = Pose2D(
                pose.x + cfg.noise_position_std * n[0],
                pose.y + cfg.noise_position_std * n[1],
                pose.theta + cfg.noise_heading_std * n[2],
            )
        stamp = t + dt
        self._readings.append(OdometryReading(stamp, stamp + cfg.odometry.latency, pose, applied))
        return self.pose

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """True (left, right) wheel speeds [rad/s] at the end of the last step."""
        if self._ideal:
            return tuple(wheel_speeds(self.twist, self.config.geometry))
        return float(self._batch.wheel_left[0]), float(self._batch.wheel_right[0])

    def take_odometry(self) -> list[OdometryReading]:
        """The odometry readings produced by the steps so far and not yet taken, oldest first."""
        out, self._readings = self._readings, []
        return out
