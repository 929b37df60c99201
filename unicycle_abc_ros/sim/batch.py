"""Batched closed loops: N robots at once, vectorised with numpy, for gain sweeps and Monte Carlo.

Each robot has its own gains (every one of them may be a per-robot array), initial error,
reference (v_r, omega_r) and simulated base (:class:`~unicycle_abc_ros.sim.plant.BatchPlant`, one
:class:`~unicycle_abc_ros.sim.plant.PlantConfig` for all or one per robot); all share the law,
rate, duration, the controller's limits and geometry. The law's arithmetic is
:func:`~unicycle_abc_ros.core.laws.adaptive_terms`, the same function the scalar law runs;
a test checks that one robot of a batch reproduces the scalar simulator.

The controller sees what a real one sees: the newest odometry reading the base has delivered by
the step's time (with the ideal default plant, the true pose of that instant), and runs the node's
timing model on it (:mod:`unicycle_abc_ros.core.timing`, vectorised): with ``latency_compensation``
the reading is carried from its stamp to the step time along the commands the controller sent
(exact arcs, :meth:`~unicycle_abc_ros.core.timing.CommandHistory.advance`); a reading stamped longer
ago than ``max_prediction_s`` (capped at ``input_timeout_s``; without compensation
``input_timeout_s``), or received longer ago than ``input_timeout_s``, or none at all yet, is stale:
the robot brakes (zero command, estimates held). The reference has no delay (it is exact at the step
time). A test checks each robot against the scalar :func:`~unicycle_abc_ros.sim.simulator.simulate`
with the plant's effects on. The result has the errors the controller saw (odometry, after
prediction; zero while braking, as the scalar simulator records them) and the true errors (the
plant's true pose against the reference).

How the prediction is vectorised: per robot, the pose ``D_k`` that dead reckoning of the sent
commands alone reaches after ``k`` steps (from the identity) is kept in a ring buffer of the last
``H = ceil(max_age / dt) + 2`` steps. Carrying the reading stamped at step ``s`` to step ``k`` along
commands ``s .. k-1`` is the rigid motion ``D_s^-1 D_k`` (exact arcs compose as SE(2) elements),
applied to the reading: one composition per step whatever the ages.

Only per-robot figures are kept (no trajectories), so memory is O(N) whatever the duration.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from unicycle_abc_ros.core.laws import LAW_NAMES, adaptive_terms
from unicycle_abc_ros.core.timing import TimingConfig
from unicycle_abc_ros.core.types import EstimatorConfig, KanayamaGains, Limits, WheelGeometry
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.sim.plant import BatchPlant, PlantConfig, is_exact_base, stamps_fall_on_ticks

__all__ = ['BATCH_COLUMNS', 'BatchResult', 'BatchSpec', 'simulate_batch']

_PI = np.pi
_TWO_PI = 2.0 * np.pi


def _per_robot(name: str, value: Any, n: int) -> np.ndarray:
    """A scalar or (N,) gain as an (N,) float array; ConfigError if not > 0 and finite everywhere."""
    arr = (
        np.broadcast_to(np.asarray(value, dtype=float), (n,)) if np.ndim(value) == 0 else np.asarray(value, dtype=float)
    )
    if arr.shape != (n,):
        msg = f'{name} must be a scalar or have N = {n} rows, got shape {arr.shape}'
        raise ConfigError(msg)
    if not np.all(np.isfinite(arr) & (arr > 0)):
        msg = f'{name} must be finite and > 0 for every robot'
        raise ConfigError(msg)
    return arr


@dataclass(frozen=True)
class BatchSpec:
    """N closed loops. Array fields have shape (N,) (or (N, 3) for ``initial_error``).

    Every gain may be a scalar (all robots) or an (N,) array (a population, e.g. for a tuner):
    ``k1``, ``k2``, ``gamma_omega``, ``gamma_v``, ``singularity_threshold`` and, for the Kanayama law,
    ``kx``, ``ky``, ``ktheta`` (``None``: from ``kanayama``). ``plant`` is one base for all robots or
    one :class:`PlantConfig` per robot (its ``initial_pose`` is ignored: the start follows from
    ``initial_error``). ``latency_compensation``, ``max_prediction_s`` and ``input_timeout_s`` are
    the controller's timing settings (:class:`~unicycle_abc_ros.core.timing.TimingConfig`).
    """

    k1: np.ndarray
    k2: np.ndarray
    initial_error: np.ndarray  # (N, 3): x_e [m], y_e [m], theta_e [rad] at t = 0
    v_r: np.ndarray  # [m/s]
    omega_r: np.ndarray  # [rad/s]
    law: str = 'adaptive'  # adaptive | adaptive_unguarded | paper_printed | kanayama
    singularity_threshold: float | np.ndarray = 0.1  # [rad/s]
    rate_hz: float = 100.0
    duration_s: float = 30.0
    settle_from_s: float = 8.0  # [s], start of the window for the max-error figures
    settle_band: float = 0.02  # [m and rad], "converged" means max error after settle_from within it
    gamma_omega: float | np.ndarray = 1.0  # adaptation gains, as core.Gains
    gamma_v: float | np.ndarray = 1.0
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    kanayama: KanayamaGains = field(default_factory=KanayamaGains)
    limits: Limits = field(default_factory=Limits)
    geometry: WheelGeometry = field(default_factory=WheelGeometry)
    kx: float | np.ndarray | None = None  # [1/s], per-robot Kanayama gains; None: kanayama.kx
    ky: float | np.ndarray | None = None  # [1/m^2]
    ktheta: float | np.ndarray | None = None  # [1/m]
    plant: PlantConfig | Sequence[PlantConfig] = field(default_factory=PlantConfig)
    # The controller's timing settings, defaults from core.timing.TimingConfig.
    latency_compensation: bool = TimingConfig.latency_compensation  # carry odometry from its stamp to the step time
    max_prediction_s: float = TimingConfig.max_prediction_s  # [s], with compensation, older odometry is stale
    input_timeout_s: float = TimingConfig.input_timeout_s  # [s], odometry stamped (or received) longer ago is stale
    steady_window_s: float = 10.0  # [s], the last window of the steady-state figures

    def __post_init__(self) -> None:
        n = len(self.k1)
        shapes = {'k2': np.shape(self.k2), 'v_r': np.shape(self.v_r), 'omega_r': np.shape(self.omega_r)}
        if any(s != (n,) for s in shapes.values()) or np.shape(self.initial_error) != (n, 3):
            msg = f'batch arrays must all have N = {n} rows, got {shapes} and initial_error {np.shape(self.initial_error)}'
            raise ConfigError(msg)
        if self.law not in LAW_NAMES:
            msg = f'unknown law {self.law!r}'
            raise ConfigError(msg)
        self.gains()  # validates every gain
        self.timing()  # validates rate_hz and the timing settings
        w = self.steady_window_s
        if not (isinstance(w, (int, float)) and math.isfinite(w) and w > 0.0):
            msg = f'steady_window_s must be a finite number > 0, got {w!r}'
            raise ConfigError(msg)
        if not isinstance(self.plant, PlantConfig) and len(self.plant) != n:
            msg = f'plant must be one PlantConfig or N = {n} of them, got {len(self.plant)}'
            raise ConfigError(msg)

    @property
    def n(self) -> int:
        return len(self.k1)

    def timing(self) -> TimingConfig:
        """The controller's timing settings, as the node's timing model takes them."""
        rate = self.rate_hz
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0.0):
            msg = f'rate_hz must be a finite number > 0, got {rate!r}'
            raise ConfigError(msg)
        return TimingConfig(
            step_s=1.0 / rate, input_timeout_s=self.input_timeout_s,
            latency_compensation=self.latency_compensation, max_prediction_s=self.max_prediction_s,
        )  # fmt: skip

    def gains(self) -> dict[str, np.ndarray]:
        """Every gain as an (N,) array (validated: finite and > 0)."""
        n, kg = self.n, self.kanayama
        names = {
            'k1': self.k1, 'k2': self.k2, 'gamma_omega': self.gamma_omega, 'gamma_v': self.gamma_v,
            'singularity_threshold': self.singularity_threshold,
            'kx': kg.kx if self.kx is None else self.kx, 'ky': kg.ky if self.ky is None else self.ky,
            'ktheta': kg.ktheta if self.ktheta is None else self.ktheta,
        }  # fmt: skip
        return {name: _per_robot(name, val, n) for name, val in names.items()}


#: Columns of :meth:`BatchResult.table`, one row per robot (the CSV written by ``simulate --batch``).
#: ``x_e .. theta_e`` and ``max_*_after`` are what the controller saw (odometry); ``true_*`` compare
#: the true pose with the reference; ``iae_true_position`` [m s] integrates the true position error;
#: ``true_steady_rms_position`` [m] is the RMS true position error over the last ``steady_window_s``
#: (as :func:`~unicycle_abc_ros.sim.simulator.steady_rms_position`); ``braked_steps`` counts the steps
#: in which the controller braked on stale odometry.
BATCH_COLUMNS = (
    'k1', 'k2', 'x_e0', 'y_e0', 'theta_e0', 'v_r', 'omega_r',
    'x_e', 'y_e', 'theta_e', 'v_hat', 'omega_hat',
    'max_pos_error_after', 'max_heading_error_after', 'peak_abs_v', 'peak_abs_omega',
    'converged', 'finite',
    'true_x_e', 'true_y_e', 'true_theta_e', 'true_max_pos_error_after', 'true_max_heading_error_after',
    'iae_true_position', 'peak_abs_wheel', 'true_steady_rms_position', 'braked_steps',
)  # fmt: skip


@dataclass(frozen=True)
class BatchResult:
    spec: BatchSpec
    final_error: np.ndarray  # (N, 3), as the controller saw it (odometry)
    final_estimates: np.ndarray  # (N, 2): v_hat, omega_hat
    max_pos_error_after: np.ndarray  # [m], max(|x_e|, |y_e|) from settle_from_s, odometry
    max_heading_error_after: np.ndarray  # [rad], odometry
    peak_abs_v: np.ndarray  # [m/s], of the command sent
    peak_abs_omega: np.ndarray  # [rad/s]
    finite: np.ndarray  # bool: no NaN/inf appeared
    steps: int
    true_final_error: np.ndarray  # (N, 3), true pose against the reference
    true_max_pos_error_after: np.ndarray  # [m]
    true_max_heading_error_after: np.ndarray  # [rad]
    iae_true_position: np.ndarray  # [m s], sum over steps of hypot(true x_e, y_e) * dt
    peak_abs_wheel: np.ndarray  # [rad/s], largest true wheel speed of the base
    true_steady_rms_position: np.ndarray  # [m], RMS of hypot(true x_e, y_e) over the last steady_window_s
    true_previous_rms_position: np.ndarray  # [m], the same over the window before (NaN if the run is shorter)
    estimates_at_window_start: np.ndarray  # (N, 2): v_hat, omega_hat when the last window began
    braked_steps: np.ndarray  # [1], steps in which the odometry was stale and the robot braked

    @property
    def converged(self) -> np.ndarray:
        band = self.spec.settle_band
        return self.finite & (self.max_pos_error_after < band) & (self.max_heading_error_after < band)

    def table(self) -> np.ndarray:
        s = self.spec
        return np.column_stack([
            s.k1, s.k2, s.initial_error, s.v_r, s.omega_r, self.final_error, self.final_estimates,
            self.max_pos_error_after, self.max_heading_error_after, self.peak_abs_v, self.peak_abs_omega,
            self.converged, self.finite, self.true_final_error, self.true_max_pos_error_after,
            self.true_max_heading_error_after, self.iae_true_position, self.peak_abs_wheel,
            self.true_steady_rms_position, self.braked_steps,
        ])  # fmt: skip


def scenario_batch(
    scenario: Any,
    n: int = 1,
    *,
    k1: np.ndarray | None = None,
    k2: np.ndarray | None = None,
    initial_error: np.ndarray | None = None,
    settle_from_s: float = 8.0,
) -> BatchSpec:
    """The batch of ``n`` copies of ``scenario`` (a :class:`~unicycle_abc_ros.sim.scenario.Scenario`):
    its reference, controller, timing settings and base; ``k1``, ``k2`` and ``initial_error`` (N, 3)
    per robot where given. Each robot then equals ``simulate(scenario)`` with its own gains and start.

    The batch models a circle or line from an initial error, and no link delay: anything else is
    refused with the reason (``simulate`` without ``--batch`` runs it).
    """
    ref = dict(scenario.reference)
    kind = ref.get('kind', 'circle')
    if kind not in ('circle', 'line') or scenario.initial_pose is not None:
        msg = f'{scenario.name}: a batch needs a circle or line reference and an initial_error (it has {kind!r})'
        raise ConfigError(msg)
    t = scenario.timing
    if t.odom_delay_s or t.reference_delay_s:
        msg = f'{scenario.name}: a batch does not model link delays (timing.odom_delay_s, timing.reference_delay_s)'
        raise ConfigError(msg)
    cfg = scenario.controller
    e0 = np.tile(np.asarray(scenario.initial_error, dtype=float), (n, 1)) if initial_error is None else initial_error
    omega_r = 0.0 if kind == 'line' else float(ref.get('omega_r', 0.6))
    return BatchSpec(
        np.full(n, cfg.gains.k1) if k1 is None else np.asarray(k1, dtype=float),
        np.full(n, cfg.gains.k2) if k2 is None else np.asarray(k2, dtype=float),
        np.asarray(e0, dtype=float), np.full(n, float(ref.get('v_r', 0.5))), np.full(n, omega_r),
        law=cfg.law, singularity_threshold=cfg.singularity_threshold, rate_hz=scenario.rate_hz,
        duration_s=scenario.duration_s, settle_from_s=settle_from_s, gamma_omega=cfg.gains.gamma_omega,
        gamma_v=cfg.gains.gamma_v, estimator=cfg.estimator, kanayama=cfg.kanayama, limits=cfg.limits,
        geometry=cfg.geometry, plant=scenario.plant, latency_compensation=t.latency_compensation,
        max_prediction_s=t.max_prediction_s, input_timeout_s=t.input_timeout_s,
    )  # fmt: skip


def _psi(w: np.ndarray, eps: float | np.ndarray, unguarded: bool = False) -> tuple[np.ndarray, np.ndarray]:
    # Vector form of core.laws.safe_inverse (same cubic inside |w| < eps), eps per robot; the
    # caller ignores floating-point errors (simulate_batch runs under np.errstate(all='ignore')).
    inv = 1.0 / w
    if unguarded:
        return inv, -inv * inv
    inside = np.abs(w) < eps
    e2 = 1.0 / (eps * eps)
    w2e2 = w * w * e2
    return np.where(inside, w * e2 * (2.0 - w2e2), inv), np.where(inside, e2 * (2.0 - 3.0 * w2e2), -inv * inv)


def _sinc(a: np.ndarray) -> np.ndarray:
    # sin(a)/a, 1 at 0 (numpy's sinc is sin(pi x)/(pi x), and a Python function of six calls).
    with np.errstate(divide='ignore', invalid='ignore'):
        return np.where(a == 0.0, 1.0, np.sin(a) / a)


def _wrap(a: np.ndarray) -> np.ndarray:
    return _PI - np.mod(_PI - a, _TWO_PI)  # (-pi, pi], like core.wrap_angle


def _errors(xr, yr, thr, x, y, th):
    # Kanayama's error (Eq. 3), vectorised.
    dx, dy = xr - x, yr - y
    c, s = np.cos(th), np.sin(th)
    return c * dx + s * dy, -s * dx + c * dy, _wrap(thr - th)


def simulate_batch(
    spec: BatchSpec, progress: Callable[[int, int], None] | None = None, *, fast_path: bool = True
) -> BatchResult:
    """Run every robot of ``spec`` in lockstep: the controller at ``rate_hz`` with ZOH on its base.

    ``progress(done_steps, steps)`` is called about a hundred times over the run, if given.

    When every base is exact (:func:`~unicycle_abc_ros.sim.plant.is_exact_base`: ideal, no delay,
    latency or noise), the controller's reading is the truth stamped at its own tick: nothing is
    stale and the prediction is the identity, so the loop skips the odometry queue, the staleness
    test and the dead-reckoning ring, and steps the plant by :meth:`~unicycle_abc_ros.sim.plant.
    BatchPlant.step_exact`. The result is bit for bit that of the general path, which
    ``fast_path=False`` forces (the tests compare the two).
    """
    n = spec.n
    dt = 1.0 / spec.rate_hz
    steps = int(round(spec.duration_s * spec.rate_hz)) + 1
    gains = spec.gains()
    k1, k2 = gains['k1'], gains['k2']
    lim, geo = spec.limits, spec.geometry
    eps = np.zeros(n) if spec.law == 'adaptive_unguarded' else gains['singularity_threshold']
    printed = spec.law == 'paper_printed'
    unguarded = bool(np.all(eps == 0.0))
    est = spec.estimator
    bounded = not all(math.isinf(b) for b in (est.v_hat_min, est.v_hat_max, est.omega_hat_min, est.omega_hat_max))
    g = _ArrayGains(k1, k2, gains['gamma_omega'], gains['gamma_v'])
    kx, ky, ktheta = gains['kx'], gains['ky'], gains['ktheta']
    timing = spec.timing()
    compensate = timing.latency_compensation
    # core.timing.InputTiming.stale_reasons, in integer nanoseconds as there.
    timeout_ns, max_age_ns = _ns(timing.input_timeout_s), _ns(timing.max_age_s)

    # Reference starts at the origin heading +x; the robot's pose follows from the error (Eq. 3).
    ex, ey, eth = np.asarray(spec.initial_error, dtype=float).T
    th = _wrap(-eth)
    c, s = np.cos(th), np.sin(th)
    start = np.column_stack([-(c * ex - s * ey), -(s * ex + c * ey), th])
    plant = BatchPlant(spec.plant if isinstance(spec.plant, PlantConfig) else list(spec.plant), n, start)
    exact = fast_path and all(map(is_exact_base, plant.configs)) and stamps_fall_on_ticks(spec.rate_hz, steps)
    reference_at = _reference_table(spec.v_r, spec.omega_r, steps, dt)
    v_hat = np.full(n, est.v_hat0)
    omega_hat = np.full(n, est.omega_hat0)
    # Dead reckoning of the sent commands (see the module docstring): ring[k % H] = D_k.
    ring_len = int(math.ceil(timing.max_age_s * spec.rate_hz)) + 2
    ring = np.zeros((ring_len, 3, n))
    robots = np.arange(n)

    max_pos = np.zeros(n)
    max_head = np.zeros(n)
    true_pos = np.zeros(n)
    true_head = np.zeros(n)
    iae = np.zeros(n)
    sq_last = np.zeros(n)
    sq_prev = np.zeros(n)
    peak_v = np.zeros(n)
    peak_w = np.zeros(n)
    peak_wheel = np.zeros(n)
    braked = np.zeros(n, dtype=np.int64)
    finite = np.ones(n, dtype=bool)
    half_b = 0.5 * geo.wheel_separation
    clips = any(math.isfinite(a) for a in (lim.max_linear, lim.max_angular, lim.max_wheel))
    settle_k = int(np.ceil(spec.settle_from_s * spec.rate_hz - 1e-9))
    # Windows as sim.simulator.steady_rms_position: t >= t_end - W (+1e-9), and the W before that.
    t_end, win = (steps - 1) * dt, spec.steady_window_s
    last_k = next(k for k in range(steps) if k * dt >= t_end - win + 1e-9)
    prev_from = t_end - 2.0 * win + 1e-9
    prev_k = next((k for k in range(steps) if k * dt >= prev_from), last_k) if prev_from >= 0.0 else None
    est_at_window = np.zeros((n, 2))
    err = (ex, ey, eth)
    true_err = err
    every = max(1, steps // 100)

    with np.errstate(all='ignore'):
        for k in range(steps):
            t = k * dt
            xr, yr, thr = reference_at(k)
            if exact:
                # The truth, stamped at this tick: fresh, and carried by the identity.
                ex, ey, eth = err = true_err = _errors(xr, yr, thr, plant.x, plant.y, plant.theta)
                stale = False
            else:
                err, true_err, stale = _observe(plant, k, t, xr, yr, thr, ring, robots, compensate, timeout_ns,
                                                max_age_ns, spec.rate_hz)  # fmt: skip
                ex, ey, eth = err
            se, ce = np.sin(eth), np.cos(eth)
            if spec.law == 'kanayama':
                u1 = spec.v_r * ce + kx * ex
                u2 = spec.omega_r + spec.v_r * (ky * ey + ktheta * se)
                vdot = wdot = 0.0
            else:
                w = k1 * eth + omega_hat
                psi, dpsi = _psi(w, eps, unguarded)
                u1, u2, vdot, wdot, *_ = adaptive_terms(
                    ex, ey, eth, v_hat, omega_hat, se, ce, psi, dpsi, g, printed=printed
                )
            # Saturation: one factor for v and omega (core.kinematics.saturate, vectorised).
            bad = ~(np.isfinite(u1) & np.isfinite(u2))
            if not exact:
                bad &= ~stale
            finite &= ~bad
            stop = bad if exact else bad | stale
            if stop.any():  # the selects are the identity otherwise
                u1 = np.where(stop, 0.0, u1)
                u2 = np.where(stop, 0.0, u2)
            held = stop  # no adaptation: a bad command, or a stale input
            if clips:  # without a finite limit every factor is 1
                wheel = (np.abs(u1) + half_b * np.abs(u2)) / geo.wheel_radius
                scale = np.minimum.reduce([
                    np.ones(n),
                    np.where(np.abs(u1) > lim.max_linear, lim.max_linear / np.abs(u1), 1.0),
                    np.where(np.abs(u2) > lim.max_angular, lim.max_angular / np.abs(u2), 1.0),
                    np.where(wheel > lim.max_wheel, lim.max_wheel / wheel, 1.0),
                ])  # fmt: skip
                u1, u2 = u1 * scale, u2 * scale
                if est.freeze_when_saturated:
                    held = stop | (scale < 1.0)
            if k == last_k:
                est_at_window = np.column_stack([v_hat, omega_hat])
            if spec.law != 'kanayama':
                v_prev, w_prev = v_hat, omega_hat
                v_hat, omega_hat = v_hat + dt * vdot, omega_hat + dt * wdot
                if held.any():
                    v_hat = np.where(held, v_prev, v_hat)
                    omega_hat = np.where(held, w_prev, omega_hat)
                if bounded:  # np.clip to (-inf, inf) is the identity
                    v_hat = np.clip(v_hat, est.v_hat_min, est.v_hat_max)
                    omega_hat = np.clip(omega_hat, est.omega_hat_min, est.omega_hat_max)
            if not exact:
                braked += stale
            if k >= settle_k:
                np.maximum(max_pos, np.maximum(np.abs(ex), np.abs(ey)), out=max_pos)
                np.maximum(max_head, np.abs(eth), out=max_head)
            if k >= settle_k and not exact:  # exact: the same as the two above (copied at the end)
                np.maximum(true_pos, np.maximum(np.abs(true_err[0]), np.abs(true_err[1])), out=true_pos)
                np.maximum(true_head, np.abs(true_err[2]), out=true_head)
            e2 = true_err[0] ** 2 + true_err[1] ** 2
            if k >= last_k:
                sq_last += e2
            elif prev_k is not None and k >= prev_k:
                sq_prev += e2
            iae += np.sqrt(e2) * dt
            np.maximum(peak_v, np.abs(u1), out=peak_v)
            np.maximum(peak_w, np.abs(u2), out=peak_w)
            # The controller's record of what it sent (a brake too), then the base: receives the
            # command now and drives it for dt.
            if exact:
                plant.step_exact(u1, u2, dt)
            else:
                if compensate:
                    dk = ring[k % ring_len]
                    ring[(k + 1) % ring_len] = _arc(dk[0], dk[1], dk[2], u1, u2, dt)
                plant.command(u1, u2, t)  # zero while braking
                plant.advance(t, dt)
            np.maximum(peak_wheel, np.maximum(np.abs(plant.wheel_left), np.abs(plant.wheel_right)), out=peak_wheel)
            if progress is not None and ((k + 1) % every == 0 or k + 1 == steps):
                progress(k + 1, steps)
    if exact:
        true_pos, true_head = max_pos.copy(), max_head.copy()
    finite &= np.isfinite(max_pos) & np.isfinite(max_head) & np.isfinite(true_pos)
    rms_last = np.sqrt(sq_last / (steps - last_k))
    rms_prev = np.sqrt(sq_prev / (last_k - prev_k)) if prev_k is not None and last_k > prev_k else np.full(n, np.nan)
    return BatchResult(
        spec, np.column_stack(err), np.column_stack([v_hat, omega_hat]), max_pos, max_head, peak_v, peak_w, finite,
        steps, np.column_stack(true_err), true_pos, true_head, iae, peak_wheel, rms_last, rms_prev, est_at_window,
        braked,
    )  # fmt: skip


def _observe(plant, k, t, xr, yr, thr, ring, robots, compensate, timeout_ns, max_age_ns, rate_hz):
    """The general path's inputs at step ``k``: (error seen, true error, stale), as core.timing decides."""
    t_ns = _ns(t)
    seen = plant.odometry_at(t)  # the newest odometry delivered by t
    stamp_ns = np.round(plant.seen_stamp * 1e9).astype(np.int64)
    # Nothing received yet: seen_at_ns is older than any timeout.
    stale = (t_ns - plant.seen_at_ns > timeout_ns) | (t_ns - stamp_ns > max_age_ns)
    robot = seen.T
    if compensate:
        # CommandHistory.advance from the stamp (a plant step boundary) to t: D_s^-1 D_k.
        s_k = np.round(plant.seen_stamp * rate_hz).astype(np.int64)
        ring_len = len(ring)
        ds = ring[np.where(stale, k, s_k) % ring_len, :, robots].T
        dk = ring[k % ring_len]
        cs, ss = np.cos(ds[2]), np.sin(ds[2])
        dx, dy = dk[0] - ds[0], dk[1] - ds[1]
        rx, ry, rth = cs * dx + ss * dy, -ss * dx + cs * dy, dk[2] - ds[2]
        co, so = np.cos(robot[2]), np.sin(robot[2])
        carried = np.array([robot[0] + co * rx - so * ry, robot[1] + so * rx + co * ry, _wrap(robot[2] + rth)])
        robot = np.where(s_k == k, robot, carried)  # age 0: the identity, exactly
    # The error seen (row 0) and the true one (row 1), in one pass of (2, N) arrays.
    both = _errors(xr, yr, thr, np.array([robot[0], plant.x]), np.array([robot[1], plant.y]),
                   np.array([robot[2], plant.theta]))  # fmt: skip
    err = np.where(stale, 0.0, np.array([e[0] for e in both]))
    return tuple(err), tuple(e[1] for e in both), stale


def _reference_table(v_r: np.ndarray, omega_r: np.ndarray, steps: int, dt: float) -> Callable:
    """``k -> (x_r, y_r, theta_r)`` of every robot at ``t = k dt``: the exact circle from the origin.

    Computed once for each distinct (v_r, omega_r) over the whole run (a tuner's or benchmark's
    robots share one), with the arithmetic of the per-step form, elementwise, so the same bits.
    """
    keys = np.ascontiguousarray(np.column_stack([v_r, omega_r]), dtype=np.float64)
    _, first, inverse = np.unique(keys.view(np.int64), axis=0, return_index=True, return_inverse=True)
    u = len(first)
    if u * steps > 2_000_000:  # too many distinct ones to tabulate: per step

        def per_step(k: int):
            t = k * dt
            half = 0.5 * omega_r * t
            chord = v_r * t * _sinc(half)
            return chord * np.cos(half), chord * np.sin(half), _wrap(2.0 * half)

        return per_step
    t = np.arange(steps, dtype=np.float64) * dt  # float(k) * dt, as k * dt
    table = np.empty((3, steps, u))
    for j, i in enumerate(first):
        half = 0.5 * omega_r[i] * t
        chord = v_r[i] * t * _sinc(half)
        table[:, :, j] = chord * np.cos(half), chord * np.sin(half), _wrap(2.0 * half)
    if u == 1:
        col = table[:, :, 0]
        return lambda k: (col[0, k], col[1, k], col[2, k])
    inverse = inverse.reshape(-1)
    return lambda k: (table[0, k][inverse], table[1, k][inverse], table[2, k][inverse])


def _arc(x: np.ndarray, y: np.ndarray, th: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    # core.kinematics.integrate_unicycle, vectorised: (3, N).
    half = 0.5 * w * dt
    chord = v * dt * _sinc(half)
    mid = th + half
    return np.array([x + chord * np.cos(mid), y + chord * np.sin(mid), _wrap(th + 2.0 * half)])


def _ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


@dataclass(frozen=True)
class _ArrayGains:
    # Per-robot gains for adaptive_terms (core Gains validates scalars; arrays were validated above).
    k1: np.ndarray
    k2: np.ndarray
    gamma_omega: np.ndarray
    gamma_v: np.ndarray
