"""Each core function that takes floats or numpy arrays gives, element by element, its float form's value.

The batched simulator and plant run these functions on (N,) arrays and the scalar loop runs them
on floats, so a robot of a batch reproduces the scalar run only if the two forms agree. Each test
evaluates the array form once over inputs chosen to cross every branch (the wrap at +-pi, the
singularity band, each saturation limit on and off, the small-angle series) and compares it with
the float form called element by element, with ``==`` (the sign of a zero aside). Where the
arithmetic includes sin or cos, the comparison is exact when numpy's sin and cos round as
``math``'s do on those inputs (as with the pinned numpy here), and to 4 ulp otherwise: a vectorised
libm may round differently, and that is not this code's arithmetic.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pytest

from unicycle_abc_ros.core import (
    Limits,
    Pose2D,
    TrackingError,
    Twist2D,
    WheelGeometry,
    integrate_unicycle,
    robot_pose_from_error,
    safe_inverse,
    saturate,
    tracking_error,
    wrap_angle,
)
from unicycle_abc_ros.errors import SingularityError

GEOM = WheelGeometry(wheel_radius=0.033, wheel_separation=0.160)
PI = math.pi


def _same(array_form, float_form, *, trig_of=None):
    """``array_form`` (an array) equals ``float_form`` (a list of floats) element by element."""
    got = np.asarray(array_form, dtype=float)
    want = np.asarray(float_form, dtype=float)
    assert got.shape == want.shape
    if trig_of is not None and not _numpy_trig_is_math(trig_of):
        np.testing.assert_array_max_ulp(got, want, maxulp=4)
        return
    assert np.array_equal(got, want, equal_nan=True), np.flatnonzero(got != want)


def _numpy_trig_is_math(angles) -> bool:
    a = np.asarray(angles, dtype=float).ravel()
    return np.array_equal(np.sin(a), [math.sin(x) for x in a]) and np.array_equal(np.cos(a), [math.cos(x) for x in a])


# --- wrap_angle ------------------------------------------------------------------------------------


def _angles() -> np.ndarray:
    # Every multiple of pi up to +-9 pi and the floats either side (the wrap's ties and edges),
    # 2 pi as the float 2 * math.pi, zeros of both signs, large angles and random ones.
    multiples = np.array([k * PI for k in range(-9, 10)] + [2.0 * PI, -2.0 * PI])
    edges = np.concatenate([multiples, np.nextafter(multiples, np.inf), np.nextafter(multiples, -np.inf)])
    rng = np.random.default_rng(5)
    return np.concatenate([edges, [0.0, -0.0, 1e6, -1e6, 1e15, 3.0e-300], rng.normal(0.0, 10.0, 500)])


def test_wrap_angle_of_an_array_is_the_float_wrap_of_each_element_including_at_pi():
    a = _angles()
    got = wrap_angle(a)
    _same(got, [wrap_angle(float(x)) for x in a])
    assert np.array_equal(np.signbit(got), [math.copysign(1.0, wrap_angle(float(x))) < 0 for x in a])
    # The interval is (-pi, pi]: -pi maps to pi, in both forms.
    assert wrap_angle(np.array([-PI, PI]))[0] == PI and wrap_angle(-PI) == PI
    assert ((got > -PI) & (got <= PI)).all()


def test_wrap_angle_of_a_non_finite_element_is_nan_where_the_float_form_raises():
    with pytest.raises(ValueError):
        wrap_angle(math.inf)
    with np.errstate(invalid='ignore'):
        got = wrap_angle(np.array([math.inf, -math.inf, math.nan, 1.0]))
    assert np.isnan(got[:3]).all() and got[3] == 1.0


# --- safe_inverse ----------------------------------------------------------------------------------


def _band_inputs(eps: float) -> np.ndarray:
    # Zero, the band's edges and the floats either side of them, inside and outside the band.
    edges = np.array([eps, -eps])
    inside = np.linspace(-eps, eps, 41)[1:-1]
    return np.concatenate(
        [
            [0.0, -0.0],
            edges,
            np.nextafter(edges, 0.0),
            np.nextafter(edges, np.inf),
            np.nextafter(edges, -np.inf),
            inside,
            [0.5, -0.5, 3.0, -1e-3, 1e-9],
        ]
    )


@pytest.mark.parametrize('eps', [0.1, 0.05, 1e-3])
def test_safe_inverse_of_an_array_is_the_float_form_of_each_element_in_and_out_of_the_band(eps):
    w = _band_inputs(eps)
    psi, dpsi = safe_inverse(w, eps)
    floats = [safe_inverse(float(x), eps) for x in w]
    _same(psi, [p for p, _ in floats])
    _same(dpsi, [d for _, d in floats])
    assert (np.abs(w) < eps).sum() > 40  # the cubic branch is exercised, not only 1/w


def test_safe_inverse_takes_one_threshold_per_element():
    rng = np.random.default_rng(8)
    eps = rng.uniform(0.05, 0.2, 300)
    w = rng.uniform(-0.3, 0.3, 300)
    psi, dpsi = safe_inverse(w, eps)
    floats = [safe_inverse(float(x), float(e)) for x, e in zip(w, eps)]
    _same(psi, [p for p, _ in floats])
    _same(dpsi, [d for _, d in floats])
    assert 0 < (np.abs(w) < eps).sum() < len(w)  # both branches in one call


def test_unguarded_safe_inverse_is_the_exact_inverse_and_infinite_where_the_float_form_raises():
    w = np.array([0.5, -2.0, 1e-3, 0.0])
    with np.errstate(divide='ignore'):
        psi, dpsi = safe_inverse(w, 0.0)
    _same(psi[:3], [safe_inverse(float(x), 0.0)[0] for x in w[:3]])
    _same(dpsi[:3], [safe_inverse(float(x), 0.0)[1] for x in w[:3]])
    assert psi[3] == math.inf and dpsi[3] == -math.inf
    with pytest.raises(SingularityError):
        safe_inverse(0.0, 0.0)


# --- saturate --------------------------------------------------------------------------------------


class _ArrayLimits(NamedTuple):
    max_linear: np.ndarray
    max_angular: np.ndarray
    max_wheel: np.ndarray


class _ArrayGeometry(NamedTuple):
    wheel_radius: np.ndarray
    wheel_separation: np.ndarray


def _twists(n: int = 400) -> Twist2D:
    # Random twists; ones within an ulp of the curvature omega / v = 4, where the limits 0.5 m/s
    # and 2 rad/s bind together and the order of the comparisons decides the factor's last bit
    # (min(0.5 / |v|, 2 / |omega|) differs for about 1 % of them); ones on each limit exactly, zero,
    # and non-finite ones (which stop).
    rng = np.random.default_rng(3)
    v = rng.uniform(-1.5, 1.5, n)
    tie = rng.uniform(0.6, 1.5, 2000)
    tie_w = 4.0 * tie * (1.0 + rng.uniform(-1e-15, 1e-15, 2000))
    v = np.concatenate([v, tie, [0.5, -0.5, 0.0, 0.0, math.nan, 0.2, math.inf]])
    w = np.concatenate([rng.uniform(-4.0, 4.0, n), tie_w, [0.0, 2.0, -2.0, 0.0, 0.1, -math.inf, 0.0]])
    return Twist2D(v, w)


def _check_saturate(twist: Twist2D, array_limits, array_geometry, float_args) -> np.ndarray:
    with np.errstate(divide='ignore', invalid='ignore'):
        got = saturate(twist, array_limits, array_geometry)
    want = [saturate(Twist2D(float(v), float(w)), *args) for v, w, args in zip(*twist, float_args)]
    _same(got.twist.v, [s.twist.v for s in want])
    _same(got.twist.omega, [s.twist.omega for s in want])
    _same(got.wheels.left, [s.wheels.left for s in want])
    _same(got.wheels.right, [s.wheels.right for s in want])
    _same(got.scale, [s.scale for s in want])
    assert got.saturated.tolist() == [s.saturated for s in want]
    return got.saturated


@pytest.mark.parametrize(
    'limits',
    [
        Limits(),
        Limits(max_linear=0.5),
        Limits(max_angular=2.0),
        Limits(max_wheel=20.0),
        Limits(0.5, 2.0),
        Limits(0.5, 2.0, 20.0),
        Limits(0.3, 0.8, 10.0),
    ],
    ids=['none', 'linear', 'angular', 'wheel', 'linear_and_angular', 'all', 'all_tight'],
)
def test_saturate_of_arrays_is_the_float_saturation_of_each_element(limits):
    twist = _twists()
    n = len(twist.v)
    saturated = _check_saturate(twist, limits, GEOM, [(limits, GEOM)] * n)
    finite = np.isfinite(twist.v) & np.isfinite(twist.omega)
    if limits == Limits():
        assert saturated.tolist() == (~finite).tolist()  # only the non-finite ones
    else:
        assert 0 < saturated[finite].sum() < finite.sum()  # saturation on for some, off for others


def test_saturate_takes_per_element_limits_and_geometry():
    twist = _twists()
    n = len(twist.v)
    rng = np.random.default_rng(4)
    lim = _ArrayLimits(
        rng.uniform(0.2, 1.5, n),
        rng.uniform(0.5, 4.0, n),
        np.where(rng.random(n) < 0.3, math.inf, rng.uniform(5.0, 40.0, n)),
    )
    geo = _ArrayGeometry(rng.uniform(0.02, 0.1, n), rng.uniform(0.1, 0.5, n))
    float_args = [(Limits(*map(float, lims)), WheelGeometry(*map(float, g))) for lims, g in zip(zip(*lim), zip(*geo))]
    saturated = _check_saturate(twist, lim, geo, float_args)
    assert 0 < saturated.sum() < n


# --- the error transform and the exact arc ---------------------------------------------------------


def _poses(rng, n: int) -> Pose2D:
    return Pose2D(rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(-PI, PI, n))


def test_tracking_error_of_arrays_is_the_float_error_of_each_element_across_the_wrap():
    rng = np.random.default_rng(6)
    n = 400
    robot, ref = _poses(rng, n), _poses(rng, n)
    # Headings either side of +-pi, so that theta_r - theta crosses the wrap both ways.
    robot = robot._replace(theta=np.concatenate([robot.theta[:-4], [PI - 1e-3, -PI + 1e-3, PI, -PI]]))
    ref = ref._replace(theta=np.concatenate([ref.theta[:-4], [-PI + 1e-3, PI - 1e-3, -PI, PI]]))
    got = tracking_error(robot, ref)
    want = [tracking_error(Pose2D(*map(float, r)), Pose2D(*map(float, q))) for r, q in zip(zip(*robot), zip(*ref))]
    for i in range(len(TrackingError._fields)):
        _same(got[i], [e[i] for e in want], trig_of=robot.theta)
    assert (np.abs(ref.theta - robot.theta) > PI).sum() > 50  # the wrap is exercised


def test_robot_pose_from_error_of_arrays_is_the_float_pose_of_each_element():
    rng = np.random.default_rng(7)
    n = 300
    ref = _poses(rng, n)
    err = TrackingError(rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(-PI, PI, n))
    got = robot_pose_from_error(ref, err)
    want = [
        robot_pose_from_error(Pose2D(*map(float, r)), TrackingError(*map(float, e)))
        for r, e in zip(zip(*ref), zip(*err))
    ]
    for i in range(3):
        _same(got[i], [p[i] for p in want], trig_of=got.theta)


def test_integrate_unicycle_of_arrays_is_the_float_arc_of_each_element_on_both_sinc_branches():
    rng = np.random.default_rng(9)
    n = 400
    pose = _poses(rng, n)
    # omega dt / 2 below 1e-4 (the series, where sin(a)/a would round differently), on either side
    # of it, zero, and ordinary turns.
    omega = np.concatenate(
        [
            rng.uniform(-3, 3, n - 108),
            rng.uniform(-0.02, 0.02, 100),
            [0.0, -0.0, 1e-3, -1e-3, 0.0199999, 0.0200001, 1e-12, 2.0],
        ]
    )
    twist = Twist2D(rng.uniform(-1, 1, n), omega)
    for dt in (0.01, rng.uniform(0.0, 0.05, n)):  # one dt for all, or one each
        got = integrate_unicycle(pose, twist, dt)
        dts = np.broadcast_to(dt, (n,))
        want = [
            integrate_unicycle(Pose2D(*map(float, p)), Twist2D(*map(float, t)), float(h))
            for p, t, h in zip(zip(*pose), zip(*twist), dts)
        ]
        mid = pose.theta + 0.5 * omega * dt
        for i in range(3):
            _same(got[i], [p[i] for p in want], trig_of=mid)
    half = 0.5 * omega * 0.01
    assert 0 < (np.abs(half) < 1e-4).sum() < n  # both branches of sinc
