"""The fleet benchmark runs, in its smoke mode: N namespaced controller processes fed by one feeder.

A check that the section measures something, not a timing test: on a shared 2-core machine the
numbers mean nothing at these window lengths, so only finiteness and tracking are asserted.
"""

from __future__ import annotations

import math

import pytest

from unicycle_abc_ros.bench import __main__ as bench

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_fleet_section_measures_jitter_and_cpu_of_every_controller_while_each_one_tracks():
    # Called as `python -m unicycle_abc_ros.bench --smoke --only fleet` would: N = 1 and 2 robots,
    # EventsExecutor, each controller in /robotK fed by the feeder's PlantNode and ReferenceNode.
    figs = bench._section('fleet', smoke=True)
    by_name = {f.name: f for f in figs}
    for n, robots in ((1, '1 robot'), (2, '2 robots')):
        prefix = f'100 Hz, EventsExecutor, {robots}'
        for part in (
            'period jitter p99, worst controller',
            'period jitter p50, median controller',
            'CPU per controller (median)',
            'CPU of all its processes',
        ):
            f = by_name.get(f'{prefix}: {part}')
            assert f is not None, f'no figure {prefix}: {part}'
            # A NaN is a controller that published fewer than 3 commands in the window; 0 % CPU one
            # that never ran: both would mean the measurement measured nothing.
            assert math.isfinite(f.value.median) and f.value.median > 0, f'{f.name}: {f.value}'
            assert f.baseline is not None and math.isfinite(f.baseline.median), f'{f.name}: {f.baseline}'
            # Every baseline ran a process that used CPU (scheduler time, not ticks): there is a ratio.
            assert f.baseline.median > 0 and f.ratio is not None and math.isfinite(f.ratio), f'{f.name}: {f.ratio}'
        # Tracking, not braking: the controller brakes to exactly zero while an input is stale or
        # missing, so a non-zero share means it had fresh odom and reference from its own namespace.
        tracking = by_name[f'{prefix}: commands non-zero (tracking), least controller']
        assert tracking.value.median > 0, f'N = {n}: some controller published only zero commands'
    (largest,) = [f for f in figs if f.name.startswith('100 Hz, EventsExecutor: largest N')]
    assert largest.value.median in (0.0, 1.0, 2.0)
    assert '| EventsExecutor | 2 |' in largest.note  # the summary table has the N = 2 row
