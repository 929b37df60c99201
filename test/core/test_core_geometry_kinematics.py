"""Error transform (Eq. 3), wheel kinematics, saturation and exact unicycle integration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_abc_ros.core import (
    Limits,
    Pose2D,
    TrackingError,
    Twist2D,
    WheelGeometry,
    WheelSpeeds,
    error_dynamics,
    integrate_unicycle,
    robot_pose_from_error,
    saturate,
    tracking_error,
    twist_from_wheels,
    wheel_speeds,
    wrap_angle,
)
from unicycle_abc_ros.errors import ConfigError

GEOM = WheelGeometry(wheel_radius=0.033, wheel_separation=0.160)


@pytest.mark.parametrize(
    ('angle', 'wrapped'),
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3 * math.pi, math.pi),
        (2 * math.pi + 0.1, 0.1),
        (-2 * math.pi - 0.1, -0.1),
        (7.0, 7.0 - 2 * math.pi),
    ],
)
def test_wrap_angle_maps_into_half_open_interval(angle, wrapped):
    assert wrap_angle(angle) == pytest.approx(wrapped, abs=1e-12)
    assert -math.pi < wrap_angle(angle) <= math.pi


def test_tracking_error_is_reference_in_robot_frame():
    # Robot at (1, 1) facing +y; reference 2 m further along +y and 1 m to -x:
    # ahead by 2 (x_e = 2), and to the robot's left by 1 (y_e = +1, since left of +y is -x).
    e = tracking_error(Pose2D(1.0, 1.0, math.pi / 2), Pose2D(0.0, 3.0, math.pi / 2 + 0.3))
    assert e.x_e == pytest.approx(2.0)
    assert e.y_e == pytest.approx(1.0)
    assert e.theta_e == pytest.approx(0.3)


def test_tracking_error_wraps_the_heading_error():
    e = tracking_error(Pose2D(0, 0, 3.0), Pose2D(0, 0, -3.0))
    assert e.theta_e == pytest.approx(2 * math.pi - 6.0)


def test_robot_pose_from_error_inverts_the_transform():
    rng = np.random.default_rng(0)
    for _ in range(500):
        ref = Pose2D(*rng.uniform(-5, 5, 2), rng.uniform(-math.pi, math.pi))
        err = TrackingError(*rng.uniform(-2, 2, 2), rng.uniform(-3, 3))
        back = tracking_error(robot_pose_from_error(ref, err), ref)
        assert back == pytest.approx(err, abs=1e-12)


def test_paper_start_pose_follows_from_the_error_definition():
    # Reference at (0, 0, 0), errors (0.5, 0.4, 0.5): theta = -0.5 and
    # (x, y) = -R(theta) (x_e, y_e) = -(0.5 cos .5 + 0.4 sin .5, -0.5 sin .5 + 0.4 cos .5).
    pose = robot_pose_from_error(Pose2D(0, 0, 0), TrackingError(0.5, 0.4, 0.5))
    c, s = math.cos(-0.5), math.sin(-0.5)
    assert pose == pytest.approx((-(c * 0.5 - s * 0.4), -(s * 0.5 + c * 0.4), -0.5))


def test_error_dynamics_match_finite_difference_of_the_transform():
    # Eq. 3a-3c against a numerical derivative of Eq. 3 along both unicycles.
    rng = np.random.default_rng(1)
    for _ in range(200):
        robot = Pose2D(*rng.uniform(-3, 3, 2), rng.uniform(-3, 3))
        ref = Pose2D(*rng.uniform(-3, 3, 2), rng.uniform(-3, 3))
        u, ur = Twist2D(*rng.uniform(-1, 1, 2)), Twist2D(*rng.uniform(-1, 1, 2))
        h = 1e-6
        e_plus = tracking_error(integrate_unicycle(robot, u, h), integrate_unicycle(ref, ur, h))
        e_minus = tracking_error(integrate_unicycle(robot, u, -h), integrate_unicycle(ref, ur, -h))
        numeric = [(a - b) / (2 * h) for a, b in zip(e_plus, e_minus)]
        numeric[2] = wrap_angle(e_plus[2] - e_minus[2]) / (2 * h)
        assert numeric == pytest.approx(error_dynamics(tracking_error(robot, ref), u, ur), abs=1e-6)


def test_error_is_invariant_when_robot_and_reference_move_together():
    rng = np.random.default_rng(2)
    for _ in range(200):
        robot = Pose2D(*rng.uniform(-3, 3, 3))
        ref = Pose2D(*rng.uniform(-3, 3, 3))
        a, tx, ty = rng.uniform(-math.pi, math.pi), *rng.uniform(-10, 10, 2)

        def move(p):
            c, s = math.cos(a), math.sin(a)
            return Pose2D(c * p.x - s * p.y + tx, s * p.x + c * p.y + ty, p.theta + a)

        assert tracking_error(move(robot), move(ref)) == pytest.approx(tracking_error(robot, ref), abs=1e-9)


def test_wheel_speeds_round_trip_and_match_hand_values():
    # v = 0.2, omega = 1.0: rims move at 0.2 -+ 0.08 m/s, i.e. 0.12/0.033 and 0.28/0.033 rad/s.
    w = wheel_speeds(Twist2D(0.2, 1.0), GEOM)
    assert w == pytest.approx((0.12 / 0.033, 0.28 / 0.033))
    assert twist_from_wheels(w, GEOM) == pytest.approx((0.2, 1.0))
    assert wheel_speeds(twist_from_wheels(WheelSpeeds(3.0, -2.0), GEOM), GEOM) == pytest.approx((3.0, -2.0))


def test_saturation_scales_both_by_one_factor_and_keeps_curvature():
    limits = Limits(max_linear=0.22, max_angular=2.84, max_wheel=6.67)  # TurtleBot3 Burger
    raw = Twist2D(0.9, 0.6)
    sat = saturate(raw, limits, GEOM)
    assert sat.saturated and 0 < sat.scale < 1
    assert sat.twist.omega / sat.twist.v == pytest.approx(raw.omega / raw.v)
    assert abs(sat.twist.v) <= 0.22 + 1e-12
    assert max(abs(sat.wheels.left), abs(sat.wheels.right)) <= 6.67 + 1e-12
    assert sat.wheels == pytest.approx(wheel_speeds(sat.twist, GEOM))


def test_saturation_binds_on_the_tightest_limit():
    # Spin in place at 5 rad/s: wheels at +-5*0.08/0.033 = 12.1 rad/s; max_wheel 6.0 binds first.
    sat = saturate(Twist2D(0.0, 5.0), Limits(max_angular=4.0, max_wheel=6.0), GEOM)
    assert sat.scale == pytest.approx(6.0 / (5.0 * 0.08 / 0.033))


def test_saturation_leaves_commands_inside_limits_untouched():
    raw = Twist2D(0.1, 0.2)
    sat = saturate(raw, Limits(1.0, 1.0, 100.0), GEOM)
    assert (sat.twist, sat.scale, sat.saturated) == (raw, 1.0, False)


@pytest.mark.parametrize('bad', [Twist2D(math.nan, 0.1), Twist2D(0.1, math.inf), Twist2D(-math.inf, math.nan)])
def test_saturation_turns_non_finite_commands_into_a_stop(bad):
    sat = saturate(bad, Limits(), GEOM)
    assert sat.twist == (0.0, 0.0) and sat.wheels == (0.0, 0.0) and sat.saturated


def test_integration_is_exact_on_a_circle():
    # v = 0.5, omega = 0.6 from the origin: after t, (x, y) = (v/w sin wt, v/w (1 - cos wt)).
    t = 7.3
    p = integrate_unicycle(Pose2D(0, 0, 0), Twist2D(0.5, 0.6), t)
    r = 0.5 / 0.6
    assert p == pytest.approx((r * math.sin(0.6 * t), r * (1 - math.cos(0.6 * t)), wrap_angle(0.6 * t)), abs=1e-12)


def test_integration_is_continuous_as_omega_goes_to_zero():
    straight = integrate_unicycle(Pose2D(1, 2, 0.3), Twist2D(0.5, 0.0), 2.0)
    assert straight == pytest.approx((1 + math.cos(0.3), 2 + math.sin(0.3), 0.3), abs=1e-15)
    for omega in (1e-3, 1e-6, 1e-9):
        nearly = integrate_unicycle(Pose2D(1, 2, 0.3), Twist2D(0.5, omega), 2.0)
        assert tuple(nearly) == pytest.approx(tuple(straight), abs=3 * omega)  # theta moves by omega*t = 2 omega


def test_integration_composes_over_substeps():
    p1 = integrate_unicycle(Pose2D(0, 0, 0.2), Twist2D(0.4, -0.9), 1.0)
    p2 = Pose2D(0, 0, 0.2)
    for _ in range(100):
        p2 = integrate_unicycle(p2, Twist2D(0.4, -0.9), 0.01)
    assert p1 == pytest.approx(p2, abs=1e-12)


@pytest.mark.parametrize(
    ('cls', 'kwargs', 'fragment'),
    [
        (WheelGeometry, {'wheel_radius': 0.0}, 'wheel_radius'),
        (WheelGeometry, {'wheel_separation': -0.1}, 'wheel_separation'),
        (WheelGeometry, {'wheel_radius': math.nan}, 'wheel_radius'),
        (Limits, {'max_linear': 0.0}, 'max_linear'),
        (Limits, {'max_wheel': math.nan}, 'max_wheel'),
        (Limits, {'max_angular': -1.0}, 'max_angular'),
    ],
)
def test_geometry_and_limits_reject_invalid_values(cls, kwargs, fragment):
    with pytest.raises(ConfigError, match=fragment):
        cls(**kwargs)
