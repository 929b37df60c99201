"""metrics.json is generated from the typed RunMetrics, reads back into it, and matches what the code wrote before.

``data/reference_metrics.json`` and ``data/reference_metrics.csv`` were written by the analysis as
it was before its split into one module per concern (then ``analysis/metrics.py``, one dict literal),
on the bags of :func:`analysis_bags.write_reference_runs`: four synthetic runs (the known run, the
same on a wall clock running at a quarter of the loop's rate, a closed loop with stamped commands,
lost odom, a burst and a stall, and a run with ground truth), and the two shipped bags. The ``bag``
entry is reduced to the bag's directory name, the one thing that depends on where it was written.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
import typing
from pathlib import Path

import pytest
from analysis_bags import write_reference_runs

from unicycle_abc_ros.analysis import analyze_bag
from unicycle_abc_ros.analysis.metrics import (
    AnalysisOptions,
    MetricsFile,
    RunMetrics,
    json_safe,
    read_metrics,
)
from unicycle_abc_ros.analysis.report import KEY_METRICS
from unicycle_abc_ros.bags import TopicNames
from unicycle_abc_ros.cli import analyze as cli
from unicycle_abc_ros.errors import ConfigError

DATA = Path(__file__).parent / 'data'


@pytest.fixture(scope='module')
def analysed(tmp_path_factory):
    """The reference bags analysed by ``analyze`` (the files) and by ``analyze_bag`` (the typed values)."""
    base = tmp_path_factory.mktemp('reference')
    bags = write_reference_runs(base / 'bags')
    out = base / 'out'
    assert cli.main([*map(str, bags), '--out', str(out), '--quiet', '--no-figures']) == 0
    results = [analyze_bag(b, b.name, TopicNames(), AnalysisOptions()) for b in bags]
    return out, results


def _same(got, want, where=''):
    """``got`` equals ``want``: the same keys in the same order, the same types, equal values (floats
    to 1e-12 relative, for another platform's libm in the synthetic bags' sin and cos)."""
    assert type(got) is type(want), (where, got, want)
    if isinstance(want, dict):
        assert list(got) == list(want), where
        for k in want:
            _same(got[k], want[k], f'{where}.{k}')
    elif isinstance(want, list):
        assert len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want)):
            _same(g, w, f'{where}[{i}]')
    elif isinstance(want, float):
        assert math.isclose(got, want, rel_tol=1e-12, abs_tol=1e-15), (where, got, want)
    else:
        assert got == want, (where, got, want)


def test_split_analysis_writes_the_metrics_json_of_the_code_before_the_split(analysed):
    out, _ = analysed
    doc = json.loads((out / 'metrics.json').read_text())
    for run in doc['runs']:
        run['bag'] = Path(run['bag']).name
    _same(doc, json.loads((DATA / 'reference_metrics.json').read_text()))


def test_split_analysis_writes_the_metrics_csv_of_the_code_before_the_split(analysed):
    out, _ = analysed
    got = list(csv.reader((out / 'metrics.csv').open(newline='')))
    want = list(csv.reader((DATA / 'reference_metrics.csv').open(newline='')))
    assert got[0] == want[0]  # the same columns in the same order
    bag = want[0].index('bag')
    assert len(got) == len(want)
    for g_row, w_row in zip(got[1:], want[1:]):
        assert Path(g_row[bag]).name == w_row[bag]
        for col, g, w in zip(want[0], g_row, w_row):
            if col == 'bag':
                continue
            try:
                wf = float(w)
            except ValueError:
                assert g == w, col
            else:
                assert math.isclose(float(g), wf, rel_tol=1e-12, abs_tol=1e-15) or g == w, (col, g, w)


def test_typed_metrics_round_trip_through_json_unchanged(analysed):
    _, results = analysed
    for res in results:
        m = res.metrics
        text = json.dumps(json_safe(m.to_dict()))
        assert RunMetrics.from_dict(json.loads(text)) == m, m.label


def test_metrics_file_reads_back_the_typed_values_analyze_wrote(analysed):
    out, results = analysed
    doc = read_metrics(out / 'metrics.json')
    assert doc.options == AnalysisOptions()
    # analyze and analyze_bag were given the same bags, labelled by their names.
    assert list(doc.runs) == [res.metrics for res in results]
    # What `make demo` prints, by field instead of by string keys.
    raw = json.loads((out / 'metrics.json').read_text())['runs'][0]
    assert doc.runs[0].errors.steady_position_rms_m == raw['errors']['steady_position_rms_m']
    # The ground-truth blocks: absent without ground truth (the known run), present with it (the truth run).
    truth = json.loads((out / 'metrics.json').read_text())['runs'][3]
    assert doc.runs[0].drift is None and doc.runs[0].samples.ground_truth is None
    assert doc.runs[3].drift.final_m == truth['drift']['final_m']
    assert doc.runs[3].samples.ground_truth == truth['samples']['ground_truth'] == 58


def test_metrics_file_write_then_read_is_the_same_value(analysed, tmp_path):
    _, results = analysed
    doc = MetricsFile(AnalysisOptions(max_points=100), tuple(r.metrics for r in results))
    doc.write(tmp_path / 'metrics.json')
    assert MetricsFile.read(tmp_path / 'metrics.json') == doc


@pytest.mark.parametrize(
    ('change', 'message'),
    [
        (lambda run: run['errors'].pop('x_e_m'), 'runs[0].errors.x_e_m: missing'),
        (lambda run: run['timing'].update(extra_ms=1.0), "runs[0].timing: unknown key(s) 'extra_ms'"),
        (lambda run: run.pop('config'), 'runs[0]: missing config'),
        (lambda run: run.update(samples=3), 'runs[0].samples: expected an object'),
    ],
    ids=['missing', 'unknown', 'no_config', 'not_an_object'],
)
def test_reading_metrics_that_do_not_match_the_typed_value_fails_naming_the_entry(analysed, tmp_path, change, message):
    out, _ = analysed
    doc = json.loads((out / 'metrics.json').read_text())
    change(doc['runs'][0])
    path = tmp_path / 'metrics.json'
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match=re.escape(message)):
        read_metrics(path)


def test_reading_a_file_that_is_not_metrics_fails_cleanly(tmp_path):
    path = tmp_path / 'metrics.json'
    path.write_text('{"runs": 1}')
    with pytest.raises(ConfigError, match='not a metrics document'):
        read_metrics(path)
    with pytest.raises(ConfigError, match='cannot read metrics'):
        read_metrics(tmp_path / 'missing.json')


def _field_type(cls, name: str):
    hint = typing.get_type_hints(cls)[name]
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    return args[0] if args else hint


def test_every_report_row_names_a_field_of_the_typed_metrics():
    # The report reads RunMetrics at dotted paths; a typo would print '-' forever instead of failing.
    for title, path, _ in KEY_METRICS:
        cls = RunMetrics
        for part in path.split('.'):
            assert dataclasses.is_dataclass(cls) and part in {f.name for f in dataclasses.fields(cls)}, (title, path)
            cls = _field_type(cls, part)
