"""Batched closed loops: N robots at once, vectorised with numpy, for gain sweeps and Monte Carlo.

Each robot has its own gains (every one of them may be a per-robot array), initial error,
reference (v_r, omega_r) and simulated base (:class:`~unicycle_abc_ros.sim.batch_plant.BatchPlant`,
one :class:`~unicycle_abc_ros.sim.plant_config.PlantConfig` for all or one per robot); all share the
law, rate, duration, the controller's limits and geometry (:class:`~unicycle_abc_ros.sim.batch_spec.
BatchSpec`). The arithmetic is core's, on arrays: :func:`~unicycle_abc_ros.core.geometry.
tracking_error`, :func:`~unicycle_abc_ros.core.laws.safe_inverse` and :func:`~unicycle_abc_ros.core.
laws.adaptive_terms`, :func:`~unicycle_abc_ros.core.kinematics.saturate` and :func:`~unicycle_abc_ros.
core.kinematics.integrate_unicycle`, the functions the scalar loop runs on floats; a test checks
that one robot of a batch reproduces the scalar simulator.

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
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from unicycle_abc_ros.core.geometry import robot_pose_from_error, tracking_error, wrap_angle
from unicycle_abc_ros.core.kinematics import integrate_unicycle, saturate
from unicycle_abc_ros.core.laws import Hedge, adaptive_terms, hedge_rates, kanayama_terms, safe_inverse
from unicycle_abc_ros.core.limiter import limit_speed
from unicycle_abc_ros.core.types import Pose2D, TrackingError, Twist2D
from unicycle_abc_ros.sim.batch_plant import BatchPlant
from unicycle_abc_ros.sim.batch_spec import (  # what a batch is, re-exported
    BATCH_COLUMNS,
    BatchResult,
    BatchSpec,
    scenario_batch,
)
from unicycle_abc_ros.sim.plant_config import PlantConfig, is_exact_base, stamps_fall_on_ticks

__all__ = ['BATCH_COLUMNS', 'BatchResult', 'BatchSpec', 'scenario_batch', 'simulate_batch']

_ORIGIN = Pose2D(0.0, 0.0, 0.0)  # where every reference starts, heading +x


def simulate_batch(
    spec: BatchSpec, progress: Callable[[int, int], None] | None = None, *, fast_path: bool = True
) -> BatchResult:
    """Run every robot of ``spec`` in lockstep: the controller at ``rate_hz`` with ZOH on its base.

    ``progress(done_steps, steps)`` is called about a hundred times over the run, if given.

    When every base is exact (:func:`~unicycle_abc_ros.sim.plant.is_exact_base`: ideal, no delay,
    latency or noise), the controller's reading is the truth stamped at its own tick: nothing is
    stale and the prediction is the identity, so the loop skips the odometry queue, the staleness
    test and the dead-reckoning ring, and steps the plant by :meth:`~unicycle_abc_ros.sim.batch_plant.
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
    est = spec.estimator
    v_lo, v_hi, w_lo, w_hi = bounds = spec.estimate_bounds()
    bounded = not all(np.isinf(b).all() for b in bounds)
    lin, ang, shapes = spec.controller_limiters()
    accel = np.minimum(lin.max_acceleration, -lin.min_acceleration)  # core.controller.braking_acceleration
    accel = float(accel[0]) if np.all(accel == accel[0]) else accel
    hedges = est.anti_windup == 'hedge' and spec.law != 'kanayama'
    freezes = est.anti_windup == 'freeze'
    sent = np.zeros((2, 2, n))  # the controller's last two commands sent: [newest, before][v, omega]
    hedge = Hedge(np.zeros(n), np.zeros(n), np.zeros(n))
    hedging = False  # whether any robot's hedge is not zero (core.controller: NO_HEDGE)
    g = _ArrayGains(k1, k2, gains['gamma_omega'], gains['gamma_v'])
    kx, ky, ktheta = gains['kx'], gains['ky'], gains['ktheta']
    timing = spec.timing()
    compensate = timing.latency_compensation
    # core.timing.InputTiming.stale_reasons, in integer nanoseconds as there.
    timeout_ns, max_age_ns = _ns(timing.input_timeout_s), _ns(timing.max_age_s)

    # Reference starts at the origin heading +x; the robot's pose follows from the error (Eq. 3).
    ex, ey, eth = np.asarray(spec.initial_error, dtype=float).T
    start = np.column_stack(robot_pose_from_error(_ORIGIN, TrackingError(ex, ey, eth)))
    if spec.start_pose is not None:
        start = np.asarray(spec.start_pose, dtype=float)
    plant = BatchPlant(spec.plant if isinstance(spec.plant, PlantConfig) else list(spec.plant), n, start)
    exact = fast_path and all(map(is_exact_base, plant.configs)) and stamps_fall_on_ticks(spec.rate_hz, steps)
    track, truth_track = spec.reference_track, spec.truth_track
    if track is None:
        reference_at = _reference_table(spec.v_r, spec.omega_r, steps, dt)
    else:  # one reference for all (a leader followed): its pose, and its twist for the Kanayama law
        reference_at = lambda k: (track[k, 0], track[k, 1], track[k, 2])  # noqa: E731
    v_r, omega_r = spec.v_r, spec.omega_r
    v_hat = np.clip(np.full(n, est.v_hat0), v_lo, v_hi)  # as TrackingController.reset
    omega_hat = np.clip(np.full(n, est.omega_hat0), w_lo, w_hi)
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
            ref_stale = False
            if track is not None:
                v_r, omega_r = track[k, 3], track[k, 4]
                ref_stale = track[k, 5] == 0.0  # the target is stale: every robot brakes
            if exact:
                # The truth, stamped at this tick: fresh, and carried by the identity.
                truth = Pose2D(plant.x, plant.y, plant.theta)
                ex, ey, eth = err = true_err = tracking_error(truth, Pose2D(xr, yr, thr))
                stale = False
            else:
                err, true_err, stale = _observe(
                    plant, k, t, xr, yr, thr, ring, robots, compensate, timeout_ns, max_age_ns, spec.rate_hz
                )
                ex, ey, eth = err
            if truth_track is not None:  # the yardstick is not the reference the controller took
                true_err = tracking_error(Pose2D(plant.x, plant.y, plant.theta), Pose2D(*truth_track[k]))
            if ref_stale:
                stale = np.ones(n, dtype=bool)
            se, ce = np.sin(eth), np.cos(eth)
            if spec.law == 'kanayama':
                u1, u2 = kanayama_terms(ex, ey, se, ce, v_r, omega_r, kx, ky, ktheta)
                vdot = wdot = z_law = 0.0
            else:
                w = k1 * eth + omega_hat
                psi, dpsi = safe_inverse(w, eps)
                u1, u2, vdot, wdot, z_law, *_ = adaptive_terms(
                    ex,
                    ey,
                    eth,
                    v_hat,
                    omega_hat,
                    se,
                    ce,
                    psi,
                    dpsi,
                    g,
                    printed=printed,
                    hedge=hedge,
                    max_acceleration=accel,
                )
            raw = u1, u2
            # A bad command (not finite) or a stale input: brake; then the controller's saturation.
            bad = ~(np.isfinite(u1) & np.isfinite(u2))
            if not exact or ref_stale:
                bad &= ~stale
            finite &= ~bad
            stop = bad | stale if (not exact or ref_stale) else bad
            if stop.any():  # the selects are the identity otherwise
                u1 = np.where(stop, 0.0, u1)
                u2 = np.where(stop, 0.0, u2)
            held = stop  # no adaptation: a bad command, or a stale input
            limited = False
            if clips:  # without a finite limit every factor is 1
                sat = saturate(Twist2D(u1, u2), lim, geo)
                u1, u2 = sat.twist
                limited = sat.saturated
            if shapes:  # the base's speed limiter, against the commands sent (core.TrackingController.shape)
                v_s = limit_speed(u1, sent[0, 0], sent[1, 0], dt, lin)
                w_s = limit_speed(u2, sent[0, 1], sent[1, 1], dt, ang)
                limited = limited | (v_s != u1) | (w_s != u2)
                u1, u2 = v_s, w_s
                sent[1], sent[0] = sent[0], (u1, u2)
            if freezes:
                held = stop | limited
            if k == last_k:
                est_at_window = np.column_stack([v_hat, omega_hat])
            if spec.law != 'kanayama':
                if hedges and (hedging or np.any(limited)):
                    d_v, d_w = raw[0] - u1, raw[1] - u2
                    rates = hedge_rates(hedge, d_v, d_w, ex, ey, se, ce, w, v_hat, psi, dpsi, k1, k2, z_law, accel)
                    new = [h + dt * r for h, r in zip(hedge, rates)]
                    # As the scalar controller: held robots keep theirs, a decayed one is zero again.
                    gone = (d_v == 0.0) & (d_w == 0.0) & (np.max(np.abs(new), axis=0) < 1e-15)
                    hedge = Hedge(*(np.where(held, h, np.where(gone, 0.0, x)) for h, x in zip(hedge, new)))
                    hedging = bool(np.any(np.column_stack(hedge)))
                v_prev, w_prev = v_hat, omega_hat
                v_hat, omega_hat = v_hat + dt * vdot, omega_hat + dt * wdot
                if held.any():
                    v_hat = np.where(held, v_prev, v_hat)
                    omega_hat = np.where(held, w_prev, omega_hat)
                if bounded:  # np.clip to (-inf, inf) is the identity
                    v_hat = np.clip(v_hat, v_lo, v_hi)
                    omega_hat = np.clip(omega_hat, w_lo, w_hi)
            if not exact or ref_stale:
                braked += stale
            if k >= settle_k:
                np.maximum(max_pos, np.maximum(np.abs(ex), np.abs(ey)), out=max_pos)
                np.maximum(max_head, np.abs(eth), out=max_head)
            if k >= settle_k and (not exact or truth_track is not None):  # exact: as above (copied at the end)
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
                    ring[(k + 1) % ring_len] = integrate_unicycle(Pose2D(dk[0], dk[1], dk[2]), Twist2D(u1, u2), dt)
                plant.command(u1, u2, t)  # zero while braking
                plant.advance(t, dt)
            np.maximum(peak_wheel, np.maximum(np.abs(plant.wheel_left), np.abs(plant.wheel_right)), out=peak_wheel)
            if progress is not None and ((k + 1) % every == 0 or k + 1 == steps):
                progress(k + 1, steps)
    if exact and truth_track is None:
        true_pos, true_head = max_pos.copy(), max_head.copy()
    finite &= np.isfinite(max_pos) & np.isfinite(max_head) & np.isfinite(true_pos)
    rms_last = np.sqrt(sq_last / (steps - last_k))
    rms_prev = np.sqrt(sq_prev / (last_k - prev_k)) if prev_k is not None and last_k > prev_k else np.full(n, np.nan)
    return BatchResult(
        spec,
        np.column_stack(err),
        np.column_stack([v_hat, omega_hat]),
        max_pos,
        max_head,
        peak_v,
        peak_w,
        finite,
        steps,
        np.column_stack(true_err),
        true_pos,
        true_head,
        iae,
        peak_wheel,
        rms_last,
        rms_prev,
        est_at_window,
        braked,
    )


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
        carried = np.array([robot[0] + co * rx - so * ry, robot[1] + so * rx + co * ry, wrap_angle(robot[2] + rth)])
        robot = np.where(s_k == k, robot, carried)  # age 0: the identity, exactly
    # The error seen (row 0) and the true one (row 1), in one pass of (2, N) arrays.
    both = tracking_error(
        Pose2D(*(np.array([r, p]) for r, p in zip(robot, (plant.x, plant.y, plant.theta)))), Pose2D(xr, yr, thr)
    )
    err = np.where(stale, 0.0, np.array([e[0] for e in both]))
    return tuple(err), tuple(e[1] for e in both), stale


def _reference_table(v_r: np.ndarray, omega_r: np.ndarray, steps: int, dt: float) -> Callable:
    """``k -> (x_r, y_r, theta_r)`` of every robot at ``t = k dt``: the exact circle from the origin.

    Computed once for each distinct (v_r, omega_r) over the whole run (a tuner's or benchmark's
    robots share one), by :func:`~unicycle_abc_ros.core.kinematics.integrate_unicycle` from the
    origin over ``t``, as the scalar :class:`~unicycle_abc_ros.core.reference.CircleReference`
    samples it, elementwise: so the same bits.
    """
    keys = np.ascontiguousarray(np.column_stack([v_r, omega_r]), dtype=np.float64)
    _, first, inverse = np.unique(keys.view(np.int64), axis=0, return_index=True, return_inverse=True)
    u = len(first)
    if u * steps > 2_000_000:  # too many distinct ones to tabulate: per step
        twists = Twist2D(v_r, omega_r)
        return lambda k: integrate_unicycle(_ORIGIN, twists, k * dt)
    t = np.arange(steps, dtype=np.float64) * dt  # float(k) * dt, as k * dt
    table = np.empty((3, steps, u))
    for j, i in enumerate(first):
        table[:, :, j] = integrate_unicycle(_ORIGIN, Twist2D(v_r[i], omega_r[i]), t)
    if u == 1:
        col = table[:, :, 0]
        return lambda k: (col[0, k], col[1, k], col[2, k])
    inverse = inverse.reshape(-1)
    return lambda k: (table[0, k][inverse], table[1, k][inverse], table[2, k][inverse])


def _ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


@dataclass(frozen=True)
class _ArrayGains:
    # Per-robot gains for adaptive_terms (core Gains validates scalars; arrays were validated above).
    k1: np.ndarray
    k2: np.ndarray
    gamma_omega: np.ndarray
    gamma_v: np.ndarray
