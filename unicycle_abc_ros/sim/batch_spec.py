"""What a batch of closed loops is: :class:`BatchSpec` (N robots), :class:`BatchResult` (their figures).

:func:`scenario_batch` builds the batch of a scenario; :func:`~unicycle_abc_ros.sim.batch.
simulate_batch` runs one (its module docstring describes the model).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np

from unicycle_abc_ros.core.controller import ControllerConfig, estimate_bounds
from unicycle_abc_ros.core.laws import LAW_NAMES
from unicycle_abc_ros.core.limiter import SpeedLimits
from unicycle_abc_ros.core.timing import TimingConfig
from unicycle_abc_ros.core.types import EstimatorConfig, KanayamaGains, Limits, WheelGeometry
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.sim.plant_config import PlantConfig

__all__ = ['BATCH_COLUMNS', 'BATCH_LAWS', 'BatchResult', 'BatchSpec', 'scenario_batch']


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


#: The laws the batch runs: all but composite, whose reference estimator is scalar.
BATCH_LAWS = tuple(law for law in LAW_NAMES if law != 'composite')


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
    law: str = 'adaptive'  # one of BATCH_LAWS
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
    # The controller's speed limiter (ControllerConfig's): one for all robots, or one per robot.
    linear_limiter: SpeedLimits | Sequence[SpeedLimits] = field(default_factory=SpeedLimits)
    angular_limiter: SpeedLimits | Sequence[SpeedLimits] = field(default_factory=SpeedLimits)
    kx: float | np.ndarray | None = None  # [1/s], per-robot Kanayama gains; None: kanayama.kx
    ky: float | np.ndarray | None = None  # [1/m^2]
    ktheta: float | np.ndarray | None = None  # [1/m]
    plant: PlantConfig | Sequence[PlantConfig] = field(default_factory=PlantConfig)
    # The controller's timing settings, defaults from core.timing.TimingConfig.
    latency_compensation: bool = TimingConfig.latency_compensation  # carry odometry from its stamp to the step time
    max_prediction_s: float = TimingConfig.max_prediction_s  # [s], with compensation, older odometry is stale
    input_timeout_s: float = TimingConfig.input_timeout_s  # [s], odometry stamped (or received) longer ago is stale
    steady_window_s: float = 10.0  # [s], the last window of the steady-state figures
    # A reference shared by every robot instead of the circle of v_r, omega_r (a leader followed,
    # sim.leader.follow_track): per step x_r, y_r, theta_r, v_r, omega_r, fresh (0: brake).
    reference_track: np.ndarray | None = None
    truth_track: np.ndarray | None = None  # per step, the true errors' yardstick pose (the leader at the follow time)
    start_pose: np.ndarray | None = None  # (N, 3): the robots' start poses; None: from initial_error

    def __post_init__(self) -> None:
        n = len(self.k1)
        shapes = {'k2': np.shape(self.k2), 'v_r': np.shape(self.v_r), 'omega_r': np.shape(self.omega_r)}
        if any(s != (n,) for s in shapes.values()) or np.shape(self.initial_error) != (n, 3):
            msg = f'batch arrays must all have N = {n} rows, got {shapes} and initial_error {np.shape(self.initial_error)}'
            raise ConfigError(msg)
        if self.law not in BATCH_LAWS:
            why = ' (composite runs on the reference estimator, which the batch lacks)' if self.law in LAW_NAMES else ''
            msg = f'the batch runs the laws {", ".join(BATCH_LAWS)}, got {self.law!r}{why}; simulate without --batch runs it'
            raise ConfigError(msg)
        self.gains()  # validates every gain
        self.timing()  # validates rate_hz and the timing settings
        w = self.steady_window_s
        if not (isinstance(w, (int, float)) and math.isfinite(w) and w > 0.0):
            msg = f'steady_window_s must be a finite number > 0, got {w!r}'
            raise ConfigError(msg)
        steps = int(round(self.duration_s * self.rate_hz)) + 1
        for name, cols in (('reference_track', 6), ('truth_track', 3)):
            track = getattr(self, name)
            if track is not None and np.shape(track) != (steps, cols):
                msg = f'{name} must have one row per step, ({steps}, {cols}); got {np.shape(track)}'
                raise ConfigError(msg)
        if self.start_pose is not None and np.shape(self.start_pose) != (n, 3):
            msg = f'start_pose must be (N, 3) = ({n}, 3), got {np.shape(self.start_pose)}'
            raise ConfigError(msg)
        if not isinstance(self.plant, PlantConfig) and len(self.plant) != n:
            msg = f'plant must be one PlantConfig or N = {n} of them, got {len(self.plant)}'
            raise ConfigError(msg)

    @property
    def n(self) -> int:
        return len(self.k1)

    def _limiters(self, which: str) -> list[SpeedLimits]:
        value = getattr(self, which)
        limiters = [value] * self.n if isinstance(value, SpeedLimits) else list(value)
        if len(limiters) != self.n or not all(isinstance(x, SpeedLimits) for x in limiters):
            msg = f'{which} must be one SpeedLimits or N = {self.n} of them'
            raise ConfigError(msg)
        return limiters

    def controller_limiters(self) -> tuple[Any, Any, bool]:
        """``(linear, angular, active)``: each bound of the controller's limiter as an (N,) array
        (what :func:`~unicycle_abc_ros.core.limiter.limit_speed` takes), and whether any is finite."""
        axes = []
        for which in ('linear_limiter', 'angular_limiter'):
            limiters = self._limiters(which)
            axes.append(
                SimpleNamespace(
                    **{f: np.array([getattr(x, f) for x in limiters]) for f in SpeedLimits.__dataclass_fields__}
                )
            )
        active = any(x.active for which in ('linear_limiter', 'angular_limiter') for x in self._limiters(which))
        return axes[0], axes[1], active

    def estimate_bounds(self) -> tuple[Any, Any, Any, Any]:
        """:func:`~unicycle_abc_ros.core.controller.estimate_bounds` per robot (floats where the
        controller's limiter is shared)."""
        cache: dict[tuple[SpeedLimits, SpeedLimits], tuple[float, float, float, float]] = {}
        for pair in zip(self._limiters('linear_limiter'), self._limiters('angular_limiter')):
            if pair not in cache:
                config = ControllerConfig(
                    estimator=self.estimator,
                    limits=self.limits,
                    geometry=self.geometry,
                    linear_limiter=pair[0],
                    angular_limiter=pair[1],
                )
                cache[pair] = estimate_bounds(config)
        if len(cache) == 1:
            return next(iter(cache.values()))
        rows = [cache[pair] for pair in zip(self._limiters('linear_limiter'), self._limiters('angular_limiter'))]
        return tuple(np.array(rows).T)

    def timing(self) -> TimingConfig:
        """The controller's timing settings, as the node's timing model takes them."""
        rate = self.rate_hz
        if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0.0):
            msg = f'rate_hz must be a finite number > 0, got {rate!r}'
            raise ConfigError(msg)
        return TimingConfig(
            step_s=1.0 / rate,
            input_timeout_s=self.input_timeout_s,
            latency_compensation=self.latency_compensation,
            max_prediction_s=self.max_prediction_s,
        )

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
        return np.column_stack(
            [
                s.k1,
                s.k2,
                s.initial_error,
                s.v_r,
                s.omega_r,
                self.final_error,
                self.final_estimates,
                self.max_pos_error_after,
                self.max_heading_error_after,
                self.peak_abs_v,
                self.peak_abs_omega,
                self.converged,
                self.finite,
                self.true_final_error,
                self.true_max_pos_error_after,
                self.true_max_heading_error_after,
                self.iae_true_position,
                self.peak_abs_wheel,
                self.true_steady_rms_position,
                self.braked_steps,
            ]
        )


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
    cfg = scenario.controller
    t = scenario.timing
    follows = cfg.follow.enabled and kind == 'leader'
    if follows:
        return _follow_batch(scenario, n, k1, k2, settle_from_s)
    if kind not in ('circle', 'line') or scenario.initial_pose is not None:
        msg = f'{scenario.name}: a batch needs a circle or line reference and an initial_error, or a leader to follow (it has {kind!r})'
        raise ConfigError(msg)
    if t.odom_delay_s or t.reference_delay_s:
        msg = f'{scenario.name}: a batch does not model link delays (timing.odom_delay_s, timing.reference_delay_s)'
        raise ConfigError(msg)
    if cfg.estimates_reference:
        msg = f'{scenario.name}: law {cfg.law} (reference_twist {cfg.reference_twist}) needs the reference estimator, which the batch lacks; simulate without --batch runs it'
        raise ConfigError(msg)
    e0 = np.tile(np.asarray(scenario.initial_error, dtype=float), (n, 1)) if initial_error is None else initial_error
    omega_r = 0.0 if kind == 'line' else float(ref.get('omega_r', 0.6))
    return BatchSpec(
        np.full(n, cfg.gains.k1) if k1 is None else np.asarray(k1, dtype=float),
        np.full(n, cfg.gains.k2) if k2 is None else np.asarray(k2, dtype=float),
        np.asarray(e0, dtype=float),
        np.full(n, float(ref.get('v_r', 0.5))),
        np.full(n, omega_r),
        law=cfg.law,
        singularity_threshold=cfg.singularity_threshold,
        rate_hz=scenario.rate_hz,
        duration_s=scenario.duration_s,
        settle_from_s=settle_from_s,
        gamma_omega=cfg.gains.gamma_omega,
        gamma_v=cfg.gains.gamma_v,
        estimator=cfg.estimator,
        kanayama=cfg.kanayama,
        limits=cfg.limits,
        geometry=cfg.geometry,
        linear_limiter=cfg.linear_limiter,
        angular_limiter=cfg.angular_limiter,
        plant=scenario.plant,
        latency_compensation=t.latency_compensation,
        max_prediction_s=t.max_prediction_s,
        input_timeout_s=t.input_timeout_s,
    )


def _follow_batch(scenario: Any, n: int, k1, k2, settle_from_s: float) -> BatchSpec:
    """``n`` followers of one leader: the follow reference computed once (``sim.leader.follow_track``)."""
    import dataclasses

    from unicycle_abc_ros.sim.leader import follow_track

    cfg = scenario.controller
    if cfg.law == 'composite':
        msg = f'{scenario.name}: law composite adapts corrections the batch lacks; simulate without --batch runs it'
        raise ConfigError(msg)
    if scenario.timing.odom_delay_s:
        msg = f'{scenario.name}: a batch does not model odometry delays (timing.odom_delay_s)'
        raise ConfigError(msg)
    track, truth = follow_track(scenario)
    spec = scenario_batch(dataclasses.replace(scenario, reference={'kind': 'circle'}, initial_pose=None,
                                              initial_error=(0.0, 0.0, 0.0), timing=dataclasses.replace(
                                                  scenario.timing, reference_delay_s=0.0),
                                              controller=dataclasses.replace(cfg, follow=dataclasses.replace(
                                                  cfg.follow, enabled=False), reference_twist='message')),
                          n, k1=k1, k2=k2, settle_from_s=settle_from_s)  # fmt: skip
    start = np.tile(np.asarray(scenario.robot_start(), dtype=float), (n, 1))
    return dataclasses.replace(spec, reference_track=track, truth_track=truth, start_pose=start)
