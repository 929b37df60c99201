r"""Tracking laws: the paper's adaptive backstepping law (derived and printed) and Kanayama's.

Every law maps a tracking error and the current estimates to a :class:`LawOutput`. Laws are
pure: the estimates live in :class:`~unicycle_abc_ros.core.controller.TrackingController`.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Protocol, overload

import numpy as np

from unicycle_abc_ros.core.types import CompositeGains, Gains, KanayamaGains, TrackingError, Twist2D
from unicycle_abc_ros.errors import ConfigError, SingularityError

__all__ = [
    'LAW_NAMES',
    'AdaptiveBacksteppingLaw',
    'CompositeLaw',
    'Estimates',
    'KanayamaLaw',
    'NO_HEDGE',
    'Hedge',
    'LawOutput',
    'adaptive_terms',
    'braking_feedback',
    'dphi_dtheta',
    'hedge_rates',
    'kanayama_terms',
    'safe_inverse',
]


class Estimates(NamedTuple):
    """The adaptive law's state: estimates of the reference velocities."""

    v_hat: float  # [m/s], estimate of v_r
    omega_hat: float  # [rad/s], estimate of omega_r


class Hedge(NamedTuple):
    """The part of the errors that the limits caused (:func:`hedge_rates`); zero while nothing limits."""

    theta: float = 0.0  # [rad], chi: of theta_e
    y: float = 0.0  # [m], eta: of y_e
    z: float = 0.0  # [m], xi: of z = x_e - phi


NO_HEDGE = Hedge()


class LawOutput(NamedTuple):
    """One evaluation of a law: the command, the estimate rates and the diagnostics."""

    v: float  # [m/s], u1
    omega: float  # [rad/s], u2
    v_hat_dot: float  # [m/s^2], Eq. 11 (0 for Kanayama)
    omega_hat_dot: float  # [rad/s^2], Eq. 7 (0 for Kanayama)
    z: float  # [m], backstepping error x_e - phi (0 for Kanayama)
    w_bar: float  # [rad/s], k1 theta_e + omega_hat (omega for Kanayama)
    phi: float  # [m], virtual control, Eq. 12 (0 for Kanayama)
    lyapunov: float  # the controller-computable part of V: (theta_e^2 + y_e^2 + z^2) / 2


@overload
def safe_inverse(w: float, threshold: float) -> tuple[float, float]: ...
@overload
def safe_inverse(w: np.ndarray, threshold: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...
def safe_inverse(w: Any, threshold: Any) -> tuple[Any, Any]:
    r"""Return ``(psi(w), psi'(w))``, a bounded stand-in for ``(1/w, -1/w^2)``.

    .. math::
        \psi(w) = \begin{cases} 1/w & |w| \ge \varepsilon \\
                  \dfrac{w}{\varepsilon^2}\left(2 - \dfrac{w^2}{\varepsilon^2}\right) & |w| < \varepsilon
                  \end{cases}

    The inner cubic is the odd polynomial that meets ``1/w`` with equal value and slope at
    ``|w| = eps``, so psi is C^1. It passes through zero at ``w = 0`` and is bounded by
    ``|psi| <= 1.09/eps`` and ``|psi'| <= 2/eps^2``. ``threshold = 0`` is the exact inverse
    and raises :class:`SingularityError` at ``w = 0``.

    For a numpy array ``w`` (``threshold`` a float or one per element) each element gets the
    float form's value; where that raises, the element is ``(inf, -inf)``, for the caller to flag
    (numpy warns of that division unless the caller's ``np.errstate`` says otherwise).
    """
    inv: Any
    if type(w) is not float and isinstance(w, np.ndarray):  # type() first: a float skips the slower call
        inside = np.abs(w) < threshold
        if not inside.any():  # outside the band everywhere (always, for threshold 0)
            inv = 1.0 / w
            return inv, -inv * inv
        inv = 1.0 / np.where(inside, 1.0, w)  # no 1/0 inside the band, where the float form has none
        e2 = 1.0 / (threshold * threshold)
        w2e2 = w * w * e2
        return np.where(inside, w * e2 * (2.0 - w2e2), inv), np.where(inside, e2 * (2.0 - 3.0 * w2e2), -inv * inv)
    aw = abs(w)
    if aw >= threshold:
        if w == 0.0:
            msg = 'w_bar = k1*theta_e + omega_hat is exactly 0; the unguarded law is undefined here'
            raise SingularityError(msg)
        inv = 1.0 / w
        return inv, -inv * inv
    e2 = 1.0 / (threshold * threshold)
    w2e2 = w * w * e2
    return w * e2 * (2.0 - w2e2), e2 * (2.0 - 3.0 * w2e2)


class AdaptiveBacksteppingLaw:
    r"""Adaptive backstepping tracking law of the paper, with u1 derived afresh.

    Orientation subsystem (Proposition 1), with ``V0 = theta_e^2/2 + omega_tilde^2/(2 gamma_omega)``:

    .. math::
        u_2 = \bar w = k_1\theta_e + \hat\omega_r \quad (6), \qquad
        \dot{\hat\omega}_r = \gamma_\omega \theta_e \quad (7), \qquad \dot V_0 = -k_1\theta_e^2.

    Position subsystem (Proposition 2), with ``V2 = (y_e^2 + v_tilde^2/gamma_v + z^2)/2``:

    .. math::
        \phi = \bar w y_e + \psi(\bar w)\,\hat v_r \sin\theta_e \quad (12), \qquad z = x_e - \phi,

        \dot{\hat v}_r = \gamma_v\left(y_e\sin\theta_e - z(\bar w\sin\theta_e - \cos\theta_e)\right) \quad (11),

        u_1 = \hat v_r\cos\theta_e - \hat v_r\bar w\sin\theta_e + \bar w^2 x_e
              - \frac{\partial\phi}{\partial\theta_e}(\hat\omega_r - \bar w)
              - \frac{\partial\phi}{\partial\hat v_r}\dot{\hat v}_r
              - \frac{\partial\phi}{\partial\hat\omega_r}\dot{\hat\omega}_r + k_2 z \quad (10),

    with ``dphi/dtheta_e = k1 y_e + psi v_hat cos(theta_e) + k1 psi' v_hat sin(theta_e)``,
    ``dphi/dv_hat = psi sin(theta_e)`` and ``dphi/domega_hat = y_e + psi' v_hat sin(theta_e)``.
    ``theta_e_dot`` is replaced by ``omega_hat - w_bar``: the law cannot know omega_r.

    **Eq. 10 as printed** has ``v_hat`` and ``omega_hat`` where the proof needs their time
    derivatives (the ``dphi/dv_hat`` and ``dphi/domega_hat`` terms). With
    ``variant='paper_printed'`` those two terms are taken verbatim from the print; it exists
    for comparison only and violates the Lyapunov identity below.

    **Identity** (tested): along the true error dynamics (Eq. 3), whenever
    ``omega_hat = omega_r``,

    .. math::
        \dot V_2 = -\bar w^2 y_e^2 - k_2 z^2 + (1 - \bar w\psi(\bar w))\,\hat v_r \sin\theta_e\, y_e .

    The last term is zero wherever ``|w_bar| >= singularity_threshold``, which gives the
    paper's ``dV2/dt = -w_bar^2 y_e^2 - k2 z^2``.

    **Singularity.** phi and u1 divide by ``w_bar``. ``psi`` (:func:`safe_inverse`) equals
    ``1/w_bar`` exactly when ``|w_bar| >= singularity_threshold`` and is a bounded C^1 cubic
    below it, and u1 is derived for that phi, so it stays the exact backstepping law of the
    modified phi. This is safe because the orientation subsystem does not involve phi:
    ``theta_e -> 0`` and ``omega_hat -> omega_r``, hence ``w_bar -> omega_r``, whatever the
    position loop does. Once ``|w_bar|`` stays above the threshold (choose it below
    ``|omega_r|``) the law is the derived law, and the paper's proof applies from there on.

    **Assumptions** (paper, Assumption 1): v_r and omega_r constant, ``v_r != 0``,
    ``omega_r != 0``. For ``omega_r = 0``, ``w_bar -> 0`` and the guarded law operates
    permanently inside the band: outputs stay bounded but the identity gains the extra term.

    References: paper Eqs. 3, 6, 7, 10-12; Krstic, Kanellakopoulos & Kokotovic (1995).
    """

    name = 'adaptive'

    def __init__(
        self,
        gains: Gains,
        *,
        singularity_threshold: float = 0.0,
        variant: str = 'derived',
        max_acceleration: float = math.inf,
    ) -> None:
        if not (math.isfinite(singularity_threshold) and singularity_threshold >= 0.0):
            msg = f'singularity_threshold must be finite and >= 0, got {singularity_threshold!r}'
            raise ConfigError(msg)
        if variant not in ('derived', 'paper_printed'):
            msg = f"variant must be 'derived' or 'paper_printed', got {variant!r}"
            raise ConfigError(msg)
        self.gains = gains
        self.singularity_threshold = float(singularity_threshold)
        self.variant = variant
        self.max_acceleration = float(max_acceleration)  # [m/s^2], of the base's linear limiter: braking_feedback
        self._printed = variant == 'paper_printed'

    def evaluate(
        self, error: TrackingError, est: Estimates, reference: Twist2D | None = None, hedge: Hedge = NO_HEDGE
    ) -> LawOutput:
        """Evaluate the law. ``reference`` is accepted for a common signature and never read; the
        estimate rates adapt on the errors less ``hedge`` (:func:`hedge_rates`)."""
        theta_e = error.theta_e
        w = self.gains.k1 * theta_e + est.omega_hat
        psi, dpsi = safe_inverse(w, self.singularity_threshold)
        return LawOutput(
            *adaptive_terms(
                error.x_e,
                error.y_e,
                theta_e,
                est.v_hat,
                est.omega_hat,
                math.sin(theta_e),
                math.cos(theta_e),
                psi,
                dpsi,
                self.gains,
                printed=self._printed,
                hedge=hedge,
                max_acceleration=self.max_acceleration,
            )
        )


class GainsLike(Protocol):
    """:class:`Gains`, or per-robot arrays of the same names (the batched simulator)."""

    @property
    def k1(self) -> Any: ...
    @property
    def k2(self) -> Any: ...
    @property
    def gamma_omega(self) -> Any: ...
    @property
    def gamma_v(self) -> Any: ...


# Floats or numpy arrays alike: Any, as numpy's arithmetic has no common protocol with float's.
def adaptive_terms(
    x_e: Any,
    y_e: Any,
    theta_e: Any,
    v_hat: Any,
    omega_hat: Any,
    s: Any,
    c: Any,
    psi: Any,
    dpsi: Any,
    gains: GainsLike,
    *,
    printed: bool = False,
    hedge: Any = NO_HEDGE,
    max_acceleration: Any = math.inf,
) -> tuple[Any, ...]:
    """The arithmetic of Eqs. 6, 7, 10-12, for floats or numpy arrays alike.

    The caller supplies ``s = sin(theta_e)``, ``c = cos(theta_e)`` and ``psi, dpsi`` (the
    inverse of w_bar and its slope), so that one formula serves the scalar law (``math``)
    and the batched simulator (numpy). ``hedge`` (a :class:`Hedge` of floats or arrays) is taken
    from the errors in the adaptation laws only (zero: Eqs. 7 and 11 bit for bit);
    ``max_acceleration`` [m/s^2] shapes the z-feedback (:func:`braking_feedback`; inf: ``k2 z``).
    Returns the fields of :class:`LawOutput` in order.
    """
    k1 = gains.k1
    w = k1 * theta_e + omega_hat  # Eq. 6: u2 = w_bar
    omega_hat_dot = gains.gamma_omega * (theta_e - hedge.theta)  # Eq. 7
    phi = w * y_e + psi * v_hat * s  # Eq. 12
    z = x_e - phi
    v_hat_dot = gains.gamma_v * (s * (y_e - hedge.y) - (z - hedge.z) * (w * s - c))  # Eq. 11
    dphi_dth = dphi_dtheta(y_e, s, c, v_hat, psi, dpsi, k1)
    dphi_dvhat = psi * s
    dphi_domega = y_e + dpsi * v_hat * s
    if printed:
        # Eq. 10 verbatim: the estimates where their derivatives belong.
        rate_terms = dphi_dvhat * v_hat + dphi_domega * omega_hat
    else:
        rate_terms = dphi_dvhat * v_hat_dot + dphi_domega * omega_hat_dot
    u1 = (
        v_hat * c
        - v_hat * w * s
        + w * w * x_e
        - dphi_dth * (omega_hat - w)
        - rate_terms
        + braking_feedback(z, gains.k2, max_acceleration)
    )  # Eq. 10
    lyap = 0.5 * (theta_e * theta_e + y_e * y_e + z * z)
    return u1, w, v_hat_dot, omega_hat_dot, z, w, phi, lyap


def braking_feedback(z: Any, k2: Any, max_acceleration: Any) -> Any:
    r"""The z-feedback of Eq. 10: ``k2 z``, or, under an acceleration limit ``a``, the braking curve
    ``sign(z) min(k2 |z|, sqrt(2 a |z|))``, for floats or arrays.

    ``z' = -kappa(z) + ...`` is driven by u1 itself, whose rate the base's limiter bounds by ``a``: a
    speed offset larger than ``sqrt(2 a |z|)`` cannot be taken back before z reaches zero, and the
    loop overshoots into a limit cycle (measured: the paper's gains at 0.25 m/s^2 cycle with metres
    of error from 2 of 4 starts, with the right estimates). kappa is a sector nonlinearity
    (``z kappa(z) > 0`` for ``z != 0``, slope ``k2`` inside ``|z| <= 2a/k2^2``), so Proposition 2's
    ``dV2/dt = -w_bar^2 y_e^2 - z kappa(z)`` keeps its sign; ``a = inf`` is ``k2 z`` bit for bit.
    """
    if type(z) is not float and isinstance(z, np.ndarray):
        az = np.abs(z)
        curve = np.sign(z) * np.minimum(k2 * az, np.sqrt(2.0 * max_acceleration * az))
        return np.where(np.isfinite(max_acceleration), curve, k2 * z)
    if max_acceleration == math.inf:
        return k2 * z
    return math.copysign(min(k2 * abs(z), math.sqrt(2.0 * max_acceleration * abs(z))), z)


def dphi_dtheta(y_e: Any, s: Any, c: Any, v_hat: Any, psi: Any, dpsi: Any, k1: Any) -> Any:
    """``dphi/dtheta_e`` of Eq. 12 (through ``w_bar = k1 theta_e + omega_hat`` too), floats or arrays."""
    return k1 * y_e + psi * v_hat * c + k1 * dpsi * v_hat * s


def hedge_rates(
    hedge: Any,
    shortfall_v: Any,
    shortfall_omega: Any,
    x_e: Any,
    y_e: Any,
    s: Any,
    c: Any,
    w: Any,
    v_hat: Any,
    psi: Any,
    dpsi: Any,
    k1: Any,
    k2: Any,
    z: Any = 0.0,
    max_acceleration: Any = math.inf,
) -> tuple[Any, Any, Any]:
    r"""The rates of :class:`Hedge`: the errors that the limits alone cause, for floats or arrays.

    The base drives ``(u1 - d1, u2 - d2)``, where ``d = (d1, d2)`` is the shortfall that the clip and
    the speed limiter took off the law's command (known: the controller shapes its own command).
    Along Eq. 3 the shortfall adds ``+d2`` to ``theta_e'``, ``+d2 x_e`` to ``y_e'`` and
    ``d1 - d2 (y_e + w_bar x_e + dphi/dtheta_e)`` to ``z'`` (``s, c`` = sin, cos theta_e, ``w`` = w_bar,
    ``psi, dpsi`` as in :func:`adaptive_terms`). The hedge is the linear filter that
    the shortfall drives through the paper's own closed loop,

    .. math::
        \dot\chi = -k_1\chi + d_2, \quad
        \dot\eta = -\bar w^2\eta - \bar w\xi + d_2 x_e, \quad
        \dot\xi = -(\kappa(z) - \kappa(z - \xi)) + \bar w\eta + d_1 - d_2(y_e + \bar w x_e + \partial\phi/\partial\theta_e),

    with ``kappa`` the z-feedback (:func:`braking_feedback`; ``k2 xi`` where it is ``k2 z``), so the
    hedged errors ``theta_e - chi``, ``y_e - eta``, ``z - xi`` obey the unlimited closed
    loop exactly, whatever ``d``. Adapting on them (Eqs. 7, 11 with the hedged errors) keeps
    ``V = (theta_bar^2 + y_bar^2 + z_bar^2 + omega_tilde^2/gamma_omega + v_tilde^2/gamma_v)/2``
    decreasing as the paper proves for the unlimited law: no estimate integrates an error that a
    limit caused. (This is command-filtered backstepping's compensating signal: Farrell,
    Polycarpou, Sharma & Dong, IEEE TAC 54(6), 2009.) With ``d = 0`` the hedge decays to zero,
    so once the limits let go the true errors follow the hedged ones to zero.
    """
    chi, eta, xi = hedge
    coupling = y_e + w * x_e + dphi_dtheta(y_e, s, c, v_hat, psi, dpsi, k1)
    # With the braking curve kappa the z-loop is z' = -kappa(z) + ...: xi takes kappa(z) - kappa(z - xi),
    # so that z - xi still obeys the unlimited loop (k2 xi where kappa is linear, a = inf).
    if np.any(np.isfinite(max_acceleration)):
        damping = braking_feedback(z, k2, max_acceleration) - braking_feedback(z - xi, k2, max_acceleration)
        damping = np.where(np.isfinite(max_acceleration), damping, k2 * xi) if np.ndim(damping) else damping
    else:
        damping = k2 * xi
    return (
        -k1 * chi + shortfall_omega,
        -w * w * eta - w * xi + shortfall_omega * x_e,
        -damping + w * eta + shortfall_v - shortfall_omega * coupling,
    )


def kanayama_terms(
    x_e: Any, y_e: Any, s: Any, c: Any, v_r: Any, omega_r: Any, kx: Any, ky: Any, ktheta: Any
) -> tuple[Any, Any]:
    """Kanayama's ``(v, omega)`` for floats or numpy arrays alike; ``s, c`` = sin, cos of theta_e."""
    return v_r * c + kx * x_e, omega_r + v_r * (ky * y_e + ktheta * s)


class KanayamaLaw:
    r"""Kanayama, Kimura, Miyazaki & Noguchi (1990), the baseline. It is told v_r and omega_r.

    .. math::
        v = v_r\cos\theta_e + k_x x_e, \qquad
        \omega = \omega_r + v_r (k_y y_e + k_\theta \sin\theta_e).

    Lyapunov function ``V = (x_e^2 + y_e^2)/2 + (1 - cos theta_e)/k_y`` with
    ``dV/dt = -k_x x_e^2 - v_r k_theta sin^2(theta_e)/k_y`` for constant v_r > 0.
    """

    name = 'kanayama'

    def __init__(self, gains: KanayamaGains) -> None:
        self.gains = gains

    def evaluate(
        self, error: TrackingError, est: Estimates, reference: Twist2D | None = None, hedge: Hedge = NO_HEDGE
    ) -> LawOutput:
        """Evaluate the law; ``reference`` (the true v_r, omega_r) is required; it has no estimates to hedge."""
        if reference is None:
            msg = 'the Kanayama law needs the reference twist (v_r, omega_r)'
            raise ConfigError(msg)
        v, omega, lyap, _, _ = _kanayama(error, reference.v, reference.omega, self.gains)
        return LawOutput(v, omega, 0.0, 0.0, 0.0, omega, 0.0, lyap)


def _kanayama(error: TrackingError, v_r: float, omega_r: float, g: KanayamaGains) -> tuple[float, ...]:
    """Kanayama's ``(v, omega)`` at the twist ``(v_r, omega_r)``, its Lyapunov function, and ``sin, cos theta_e``."""
    x_e, y_e, theta_e = error
    s, c = math.sin(theta_e), math.cos(theta_e)
    v, omega = kanayama_terms(x_e, y_e, s, c, v_r, omega_r, g.kx, g.ky, g.ktheta)
    return v, omega, 0.5 * (x_e * x_e + y_e * y_e) + (1.0 - c) / g.ky, s, c


class CompositeLaw:
    r"""Velocity-free tracking of any reference: Kanayama's structure on the estimated twist, corrected
    by composite adaptation. It is given the estimator's twist ``(v_e, omega_e)``
    (:mod:`~unicycle_abc_ros.core.reference_estimation`), never the reference's own.

    .. math::
        \hat v = v_e + \delta_v, \quad \hat\omega = \omega_e + \delta_\omega, \qquad
        v = \hat v\cos\theta_e + k_x x_e, \quad
        \omega = \hat\omega + \hat v (k_y y_e + k_\theta \sin\theta_e),

        \dot\delta_v = \gamma_v (x_e\cos\theta_e + y_e\sin\theta_e) - \lambda\delta_v, \qquad
        \dot\delta_\omega = \gamma_\omega \sin\theta_e / k_y - \lambda\delta_\omega .

    **Stability, constant v_r and omega_r (omega_r = 0 included).** Let ``e = (v_r - v_e, omega_r - omega_e)``
    be the estimator's error and ``v_tilde = v_r - v_hat = e_v - delta_v`` (likewise omega). With

    .. math::
        V = \tfrac12(x_e^2 + y_e^2) + \frac{1 - \cos\theta_e}{k_y}
            + \frac{\tilde v^2}{2\gamma_v} + \frac{\tilde\omega^2}{2\gamma_\omega}

    Eq. 3 gives, for constant ``e``,

    .. math::
        \dot V = -k_x x_e^2 - \hat v\frac{k_\theta}{k_y}\sin^2\theta_e
                  - \frac{\lambda}{\gamma_v}\delta_v(\delta_v - e_v)
                  - \frac{\lambda}{\gamma_\omega}\delta_\omega(\delta_\omega - e_\omega) .

    The arc filter is unbiased on a constant twist (``e -> 0``): then ``dV/dt <= 0`` while
    ``v_hat > 0``, and on the set ``dV/dt = 0`` (``x_e = 0``, ``theta_e = 0``, ``delta = 0``)
    ``theta_e' = omega_r - omega = -v_r k_y y_e`` forces ``y_e = 0`` whenever ``v_r != 0``, whatever
    omega_r: LaSalle gives convergence on lines and circles alike, which the paper's law lacks
    (its ``u2`` has no ``y_e`` term). The leak ``lambda`` removes the equilibria with a lateral
    offset that pure adaptation from the tracking error has.

    **Time-varying v_r, omega_r.** ``e`` is then the estimator's lag (about ``|v_r'|`` times its
    time constant); the cross terms make ``V`` input-to-state stable in ``e``, and the steady error
    along the path is ``e_v / (k_x + gamma_v / lambda)``: the corrections cancel the part of a slow
    lag that certainty equivalence (``gamma = 0``: ``e_v / k_x``) leaves.
    """

    name = 'composite'

    def __init__(self, gains: KanayamaGains, adaptation: CompositeGains) -> None:
        self.gains = gains
        self.adaptation = adaptation

    def evaluate(
        self, error: TrackingError, est: Estimates, reference: Twist2D | None = None, hedge: Hedge = NO_HEDGE
    ) -> LawOutput:
        """``est`` holds the corrections ``(delta_v, delta_omega)``; ``reference`` the estimated twist."""
        if reference is None:
            msg = 'the composite law needs the estimated reference twist'
            raise ConfigError(msg)
        g, a = self.gains, self.adaptation
        v, omega, lyap, s, c = _kanayama(error, reference.v + est.v_hat, reference.omega + est.omega_hat, g)
        dv = a.gamma_v * (error.x_e * c + error.y_e * s) - a.leak * est.v_hat
        dw = a.gamma_omega * s / g.ky - a.leak * est.omega_hat
        return LawOutput(v, omega, dv, dw, 0.0, omega, 0.0, lyap)


#: Names accepted by :func:`unicycle_abc_ros.core.controller.make_law`.
LAW_NAMES = ('adaptive', 'adaptive_unguarded', 'composite', 'kanayama', 'paper_printed')
