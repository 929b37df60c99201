r"""The reference's motion from its stamped poses alone: twist, a filtered pose, their uncertainty.

A velocity-free law is told where the reference was, and when; never how fast it moves (the
message's own twist is read only by a law configured to read it). Two estimators, behind one
interface (:class:`ReferenceEstimator`):

- :class:`ArcAccelerationFilter` (``method: kalman_accel``, the default): the filter below with
  the twist's rates ``(a, alpha)`` as states, so a steady speed-up or turn-in carries no lag.
- :class:`ArcKalmanFilter` (``method: kalman``): an extended Kalman filter on the
  unicycle itself, state ``(x, y, theta, v, omega)``, predicted along exact arcs (Eq. 2 over the
  interval between stamps) with ``v`` and ``omega`` random walks. An arc is a fixed point of its
  model, so a constant twist (circle, line, rest) is estimated without bias, and its gain adapts
  to any interval: a late, dropped or irregular sample is an interval like any other.
- :class:`WindowFit` (``method: window``): a least-squares quadratic in time of ``x, y, theta``
  over the samples of the last ``window_s``, differentiated at the newest stamp.

``python -m unicycle_abc_ros.sim.study --estimators`` compares them by lag against noise
(README, "Tracking without the reference's velocity"). Both reject a stamp that is not newer than
the last; one from further back than ``restart_after_s`` is a new time line (a restarted
simulation or bag) and restarts the estimator.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from unicycle_abc_ros.core.geometry import wrap_angle
from unicycle_abc_ros.core.kinematics import integrate_unicycle
from unicycle_abc_ros.core.schema import check_ranges, param
from unicycle_abc_ros.core.types import Pose2D, Twist2D
from unicycle_abc_ros.errors import ConfigError

__all__ = [
    'ESTIMATOR_METHODS',
    'ArcAccelerationFilter',
    'ArcKalmanFilter',
    'ReferenceEstimate',
    'ReferenceEstimator',
    'ReferenceEstimatorConfig',
    'WindowFit',
    'make_estimator',
]

#: :attr:`ReferenceEstimatorConfig.method`'s choices.
ESTIMATOR_METHODS = ('kalman', 'kalman_accel', 'window')


@dataclass(frozen=True)
class ReferenceEstimatorConfig:
    """How the reference's twist is estimated from its poses (laws that are not told it)."""

    method: str = param(
        'kalman_accel',
        choices=ESTIMATOR_METHODS,
        doc="kalman_accel: an extended Kalman filter on the unicycle with the twist's rates as states (a steady "
        'speed-up or turn-in is followed without lag; default). kalman: the same with a constant twist (unbiased '
        'on circles and lines, lags a ramp). window: a least-squares quadratic over the last window_s, for '
        'comparison.',
    )
    position_noise: float = param(
        0.001,
        unit='m',
        range='[1e-5, 10]',
        doc="1-sigma noise of the reference's position [m]: a published trajectory about 1 mm, a tracked leader its "
        "sensor's figure. Too low: the noise reaches the command; too high: the twist lags.",
    )
    heading_noise: float = param(
        0.001,
        unit='rad',
        range='[1e-5, 10]',
        doc="1-sigma noise of the reference's heading [rad]. Too low: noise in omega; too high: omega lags.",
    )
    speed_change: float = param(
        3.0,
        unit='m/s^2',
        range='[1e-6, 1e3]',
        doc="How fast the reference's speed changes, the filter's process noise: the density of white jerk "
        '[m/s^3 per sqrt(Hz)] (kalman_accel) or of white acceleration [m/s^2 per sqrt(Hz)] (kalman). Too low: lag '
        'after a speed change; too high: a noisy speed.',
    )
    turn_change: float = param(
        3.0,
        unit='rad/s^2',
        range='[1e-6, 1e3]',
        doc="How fast the reference's turn rate changes, the filter's process noise: white angular jerk "
        '(kalman_accel) or angular acceleration (kalman), per sqrt(Hz). Too low: lag entering a turn; too high: a '
        'noisy turn rate.',
    )
    window_s: float = param(
        0.3,
        unit='s',
        range='[0.01, 10]',
        doc='Length of the least-squares window [s] (window). Longer: less noise, more lag.',
    )
    restart_after_s: float = param(
        1.0,
        unit='s',
        range='(0, 1e3]',
        doc='A sample stamped this much [s] before the last one starts a new time line: the estimator restarts.',
    )

    def __post_init__(self) -> None:
        check_ranges(self)
        if self.method not in ESTIMATOR_METHODS:
            msg = f'method must be one of {", ".join(ESTIMATOR_METHODS)}; got {self.method!r}'
            raise ConfigError(msg)


class ReferenceEstimate(NamedTuple):
    """The estimator's belief about the reference at ``stamp_ns``."""

    pose: Pose2D  # filtered pose at stamp_ns
    twist: Twist2D  # (v_r, omega_r), estimated
    stamp_ns: int  # [ns], of the newest sample used
    twist_std: Twist2D  # 1-sigma of twist [m/s, rad/s]
    rates: Twist2D = Twist2D(0.0, 0.0)  # [m/s^2, rad/s^2], the twist's rates (kalman_accel; else 0)

    def twist_at(self, t_ns: int) -> Twist2D:
        """The twist at ``t_ns``, carried from the stamp by its rates."""
        if t_ns == self.stamp_ns or self.rates == (0.0, 0.0):
            return self.twist
        dt = (t_ns - self.stamp_ns) * 1e-9
        return Twist2D(self.twist.v + self.rates.v * dt, self.twist.omega + self.rates.omega * dt)

    def carry_twist(self, t_ns: int) -> Twist2D:
        """The twist whose arc carries the pose from the stamp to ``t_ns``: the interval's mid twist."""
        return self.twist_at((t_ns + self.stamp_ns) // 2)

    def predict(self, t_ns: int) -> Pose2D:
        """The pose at ``t_ns`` (the model's own prediction, as the timing model carries it)."""
        if t_ns == self.stamp_ns:
            return self.pose
        return integrate_unicycle(self.pose, self.carry_twist(t_ns), (t_ns - self.stamp_ns) * 1e-9)


class ReferenceEstimator(Protocol):
    def update(self, pose: Pose2D, stamp_ns: int) -> bool:
        """Take one sample; False (and no change) for a stamp not newer than the last."""

    def estimate(self) -> ReferenceEstimate | None:
        """The current belief; None before the first sample."""

    def reset(self) -> None: ...


def make_estimator(config: ReferenceEstimatorConfig) -> ArcKalmanFilter | ArcAccelerationFilter | WindowFit:
    if config.method == 'kalman':
        return ArcKalmanFilter(config)
    return ArcAccelerationFilter(config) if config.method == 'kalman_accel' else WindowFit(config)


def _arc_terms(a: float) -> tuple[float, float, float, float]:
    """``S = sin(a)/a``, ``C = (1 - cos a)/a`` and their derivatives, with series near ``a = 0``."""
    if abs(a) < 1e-4:
        a2 = a * a
        return 1.0 - a2 / 6.0, a / 2.0 - a * a2 / 24.0, -a / 3.0, 0.5 - a2 / 8.0
    s, c = math.sin(a), math.cos(a)
    return s / a, (1.0 - c) / a, (a * c - s) / (a * a), (a * s - 1.0 + c) / (a * a)


class _PoseFilter:
    """An extended Kalman filter whose first three states are the measured pose ``(x, y, theta)``, the
    next two ``(v, omega)``: the update, the stamps and the estimate, shared by both arc filters.

    A subclass sets ``N`` (the state's size) and defines ``_propagate(dt)`` on ``_x`` and ``_p``.
    The measurement is the pose, heading innovations wrapped; the update uses the Joseph form,
    which stays symmetric and positive at any gain.
    """

    N = 5

    def __init__(self, config: ReferenceEstimatorConfig) -> None:
        self.config = config
        self._r = np.diag([config.position_noise**2, config.position_noise**2, config.heading_noise**2])
        self._qv, self._qw = config.speed_change**2, config.turn_change**2
        self._restart_ns = round(config.restart_after_s * 1e9)
        self.reset()

    def reset(self) -> None:
        self._x: np.ndarray | None = None
        self._p = np.zeros((self.N, self.N))
        self._t_ns = 0

    def _propagate(self, dt: float) -> None:
        raise NotImplementedError

    def update(self, pose: Pose2D, stamp_ns: int) -> bool:
        if self._x is not None and stamp_ns <= self._t_ns:
            if self._t_ns - stamp_ns <= self._restart_ns:
                return False
            self.reset()  # a new time line
        z = np.array([pose.x, pose.y, pose.theta], dtype=float)
        if not np.all(np.isfinite(z)):
            return False
        if self._x is None:
            self._x = np.concatenate([z, np.zeros(self.N - 3)])
            # Nothing known of the motion yet: the first interval sets it.
            self._p = np.diag([*np.diag(self._r), *([10.0**2] * (self.N - 3))])
            self._t_ns = stamp_ns
            return True
        self._propagate((stamp_ns - self._t_ns) * 1e-9)
        innov = z - self._x[:3]
        innov[2] = wrap_angle(innov[2])
        p = self._p
        k = np.linalg.solve(p[:3, :3] + self._r, p[:3, :]).T  # P H^T S^-1, S symmetric
        self._x = self._x + k @ innov
        self._x[2] = wrap_angle(self._x[2])
        i_kh = np.eye(self.N)
        i_kh[:, :3] -= k
        self._p = i_kh @ p @ i_kh.T + k @ self._r @ k.T
        self._t_ns = stamp_ns
        return True

    def estimate(self) -> ReferenceEstimate | None:
        if self._x is None:
            return None
        x, y, th, v, w = (float(c) for c in self._x[:5])
        std = Twist2D(math.sqrt(max(self._p[3, 3], 0.0)), math.sqrt(max(self._p[4, 4], 0.0)))
        rates = Twist2D(float(self._x[5]), float(self._x[6])) if self.N == 7 else Twist2D(0.0, 0.0)
        return ReferenceEstimate(Pose2D(x, y, th), Twist2D(v, w), self._t_ns, std, rates)


class ArcKalmanFilter(_PoseFilter):
    r"""Extended Kalman filter on ``(x, y, theta, v, omega)``, the reference as a unicycle (Eq. 2).

    Prediction over ``dt`` is the exact arc: in the frame of ``theta`` the chord is
    ``v dt (S(a), C(a))`` with ``a = omega dt``, ``S = sin a / a``, ``C = (1 - cos a)/a``. The
    process noise is white acceleration of ``v`` and ``omega`` (densities ``speed_change^2``,
    ``turn_change^2``), entering the position through half an interval's drive (the CTRV model of
    Schubert, Richter & Wanielik, 2008).
    """

    N = 5

    def _propagate(self, dt: float) -> None:
        assert self._x is not None
        x, y, th, v, w = self._x
        a = w * dt
        s_a, c_a, ds_a, dc_a = _arc_terms(a)
        ct, st = math.cos(th), math.sin(th)
        lx, ly = v * dt * s_a, v * dt * c_a  # chord in the frame of theta
        dx, dy = ct * lx - st * ly, st * lx + ct * ly
        f = np.eye(5)
        f[0, 2], f[1, 2] = -dy, dx
        f[0, 3], f[1, 3] = dt * (ct * s_a - st * c_a), dt * (st * s_a + ct * c_a)
        wx, wy = v * dt * dt * ds_a, v * dt * dt * dc_a
        f[0, 4], f[1, 4] = ct * wx - st * wy, st * wx + ct * wy
        f[2, 4] = dt
        self._x = np.array([x + dx, y + dy, wrap_angle(th + a), v, w])
        h = 0.5 * dt * dt
        g = np.array([[h * ct, 0.0], [h * st, 0.0], [0.0, h], [dt, 0.0], [0.0, dt]])
        q = g @ np.diag([self._qv / dt, self._qw / dt]) @ g.T
        self._p = f @ self._p @ f.T + q


class ArcAccelerationFilter(_PoseFilter):
    r"""Extended Kalman filter on ``(x, y, theta, v, omega, a, alpha)``: the arc filter with the twist's
    rates as states (white jerk of densities ``speed_change^2``, ``turn_change^2`` per second).

    A reference that speeds up or enters a turn at a steady rate is then a fixed point of the model,
    so such a ramp is followed without the constant-twist model's lag, at the price of more noise
    in the twist. Prediction over ``dt`` drives the arc at the interval's mid twist; the Jacobian is
    taken by central differences of that map.
    """

    N = 7

    @staticmethod
    def _f(s: np.ndarray, dt: float) -> np.ndarray:
        x, y, th, v, w, a, al = s
        p = integrate_unicycle(Pose2D(x, y, th), Twist2D(v + 0.5 * a * dt, w + 0.5 * al * dt), dt)
        return np.array([p.x, p.y, th + (w + 0.5 * al * dt) * dt, v + a * dt, w + al * dt, a, al])

    def _propagate(self, dt: float) -> None:
        x0 = self._x
        assert x0 is not None
        f = np.empty((7, 7))
        for j in range(7):
            h = 1e-6 * max(1.0, abs(x0[j]))
            e = np.zeros(7)
            e[j] = h
            f[:, j] = (self._f(x0 + e, dt) - self._f(x0 - e, dt)) / (2.0 * h)
        new = self._f(x0, dt)
        new[2] = wrap_angle(new[2])
        self._x = new
        # White jerk: the [s, v, a] and [theta, omega, alpha] chains, s along the heading.
        d2, d3, d4, d5 = dt * dt, dt**3, dt**4, dt**5
        chain = np.array([[d5 / 20, d4 / 8, d3 / 6], [d4 / 8, d3 / 3, d2 / 2], [d3 / 6, d2 / 2, dt]])
        ct, st = math.cos(x0[2]), math.sin(x0[2])
        g = np.zeros((7, 6))  # (s, v, a, theta, omega, alpha) -> state
        g[0, 0], g[1, 0] = ct, st
        g[3, 1], g[5, 2] = 1.0, 1.0
        g[2, 3], g[4, 4], g[6, 5] = 1.0, 1.0, 1.0
        q6 = np.zeros((6, 6))
        q6[:3, :3] = self._qv * chain
        q6[3:, 3:] = self._qw * chain
        self._p = f @ self._p @ f.T + g @ q6 @ g.T


class WindowFit:
    """Least-squares quadratic in time of ``x, y`` and the unwrapped ``theta`` over the last ``window_s``.

    The twist is the fit's slope at the newest stamp, ``v = x' cos(theta) + y' sin(theta)`` and
    ``omega = theta'``; the pose is the fit's value there. Its uncertainty is the fit's, at the
    configured noise. With fewer than three samples it falls back to a line, then to the pose at rest.
    """

    def __init__(self, config: ReferenceEstimatorConfig) -> None:
        self.config = config
        self._window_ns = round(config.window_s * 1e9)
        self._restart_ns = round(config.restart_after_s * 1e9)
        self.reset()

    def reset(self) -> None:
        self._samples: deque[tuple[int, float, float, float]] = deque()  # (stamp, x, y, unwrapped theta)
        self._cache: ReferenceEstimate | None = None

    def update(self, pose: Pose2D, stamp_ns: int) -> bool:
        samples = self._samples
        if samples and stamp_ns <= samples[-1][0]:
            if samples[-1][0] - stamp_ns <= self._restart_ns:
                return False
            self.reset()
            samples = self._samples
        if not all(map(math.isfinite, pose)):
            return False
        th = pose.theta if not samples else samples[-1][3] + wrap_angle(pose.theta - samples[-1][3])
        samples.append((stamp_ns, pose.x, pose.y, th))
        while len(samples) > 3 and stamp_ns - samples[0][0] > self._window_ns:
            samples.popleft()
        self._cache = None
        return True

    def estimate(self) -> ReferenceEstimate | None:
        if not self._samples:
            return None
        if self._cache is not None:
            return self._cache
        data = np.array(self._samples, dtype=float)
        t_last = int(data[-1, 0])
        tau = (data[:, 0] - t_last) * 1e-9
        n = len(tau)
        cfg = self.config
        if n == 1:
            x, y, th = data[0, 1:]
            est = ReferenceEstimate(
                Pose2D(x, y, wrap_angle(th)), Twist2D(0.0, 0.0), t_last, Twist2D(math.inf, math.inf)
            )
        else:
            order = 2 if n >= 3 else 1
            a = np.vander(tau, order + 1, increasing=True)  # columns 1, tau, tau^2
            coef, *_ = np.linalg.lstsq(a, data[:, 1:], rcond=None)
            cov = np.linalg.pinv(a.T @ a)[1, 1]  # variance of the slope per unit noise variance
            (x, y, th), (dx, dy, dth) = coef[0], coef[1]
            v = float(dx * math.cos(th) + dy * math.sin(th))
            std = Twist2D(cfg.position_noise * math.sqrt(cov), cfg.heading_noise * math.sqrt(cov))
            est = ReferenceEstimate(
                Pose2D(float(x), float(y), wrap_angle(float(th))), Twist2D(v, float(dth)), t_last, std
            )
        self._cache = est
        return est
