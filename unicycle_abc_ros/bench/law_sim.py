"""Benchmarks 1 and 2: the law's step cost and the simulator's speed, scalar and batched."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from unicycle_abc_ros.bench.stats import Figure, Sample, interleaved, per_call_us
from unicycle_abc_ros.core import ControllerConfig, TrackingController, TrackingError, Twist2D
from unicycle_abc_ros.sim.batch import BatchSpec, simulate_batch
from unicycle_abc_ros.sim.scenario import load_scenario
from unicycle_abc_ros.sim.simulator import simulate

__all__ = ['bench_law', 'bench_sim']


def _node_step(controller: TrackingController, err: TrackingError, ref: Twist2D | None):
    # What the controller node does per tick besides I/O: the step, and the diagnostics row.
    st = controller.step(err, 0.01, ref)
    out = st.law
    return (
        err.x_e, err.y_e, err.theta_e, out.z, out.w_bar, out.phi, st.estimates.v_hat,
        st.estimates.omega_hat, out.lyapunov, out.v, out.omega, st.scale, float(st.adapted),
    )  # fmt: skip


def bench_law(smoke: bool = False) -> list[Figure]:
    calls = 2_000 if smoke else 20_000
    rounds = 3 if smoke else 15
    adaptive = TrackingController(ControllerConfig(law='adaptive'))
    kanayama = TrackingController(ControllerConfig(law='kanayama'))
    err = TrackingError(0.5, 0.4, 0.5)
    band = TrackingError(0.5, 0.4, 0.02)  # w_bar = k1 * 0.02 + omega_hat, inside the 0.1 band
    ref = Twist2D(0.5, 0.6)

    def reset_then(ctrl, e, r):
        ctrl.reset()
        return lambda: _node_step(ctrl, e, r)

    res = interleaved(
        {
            'adaptive': per_call_us(reset_then(adaptive, err, None), calls),
            'adaptive_band': per_call_us(reset_then(TrackingController(ControllerConfig()), band, None), calls),
            'kanayama': per_call_us(reset_then(kanayama, err, ref), calls),
        },
        rounds,
        'µs',
    )
    return [
        Figure(
            'law step, adaptive (safe form + saturation + diagnostics)',
            res['adaptive'],
            'Kanayama step',
            res['kanayama'],
            '≤ 5 µs',
            res['adaptive'].median <= 5.0,
        ),
        Figure(
            'law step, adaptive inside the singularity band',
            res['adaptive_band'],
            'Kanayama step',
            res['kanayama'],
            '≤ 5 µs',
            res['adaptive_band'].median <= 5.0,
        ),
    ]


def bench_sim(smoke: bool = False) -> list[Figure]:
    sc = load_scenario('paper')
    if smoke:
        sc = dataclasses.replace(sc, duration_s=2.0)
    kan = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, law='kanayama'))
    steps = int(round(sc.duration_s * sc.rate_hz)) + 1
    rounds = 3 if smoke else 9

    def rtf(scenario, fast_path=True):
        def measure():
            t0 = time.perf_counter()
            simulate(scenario, fast_path=fast_path)
            return scenario.duration_s / (time.perf_counter() - t0)

        return measure

    res = interleaved(
        {'adaptive': rtf(sc), 'kanayama': rtf(kan), 'general': rtf(sc, fast_path=False)}, rounds, '× real time'
    )
    per_step = Sample(tuple(sc.duration_s / v / steps * 1e6 for v in res['adaptive'].values), 'µs/step')
    per_step_k = Sample(tuple(kan.duration_s / v / steps * 1e6 for v in res['kanayama'].values), 'µs/step')
    # Targets: the issue "the simulator's speed back, with every model kept" (what the loop reached
    # before the timing and plant models entered the step); 10 000x is out of CPython's reach (notes).
    figs = [
        Figure(
            'simulate --scenario paper, real-time factor',
            res['adaptive'],
            'same loop with the Kanayama law',
            res['kanayama'],
            '≥ 1 000×',
            res['adaptive'].median >= 1_000,
        ),
        Figure(
            'simulate --scenario paper, ideal-base fast path',
            res['adaptive'],
            'general path, same scenario (fast_path=False)',
            res['general'],
        ),
        Figure('simulate --scenario paper, time per step', per_step, 'Kanayama', per_step_k),
    ]
    scalar_rate = Sample(tuple(steps / (sc.duration_s / v) for v in res['adaptive'].values), 'robot-steps/s')
    sizes = (1, 100, 1000) if smoke else (1, 100, 10_000)
    general = {}
    for n in sizes:
        spec = BatchSpec(
            np.full(n, 1.25),
            np.full(n, 3.5),
            np.tile([0.5, 0.4, 0.5], (n, 1)),
            np.full(n, 0.5),
            np.full(n, 0.6),
            duration_s=sc.duration_s,
        )

        def measure(spec=spec, n=n, fast_path=True):
            t0 = time.perf_counter()
            r = simulate_batch(spec, fast_path=fast_path)
            return n * r.steps / (time.perf_counter() - t0)

        reps = 1 if n >= 10_000 and smoke else 3
        both = interleaved({'fast': measure, 'general': lambda m=measure: m(fast_path=False)}, reps, 'robot-steps/s')
        s, general[n] = both['fast'], both['general']
        target, met = {
            100: ('≥ 10⁶ robot-steps/s', s.median >= 1e6),
            10_000: ('≥ 6 × 10⁶ robot-steps/s', s.median >= 6e6),
        }.get(n, ('', None))
        figs.append(Figure(f'batched simulate, N = {n}', s, 'scalar simulate', scalar_rate, target, met))
    n = sizes[-1]
    figs.append(
        Figure(
            f'batched simulate, N = {n}, ideal-base fast path',
            figs[-1].value,
            'general path, same batch (fast_path=False)',
            general[n],
        )
    )
    return figs
