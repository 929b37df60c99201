"""The tracking controller: a law, its estimates, saturation and wheel kinematics in one step.

This is the single code path that the simulator and the controller node both run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from unicycle_abc_ros.core.kinematics import saturate
from unicycle_abc_ros.core.laws import (
    LAW_NAMES,
    AdaptiveBacksteppingLaw,
    Estimates,
    KanayamaLaw,
    LawOutput,
)
from unicycle_abc_ros.core.schema import check_ranges, group, param
from unicycle_abc_ros.core.types import (
    EstimatorConfig,
    Gains,
    KanayamaGains,
    Limits,
    TrackingError,
    Twist2D,
    WheelGeometry,
    WheelSpeeds,
)
from unicycle_abc_ros.errors import ConfigError

_isfinite = math.isfinite

__all__ = ['ControlStep', 'ControllerConfig', 'TrackingController', 'config_from_dict', 'config_to_dict', 'make_law']


@dataclass(frozen=True)
class ControllerConfig:
    """Everything that defines a controller, validated as one set.

    ``law`` is one of :data:`~unicycle_abc_ros.core.laws.LAW_NAMES`:

    - ``adaptive``: the derived law in its singularity-safe form (the default);
    - ``adaptive_unguarded``: the derived law with the exact ``1/w_bar``, for research;
    - ``paper_printed``: Eq. 10 exactly as printed, for comparison only;
    - ``kanayama``: the baseline, which is given the reference twist.
    """

    law: str = param(
        'adaptive',
        choices=LAW_NAMES,
        doc='Control law. adaptive: the derived law, singularity-safe (default). adaptive_unguarded: exact 1/w_bar, '
        "raises at w_bar = 0 and the node brakes. kanayama: baseline that reads the reference's twist, so it needs "
        'v_r and omega_r on the reference topic. paper_printed: Eq. 10 as printed, for comparison only; it violates '
        'the Lyapunov identity.',
    )
    gains: Gains = group(Gains, doc='adaptive laws, paper Eqs. 6, 7, 10, 11')
    kanayama: KanayamaGains = group(KanayamaGains, doc='law: kanayama only')
    singularity_threshold: float = param(
        0.1,
        unit='rad/s',
        range='[1e-6, 10]',
        note='keep below |omega_r|',
        doc='|w_bar| [rad/s] below which 1/w_bar is replaced by a bounded C^1 cubic (law=adaptive). Above '
        "|omega_r|: the law never becomes the paper's law and the Lyapunov identity gains an extra term; too small: "
        'huge transient commands while w_bar crosses zero.',
    )
    estimator: EstimatorConfig = group(EstimatorConfig)
    limits: Limits = group(Limits)
    geometry: WheelGeometry = group(WheelGeometry, doc='TurtleBot3 Burger')

    def __post_init__(self) -> None:
        if self.law not in LAW_NAMES:
            msg = f'law must be one of {", ".join(LAW_NAMES)}; got {self.law!r}'
            raise ConfigError(msg)
        check_ranges(self)


def make_law(config: ControllerConfig) -> AdaptiveBacksteppingLaw | KanayamaLaw:
    """Build the law that ``config.law`` names."""
    if config.law == 'kanayama':
        return KanayamaLaw(config.kanayama)
    if config.law == 'adaptive_unguarded':
        return AdaptiveBacksteppingLaw(config.gains, singularity_threshold=0.0)
    variant = 'paper_printed' if config.law == 'paper_printed' else 'derived'
    return AdaptiveBacksteppingLaw(config.gains, singularity_threshold=config.singularity_threshold, variant=variant)


class ControlStep(NamedTuple):
    """What one control step produced."""

    command: Twist2D  # the twist to send, after limits
    wheels: WheelSpeeds  # [rad/s], wheel speeds of ``command``
    law: LawOutput  # the law's raw output, before limits
    estimates: Estimates  # the estimates the law used in this step
    scale: float  # saturation factor in [0, 1]
    saturated: bool
    adapted: bool  # whether the estimates were integrated in this step


class TrackingController:
    """Runs one law at a fixed period with zero-order hold and owns its estimates.

    Each :meth:`step` evaluates the law with the current estimates, limits the command by
    one common factor (curvature preserved), then integrates the estimates by forward Euler
    over ``dt``. Integration is skipped while the command is saturated (when
    ``estimator.freeze_when_saturated``) or the output is not finite, and the estimates are
    clipped to the estimator's bounds.
    """

    def __init__(self, config: ControllerConfig) -> None:
        self._config = config
        self._law = make_law(config)
        self._estimates = Estimates(config.estimator.v_hat0, config.estimator.omega_hat0)

    @property
    def config(self) -> ControllerConfig:
        return self._config

    @property
    def estimates(self) -> Estimates:
        return self._estimates

    @property
    def needs_reference_twist(self) -> bool:
        """Only the baseline may read the reference's twist."""
        return self._config.law == 'kanayama'

    def reconfigure(self, config: ControllerConfig) -> None:
        """Swap in a validated config, keeping the current estimates (clipped to new bounds)."""
        law = make_law(config)
        est = config.estimator
        v_hat, omega_hat = self._estimates
        self._config, self._law = config, law
        self._estimates = Estimates(
            min(max(v_hat, est.v_hat_min), est.v_hat_max),
            min(max(omega_hat, est.omega_hat_min), est.omega_hat_max),
        )

    def reset(self) -> None:
        """Return the estimates to their initial values."""
        est = self._config.estimator
        self._estimates = Estimates(est.v_hat0, est.omega_hat0)

    def step(self, error: TrackingError, dt: float, reference: Twist2D | None = None) -> ControlStep:
        """One control period of length ``dt`` [s]. Raises SingularityError for the unguarded law at w_bar = 0."""
        if not dt > 0.0:
            msg = f'dt must be > 0, got {dt!r}'
            raise ConfigError(msg)
        cfg = self._config
        est = self._estimates
        out = self._law.evaluate(error, est, reference)
        v, omega = out.v, out.omega
        sat = saturate(Twist2D(v, omega), cfg.limits, cfg.geometry)
        e = cfg.estimator
        adapt = _isfinite(v) and _isfinite(omega) and not (sat.saturated and e.freeze_when_saturated)
        if adapt:
            v_new = est.v_hat + dt * out.v_hat_dot
            w_new = est.omega_hat + dt * out.omega_hat_dot
            if _isfinite(v_new) and _isfinite(w_new):
                # min(max(x, lo), hi) with the same comparisons and no builtin calls (every step runs it).
                v_lo, v_hi, w_lo, w_hi = e.v_hat_min, e.v_hat_max, e.omega_hat_min, e.omega_hat_max
                v_new = v_lo if v_lo > v_new else v_new
                w_new = w_lo if w_lo > w_new else w_new
                self._estimates = Estimates(v_hi if v_hi < v_new else v_new, w_hi if w_hi < w_new else w_new)
            else:
                adapt = False
        return ControlStep(sat.twist, sat.wheels, out, est, sat.scale, sat.saturated, adapt)


def config_to_dict(config: ControllerConfig) -> dict:
    """A JSON-ready dict of ``config``; infinities become the string 'inf'."""
    from dataclasses import asdict

    def clean(obj):
        if isinstance(obj, dict):
            return {k: clean(v) for k, v in obj.items()}
        if isinstance(obj, float) and math.isinf(obj):
            return 'inf' if obj > 0 else '-inf'
        return obj

    return clean(asdict(config))


def config_from_dict(data: dict) -> ControllerConfig:
    """Inverse of :func:`config_to_dict`; raises ConfigError on unknown or invalid fields."""

    def num(v):
        return float(v) if isinstance(v, str) else v

    sub = {
        'gains': Gains,
        'kanayama': KanayamaGains,
        'estimator': EstimatorConfig,
        'limits': Limits,
        'geometry': WheelGeometry,
    }
    kwargs = {}
    try:
        for key, val in data.items():
            if key in sub:
                kwargs[key] = sub[key](**{k: (v if isinstance(v, bool) else num(v)) for k, v in val.items()})
            else:
                kwargs[key] = val
        return ControllerConfig(**kwargs)
    except TypeError as err:
        msg = f'invalid controller config: {err}'
        raise ConfigError(msg) from err
