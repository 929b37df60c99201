"""The ``tune`` benchmark: a full ``tune --scenario paper`` against its evaluator's floor.

The floor is the batched simulator alone: as many ``simulate_batch`` calls of a population's robots
(popsize x starts x the tuner's plant variations: ideal, wheel radius +-1 %, odometry 20 ms late) as the
run has generations, measured in the same run. Their ratio is the
tuner's own cost (CMA-ES, bookkeeping, the held-out scoring and the figures at the end).
"""

from __future__ import annotations

import contextlib
import io
import tempfile
import time

import numpy as np

from unicycle_abc_ros.bench.stats import Figure, Sample
from unicycle_abc_ros.sim.batch import BatchSpec, simulate_batch
from unicycle_abc_ros.sim.plant import PlantConfig
from unicycle_abc_ros.sim.tune import plant_variations

__all__ = ['bench_tune']

_POPSIZE, _STARTS, _PLANTS = 12, 6, 4  # tune's defaults


def bench_tune(smoke: bool = False) -> list[Figure]:
    from unicycle_abc_ros.cli.tune import main as tune_main

    budget, duration = (24, 5.0) if smoke else (600, 30.0)
    argv = ['--scenario', 'paper', '--budget', str(budget), '--duration', str(duration)]
    if smoke:
        argv += ['--starts', '2', '--holdout', '2']
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            code = tune_main([*argv, '--out', out])
        wall = time.perf_counter() - t0
    if code != 0:
        msg = f'tune exited with {code}'
        raise RuntimeError(msg)
    generations = -(-budget // _POPSIZE)
    starts = 2 if smoke else _STARTS
    n = _POPSIZE * starts * _PLANTS
    plants = [pc for _ in range(_POPSIZE) for _, pc in plant_variations(PlantConfig()) for _ in range(starts)]
    spec = BatchSpec(
        np.full(n, 1.25),
        np.full(n, 3.5),
        np.tile([0.5, 0.4, 0.5], (n, 1)),
        np.full(n, 0.5),
        np.full(n, 0.6),
        duration_s=duration,
        plant=plants,
    )
    t0 = time.perf_counter()
    simulate_batch(spec)
    floor = (time.perf_counter() - t0) * generations
    return [
        Figure(
            f'tune --scenario paper (defaults: {budget} evaluations, {generations} generations of {n} robots), wall time',
            Sample((wall,), 's'),
            f'{generations} x simulate_batch of {n} robots (the evaluator alone)',
            Sample((floor,), 's'),
            # The issue "the simulator's speed back": a full default run within a minute.
            '≤ 60 s' if not smoke else '',
            wall <= 60.0 if not smoke else None,
        )
    ]
