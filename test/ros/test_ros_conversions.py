"""Message <-> core conversions: round trips, rejection of unusable fields, the diagnostics layout."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from unicycle_abc_ros.contract import CONTROLLER_STATE_FIELDS
from unicycle_abc_ros.core import (
    ControllerConfig,
    Gains,
    Limits,
    Pose2D,
    Twist2D,
    WheelSpeeds,
    config_from_dict,
    wrap_angle,
)
from unicycle_abc_ros.ros import conversions as conv

angles = st.floats(-math.pi, math.pi, allow_nan=False)
coords = st.floats(-1e3, 1e3, allow_nan=False)


@given(angles)
def test_yaw_survives_the_quaternion_round_trip(theta):
    yaw = conv.yaw_from_quaternion(*conv.quaternion_from_yaw(theta))
    assert math.isclose(wrap_angle(yaw - theta), 0.0, abs_tol=1e-12)


@given(angles, st.floats(1e-3, 1e3))
def test_yaw_ignores_the_scale_of_an_unnormalised_quaternion(theta, scale):
    q = [scale * c for c in conv.quaternion_from_yaw(theta)]
    assert math.isclose(wrap_angle(conv.yaw_from_quaternion(*q) - theta), 0.0, abs_tol=1e-9)


@given(coords, coords, angles, coords, coords, st.integers(0, 2**40))
def test_odometry_message_round_trips_pose_twist_and_stamp(x, y, theta, v, omega, t_ns):
    msg = conv.odometry_msg(Pose2D(x, y, theta), Twist2D(v, omega), conv.ns_to_time_msg(t_ns), 'odom', 'base_link')
    sample = conv.odometry_sample(msg)
    assert sample.stamp_ns == t_ns
    assert sample.pose.x == x and sample.pose.y == y
    assert math.isclose(wrap_angle(sample.pose.theta - theta), 0.0, abs_tol=1e-12)
    assert sample.twist == Twist2D(v, omega)
    assert (msg.header.frame_id, msg.child_frame_id) == ('odom', 'base_link')


FIELDS = [
    ('pose.pose.position', 'x'),
    ('pose.pose.position', 'y'),
    ('pose.pose.position', 'z'),
    ('pose.pose.orientation', 'x'),
    ('pose.pose.orientation', 'y'),
    ('pose.pose.orientation', 'z'),
    ('pose.pose.orientation', 'w'),
    ('twist.twist.linear', 'x'),
    ('twist.twist.linear', 'y'),
    ('twist.twist.linear', 'z'),
    ('twist.twist.angular', 'x'),
    ('twist.twist.angular', 'y'),
    ('twist.twist.angular', 'z'),
]


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize(('path', 'attr'), FIELDS)
def test_odometry_with_any_non_finite_field_is_unusable(path, attr, bad):
    msg = conv.odometry_msg(Pose2D(1.0, 2.0, 0.3), Twist2D(0.5, 0.6), conv.ns_to_time_msg(1), 'odom', 'base_link')
    assert conv.odometry_sample(msg) is not None  # the message is fine before the field is spoilt
    obj = msg
    for part in path.split('.'):
        obj = getattr(obj, part)
    setattr(obj, attr, bad)
    assert conv.odometry_sample(msg) is None


def test_odometry_with_a_zero_quaternion_is_unusable():
    # A zero-length quaternion has no yaw; atan2(0, 0) would silently read it as 0.
    msg = conv.odometry_msg(Pose2D(1.0, 2.0, 0.3), Twist2D(0.5, 0.6), conv.ns_to_time_msg(1), 'odom', 'base_link')
    o = msg.pose.pose.orientation
    o.x = o.y = o.z = o.w = 0.0
    assert conv.odometry_sample(msg) is None


def test_pose_covariance_puts_the_noise_variances_on_the_diagonal():
    cov = conv.pose_covariance(0.1, 0.02)
    # Row-major 6x6: element (i, i) is at 7 i. x and y carry 0.1^2, yaw 0.02^2, z/roll/pitch "unmeasured".
    assert cov[0] == pytest.approx(0.01) and cov[7] == pytest.approx(0.01) and cov[35] == pytest.approx(0.0004)
    assert cov[14] == cov[21] == cov[28] == 1e6
    assert sum(cov) == pytest.approx(0.01 + 0.01 + 0.0004 + 3e6)


def test_controller_state_names_each_value_in_contract_order():
    values = {name: float(i) for i, name in enumerate(CONTROLLER_STATE_FIELDS)}
    msg = conv.controller_state_msg(values, conv.ns_to_time_msg(5))
    assert tuple(msg.name) == CONTROLLER_STATE_FIELDS
    assert list(msg.position) == [float(i) for i in range(len(CONTROLLER_STATE_FIELDS))]
    assert conv.controller_state_from_msg(msg) == values


def test_config_message_is_core_config_dict_plus_shell_settings():
    config = ControllerConfig(gains=Gains(k1=2.0), limits=Limits(max_linear=0.22))
    data = json.loads(conv.config_msg(config, rate_hz=50.0, stamped_cmd_vel=True).data)
    assert data.pop('rate_hz') == 50.0
    assert data.pop('stamped_cmd_vel') is True
    # What remains is exactly what core reads back, infinities included (as 'inf').
    assert data['limits']['max_angular'] == 'inf'
    assert config_from_dict(data) == config


def test_wheel_messages_keep_left_right_order():
    wheels = WheelSpeeds(-1.5, 2.5)
    js = conv.wheel_joint_state(wheels, ['l', 'r'], conv.ns_to_time_msg(3))
    assert list(js.name) == ['l', 'r'] and list(js.velocity) == [-1.5, 2.5]
    assert list(conv.float64_array_msg(wheels).data) == [-1.5, 2.5]
