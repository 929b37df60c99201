"""Property-based tests (hypothesis) of the core's invariants."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from unicycle_abc_ros.core import (
    AdaptiveBacksteppingLaw,
    ControllerConfig,
    Estimates,
    Gains,
    Limits,
    Pose2D,
    TrackingController,
    TrackingError,
    Twist2D,
    WheelGeometry,
    saturate,
    tracking_error,
    twist_from_wheels,
    wheel_speeds,
)

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
angle = st.floats(min_value=-math.pi, max_value=math.pi)
positive = st.floats(min_value=1e-3, max_value=1e2)
limit = st.one_of(st.just(math.inf), st.floats(min_value=1e-3, max_value=1e2))
SETTINGS = settings(max_examples=400, deadline=None)


@SETTINGS
@given(finite, finite, angle, finite, finite, positive, positive, st.floats(min_value=1e-3, max_value=1.0))
def test_guarded_law_outputs_are_finite_over_the_whole_domain(xe, ye, th, vh, wh, k1, k2, eps):
    out = AdaptiveBacksteppingLaw(Gains(k1=k1, k2=k2), singularity_threshold=eps).evaluate(
        TrackingError(xe, ye, th), Estimates(vh, wh)
    )
    assert all(math.isfinite(v) for v in out)


@SETTINGS
@given(finite, finite, angle, finite, finite)
def test_controller_commands_are_finite_and_within_limits(xe, ye, th, vh, wh):
    limits = Limits(max_linear=0.22, max_angular=2.84, max_wheel=6.67)
    geometry = WheelGeometry()
    ctrl = TrackingController(ControllerConfig(limits=limits, geometry=geometry))
    st_ = ctrl.step(TrackingError(xe, ye, th), 0.01)
    v, w = st_.command
    assert math.isfinite(v) and math.isfinite(w)
    assert abs(v) <= 0.22 * (1 + 1e-12) and abs(w) <= 2.84 * (1 + 1e-12)
    assert max(map(abs, st_.wheels)) <= 6.67 * (1 + 1e-12)
    assert all(math.isfinite(e) for e in ctrl.estimates)


@SETTINGS
@given(finite, finite, limit, limit, limit, positive, positive)
def test_saturation_preserves_curvature_and_respects_every_limit(v, w, lv, lw, lq, r, b):
    geometry = WheelGeometry(wheel_radius=r, wheel_separation=b)
    sat = saturate(Twist2D(v, w), Limits(lv, lw, lq), geometry)
    tol = 1 + 1e-9
    assert abs(sat.twist.v) <= lv * tol and abs(sat.twist.omega) <= lw * tol
    assert max(abs(sat.wheels.left), abs(sat.wheels.right)) <= lq * tol
    assert 0 <= sat.scale <= 1
    # One common factor: each component is the input scaled by the same number.
    assert math.isclose(sat.twist.v, v * sat.scale, rel_tol=1e-12, abs_tol=1e-300)
    assert math.isclose(sat.twist.omega, w * sat.scale, rel_tol=1e-12, abs_tol=1e-300)


@SETTINGS
@given(finite, finite, positive, positive)
def test_wheel_kinematics_round_trip(v, w, r, b):
    g = WheelGeometry(wheel_radius=r, wheel_separation=b)
    back = twist_from_wheels(wheel_speeds(Twist2D(v, w), g), g)
    scale = abs(v) + abs(w) * b + 1e-12
    assert math.isclose(back.v, v, abs_tol=1e-12 * scale)
    assert math.isclose(back.omega, w, abs_tol=1e-12 * scale / b)


@SETTINGS
@given(finite, finite, angle, finite, finite, angle, angle, finite, finite)
def test_error_transform_is_invariant_under_a_common_rigid_motion(x, y, th, xr, yr, thr, a, tx, ty):
    def move(p):
        c, s = math.cos(a), math.sin(a)
        return Pose2D(c * p.x - s * p.y + tx, s * p.x + c * p.y + ty, p.theta + a)

    robot, ref = Pose2D(x, y, th), Pose2D(xr, yr, thr)
    e0, e1 = tracking_error(robot, ref), tracking_error(move(robot), move(ref))
    size = 1 + abs(x) + abs(y) + abs(xr) + abs(yr) + abs(tx) + abs(ty)
    assert math.isclose(e0.x_e, e1.x_e, abs_tol=1e-9 * size)
    assert math.isclose(e0.y_e, e1.y_e, abs_tol=1e-9 * size)
    d = math.remainder(e0.theta_e - e1.theta_e, 2 * math.pi)
    assert abs(d) < 1e-9
