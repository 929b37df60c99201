"""Batched closed loops: N robots at once, vectorised with numpy, for gain sweeps and Monte Carlo.

Each robot has its own gains, initial error and reference (v_r, omega_r); all share the law,
rate, duration, limits and geometry. The law's arithmetic is
:func:`~unicycle_abc_ros.core.laws.adaptive_terms`, the same function the scalar law runs;
a test checks that one robot of a batch reproduces the scalar simulator.

Only per-robot figures are kept (no trajectories), so memory is O(N) whatever the duration.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from unicycle_abc_ros.core.laws import adaptive_terms
from unicycle_abc_ros.core.types import EstimatorConfig, KanayamaGains, Limits, WheelGeometry
from unicycle_abc_ros.errors import ConfigError

__all__ = ['BATCH_COLUMNS', 'BatchResult', 'BatchSpec', 'simulate_batch']

_PI = np.pi
_TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class BatchSpec:
    """N closed loops. Array fields have shape (N,) (or (N, 3) for ``initial_error``)."""

    k1: np.ndarray
    k2: np.ndarray
    initial_error: np.ndarray  # (N, 3): x_e [m], y_e [m], theta_e [rad] at t = 0
    v_r: np.ndarray  # [m/s]
    omega_r: np.ndarray  # [rad/s]
    law: str = 'adaptive'  # adaptive | adaptive_unguarded | paper_printed | kanayama
    singularity_threshold: float = 0.1  # [rad/s]
    rate_hz: float = 100.0
    duration_s: float = 30.0
    settle_from_s: float = 8.0  # [s], start of the window for the max-error figures
    settle_band: float = 0.02  # [m and rad], "converged" means max error after settle_from within it
    gamma_omega: float = 1.0  # adaptation gains, as core.Gains
    gamma_v: float = 1.0
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    kanayama: KanayamaGains = field(default_factory=KanayamaGains)
    limits: Limits = field(default_factory=Limits)
    geometry: WheelGeometry = field(default_factory=WheelGeometry)

    def __post_init__(self) -> None:
        n = len(self.k1)
        shapes = {'k2': self.k2.shape, 'v_r': self.v_r.shape, 'omega_r': self.omega_r.shape}
        if any(s != (n,) for s in shapes.values()) or self.initial_error.shape != (n, 3):
            msg = f'batch arrays must all have N = {n} rows, got {shapes} and initial_error {self.initial_error.shape}'
            raise ConfigError(msg)
        if self.law not in ('adaptive', 'adaptive_unguarded', 'paper_printed', 'kanayama'):
            msg = f'unknown law {self.law!r}'
            raise ConfigError(msg)
        if not (np.all(self.k1 > 0) and np.all(self.k2 > 0) and self.gamma_omega > 0 and self.gamma_v > 0):
            msg = 'k1, k2 and the adaptation gains must be > 0 for every robot'
            raise ConfigError(msg)

    @property
    def n(self) -> int:
        return len(self.k1)


#: Columns of :meth:`BatchResult.table`, one row per robot (the CSV written by ``simulate --batch``).
BATCH_COLUMNS = (
    'k1', 'k2', 'x_e0', 'y_e0', 'theta_e0', 'v_r', 'omega_r',
    'x_e', 'y_e', 'theta_e', 'v_hat', 'omega_hat',
    'max_pos_error_after', 'max_heading_error_after', 'peak_abs_v', 'peak_abs_omega',
    'converged', 'finite',
)  # fmt: skip


@dataclass(frozen=True)
class BatchResult:
    spec: BatchSpec
    final_error: np.ndarray  # (N, 3)
    final_estimates: np.ndarray  # (N, 2): v_hat, omega_hat
    max_pos_error_after: np.ndarray  # [m], max(|x_e|, |y_e|) from settle_from_s
    max_heading_error_after: np.ndarray  # [rad]
    peak_abs_v: np.ndarray  # [m/s], of the command sent
    peak_abs_omega: np.ndarray  # [rad/s]
    finite: np.ndarray  # bool: no NaN/inf appeared
    steps: int

    @property
    def converged(self) -> np.ndarray:
        band = self.spec.settle_band
        return self.finite & (self.max_pos_error_after < band) & (self.max_heading_error_after < band)

    def table(self) -> np.ndarray:
        s = self.spec
        return np.column_stack([
            s.k1, s.k2, s.initial_error, s.v_r, s.omega_r, self.final_error, self.final_estimates,
            self.max_pos_error_after, self.max_heading_error_after, self.peak_abs_v, self.peak_abs_omega,
            self.converged, self.finite,
        ])  # fmt: skip


def _psi(w: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    # Vector form of core.laws.safe_inverse (same cubic inside |w| < eps).
    with np.errstate(divide='ignore', invalid='ignore'):
        inv = 1.0 / w
    if eps == 0.0:
        return inv, -inv * inv
    inside = np.abs(w) < eps
    e2 = 1.0 / (eps * eps)
    w2e2 = w * w * e2
    return np.where(inside, w * e2 * (2.0 - w2e2), inv), np.where(inside, e2 * (2.0 - 3.0 * w2e2), -inv * inv)


def _sinc(a: np.ndarray) -> np.ndarray:
    return np.sinc(a / _PI)  # numpy's sinc is sin(pi x)/(pi x)


def _wrap(a: np.ndarray) -> np.ndarray:
    return _PI - np.mod(_PI - a, _TWO_PI)  # (-pi, pi], like core.wrap_angle


def simulate_batch(spec: BatchSpec) -> BatchResult:
    """Run every robot of ``spec`` in lockstep: the controller at ``rate_hz`` with ZOH, exact arcs."""
    n = spec.n
    dt = 1.0 / spec.rate_hz
    steps = int(round(spec.duration_s * spec.rate_hz)) + 1
    k1, k2 = spec.k1.astype(float), spec.k2.astype(float)
    lim, geo = spec.limits, spec.geometry
    eps = 0.0 if spec.law == 'adaptive_unguarded' else spec.singularity_threshold
    printed = spec.law == 'paper_printed'
    est = spec.estimator

    # Reference starts at the origin heading +x; the robot's pose follows from the error (Eq. 3).
    xr = np.zeros(n)
    yr = np.zeros(n)
    thr = np.zeros(n)
    ex, ey, eth = spec.initial_error.T.astype(float)
    th = _wrap(thr - eth)
    c, s = np.cos(th), np.sin(th)
    x = xr - (c * ex - s * ey)
    y = yr - (s * ex + c * ey)
    v_hat = np.full(n, est.v_hat0)
    omega_hat = np.full(n, est.omega_hat0)

    max_pos = np.zeros(n)
    max_head = np.zeros(n)
    peak_v = np.zeros(n)
    peak_w = np.zeros(n)
    finite = np.ones(n, dtype=bool)
    half_b = 0.5 * geo.wheel_separation
    settle_k = int(np.ceil(spec.settle_from_s * spec.rate_hz - 1e-9))
    err = (ex, ey, eth)

    with np.errstate(all='ignore'):
        for k in range(steps):
            # Reference at t = k dt, exactly (constant v_r, omega_r from the origin).
            t = k * dt
            half = 0.5 * spec.omega_r * t
            chord = spec.v_r * t * _sinc(half)
            xr, yr, thr = chord * np.cos(half), chord * np.sin(half), _wrap(2.0 * half)
            dx, dy = xr - x, yr - y
            c, s = np.cos(th), np.sin(th)
            ex, ey, eth = c * dx + s * dy, -s * dx + c * dy, _wrap(thr - th)
            err = (ex, ey, eth)
            se, ce = np.sin(eth), np.cos(eth)
            if spec.law == 'kanayama':
                kg = spec.kanayama
                u1 = spec.v_r * ce + kg.kx * ex
                u2 = spec.omega_r + spec.v_r * (kg.ky * ey + kg.ktheta * se)
                vdot = wdot = 0.0
            else:
                w = k1 * eth + omega_hat
                psi, dpsi = _psi(w, eps)
                g = _ArrayGains(k1, k2, spec.gamma_omega, spec.gamma_v)
                u1, u2, vdot, wdot, *_ = adaptive_terms(ex, ey, eth, v_hat, omega_hat, se, ce, psi, dpsi, g, printed=printed)
            # Saturation: one factor for v and omega (core.kinematics.saturate, vectorised).
            bad = ~(np.isfinite(u1) & np.isfinite(u2))
            finite &= ~bad
            u1 = np.where(bad, 0.0, u1)
            u2 = np.where(bad, 0.0, u2)
            wheel = (np.abs(u1) + half_b * np.abs(u2)) / geo.wheel_radius
            scale = np.minimum.reduce([
                np.ones(n),
                np.where(np.abs(u1) > lim.max_linear, lim.max_linear / np.abs(u1), 1.0),
                np.where(np.abs(u2) > lim.max_angular, lim.max_angular / np.abs(u2), 1.0),
                np.where(wheel > lim.max_wheel, lim.max_wheel / wheel, 1.0),
            ])  # fmt: skip
            saturated = scale < 1.0
            u1, u2 = u1 * scale, u2 * scale
            if spec.law != 'kanayama':
                adapt = ~bad & ~(saturated & est.freeze_when_saturated)
                v_hat = np.clip(np.where(adapt, v_hat + dt * vdot, v_hat), est.v_hat_min, est.v_hat_max)
                omega_hat = np.clip(np.where(adapt, omega_hat + dt * wdot, omega_hat), est.omega_hat_min, est.omega_hat_max)
            if k >= settle_k:
                np.maximum(max_pos, np.maximum(np.abs(ex), np.abs(ey)), out=max_pos)
                np.maximum(max_head, np.abs(eth), out=max_head)
            np.maximum(peak_v, np.abs(u1), out=peak_v)
            np.maximum(peak_w, np.abs(u2), out=peak_w)
            # Plant: exact arc over dt (core.kinematics.integrate_unicycle, vectorised).
            half = 0.5 * u2 * dt
            chord = u1 * dt * _sinc(half)
            mid = th + half
            x, y, th = x + chord * np.cos(mid), y + chord * np.sin(mid), _wrap(th + 2.0 * half)
    finite &= np.isfinite(max_pos) & np.isfinite(max_head)
    return BatchResult(
        spec, np.column_stack(err), np.column_stack([v_hat, omega_hat]), max_pos, max_head, peak_v, peak_w, finite, steps
    )


@dataclass(frozen=True)
class _ArrayGains:
    # Per-robot gains for adaptive_terms (core Gains validates scalars; arrays were validated above).
    k1: np.ndarray
    k2: np.ndarray
    gamma_omega: float
    gamma_v: float
