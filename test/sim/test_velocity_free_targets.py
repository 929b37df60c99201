"""Issue targets of velocity-free tracking, headless: the composite law given only the reference's poses.

Steady state is the last 10 s, error is the true position error, controller at 100 Hz (the README's
study, ``make study``, prints the same figures for every law).
"""

from __future__ import annotations

import pytest

from unicycle_abc_ros.sim.study import run_case


@pytest.mark.parametrize('reference', ['line', 'figure_eight'])
def test_ideal_perception_line_and_figure_eight_within_2_mm(reference):
    composite, _ = run_case(reference, 'composite', 'ideal')
    paper, _ = run_case(reference, 'paper', 'ideal')
    assert composite.steady_rms <= 0.002
    assert paper.steady_rms > 0.15  # the paper's law keeps 190 mm (line) and 224 mm (figure-eight)


def test_paper_circle_no_worse_than_the_paper_law_at_its_gains():
    composite, _ = run_case('circle', 'composite', 'ideal')
    paper, _ = run_case('circle', 'paper', 'ideal')
    assert composite.iae <= paper.iae <= 1.222  # the paper's law: 1.221 m s
    assert composite.steady_rms <= 0.0006


def test_changing_reference_through_a_30_hz_late_noisy_sensor():
    composite, _ = run_case('maneuvers', 'composite', '30Hz_50ms_5mm')
    told, _ = run_case('maneuvers', 'kanayama_true', '30Hz_50ms_5mm')
    assert composite.mean_after <= 1.5 * told.mean_after
    assert composite.max_after <= 0.030
    assert not composite.stopped


def test_make_study_writes_its_table_csv_and_figure_with_what_each_law_was_given(tmp_path, monkeypatch):
    from unicycle_abc_ros.cli import study as cli
    from unicycle_abc_ros.sim import study

    # Two laws on one reference keep this quick; make study runs all of them.
    monkeypatch.setattr(study, 'LAWS', {k: study.LAWS[k] for k in ('composite', 'kanayama_true')})
    monkeypatch.setattr(study, 'REFERENCES', {'line': 'line'})
    assert cli.main(['--out', str(tmp_path / 'out'), '--figure', str(tmp_path / 'study.png')]) == 0
    table = (tmp_path / 'out' / 'study.md').read_text()
    assert '| ideal | line | composite | poses |' in table
    assert '| 30Hz_50ms_5mm | line | kanayama_true | true twist |' in table
    assert '| kalman_accel | turn_change 3 |' in table
    rows = (tmp_path / 'out' / 'study.csv').read_text().splitlines()
    assert len(rows) == 1 + 2 * 2 and rows[0].startswith('reference,perception,law,given')
    assert (tmp_path / 'study.png').stat().st_size > 10_000


def test_the_batch_refuses_a_law_on_the_reference_estimator_and_says_what_runs_it():
    import dataclasses

    from unicycle_abc_ros.errors import ConfigError
    from unicycle_abc_ros.sim.batch_spec import scenario_batch
    from unicycle_abc_ros.sim.scenario import load_scenario

    sc = load_scenario('line')
    for changes in ({'law': 'composite'}, {'law': 'kanayama', 'reference_twist': 'estimated'}):
        bad = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, **changes))
        with pytest.raises(ConfigError, match='needs the reference estimator.*simulate without --batch'):
            scenario_batch(bad, 2)
