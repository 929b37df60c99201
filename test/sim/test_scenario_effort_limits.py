"""A scenario's ``effort_limits`` (what ``tune`` keeps the peaks within on the ideal base): loaded typed,
validated with one clear ConfigError line, and, for the paper, the paper run's own peaks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.sim.scenario import load_scenario
from unicycle_abc_ros.sim.simulator import simulate
from unicycle_abc_ros.sim.tune import EffortLimits

_HEAD = """name: limited
reference: {kind: circle, v_r: 0.5, omega_r: 0.6}
initial_error: [0.5, 0.4, 0.5]
"""


def _scenario(tmp_path, effort_limits: str):
    path = tmp_path / 'scenario_limited.yaml'
    path.write_text(_HEAD + f'effort_limits: {effort_limits}\n')
    return path


def _round_up_2_digits(x: float) -> float:
    step = 10.0 ** (math.floor(math.log10(x)) - 1)
    return math.ceil(round(x / step, 9)) * step


def test_paper_states_its_own_peaks_rounded_up_to_2_significant_digits():
    sc = load_scenario('paper')
    res = simulate(sc)
    peaks = (
        float(np.max(np.abs(res['v']))),
        float(np.max(np.abs(res['omega']))),
        float(np.max(np.abs(np.column_stack([res['wheel_left'], res['wheel_right']])))),
    )
    lim = sc.effort_limits
    assert (lim.max_linear, lim.max_angular, lim.max_wheel) == pytest.approx([_round_up_2_digits(p) for p in peaks])
    assert (lim.max_linear, lim.max_angular, lim.max_wheel) == pytest.approx((0.93, 0.85, 30.0))
    assert all(p <= m for p, m in zip(peaks, lim.peaks(), strict=True))
    assert math.isinf(lim.max_accel_linear) and math.isinf(lim.max_accel_angular)


def test_a_scenario_without_the_key_states_no_limits():
    sc = load_scenario('line')
    assert sc.effort_limits == EffortLimits()
    assert not sc.effort_limits.limits_a_peak()


def test_every_key_loads_and_inf_means_no_limit(tmp_path):
    path = _scenario(
        tmp_path, '{max_linear: 1, max_angular: .inf, max_wheel: 20.5, max_accel_linear: 2, max_accel_angular: 3}'
    )
    lim = load_scenario(path).effort_limits
    assert lim == EffortLimits(1.0, math.inf, 20.5, 2.0, 3.0)
    assert type(lim.max_linear) is float  # a YAML integer becomes a float limit
    assert lim.limits_a_peak()


@pytest.mark.parametrize(
    ('entry', 'needle'),
    [
        ('{max_linear: -1}', 'effort_limits.max_linear must be a number > 0'),
        ('{max_wheel: 0}', 'effort_limits.max_wheel must be a number > 0'),
        ('{max_angular: fast}', "got 'fast'"),
        ('{max_angular: .nan}', 'effort_limits.max_angular must be a number > 0'),
        ('{max_linear: true}', 'got True'),
        ('{max_speed: 1.0}', "unknown keys ['max_speed']"),
        ('{max_accel: 1.0}', "allowed: ['max_linear', 'max_angular', 'max_wheel', 'max_accel_linear'"),
        ('[0.9, 0.9]', 'effort_limits must be a mapping'),
    ],
    ids=['negative', 'zero', 'text', 'nan', 'bool', 'unknown-key', 'cli-name', 'not-a-mapping'],
)
def test_an_invalid_entry_is_one_clear_config_error(tmp_path, entry, needle):
    path = _scenario(tmp_path, entry)
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert needle in msg and msg.startswith(f'{path}: effort_limits') and '\n' not in msg
