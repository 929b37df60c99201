"""analyze writes the figures, the report and the tables; several bags are compared; bad bags fail cleanly."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from analysis_bags import SyntheticBag, write_closed_loop, write_known_run
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from unicycle_abc_ros.analysis import analyze_bag
from unicycle_abc_ros.analysis.figures import FIGURES, plot_error, plot_estimate, plot_input, plot_path, plot_tracking
from unicycle_abc_ros.analysis.metrics import RunResult, RunSeries
from unicycle_abc_ros.cli import analyze as cli
from unicycle_abc_ros.core import Pose2D

REPO = Path(__file__).resolve().parents[2]
SHIPPED = {name: REPO / 'bags' / name for name in ('reference_sim', 'reference_live')}


def _analyze(*args: str) -> int:
    return cli.main([*args, '--quiet'])


def test_report_embeds_every_paper_figure(tmp_path):
    bag = write_known_run(tmp_path / 'run')
    out = tmp_path / 'out'
    assert _analyze(str(bag), '--out', str(out)) == 0
    report = (out / 'report.md').read_text()
    for name in FIGURES:
        png = out / name
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', name
        assert png.stat().st_size > 10_000, name
        assert f']({name})' in report
    assert '| RMS position error [m] |' in report
    assert 'DISAGREE' in report  # the known run's diagnostics are off by 3 mm once


def test_metrics_csv_has_one_row_per_bag_with_dotted_columns(tmp_path):
    a = write_known_run(tmp_path / 'a')
    b = write_closed_loop(tmp_path / 'b', steps=200)
    out = tmp_path / 'out'
    assert _analyze(str(a), str(b), '--label', 'known', '--label', 'loop', '--out', str(out), '--no-figures') == 0
    rows = list(csv.DictReader((out / 'metrics.csv').open()))
    assert [r['label'] for r in rows] == ['known', 'loop']
    assert float(rows[0]['errors.theta_e_rad.max_abs']) == pytest.approx(0.2)
    doc = json.loads((out / 'metrics.json').read_text())
    assert [r['label'] for r in doc['runs']] == ['known', 'loop']
    assert doc['options']['band_position_m'] == 0.02


def test_several_bags_give_a_comparison_table_and_overlaid_figures(tmp_path):
    a = write_closed_loop(tmp_path / 'adaptive', steps=200)
    b = write_known_run(tmp_path / 'known')
    out = tmp_path / 'out'
    assert _analyze(str(a), str(b), '--out', str(out)) == 0
    report = (out / 'report.md').read_text()
    assert '## Comparison' in report
    assert '| metric | adaptive | known |' in report


def _fake_runs(n: int) -> list[RunResult]:
    import numpy as np

    t = np.linspace(0.0, 1.0, 11)
    track = np.column_stack([t] + [np.sin(t + i) for i in range(11)])
    three = np.column_stack([t, t, t])
    return [RunResult(f'run{i}', {}, RunSeries(track, three, three, three)) for i in range(n)]


@pytest.mark.parametrize(
    ('draw', 'xlabel', 'ylabel'),
    [
        (lambda ax, r: plot_error(ax, r, 'theta_e'), 'time [s]', r'$\theta_e$ [rad]'),
        (lambda ax, r: plot_tracking(ax, r, 'x'), 'time [s]', '$x$ [m]'),
        (lambda ax, r: plot_path(ax, r), 'x [m]', 'y [m]'),
        (lambda ax, r: plot_input(ax, r, 'u1'), 'time [s]', '$u_1 = v$ [m/s]'),
        (lambda ax, r: plot_estimate(ax, r, 'omega_hat'), 'time [s]', r'$\hat\omega_r$ [rad/s]'),
    ],
    ids=['errors', 'states', 'path', 'inputs', 'estimates'],
)
def test_plot_functions_label_axes_with_units_and_overlay_runs(draw, xlabel, ylabel):
    ax: Axes = Figure().add_subplot()
    draw(ax, _fake_runs(2))
    assert (ax.get_xlabel(), ax.get_ylabel()) == (xlabel, ylabel)
    labels = ax.get_legend_handles_labels()[1]
    assert any(lab.startswith('run0') for lab in labels) and any(lab.startswith('run1') for lab in labels)


def test_long_bag_keeps_plot_series_bounded(tmp_path):
    bag = SyntheticBag(tmp_path / 'long', topics={'odom', 'reference'})
    for k in range(3000):
        t_ns = 10_000_000 * k
        bag.reference(t_ns, t_ns, Pose2D(0.0, 0.0, 0.0))
        bag.odom(t_ns, t_ns, Pose2D(0.0, 0.0, 0.0))
    path = bag.close()
    from unicycle_abc_ros.analysis.metrics import AnalysisOptions
    from unicycle_abc_ros.bags import TopicNames

    res = analyze_bag(path, 'long', TopicNames(), AnalysisOptions(max_points=100))
    assert res.metrics.samples.aligned == 3000
    assert len(res.series.track) <= 101


# -- bad input ----------------------------------------------------------------------------------


def _empty_bag(tmp: Path) -> Path:
    return SyntheticBag(tmp / 'empty').close()


def _odom_only(tmp: Path) -> Path:
    bag = SyntheticBag(tmp / 'odom_only', topics={'odom'})
    bag.odom(0, 0, Pose2D(0.0, 0.0, 0.0))
    return bag.close()


def _truncated(tmp: Path) -> Path:
    bag = write_known_run(tmp / 'trunc')
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    return bag


def _killed(tmp: Path) -> Path:
    bag = _truncated(tmp)
    (bag / 'metadata.yaml').unlink()
    return bag


def _wrong_type(tmp: Path) -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    w = Writer(tmp / 'wrong', version=9, storage_plugin=StoragePlugin.MCAP)
    w.open()
    for topic in ('/odom', '/reference'):
        c = w.add_connection(topic, 'std_msgs/msg/String', typestore=ts)
        w.write(c, 0, ts.serialize_cdr(ts.types['std_msgs/msg/String'](data='x'), 'std_msgs/msg/String'))
    w.close()
    return tmp / 'wrong'


def _not_a_bag(tmp: Path) -> Path:
    (tmp / 'plain').mkdir()
    return tmp / 'plain'


BAD = {
    'nonexistent': (lambda tmp: tmp / 'nope', 'no such file or directory'),
    'empty': (_empty_bag, 'the bag is empty'),
    'missing_topic': (_odom_only, "topic 'reference' for reference is not in the bag"),
    'truncated': (_truncated, 'truncated or corrupt'),
    'killed_without_metadata': (_killed, 'not closed cleanly'),
    'wrong_type': (_wrong_type, 'has type std_msgs/msg/String; expected nav_msgs/msg/Odometry'),
    'not_a_bag': (_not_a_bag, 'not a rosbag2 bag'),
}


@pytest.mark.parametrize('case', sorted(BAD))
def test_bad_bag_exits_1_with_a_clear_message_and_no_traceback(case, tmp_path, capsys):
    make, expected = BAD[case]
    path = make(tmp_path)
    assert _analyze(str(path), '--out', str(tmp_path / 'out')) == 1
    err = capsys.readouterr().err
    assert expected in err
    assert err.startswith('analyze: error: ')
    assert 'Traceback' not in err


def test_bad_bag_from_the_installed_executable_prints_no_traceback(tmp_path):
    # The console script, as a user runs it: exit code 1 and one line on stderr.
    exe = Path(sys.executable).parent / 'analyze'
    proc = subprocess.run(
        [str(exe), str(tmp_path / 'missing'), '--out', str(tmp_path / 'o')], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 1
    assert 'no such file or directory' in proc.stderr
    assert 'Traceback' not in proc.stderr


def test_analysis_never_imports_rclpy():
    code = (
        'import sys; import unicycle_abc_ros.analysis, unicycle_abc_ros.cli.analyze, unicycle_abc_ros.cli.replay, '
        'unicycle_abc_ros.analysis.replay, unicycle_abc_ros.analysis.recover, unicycle_abc_ros.analysis.figures, '
        'unicycle_abc_ros.analysis.report; print("rclpy" in sys.modules)'
    )
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == 'False'


# -- the shipped reference bags ------------------------------------------------------------------


@pytest.mark.parametrize('name', sorted(SHIPPED))
def test_shipped_bag_analysis_writes_every_figure_and_the_report(name, tmp_path):
    bag = SHIPPED[name]
    assert (bag / 'metadata.yaml').exists(), f'{bag} is missing: it ships with the repository (bags/README.md)'
    out = tmp_path / 'out'
    assert _analyze(str(bag), '--out', str(out)) == 0
    for fig in FIGURES:
        assert (out / fig).stat().st_size > 10_000
    m = json.loads((out / 'metrics.json').read_text())['runs'][0]
    # The paper scenario converges: the estimates end within 1 % of v_r = 0.5, omega_r = 0.6.
    assert abs(m['estimates']['v_hat_rel_error']) < 0.01
    assert abs(m['estimates']['omega_hat_rel_error']) < 0.01
    assert max(m['diagnostics']['same_inputs_max_abs'].values()) < 1e-9
    shutil.rmtree(out)
