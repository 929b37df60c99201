"""A user's timed trajectory (CSV or nav_msgs/Path): good input plays back exactly, bad input names its row."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_abc_ros.core.controller import ControllerConfig
from unicycle_abc_ros.core.reference import make_reference
from unicycle_abc_ros.core.trajectory import TimedTrajectory, load_trajectory_csv
from unicycle_abc_ros.core.types import TrackingError
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.sim.scenario import Scenario
from unicycle_abc_ros.sim.simulator import simulate, steady_rms_position


def _circle_csv(path, rate_hz=20.0, duration_s=40.0, heading=True, header=True):
    circle = make_reference('circle', v_r=0.5, omega_r=0.3)
    lines = (['t,x,y,theta'] if heading else ['t,x,y']) if header else []
    for j in range(int(duration_s * rate_hz) + 1):
        t = j / rate_hz
        p = circle.sample(t).pose
        lines.append(f'{t:.6f},{p.x:.9f},{p.y:.9f}' + (f',{p.theta:.9f}' if heading else ''))
    path.write_text('\n'.join(lines) + '\n')
    return circle


@pytest.mark.parametrize('heading', [True, False])
def test_a_csv_trajectory_plays_back_its_path_and_its_own_lag_free_twist(tmp_path, heading):
    circle = _circle_csv(tmp_path / 'c.csv', heading=heading)
    traj = load_trajectory_csv(tmp_path / 'c.csv')
    for t in np.linspace(1.0, 39.0, 77):  # between samples too
        got, want = traj.sample(t), circle.sample(t)
        assert math.hypot(got.pose.x - want.pose.x, got.pose.y - want.pose.y) < 1e-4
        assert abs(math.remainder(got.pose.theta - want.pose.theta, math.tau)) < 2e-3
        assert got.twist.v == pytest.approx(0.5, abs=2e-3) and got.twist.omega == pytest.approx(0.3, abs=2e-3)
    end = traj.sample(100.0)  # after the last row: at rest there
    assert end.twist == (0.0, 0.0) and end.pose.x == pytest.approx(circle.sample(40.0).pose.x, abs=1e-6)


def test_the_composite_law_tracks_a_csv_trajectory_from_its_poses(tmp_path):
    _circle_csv(tmp_path / 'c.csv')
    sc = Scenario(
        name='csv',
        duration_s=40.0,
        reference={'kind': 'file', 'file': str(tmp_path / 'c.csv')},
        initial_error=TrackingError(0.2, 0.2, 0.2),
        controller=ControllerConfig(law='composite'),
    )
    assert steady_rms_position(simulate(sc)) < 0.002


@pytest.mark.parametrize(
    ('rows', 'message'),
    [
        (['t,x,y', '0,0,0', '0.2,0.1,0', '0.1,0.2,0'], r'c\.csv: row 4: t = 0\.1 s is not after the previous row'),
        (['t,x,y', '0,0,0', '0.1,nan,0'], r'c\.csv: row 3: x = nan is not a finite number'),
        (['0,0,0,0', '0.1,0.05,0,1.5708', '0.2,0.1,0,0'], r'c\.csv: row 1: theta = 0\.000 rad, but the path heads'),
        (['t,x,y', '0,0,0', '0.1,0.1'], r'c\.csv: row 3: 2 columns, expected 3'),
        (['t,x,y', '0,0,0', '0.1,abc,0'], r"c\.csv: row 3: 'abc' is not a number"),
        (['time,x,y', '0,0,0'], r'c\.csv: row 1: header'),
        (['0,0,0'], r'at least 2 samples'),
    ],
)
def test_bad_trajectory_input_gets_one_line_that_names_the_row(tmp_path, rows, message):
    (tmp_path / 'c.csv').write_text('\n'.join(rows) + '\n')
    with pytest.raises(ConfigError, match=message) as info:
        load_trajectory_csv(tmp_path / 'c.csv')
    assert '\n' not in str(info.value)


def test_driving_backwards_along_the_heading_is_not_a_contradiction():
    t = np.arange(5) * 0.1
    traj = TimedTrajectory(t, -0.05 * np.arange(5), np.zeros(5), np.zeros(5))  # reversing, facing +x
    assert traj.sample(0.2).twist.v == pytest.approx(-0.5)


def test_a_missing_file_and_kind_file_without_one_are_refused():
    with pytest.raises(ConfigError, match='does not exist'):
        load_trajectory_csv('/nonexistent/t.csv')
    with pytest.raises(ConfigError, match='needs the parameter file'):
        make_reference('file')
