"""The benchmark suite runs, in its quick smoke mode: a check that the code works, not a timing test.

Each section is called in-process (as ``python -m unicycle_abc_ros.bench --smoke --only
SECTION`` would) and must return figures whose values and baselines are finite, positive
medians: a NaN or a zero means a measurement that silently measured nothing (no messages
received, an empty bag, a process that never started). The numbers themselves are not checked;
on a shared 2-core machine they mean nothing in smoke mode.
"""

from __future__ import annotations

import math

import pytest

from unicycle_abc_ros.bench import __main__ as bench
from unicycle_abc_ros.bench.stats import Figure


def _assert_measured(figs: list[Figure]) -> None:
    assert figs, 'the section returned no figures'
    for f in figs:
        assert math.isfinite(f.value.median) and f.value.median > 0, f'{f.name}: value {f.value}'
        assert f.baseline is not None, f'{f.name}: no baseline'
        assert math.isfinite(f.baseline.median) and f.baseline.median > 0, f'{f.name}: baseline {f.baseline}'
        assert f.ratio is not None and math.isfinite(f.ratio), f'{f.name}: ratio {f.ratio}'


@pytest.mark.slow
def test_law_section_measures_every_figure_against_its_baseline():
    _assert_measured(bench._section('law', smoke=True))


@pytest.mark.slow
def test_sim_section_measures_every_figure_against_its_baseline():
    _assert_measured(bench._section('sim', smoke=True))


@pytest.mark.slow
@pytest.mark.ros
def test_loop_section_measures_rate_jitter_latency_and_cpu_of_both_executors_and_triggers():
    figs = bench._section('loop', smoke=True)
    _assert_measured(figs)
    names = ' '.join(f.name for f in figs)
    for part in ('SingleThreadedExecutor', 'EventsExecutor', 'jitter p99', 'latency', 'CPU'):
        assert part in names, f'no figure for {part!r}'
    # trigger: odom (the controller parameter) against trigger: timer, for both executors.
    for executor in ('SingleThreadedExecutor', 'EventsExecutor'):
        for trigger in ('timer', 'odom'):
            assert f'{executor}, trigger {trigger}: latency' in names, f'no latency of {executor}, trigger {trigger}'


@pytest.mark.slow
@pytest.mark.ros
def test_recorder_section_finds_a_loss_free_rate_and_bytes_per_message():
    figs = bench._section('recorder', smoke=True)
    _assert_measured(figs)
    names = ' '.join(f.name for f in figs)
    for part in ('default topic set', 'single flood topic', 'bytes per message, zstd'):
        assert part in names, f'no figure for {part!r}'


@pytest.mark.slow
def test_analysis_section_measures_throughput_and_memory_on_a_generated_bag():
    # The section also checks that its templated bag writer reproduces simulator.write_bag byte
    # for byte on the short bag, and raises if not.
    figs = bench._section('analysis', smoke=True)
    _assert_measured(figs)
    names = ' '.join(f.name for f in figs)
    for part in ('throughput', 'peak memory'):
        assert part in names, f'no figure for {part!r}'


def test_tune_section_times_a_whole_tune_against_the_evaluator_alone():
    from unicycle_abc_ros.bench.tune import bench_tune

    (fig,) = bench_tune(smoke=True)
    assert fig.value.unit == 's' and fig.value.median > 0 and fig.baseline.median > 0
    assert fig.ratio is not None and math.isfinite(fig.ratio)  # about 1: the simulations are the cost


def test_render_writes_every_figure_with_its_baseline_ratio_and_notes():
    # A figure with values (1, 2, 3) and baseline 4: median 2, spread min..max (fewer than four
    # values), ratio 2 / 4 = 0.5; a target that is not met is printed in bold.
    from unicycle_abc_ros.bench.stats import Sample

    fig = Figure('x', Sample((1.0, 2.0, 3.0), 'ms'), 'base', Sample((4.0,), 'ms'), '< 1 ms', False, note='why')
    md = bench.render({'s': [fig]}, 'cmd', 1.0, {'s': 'profile here\n'})
    assert '| x | 2 ms [1–3] | base | 4 ms [4–4] | 0.5 | < 1 ms | **no** |' in md
    assert '- why' in md
    assert 'profile here' in md


def test_merge_replaces_the_measured_section_and_keeps_the_others_with_when_they_were_measured():
    # A file as `make bench` wrote it before sections carried their own line (one header line for
    # the whole run), merged with a run of `--only loop`: law and recorder are kept byte for byte
    # under a line taken from the old header, loop is the new one, in SECTIONS order.
    old = (
        '# Benchmarks\n\n- Machine: m\n- Command: `make bench` (302 s), commit `71a8835`, 2026-12-13 16:16 UTC\n\n'
        '## law\n\n| a | b |\n|---|---|\n| law row | 1 |\n\nlaw note\n\n'
        '## loop\n\n| a | b |\n|---|---|\n| old loop row | 1 |\n\n'
        '## recorder\n\n| a | b |\n|---|---|\n| recorder row | 1 |\n'
    )
    new = '# Benchmarks\n\n- Machine: m2\n\n## loop\n\n_Measured: `make bench ONLY=loop` ..._\n\n| new loop row | 2 |\n'
    merged = bench.merge(old, new)
    assert 'old loop row' not in merged
    assert merged.index('## law') < merged.index('## loop') < merged.index('## recorder')
    assert '- Machine: m2' in merged and '- Machine: m\n' not in merged
    stamp = '_Measured: `make bench` (302 s for the whole run), commit `71a8835`, 2026-12-13 16:16 UTC._'
    assert f'## law\n\n{stamp}\n\n| a | b |\n|---|---|\n| law row | 1 |\n\nlaw note\n' in merged
    assert f'## recorder\n\n{stamp}\n\n| a | b |' in merged
    assert '| new loop row | 2 |' in merged
    assert bench.merge(merged, new) == merged  # merging the same run again changes nothing
