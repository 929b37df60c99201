"""Gain tuning: CMA-ES over a law's gains, each generation one call of the batched simulator.

The problem (:class:`TuneProblem`): the gains of one law (adaptive: ``k1, k2, gamma_omega,
gamma_v`` and, on request, ``singularity_threshold``; Kanayama: ``kx, ky, ktheta``), searched as
``log10`` of the gain inside the ranges that :mod:`unicycle_abc_ros.parameters` declares, so a
tuned value is always one the controller node accepts. A candidate is scored over every training
start (seeded initial errors: the scenario's own and draws around it) on every plant variation
(the base profile and perturbed copies of it), all in one :func:`~unicycle_abc_ros.sim.batch.
simulate_batch` call: population x starts x plants robots.

Method: CMA-ES (Hansen), through ``cma`` (pycma), the reference implementation. Why: it is
population-based, so one generation is one batched simulation (the batch costs about the same
for 10 or 300 robots, the per-step Python overhead dominates); it needs no gradients (the
objective is a 30 s closed loop with saturating limits); it handles a handful of continuous,
differently scaled parameters by learning their covariance; and it is the standard
derivative-free method for this size of problem. ``cma`` is pure Python on numpy. Its
``ask``/``tell`` interface lets this module own the loop: ask a population, simulate it in one
batch, tell the penalised scores. pycma draws from numpy's global generator, seeded with
``seed + 1`` (pycma reads seed 0 as "from the clock"); nothing else here uses global state.

Aggregate: the objective of a candidate is the **mean** over its starts x plants of the
per-robot figure (``iae_position``: IAE of the true position error [m s]; ``max_position_after``:
the largest true position error after ``settle_from_s`` [m]). Constraints are **worst case**:
the largest peak over every start and plant.

Constraints: peak ``|u1|``, ``|u2|`` and true wheel speed must stay at or below the limits. The
tuning runs the controller *without* its own limits, so a peak is the raw demand; a candidate
within the limits never saturates on the training set, and the limits written next to the gains
then only act on starts outside it. Handling: a **penalty** in the search (``objective +
PENALTY * sum of relative excesses``, non-finite runs score ``FAIL``) and **rejection** in the
result (the best is the best *feasible* candidate, every peak <= its limit exactly; an
infeasible one is never returned). The batch reports no accelerations and no saturated fraction,
so neither is constrained in the search (the CLI checks the winner's command accelerations on one
:func:`~unicycle_abc_ros.sim.simulator.simulate` run, and rejects it, exit 1 and no parameter
file, where one is over its limit).

Limits (:func:`resolve_limits`): each one from the first that gives it, the ``--max-*`` option,
the base profile (:func:`effort_limits_of_base`, where finite), the scenario's ``effort_limits``.
A problem whose limits leave all of ``|u1|``, ``|u2|`` and wheel speed free is refused by the CLI:
its optimum runs to the edge of the parameter ranges (k2 = 100, a peak |u1| of 257 m/s on the paper
scenario), gains no base can use.

Overfitting guard: the best gains are re-scored on held-out starts (a separate seeded draw) on
every plant variation (:func:`score`), and the CLI reports both.

Ctrl-C: a ``KeyboardInterrupt`` inside a generation ends the search with the best feasible result
so far (``TuneResult.interrupted``); the generation in progress is dropped.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from unicycle_abc_ros.core.controller import ControllerConfig
from unicycle_abc_ros.core.types import Limits
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.sim.batch import BatchSpec, simulate_batch
from unicycle_abc_ros.sim.plant import CalibrationError, PlantConfig

__all__ = [
    'FAIL',
    'LAW_GAINS',
    'OBJECTIVES',
    'PARAMETER_NAMES',
    'PENALTY',
    'EffortLimits',
    'Scores',
    'Search',
    'TuneProblem',
    'TuneResult',
    'bounds_of',
    'draw_starts',
    'effort_limits_of_base',
    'minimise',
    'penalised',
    'plant_variations',
    'resolve_limits',
    'score',
    'start_gains',
    'tune',
]

#: Gains searched per law (``singularity_threshold`` is added for the adaptive law on request).
LAW_GAINS = {'adaptive': ('k1', 'k2', 'gamma_omega', 'gamma_v'), 'kanayama': ('kx', 'ky', 'ktheta')}
#: Gain -> the controller parameter that carries it (the schema in core, config/controller.yaml).
PARAMETER_NAMES = {
    'k1': 'gains.k1', 'k2': 'gains.k2', 'gamma_omega': 'gains.gamma_omega', 'gamma_v': 'gains.gamma_v',
    'singularity_threshold': 'singularity_threshold',
    'kx': 'kanayama.kx', 'ky': 'kanayama.ky', 'ktheta': 'kanayama.ktheta',
}  # fmt: skip
#: Objectives: the per-robot BatchResult figure that is averaged.
OBJECTIVES = {'iae_position': 'iae_true_position', 'max_position_after': 'true_max_pos_error_after'}
PENALTY = 100.0  # objective units per unit of relative constraint excess (0.01 = 1 % over a limit)
FAIL = 1e6  # score of a candidate with a non-finite run

_EFFORTS = ('linear', 'angular', 'wheel')  # the peaks that are constrained, in this order


@dataclass(frozen=True)
class EffortLimits:
    """Limits on the peaks of a closed loop; ``inf``: unconstrained. Accelerations are checked, not searched."""

    max_linear: float = math.inf  # [m/s], peak |u1|
    max_angular: float = math.inf  # [rad/s], peak |u2|
    max_wheel: float = math.inf  # [rad/s], peak true wheel speed
    max_accel_linear: float = math.inf  # [m/s^2], of the command series (post-check only)
    max_accel_angular: float = math.inf  # [rad/s^2]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            val = getattr(self, f.name)
            if isinstance(val, bool) or not (isinstance(val, (int, float)) and val > 0 and not math.isnan(val)):
                msg = f'{f.name} must be a number > 0 (inf: unconstrained), got {val!r}'
                raise ConfigError(msg)

    def peaks(self) -> np.ndarray:
        return np.array([self.max_linear, self.max_angular, self.max_wheel])

    def limits_a_peak(self) -> bool:
        """Whether any of peak |u1|, |u2|, wheel speed is limited (accelerations are only checked)."""
        return bool(np.isfinite(self.peaks()).any())

    def controller_limits(self) -> Limits:
        """The limits written next to the tuned gains (they act only outside the training set)."""
        return Limits(self.max_linear, self.max_angular, self.max_wheel)


def effort_limits_of_base(plant: PlantConfig) -> EffortLimits:
    """A base's limits: its hard ``limits`` and speed limiter; the wheel limit, if the base has none,
    from its geometry (the wheel speed of driving straight at the speed limit, ``v_max / r``)."""

    def sym(a: float, b: float) -> float:
        return min(abs(a), abs(b))

    lin, ang = plant.linear_limiter, plant.angular_limiter
    max_linear = min(plant.limits.max_linear, sym(lin.max_velocity, lin.min_velocity))
    max_angular = min(plant.limits.max_angular, sym(ang.max_velocity, ang.min_velocity))
    max_wheel = plant.limits.max_wheel
    if math.isinf(max_wheel) and math.isfinite(max_linear):
        max_wheel = max_linear / plant.geometry.wheel_radius
    return EffortLimits(
        max_linear,
        max_angular,
        max_wheel,
        sym(lin.max_acceleration, lin.min_acceleration),
        sym(ang.max_acceleration, ang.min_acceleration),
    )


def resolve_limits(
    options: Mapping[str, float | None], base: EffortLimits, scenario: EffortLimits
) -> tuple[EffortLimits, dict[str, str]]:
    """Each limit from the first that gives it: ``options`` (the ``--max-*`` values, ``None``: not
    given), the ``base`` where finite, the ``scenario``'s ``effort_limits``. Returns the limits and,
    per field, where each came from (``option``, ``base``, ``scenario`` or ``none``)."""
    values, sources = {}, {}
    for f in dataclasses.fields(EffortLimits):
        opt, b, sc = options.get(f.name), getattr(base, f.name), getattr(scenario, f.name)
        if opt is not None:
            values[f.name], sources[f.name] = opt, 'option'
        elif math.isfinite(b):
            values[f.name], sources[f.name] = b, 'base'
        else:
            values[f.name], sources[f.name] = sc, 'scenario' if math.isfinite(sc) else 'none'
    return EffortLimits(**values), sources


def plant_variations(
    base: PlantConfig, radius_error: float = 0.01, latency_s: float = 0.02
) -> list[tuple[str, PlantConfig]]:
    """The base and perturbed copies: both wheel radii +-``radius_error``, odometry ``latency_s`` later.

    A radius error makes odometry drift from the truth by the same amount whatever the gains (the
    controller tracks odometry), so it adds a nearly constant share to a true-error objective; it
    is there to reject gains that only work on an exactly calibrated base. The batched controller
    runs without latency compensation (batch.py), so the latency copy is the uncompensated case.
    """
    out = [('nominal', base)]
    if radius_error:
        for sign, label in ((1.0, '+'), (-1.0, '-')):
            c = base.calibration_error
            err = CalibrationError(
                c.left_radius + sign * radius_error, c.right_radius + sign * radius_error, c.separation
            )
            out.append((f'radius {label}{radius_error:.0%}', dataclasses.replace(base, calibration_error=err)))
    if latency_s:
        odo = dataclasses.replace(base.odometry, latency=base.odometry.latency + latency_s)
        out.append((f'odometry latency +{latency_s * 1e3:g} ms', dataclasses.replace(base, odometry=odo)))
    return out


def draw_starts(
    nominal: Sequence[float], n: int, spread: Sequence[float], rng: np.random.Generator, *, include_nominal: bool = True
) -> np.ndarray:
    """``n`` initial errors (x_e [m], y_e [m], theta_e [rad]): the nominal one first (if asked),
    then uniform draws in ``nominal +- spread``."""
    nominal = np.asarray(nominal, dtype=float)
    k = n - 1 if include_nominal else n
    draws = nominal + rng.uniform(-1.0, 1.0, (max(k, 0), 3)) * np.asarray(spread, dtype=float)
    return np.vstack([nominal[None, :], draws]) if include_nominal else draws


@dataclass(frozen=True)
class TuneProblem:
    """One tuning problem: which gains, over which starts and plants, against which limits."""

    law: str  # adaptive | kanayama
    names: tuple[str, ...]  # the searched gains, in the order of a candidate vector
    x0: np.ndarray  # log10 of the start gains
    lower: np.ndarray  # log10 bounds, from the declared parameter ranges
    upper: np.ndarray
    controller: ControllerConfig  # everything not searched (estimator, fixed gains, geometry)
    v_r: float  # [m/s]
    omega_r: float  # [rad/s]
    starts: np.ndarray  # (S, 3) training initial errors
    holdout: np.ndarray  # (H, 3) held-out initial errors
    plants: tuple[tuple[str, PlantConfig], ...]
    limits: EffortLimits = field(default_factory=EffortLimits)
    limit_sources: Mapping[str, str] = field(default_factory=dict)  # per limit: option | base | scenario | none
    objective: str = 'iae_position'
    rate_hz: float = 100.0
    duration_s: float = 30.0
    settle_from_s: float = 8.0

    def __post_init__(self) -> None:
        if self.law not in LAW_GAINS:
            msg = f'tune supports the laws {", ".join(LAW_GAINS)}, got {self.law!r}'
            raise ConfigError(msg)
        if self.objective not in OBJECTIVES:
            msg = f'unknown objective {self.objective!r}; one of {", ".join(OBJECTIVES)}'
            raise ConfigError(msg)
        d = len(self.names)
        if any(np.shape(a) != (d,) for a in (self.x0, self.lower, self.upper)) or not np.all(self.lower < self.upper):
            msg = f'x0, lower and upper must have {d} entries with lower < upper'
            raise ConfigError(msg)

    def gains_of(self, x: np.ndarray) -> dict[str, float]:
        """Candidate vector (log10) -> gains, clipped to the bounds."""
        x = np.clip(np.asarray(x, dtype=float), self.lower, self.upper)
        return {name: float(10.0**xi) for name, xi in zip(self.names, x, strict=True)}

    def config_of(self, gains: dict[str, float]) -> ControllerConfig:
        """The controller config with these gains and the effort limits (validated by core)."""
        c = self.controller
        g = {k: v for k, v in gains.items() if k in ('k1', 'k2', 'gamma_omega', 'gamma_v')}
        kg = {k: v for k, v in gains.items() if k in ('kx', 'ky', 'ktheta')}
        return dataclasses.replace(
            c,
            law=self.law,
            gains=dataclasses.replace(c.gains, **g),
            kanayama=dataclasses.replace(c.kanayama, **kg),
            singularity_threshold=gains.get('singularity_threshold', c.singularity_threshold),
            limits=self.limits.controller_limits(),
        )


class Scores(NamedTuple):
    """Per-candidate scores of one population (P candidates)."""

    objective: np.ndarray  # (P,), mean over starts x plants; inf if any run was non-finite
    violation: np.ndarray  # (P,), sum of relative excesses over the limits; 0: feasible
    peaks: np.ndarray  # (P, 3): worst peak |u1| [m/s], |u2| [rad/s], wheel [rad/s]


def score(problem: TuneProblem, x: np.ndarray, starts: np.ndarray | None = None) -> Scores:
    """Simulate the candidates ``x`` (P, d) (log10 gains) over ``starts`` (default: the training
    set) x every plant variation, in one batch."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    starts = problem.starts if starts is None else np.asarray(starts, dtype=float)
    p, s, v = len(x), len(starts), len(problem.plants)
    per = s * v  # robots per candidate: plant-major, then start
    gains = np.clip(x, problem.lower, problem.upper)
    cfg = problem.controller
    arrays = {name: np.repeat(10.0 ** gains[:, i], per) for i, name in enumerate(problem.names)}
    fixed = {
        'k1': cfg.gains.k1, 'k2': cfg.gains.k2, 'gamma_omega': cfg.gains.gamma_omega, 'gamma_v': cfg.gains.gamma_v,
        'singularity_threshold': cfg.singularity_threshold,
        'kx': cfg.kanayama.kx, 'ky': cfg.kanayama.ky, 'ktheta': cfg.kanayama.ktheta,
    }  # fmt: skip
    n = p * per
    g = {k: arrays.get(k, np.full(n, val)) for k, val in fixed.items()}
    spec = BatchSpec(
        g['k1'],
        g['k2'],
        np.tile(starts, (p * v, 1)),
        np.full(n, problem.v_r),
        np.full(n, problem.omega_r),
        law=problem.law,
        singularity_threshold=g['singularity_threshold'],
        rate_hz=problem.rate_hz,
        duration_s=problem.duration_s,
        settle_from_s=problem.settle_from_s,
        gamma_omega=g['gamma_omega'],
        gamma_v=g['gamma_v'],
        estimator=cfg.estimator,
        limits=Limits(),
        geometry=cfg.geometry,
        kx=g['kx'],
        ky=g['ky'],
        ktheta=g['ktheta'],
        plant=[pc for _ in range(p) for _, pc in problem.plants for _ in range(s)],
    )
    res = simulate_batch(spec)
    fig = getattr(res, OBJECTIVES[problem.objective]).reshape(p, per)
    finite = res.finite.reshape(p, per).all(axis=1)
    objective = np.where(finite, fig.mean(axis=1), np.inf)
    peaks = np.column_stack(
        [
            res.peak_abs_v.reshape(p, per).max(axis=1),
            res.peak_abs_omega.reshape(p, per).max(axis=1),
            res.peak_abs_wheel.reshape(p, per).max(axis=1),
        ]
    )
    lim = problem.limits.peaks()
    # Relative excess, at least eps where a peak is over its limit (or NaN): feasible (0) means
    # peak <= limit exactly, even where peak / limit rounds to 1.
    excess = np.where(peaks <= lim, 0.0, np.maximum(peaks / lim - 1.0, np.finfo(float).eps))
    violation = np.where(finite, np.nan_to_num(excess, nan=np.inf).sum(axis=1), np.inf)
    return Scores(objective, violation, peaks)


def penalised(scores: Scores) -> np.ndarray:
    """What CMA-ES minimises: the objective, plus PENALTY per unit relative excess; FAIL if non-finite."""
    f = scores.objective + PENALTY * scores.violation
    return np.where(np.isfinite(f), f, FAIL)


@dataclass
class Search:
    """The outcome of :func:`minimise`: the best feasible point and the convergence history."""

    x: np.ndarray | None = None  # best feasible candidate (log10); None if none was feasible
    objective: float = math.inf
    peaks: np.ndarray | None = None
    evaluations: int = 0
    generations: int = 0
    interrupted: bool = False
    stop: str = ''
    history: list[tuple[int, float, float]] = field(
        default_factory=list
    )  # (evaluations, best feasible, generation best penalised)
    wall_s: float = 0.0


def minimise(
    evaluate: Callable[[np.ndarray], Scores],
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    sigma0: float = 0.3,
    budget: int = 600,
    popsize: int = 12,
    seed: int = 0,
    progress: Callable[[Search, float, float], None] | None = None,
) -> Search:
    """CMA-ES ask/tell: each generation is one ``evaluate`` call on the whole population (P, d).

    Stops after ``budget`` evaluations (rounded up to whole generations) or when CMA-ES stops;
    a ``KeyboardInterrupt`` from ``evaluate`` stops it with the best so far.
    """
    import cma

    opts = {
        'bounds': [list(map(float, lower)), list(map(float, upper))], 'popsize': int(popsize),
        'seed': int(seed) + 1, 'verbose': -9, 'maxfevals': int(budget), 'tolfun': 1e-9, 'tolx': 1e-6,
    }  # fmt: skip
    es = cma.CMAEvolutionStrategy(list(map(float, x0)), float(sigma0), opts)
    out = Search()
    t0 = time.perf_counter()
    try:
        while out.evaluations < budget and not es.stop():
            xs = es.ask()
            pop = np.asarray(xs)
            s = evaluate(pop)
            f = penalised(s)
            es.tell(xs, f.tolist())
            out.evaluations += len(pop)
            out.generations += 1
            feasible = np.isfinite(s.objective) & (s.violation == 0.0)
            if feasible.any():
                i = int(np.argmin(np.where(feasible, s.objective, np.inf)))
                if s.objective[i] < out.objective:
                    out.x, out.objective, out.peaks = pop[i].copy(), float(s.objective[i]), s.peaks[i].copy()
            out.history.append((out.evaluations, out.objective, float(f.min())))
            if progress is not None:
                progress(out, float(f.min()), float(es.sigma))
        out.stop = 'budget' if out.evaluations >= budget else ', '.join(es.stop())
    except KeyboardInterrupt:
        out.interrupted, out.stop = True, 'interrupted (Ctrl-C): best so far'
    out.wall_s = time.perf_counter() - t0
    return out


@dataclass
class TuneResult:
    problem: TuneProblem
    search: Search
    gains: dict[str, float] | None  # best feasible gains; None if none was feasible
    start_scores: Scores  # the start gains (x0) on the training set
    holdout: Scores | None  # the best gains on the held-out starts
    start_holdout: Scores | None  # the start gains on the held-out starts


def tune(
    problem: TuneProblem,
    *,
    budget: int = 600,
    popsize: int = 12,
    seed: int = 0,
    sigma0: float = 0.3,
    evaluate: Callable[[np.ndarray], Scores] | None = None,
    progress: Callable[[Search, float, float], None] | None = None,
) -> TuneResult:
    """Tune ``problem``; score the start and best gains on the held-out starts."""
    evaluate = evaluate or (lambda x: score(problem, x))
    start = score(problem, problem.x0[None, :])
    search = minimise(
        evaluate,
        problem.x0,
        problem.lower,
        problem.upper,
        sigma0=sigma0,
        budget=budget,
        popsize=popsize,
        seed=seed,
        progress=progress,
    )
    gains = None if search.x is None else problem.gains_of(search.x)
    holdout = start_holdout = None
    if len(problem.holdout):
        both = np.vstack([problem.x0] + ([search.x] if search.x is not None else []))
        s = score(problem, both, problem.holdout)
        start_holdout = Scores(*(a[:1] for a in s))
        holdout = Scores(*(a[1:] for a in s)) if search.x is not None else None
    return TuneResult(problem, search, gains, start, holdout, start_holdout)


def start_gains(config: ControllerConfig, names: Sequence[str]) -> np.ndarray:
    values = {
        **dataclasses.asdict(config.gains),
        **dataclasses.asdict(config.kanayama),
        'singularity_threshold': config.singularity_threshold,
    }
    return np.log10(np.array([values[n] for n in names], dtype=float))


def bounds_of(names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """log10 bounds of the gains: the ranges the controller declares (core.schema, unicycle_abc_ros.parameters)."""
    from unicycle_abc_ros import parameters as params  # lazy: the schema imports the plant

    ranges = {s.name: s.range for s in params.controller_specs()}
    lo = np.array([math.log10(ranges[PARAMETER_NAMES[n]][0]) for n in names])
    hi = np.array([math.log10(ranges[PARAMETER_NAMES[n]][1]) for n in names])
    return lo, hi
