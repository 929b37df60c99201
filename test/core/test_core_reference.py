"""Reference generators: exact Eq. 2 on circles and lines, consistent twist on the figure-eight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_abc_ros.core import CircleReference, FigureEightReference, Pose2D, make_reference, wrap_angle
from unicycle_abc_ros.errors import ConfigError


def test_circle_reference_is_the_exact_solution_of_eq_2():
    ref = CircleReference(0.5, 0.6)
    r = 0.5 / 0.6
    for t in (0.0, 1.0, 10.0, 29.99):
        s = ref.sample(t)
        assert s.pose == pytest.approx((r * math.sin(0.6 * t), r * (1 - math.cos(0.6 * t)), wrap_angle(0.6 * t)))
        assert s.twist == (0.5, 0.6)


def test_reference_rests_at_its_start_pose_before_start_time():
    ref = CircleReference(0.5, 0.6, start=Pose2D(1, 2, 0.3), start_time=5.0)
    assert ref.sample(4.9) == ((1, 2, 0.3), (0.0, 0.0))
    assert ref.sample(5.0).twist == (0.5, 0.6)


def test_line_reference_has_zero_angular_velocity():
    ref = make_reference('line', v_r=0.4, start_theta=0.5)
    s = ref.sample(10.0)
    assert s.twist == (0.4, 0.0)
    assert s.pose == pytest.approx((4 * math.cos(0.5), 4 * math.sin(0.5), 0.5))


def test_figure_eight_twist_is_the_derivative_of_its_pose():
    ref = FigureEightReference(amplitude=2.0, period=40.0, start=Pose2D(1.0, -1.0, 0.4))
    h = 1e-5
    for t in np.linspace(0.5, 39.5, 40):
        a, b, mid = ref.sample(t - h), ref.sample(t + h), ref.sample(t)
        speed = math.hypot(b.pose.x - a.pose.x, b.pose.y - a.pose.y) / (2 * h)
        heading_rate = wrap_angle(b.pose.theta - a.pose.theta) / (2 * h)
        assert mid.twist.v == pytest.approx(speed, rel=1e-6)
        assert mid.twist.omega == pytest.approx(heading_rate, abs=1e-6)
        # Unicycle consistency: the velocity points along the heading (Eq. 2).
        vx, vy = (b.pose.x - a.pose.x) / (2 * h), (b.pose.y - a.pose.y) / (2 * h)
        assert math.atan2(vy, vx) == pytest.approx(mid.pose.theta, abs=1e-6)


@pytest.mark.parametrize(
    ('kind', 'params', 'fragment'),
    [
        ('spiral', {}, 'reference kind'),
        ('circle', {'v_r': math.nan}, 'v_r'),
        ('circle', {'radius': 3.0}, 'bad parameters'),
        ('figure_eight', {'period': 0.0}, 'period'),
    ],
)
def test_make_reference_rejects_bad_input_with_a_reason(kind, params, fragment):
    with pytest.raises(ConfigError, match=fragment):
        make_reference(kind, **params)
