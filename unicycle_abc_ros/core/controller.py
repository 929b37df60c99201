"""The tracking controller: a law, its estimates, saturation and wheel kinematics in one step.

This is the single code path that the simulator and the controller node both run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from unicycle_abc_ros.core.follow import FollowConfig, LeaderFollower
from unicycle_abc_ros.core.kinematics import saturate, wheel_speeds
from unicycle_abc_ros.core.laws import (
    LAW_NAMES,
    NO_HEDGE,
    AdaptiveBacksteppingLaw,
    CompositeLaw,
    Estimates,
    Hedge,
    KanayamaLaw,
    LawOutput,
    hedge_rates,
    safe_inverse,
)
from unicycle_abc_ros.core.limiter import CONTROLLER_LIMITER, SpeedLimits, limit_speed
from unicycle_abc_ros.core.reference_estimation import (
    ReferenceEstimate,
    ReferenceEstimator,
    ReferenceEstimatorConfig,
    make_estimator,
)
from unicycle_abc_ros.core.schema import check_ranges, group, param
from unicycle_abc_ros.core.types import (
    CompositeGains,
    EstimatorConfig,
    Gains,
    KanayamaGains,
    Limits,
    Pose2D,
    TrackingError,
    Twist2D,
    WheelGeometry,
    WheelSpeeds,
)
from unicycle_abc_ros.errors import ConfigError

_isfinite = math.isfinite

__all__ = [
    'ControlStep',
    'ControllerConfig',
    'REFERENCE_TWISTS',
    'TrackingController',
    'config_from_dict',
    'config_to_dict',
    'braking_acceleration',
    'estimate_bounds',
    'make_law',
]


#: :attr:`ControllerConfig.reference_twist`'s choices.
REFERENCE_TWISTS = ('message', 'estimated')


@dataclass(frozen=True)
class ControllerConfig:
    """Everything that defines a controller, validated as one set.

    ``law`` is one of :data:`~unicycle_abc_ros.core.laws.LAW_NAMES`:

    - ``adaptive``: the derived law in its singularity-safe form (the default);
    - ``adaptive_unguarded``: the derived law with the exact ``1/w_bar``, for research;
    - ``paper_printed``: Eq. 10 exactly as printed, for comparison only;
    - ``composite``: velocity-free tracking of any reference (Kanayama's structure on the twist
      estimated from the reference's poses, with composite adaptation);
    - ``kanayama``: the baseline, given the reference's twist (``reference_twist: message``) or the
      estimated one (``reference_twist: estimated``).
    """

    law: str = param(
        'adaptive',
        choices=LAW_NAMES,
        doc='Control law. adaptive: the derived law, singularity-safe (default). adaptive_unguarded: exact 1/w_bar, '
        "raises at w_bar = 0 and the node brakes. kanayama: baseline that reads the reference's twist, so it needs "
        'v_r and omega_r on the reference topic (or reference_twist: estimated). composite: velocity-free tracking of '
        "any reference (lines, speed changes, stops) from the reference's poses alone. paper_printed: Eq. 10 as "
        'printed, for comparison only; it violates the Lyapunov identity.',
    )
    reference_twist: str = param(
        'message',
        choices=REFERENCE_TWISTS,
        doc="law: kanayama only. message: the reference message's own twist (the law is told v_r, omega_r). "
        "estimated: the reference estimator's twist, from the poses alone, the composite law's information.",
    )
    gains: Gains = group(Gains, doc='adaptive laws, paper Eqs. 6, 7, 10, 11')
    kanayama: KanayamaGains = group(KanayamaGains, doc='laws kanayama and composite')
    composite: CompositeGains = group(CompositeGains, doc='law: composite only')
    reference_estimator: ReferenceEstimatorConfig = group(
        ReferenceEstimatorConfig, doc="the reference's twist from its poses: law composite, kanayama estimated"
    )
    follow: FollowConfig = group(FollowConfig, doc='the reference is a leader: its path, a time gap behind')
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
    # The base's speed limiter, under the base profile's names: one profile configures both.
    linear_limiter: SpeedLimits = group(
        SpeedLimits, subs=CONTROLLER_LIMITER['linear'], doc="the base's, as in its profile; the command is shaped by it"
    )
    angular_limiter: SpeedLimits = group(SpeedLimits, subs=CONTROLLER_LIMITER['angular'])

    def __post_init__(self) -> None:
        if self.law not in LAW_NAMES:
            msg = f'law must be one of {", ".join(LAW_NAMES)}; got {self.law!r}'
            raise ConfigError(msg)
        if self.reference_twist not in REFERENCE_TWISTS:
            msg = f'reference_twist must be one of {", ".join(REFERENCE_TWISTS)}; got {self.reference_twist!r}'
            raise ConfigError(msg)
        check_ranges(self)

    @property
    def estimates_reference(self) -> bool:
        """Whether the law runs on the reference estimator's twist (never the message's)."""
        return self.law == 'composite' or (self.law == 'kanayama' and self.reference_twist == 'estimated')


def estimate_bounds(config: ControllerConfig) -> tuple[float, float, float, float]:
    """``(v_lo, v_hi, omega_lo, omega_hi)``: the estimator's bounds within what the base can drive.

    An estimate of the reference's speed beyond the base's top speed (the limiter's velocity
    bounds, the clip's ``max_linear``, ``max_wheel * r``) or top turn rate (``max_angular``,
    ``2 max_wheel r / b``) could never be driven, so it is never held: the defaults follow the
    base, and infinite limits leave the estimator's own bounds. The initial estimates are clipped
    into them too (a limit tightened at run time must not be refused for an ``v_hat0`` above it).
    """
    e, lim, g = config.estimator, config.limits, config.geometry
    lin, ang = config.linear_limiter, config.angular_limiter
    top_v = min(lim.max_linear, lim.max_wheel * g.wheel_radius)
    top_w = min(lim.max_angular, 2.0 * lim.max_wheel * g.wheel_radius / g.wheel_separation)
    return (
        max(e.v_hat_min, lin.min_velocity, -top_v),
        min(e.v_hat_max, lin.max_velocity, top_v),
        max(e.omega_hat_min, ang.min_velocity, -top_w),
        min(e.omega_hat_max, ang.max_velocity, top_w),
    )


def braking_acceleration(limiter: SpeedLimits) -> float:
    """[m/s^2] the smaller of a linear limiter's two acceleration bounds (inf: none), for the law's
    braking curve (:func:`~unicycle_abc_ros.core.laws.braking_feedback`)."""
    return min(limiter.max_acceleration, -limiter.min_acceleration)


def make_law(config: ControllerConfig) -> AdaptiveBacksteppingLaw | KanayamaLaw | CompositeLaw:
    """Build the law that ``config.law`` names; the adaptive laws brake within the base's acceleration."""
    if config.law == 'kanayama':
        return KanayamaLaw(config.kanayama)
    if config.law == 'composite':
        return CompositeLaw(config.kanayama, config.composite)
    a = braking_acceleration(config.linear_limiter)
    if config.law == 'adaptive_unguarded':
        return AdaptiveBacksteppingLaw(config.gains, singularity_threshold=0.0, max_acceleration=a)
    variant = 'paper_printed' if config.law == 'paper_printed' else 'derived'
    return AdaptiveBacksteppingLaw(
        config.gains, singularity_threshold=config.singularity_threshold, variant=variant, max_acceleration=a
    )


class ControlStep(NamedTuple):
    """What one control step produced."""

    command: Twist2D  # the twist to send, after limits
    wheels: WheelSpeeds  # [rad/s], wheel speeds of ``command``
    law: LawOutput  # the law's raw output, before limits
    estimates: Estimates  # the estimates the law used in this step
    scale: float  # the clip's factor in [0, 1]
    saturated: bool  # a limit acted: the clip, or the speed limiter shaped the command
    adapted: bool  # whether the estimates were integrated in this step


class TrackingController:
    """Runs one law at a fixed period with zero-order hold and owns its estimates.

    Each :meth:`step` evaluates the law with the current estimates, limits the command by one
    common factor (curvature kept, ``limits``), shapes it with the base's speed limiter
    (``linear_limiter``, ``angular_limiter``, against the commands :meth:`sent` noted), so that
    the command published is what the base will do, then integrates the estimates by forward
    Euler over ``dt``. While a limit keeps the command from the base, ``estimator.anti_windup``
    decides what the estimates do (``hedge``: :func:`~unicycle_abc_ros.core.laws.hedge_rates`);
    they are clipped to :func:`estimate_bounds`, and held when the output is not finite.
    """

    def __init__(self, config: ControllerConfig) -> None:
        self._config = config
        self._law = make_law(config)
        self._estimates: Estimates = NO_ESTIMATES
        self._hedge = NO_HEDGE
        self._sent = (_STILL, _STILL)  # the last two commands sent, newest first (the limiter's queue)
        self._reference_estimator: ReferenceEstimator | None = None
        self._estimator_config: ReferenceEstimatorConfig | None = None
        self._follower: LeaderFollower | None = None
        self._setup()
        self.reset()

    def _setup(self) -> None:
        cfg = self._config
        self._bounds = estimate_bounds(cfg)
        self._shapes = cfg.linear_limiter.active or cfg.angular_limiter.active
        law = self._law
        self._hedges = cfg.estimator.anti_windup == 'hedge' and isinstance(law, AdaptiveBacksteppingLaw)
        # The composite law has no hedge of its own (its errors' response to a shortfall is not derived):
        # it holds its corrections while limited, unless anti_windup is off.
        self._freezes = cfg.estimator.anti_windup == 'freeze' or (
            isinstance(law, CompositeLaw) and cfg.estimator.anti_windup == 'hedge'
        )
        if cfg.follow.enabled:
            # The follow time's centred fit replaces the estimator (core.follow): the leader's samples on
            # both sides of it are known, so its twist carries no lag.
            told = cfg.law == 'kanayama' and cfg.reference_twist == 'message'  # the baseline told the twist
            if self._follower is None:
                self._follower = LeaderFollower(cfg.follow, told_twist=told)
            else:  # a parameter change keeps the leader's samples and the follow time
                self._follower.reconfigure(cfg.follow, told_twist=told)
            self._reference_estimator, self._estimator_config = None, None
        elif cfg.estimates_reference:
            self._follower = None
            if self._estimator_config != cfg.reference_estimator:
                self._reference_estimator = make_estimator(cfg.reference_estimator)
                self._estimator_config = cfg.reference_estimator
        else:
            self._reference_estimator, self._estimator_config, self._follower = None, None, None
        self._eps = law.singularity_threshold if isinstance(law, AdaptiveBacksteppingLaw) else 0.0
        # Asked at every step (core.loop.track): decided once per config.
        self._told = cfg.law == 'kanayama' and cfg.reference_twist == 'message'
        self._filters = cfg.law == 'composite'
        # Laws whose evaluation takes a reference twist; the adaptive laws never do.
        self._twisted = cfg.law in ('kanayama', 'composite')
        self._accel = braking_acceleration(cfg.linear_limiter)

    @property
    def config(self) -> ControllerConfig:
        return self._config

    @property
    def estimates(self) -> Estimates:
        return self._estimates

    @property
    def hedge(self) -> Hedge:
        """The part of the errors the limits caused, taken out of the adaptation (zero if never limited)."""
        return self._hedge

    @property
    def needs_reference_twist(self) -> bool:
        """Only the baseline, told the twist (``reference_twist: message``), reads the reference's twist."""
        return self._told

    @property
    def has_singularity_band(self) -> bool:
        """Whether the law divides by ``w_bar`` (the adaptive laws): its steps can lie in the band."""
        return isinstance(self._law, AdaptiveBacksteppingLaw)

    @property
    def estimates_reference(self) -> bool:
        """Whether the law runs on the reference estimator (:meth:`observe_reference`)."""
        return self._reference_estimator is not None

    @property
    def follower(self) -> LeaderFollower | None:
        """The leader follower (``follow.enabled``): it turns the leader's samples into the step's reference."""
        return self._follower

    @property
    def takes_twist(self) -> bool:
        """Whether the law is given a reference twist (kanayama, composite); the adaptive laws estimate theirs."""
        return self._twisted

    @property
    def filters_reference(self) -> bool:
        """Whether the law compares against the estimator's filtered pose (composite) or the message's."""
        return self._filters

    def observe_reference(self, pose: Pose2D, stamp_ns: int) -> ReferenceEstimate | None:
        """Feed a reference pose to the estimator (a stamp not newer than the last is ignored); the belief."""
        est = self._reference_estimator
        if est is None:
            return None
        est.update(pose, stamp_ns)
        return est.estimate()

    def reference_estimate(self) -> ReferenceEstimate | None:
        """The estimator's belief about the reference; None without an estimator or before a sample."""
        est = self._reference_estimator
        return None if est is None else est.estimate()

    def reconfigure(self, config: ControllerConfig) -> None:
        """Swap in a validated config, keeping the current estimates (clipped to new bounds)."""
        law = make_law(config)
        v_hat, omega_hat = self._estimates
        switched = (config.law == 'composite') != (self._config.law == 'composite')  # corrections vs estimates
        self._config, self._law = config, law
        self._setup()
        if switched:
            self.reset()
            return
        v_lo, v_hi, w_lo, w_hi = self._bounds
        self._estimates = Estimates(min(max(v_hat, v_lo), v_hi), min(max(omega_hat, w_lo), w_hi))
        if not self._hedges:
            self._hedge = NO_HEDGE

    def reset(self) -> None:
        """Return the estimates to their initial values (the base's motion, :meth:`sent`, is kept)."""
        est = self._config.estimator
        v_lo, v_hi, w_lo, w_hi = self._bounds
        if self._config.law == 'composite':  # corrections of the estimated twist, none at first
            self._estimates = NO_ESTIMATES
        else:
            self._estimates = Estimates(min(max(est.v_hat0, v_lo), v_hi), min(max(est.omega_hat0, w_lo), w_hi))
        self._hedge = NO_HEDGE
        if self._reference_estimator is not None:
            self._reference_estimator.reset()
        if self._follower is not None:
            self._follower.reset()

    def sent(self, command: Twist2D) -> None:
        """Note the command published (a brake too): the speed limiter shapes against the last two."""
        self._sent = (command, self._sent[0])

    def shape(self, command: Twist2D, period: float) -> Twist2D:
        """``command`` through the base's speed limiter, after the last two commands :meth:`sent`."""
        if not self._shapes:
            return command
        (v0, w0), (v1, w1) = self._sent
        cfg = self._config
        return Twist2D(
            limit_speed(command.v, v0, v1, period, cfg.linear_limiter),
            limit_speed(command.omega, w0, w1, period, cfg.angular_limiter),
        )

    def brake(self, period: float) -> tuple[Twist2D, WheelSpeeds]:
        """The command that stops the robot, as fast as the base's limits allow, and its wheel speeds."""
        command = self.shape(_STILL, period)
        if command == _STILL:
            return _STILL, _STILL_WHEELS
        return command, wheel_speeds(command, self._config.geometry)

    def step(
        self, error: TrackingError, dt: float, reference: Twist2D | None = None, period: float | None = None
    ) -> ControlStep:
        """One control period: ``dt`` [s] integrates the estimates, ``period`` [s] (default ``dt``) is the
        speed limiter's update period. Raises SingularityError for the unguarded law at w_bar = 0."""
        if not dt > 0.0:
            msg = f'dt must be > 0, got {dt!r}'
            raise ConfigError(msg)
        cfg = self._config
        est = self._estimates
        hedge = self._hedge
        out = self._law.evaluate(error, est, reference, hedge)
        v, omega = out.v, out.omega
        sat = saturate(Twist2D(v, omega), cfg.limits, cfg.geometry)
        command, wheels, limited = sat.twist, sat.wheels, sat.saturated
        if self._shapes:
            command = self.shape(command, dt if period is None else period)
            if command != sat.twist:
                wheels, limited = wheel_speeds(command, cfg.geometry), True
        adapt = _isfinite(v) and _isfinite(omega) and not (limited and self._freezes)
        if adapt:
            v_new = est.v_hat + dt * out.v_hat_dot
            w_new = est.omega_hat + dt * out.omega_hat_dot
            if _isfinite(v_new) and _isfinite(w_new):
                # min(max(x, lo), hi) with the same comparisons and no builtin calls (every step runs it).
                v_lo, v_hi, w_lo, w_hi = self._bounds
                v_new = v_lo if v_lo > v_new else v_new
                w_new = w_lo if w_lo > w_new else w_new
                self._estimates = Estimates(v_hi if v_hi < v_new else v_new, w_hi if w_hi < w_new else w_new)
                if self._hedges and (limited or hedge is not NO_HEDGE):
                    self._hedge = self._hedged(error, est, out, v - command.v, omega - command.omega, dt)
            else:
                adapt = False
        if (self._reference_estimator is not None or self._follower is not None) and reference is not None:
            # What the law drove on: the estimated twist (plus the composite law's corrections).
            est = (
                Estimates(reference.v + est.v_hat, reference.omega + est.omega_hat)
                if cfg.law == 'composite'
                else (Estimates(*reference))
            )
        return ControlStep(command, wheels, out, est, sat.scale, limited, adapt)

    def _hedged(self, error: TrackingError, est: Estimates, out: LawOutput, d_v: float, d_w: float, dt: float) -> Hedge:
        """The hedge one Euler step on, driven by the shortfall ``(d_v, d_w)``; NO_HEDGE once it has decayed."""
        g = self._config.gains
        th = error.theta_e
        psi, dpsi = safe_inverse(out.w_bar, self._eps)
        h = self._hedge
        s, c = math.sin(th), math.cos(th)
        rates = hedge_rates(
            h, d_v, d_w, error.x_e, error.y_e, s, c, out.w_bar, est.v_hat, psi, dpsi, g.k1, g.k2, out.z, self._accel
        )
        new = Hedge(*(x + dt * r for x, r in zip(h, rates)))
        # Below a femtometre it is gone: the law is the paper's again, bit for bit.
        return NO_HEDGE if d_v == 0.0 and d_w == 0.0 and max(map(abs, new)) < 1e-15 else new


_STILL = Twist2D(0.0, 0.0)
_STILL_WHEELS = WheelSpeeds(0.0, 0.0)
NO_ESTIMATES = Estimates(0.0, 0.0)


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

    def num(v):  # config_to_dict's 'inf' and '-inf'; other strings (anti_windup) are values
        return float(v) if isinstance(v, str) and v.lstrip('+-') in ('inf', 'infinity') else v

    sub = {
        'gains': Gains,
        'kanayama': KanayamaGains,
        'composite': CompositeGains,
        'reference_estimator': ReferenceEstimatorConfig,
        'follow': FollowConfig,
        'estimator': EstimatorConfig,
        'limits': Limits,
        'geometry': WheelGeometry,
        'linear_limiter': SpeedLimits,
        'angular_limiter': SpeedLimits,
    }
    kwargs = {}
    est = data.get('estimator')
    if isinstance(est, dict) and 'freeze_when_saturated' in est:
        # Recorded before anti_windup: that controller froze while saturated, or adapted on.
        est = {k: v for k, v in est.items() if k != 'freeze_when_saturated'}
        est.setdefault('anti_windup', 'freeze' if data['estimator']['freeze_when_saturated'] else 'off')
        data = {**data, 'estimator': est}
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
