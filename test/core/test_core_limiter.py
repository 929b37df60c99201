"""The speed limiter reproduces diff_drive_controller's SpeedLimiter, worked by hand from its C++."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_abc_ros.core.limiter import SpeedLimits, limit_speed
from unicycle_abc_ros.errors import ConfigError

ALL = SpeedLimits(
    max_velocity=1.0, min_velocity=-1.0, max_acceleration=2.0, min_acceleration=-2.0, max_jerk=10.0, min_jerk=-10.0
)


def _run(limits: SpeedLimits, commands, dt: float) -> list[float]:
    # As DiffDriveController::update: v0, v1 are the previous two *limited* commands, zeros at first.
    v0 = v1 = 0.0
    out = []
    for v in commands:
        lim = limit_speed(v, v0, v1, dt, limits)
        out.append(lim)
        v0, v1 = lim, v0
    return out


def test_one_update_applies_jerk_then_acceleration_then_velocity_as_the_cpp_does():
    # speed_limiter.cpp, limit(v = 1.5, v0 = 0.3, v1 = 0.2, dt = 0.1) with every limit of ALL:
    #   limit_jerk:          dv = 1.5 - 0.3 = 1.2, dv0 = 0.3 - 0.2 = 0.1, dt2 = 2 dt^2 = 0.02,
    #                        da = clamp(dv - dv0 = 1.1, -10 * 0.02, 10 * 0.02) = 0.2, v = v0 + dv0 + da = 0.6
    #   limit_acceleration:  dv = clamp(0.6 - 0.3, -2 * 0.1, 2 * 0.1) = 0.2, v = 0.3 + 0.2 = 0.5
    #   limit_velocity:      clamp(0.5, -1, 1) = 0.5
    assert limit_speed(1.5, 0.3, 0.2, 0.1, ALL) == pytest.approx(0.5, abs=1e-15)
    # The same with the velocity limit binding: a smaller step from v0 = 0.9, v1 = 0.9:
    #   jerk: dv = 0.6, dv0 = 0, da = 0.2 -> 1.1; acceleration: clamp(0.2, +-0.2) -> 1.1; velocity -> 1.0
    assert limit_speed(1.5, 0.9, 0.9, 0.1, ALL) == pytest.approx(1.0, abs=1e-15)


def test_acceleration_limit_ramps_a_step_command():
    # max_acceleration 2 m/s^2, dt 0.1 s: at most 0.2 m/s per update, so a step to 1 m/s takes 5 updates.
    lim = SpeedLimits(max_acceleration=2.0, min_acceleration=-2.0)
    assert _run(lim, [1.0] * 6, 0.1) == pytest.approx([0.2, 0.4, 0.6, 0.8, 1.0, 1.0], abs=1e-12)
    # and braking to zero is ramped the same way (a timed-out command is limited too)
    assert _run(lim, [1.0] * 5 + [0.0] * 5, 0.1)[5:] == pytest.approx([0.8, 0.6, 0.4, 0.2, 0.0], abs=1e-12)


def test_jerk_limit_alone_overshoots_as_the_cpp_does():
    # max_jerk 10, dt 0.1: the per-update change of dv is at most 2 dt^2 * 10 = 0.2 (speed_limiter.cpp's
    # dt2 = 2 * dt * dt). From rest towards 1.0, (v0, v1) -> dv0 = v0 - v1, da = clamp(v - v0 - dv0, +-0.2):
    #   1: (0, 0):     dv0 0,    da = clamp(1.0)  = 0.2   -> 0.2
    #   2: (0.2, 0):   dv0 0.2,  da = clamp(0.6)  = 0.2   -> 0.6
    #   3: (0.6, 0.2): dv0 0.4,  da = clamp(0.0)  = 0.0   -> 1.0
    #   4: (1.0, 0.6): dv0 0.4,  da = clamp(-0.4) = -0.2  -> 1.2   (overshoot: no acceleration limit)
    #   5: (1.2, 1.0): dv0 0.2,  da = clamp(-0.4) = -0.2  -> 1.2
    #   6: (1.2, 1.2): dv0 0,    da = clamp(-0.2) = -0.2  -> 1.0
    #   7: (1.0, 1.2): dv0 -0.2, da = clamp(0.2)  = 0.2   -> 1.0
    lim = SpeedLimits(max_jerk=10.0, min_jerk=-10.0)
    assert _run(lim, [1.0] * 7, 0.1) == pytest.approx([0.2, 0.6, 1.0, 1.2, 1.2, 1.0, 1.0], abs=1e-12)


def test_velocity_limit_clamps_to_asymmetric_bounds():
    lim = SpeedLimits(max_velocity=0.5, min_velocity=-0.1)  # e.g. a base that reverses slowly
    assert [limit_speed(v, 0.0, 0.0, 0.01, lim) for v in (0.7, 0.3, -0.3)] == [0.5, 0.3, -0.1]


def test_no_limits_return_the_command_bit_for_bit():
    for v in (0.1, -2.7, 1e-17, 123.456):
        assert limit_speed(v, 0.3, -0.4, 0.01, SpeedLimits()) == v


def test_arrays_are_limited_elementwise_like_floats():
    rng = np.random.default_rng(3)
    v, v0, v1 = rng.uniform(-2, 2, (3, 50))
    lim = [ALL, SpeedLimits(), SpeedLimits(max_acceleration=1.0, min_acceleration=-3.0)]
    arrays = type('L', (), {f: np.array([getattr(lim[i % 3], f) for i in range(50)]) for f in ALL.__dataclass_fields__})
    got = limit_speed(v, v0, v1, 0.05, arrays)
    expected = [limit_speed(v[i], v0[i], v1[i], 0.05, lim[i % 3]) for i in range(50)]
    assert got.tolist() == expected


@pytest.mark.parametrize(
    ('kwargs', 'message'),
    [
        ({'max_acceleration': 0.0}, 'min_acceleration < 0 < max_acceleration'),
        ({'min_jerk': 1.0}, 'min_jerk < 0 < max_jerk'),
        ({'min_velocity': 0.2}, 'min_velocity <= 0 <= max_velocity'),
        ({'max_velocity': math.nan}, 'max_velocity must be a number'),
    ],
)
def test_limits_that_cannot_stop_or_start_the_base_are_rejected(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        SpeedLimits(**kwargs)
