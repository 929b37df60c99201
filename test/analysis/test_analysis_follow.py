"""The follow analysis (analysis.follow) on tracks whose answers are known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_abc_ros.analysis.follow import FollowTracks, follow_metrics, write_follow_figure, write_follow_report


def _line(offset_m: float, gap_s: float, v: float = 0.5, rate_hz: float = 100.0, duration_s: float = 30.0):
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    leader = np.column_stack((t, v * t, np.zeros_like(t), np.zeros_like(t), np.full_like(t, v), np.zeros_like(t)))
    behind = np.clip(t - gap_s, 0.0, None)
    follower = np.column_stack((t, v * behind, np.full_like(t, offset_m)))
    estimates = np.column_stack((t, np.full_like(t, v + 0.01), np.full_like(t, 0.02)))
    return FollowTracks(leader, follower, estimates)


def test_a_follower_beside_the_leaders_line_a_gap_behind_is_measured_as_such():
    m = follow_metrics(_line(0.005, 1.5))
    assert m.path_error_mean_m == pytest.approx(0.005, abs=1e-12)
    assert m.path_error_max_m == pytest.approx(0.005, abs=1e-12)
    assert m.gap_time_mean_s == pytest.approx(1.5, abs=1e-9)
    assert m.gap_distance_mean_m == pytest.approx(math.hypot(0.75, 0.005), abs=1e-9)
    assert m.v_estimate_rms_mps == pytest.approx(0.01, abs=1e-6)  # the law drove on 0.51 for the leader's 0.5
    assert m.omega_estimate_rms_radps == pytest.approx(0.02, abs=1e-9)


def test_on_a_path_that_crosses_itself_the_follower_is_on_the_part_it_has_reached():
    # A circle of radius 1 driven twice: the follower 2 s behind is near the first lap's points too.
    t = np.arange(0.0, 40.0, 0.01)
    w, r = 0.5, 1.0
    leader = np.column_stack(
        (t, r * np.sin(w * t), r * (1 - np.cos(w * t)), w * t, np.full_like(t, r * w), np.full_like(t, w))
    )
    s = np.clip(t - 2.0, 0.0, None)
    follower = np.column_stack((t, r * np.sin(w * s), r * (1 - np.cos(w * s))))
    m = follow_metrics(FollowTracks(leader, follower), search_s=40.0)
    assert m.gap_time_max_s == pytest.approx(2.0, abs=0.02)  # not the lap before (2 + 4 pi s)
    assert m.path_error_max_m < 1e-4


def test_the_follow_report_and_figure_are_written(tmp_path):
    tracks = _line(0.002, 1.0)
    m = follow_metrics(tracks)
    json_path, md = write_follow_report(m, tmp_path, 'Follow: line')
    fig = write_follow_figure(tracks, tmp_path / 'fig_follow.png')
    assert fig.stat().st_size > 10_000 and json_path.is_file()
    assert 'path error, mean [mm]                      2.000' in md.read_text()
