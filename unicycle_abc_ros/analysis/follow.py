"""Following a leader, measured from where both robots truly were: path error, gap, estimates.

Both the live bag (``/leader/ground_truth``, ``/follower/ground_truth``) and ``simulate`` give the
two true tracks; nothing here asks the controller what it aimed at. For each follower sample at
``t``:

- **path error**: its distance to the leader's path driven up to ``t`` (the nearest point on the
  polyline of the leader's positions, within ``search_s`` before ``t``, and from half a second
  before the previous sample's nearest point on, so that a path that crosses itself is not
  mistaken for the part the follower is on);
- **gap in time**: ``t`` minus the time at which the leader was at that nearest point;
- **gap in distance**: the straight distance to the leader at ``t``;
- **estimates**: the twist the follower's law drove on (``controller_state`` ``v_hat``,
  ``omega_hat``; the composite law reports its estimated twist plus corrections) against the
  leader's true twist at the time the gap points to, times the rate at which the follower goes
  through the leader's time (1 while the gap holds; less while slowing to the stand-off, more
  while catching up after it).

Means and extremes are over ``t >= settle_s`` from the first follower sample.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from unicycle_abc_ros.errors import BagError

__all__ = [
    'FOLLOW_TOPICS',
    'FollowMetrics',
    'FollowTracks',
    'follow_metrics',
    'follow_tracks_from_bag',
    'follow_tracks_from_sim',
    'is_follow_bag',
    'write_follow_figure',
    'write_follow_report',
]

_BACK_S = 0.5  # [s] how far back along the leader's time the nearest point may move between two samples
#: The namespaces of the follow demo's two robots.
FOLLOW_TOPICS = {'leader': '/leader/ground_truth', 'follower': '/follower/ground_truth'}


@dataclass(frozen=True)
class FollowTracks:
    """The two true tracks on one time axis [s] (from the follower's first sample), and the estimates."""

    leader: np.ndarray  # (n, 6): t, x, y, theta, v, omega
    follower: np.ndarray  # (m, 3): t, x, y
    estimates: np.ndarray | None = None  # (k, 3): t, v_hat, omega_hat, while tracking


@dataclass(frozen=True)
class FollowMetrics:
    settle_s: float  # [s], the means start here
    duration_s: float  # [s]
    path_error_mean_m: float
    path_error_max_m: float
    gap_time_mean_s: float
    gap_time_max_s: float
    gap_distance_mean_m: float
    gap_distance_min_m: float
    v_estimate_rms_mps: float  # nan without estimates
    omega_estimate_rms_radps: float

    def lines(self) -> list[str]:
        rows = [
            ('path error, mean [mm]', f'{self.path_error_mean_m * 1e3:.3f}'),
            ('path error, worst [mm]', f'{self.path_error_max_m * 1e3:.3f}'),
            ('gap in time, mean [s]', f'{self.gap_time_mean_s:.3f}'),
            ('gap in time, longest [s]', f'{self.gap_time_max_s:.3f}'),
            ('gap in distance, mean [m]', f'{self.gap_distance_mean_m:.3f}'),
            ('gap in distance, closest [m]', f'{self.gap_distance_min_m:.3f}'),
            ('v estimate vs the leader, RMS [m/s]', f'{self.v_estimate_rms_mps:.4f}'),
            ('omega estimate vs the leader, RMS [rad/s]', f'{self.omega_estimate_rms_radps:.4f}'),
        ]
        width = max(len(k) for k, _ in rows)
        head = f'follow, from t = {self.settle_s:g} s of {self.duration_s:.1f} s'
        return [head, *(f'  {k:<{width}}  {v}' for k, v in rows)]


def _nearest_on_path(leader: np.ndarray, follower: np.ndarray, search_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Per follower sample: distance to the leader's polyline driven before it, and the time there."""
    lt, lx, ly = leader[:, 0], leader[:, 1], leader[:, 2]
    dist = np.full(len(follower), np.nan)
    when = np.full(len(follower), np.nan)
    last = -math.inf  # the leader time found for the previous sample: the follower moves on along the path
    for i, (t, x, y) in enumerate(follower):
        hi = int(np.searchsorted(lt, t, side='right'))
        # From just before the previous point on: where the leader's path crosses itself, the
        # follower is on the part it has reached, not on the other one.
        lo = int(np.searchsorted(lt, max(t - search_s, last - _BACK_S), side='left'))
        if hi - lo < 2:
            continue
        ax, ay, bx, by = lx[lo : hi - 1], ly[lo : hi - 1], lx[lo + 1 : hi], ly[lo + 1 : hi]
        dx, dy = bx - ax, by - ay
        seg = dx * dx + dy * dy
        with np.errstate(invalid='ignore', divide='ignore'):
            f = np.clip(np.where(seg > 0.0, ((x - ax) * dx + (y - ay) * dy) / seg, 0.0), 0.0, 1.0)
        d2 = (ax + f * dx - x) ** 2 + (ay + f * dy - y) ** 2
        # The latest of the nearest (a stop leaves many points at one place: the follower is behind the last).
        j = int(np.flatnonzero(d2 <= d2.min() + 1e-12)[-1])
        dist[i] = math.sqrt(d2[j])
        when[i] = last = lt[lo + j] + f[j] * (lt[lo + j + 1] - lt[lo + j])
    return dist, when


def _leader_twist_at_follower(
    tracks: FollowTracks, when: np.ndarray, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The leader's true twist where the follower is, times the rate at which the follower goes through the
    leader's time (1 while the gap holds; below 1 while slowing to the stand-off, above while catching up)."""
    leader, t = tracks.leader, tracks.follower[:, 0]
    at = np.where(np.isfinite(when), when, t)
    rate = np.gradient(at, t) if len(t) > 1 else np.ones_like(t)
    width = max(1, int(round(0.2 / max(np.median(np.diff(t)) if len(t) > 1 else 1.0, 1e-9))))
    box = np.ones(width)  # the nearest point moves in steps; averaged over 0.2 s, the ends over what there is
    rate = np.convolve(rate, box, mode='same') / np.convolve(np.ones_like(rate), box, mode='same')
    at_e, rate_e = np.interp(times, t, at), np.interp(times, t, rate)
    v = np.interp(at_e, leader[:, 0], leader[:, 4]) * rate_e
    w = np.interp(at_e, leader[:, 0], leader[:, 5]) * rate_e
    return v, w


def follow_metrics(tracks: FollowTracks, settle_s: float = 10.0, search_s: float = 20.0) -> FollowMetrics:
    leader, follower = tracks.leader, tracks.follower
    dist, when = _nearest_on_path(leader, follower, search_s)
    t = follower[:, 0]
    gap_t = t - when
    lx = np.interp(t, leader[:, 0], leader[:, 1])
    ly = np.interp(t, leader[:, 0], leader[:, 2])
    gap_d = np.hypot(lx - follower[:, 1], ly - follower[:, 2])
    m = (t >= settle_s) & np.isfinite(dist)
    if not m.any():
        msg = f'no follower sample after {settle_s:g} s with the leader ahead of it'
        raise BagError(msg)
    v_rms = w_rms = math.nan
    est = tracks.estimates
    if est is not None and len(est):
        e = est[est[:, 0] >= settle_s]
        v_true, w_true = _leader_twist_at_follower(tracks, when, e[:, 0])
        if len(e):
            v_rms = float(np.sqrt(np.mean((e[:, 1] - v_true) ** 2)))
            w_rms = float(np.sqrt(np.mean((e[:, 2] - w_true) ** 2)))
    return FollowMetrics(
        settle_s,
        float(t[-1] - t[0]),
        float(dist[m].mean()),
        float(dist[m].max()),
        float(np.nanmean(gap_t[m])),
        float(np.nanmax(gap_t[m])),
        float(gap_d[m].mean()),
        float(gap_d[m].min()),
        v_rms,
        w_rms,
    )


def follow_tracks_from_sim(result) -> FollowTracks:
    """The tracks of a ``simulate`` run of a leader scenario (``reference: {kind: leader}``)."""
    leader = result.scenario.make_reference()
    t = result['t']
    samples = [leader.sample(float(s)) for s in t]
    lead = np.array([(s_t, *s.pose, *s.twist) for s_t, s in zip(t, samples, strict=True)])
    fol = np.column_stack((t, result['x'], result['y']))
    tracking = result['inputs_fresh'] == 1.0
    est = np.column_stack((t, result['v_hat'], result['omega_hat']))[tracking]
    return FollowTracks(lead, fol, est)


def is_follow_bag(summary) -> bool:
    return all(topic in summary.topics for topic in FOLLOW_TOPICS.values())


def follow_tracks_from_bag(path: Path | str, leader: str = 'leader', follower: str = 'follower') -> FollowTracks:
    """The two robots' ``ground_truth`` and the follower's ``controller_state`` of a follow bag."""
    from unicycle_abc_ros.bags import TopicNames, open_run

    def read(ns: str, roles: tuple[str, ...]) -> dict[str, list]:
        absent = '/_not_recorded'
        names = TopicNames(
            odom=absent,
            reference=absent,
            cmd_vel=absent,
            wheel_speeds=absent,
            controller_state=f'/{ns}/controller_state',
            controller_config=absent,
            ground_truth=f'/{ns}/ground_truth',
        )
        out: dict[str, list] = {r: [] for r in roles}
        with open_run(path, names, require=('ground_truth',)) as run:
            for role, rec in run.records([r for r in roles if r in run.topics]):
                out[role].append(rec)
        return out

    lead = read(leader, ('ground_truth',))['ground_truth']
    fol = read(follower, ('ground_truth', 'controller_state'))
    if not lead or not fol['ground_truth']:
        msg = f'{path}: a follow bag needs /{leader}/ground_truth and /{follower}/ground_truth'
        raise BagError(msg)
    t0 = fol['ground_truth'][0].stamp_ns
    leader_arr = np.array([((r.stamp_ns - t0) * 1e-9, *r.pose, *r.twist) for r in lead])
    follower_arr = np.array([((r.stamp_ns - t0) * 1e-9, r.pose.x, r.pose.y) for r in fol['ground_truth']])
    states = [s for s in fol['controller_state'] if s.state.inputs_fresh == 1.0]
    est = np.array([((s.stamp_ns - t0) * 1e-9, s.state.v_hat, s.state.omega_hat) for s in states]).reshape(-1, 3)
    order = np.argsort(leader_arr[:, 0], kind='stable')
    return FollowTracks(leader_arr[order], follower_arr, est)


def write_follow_figure(tracks: FollowTracks, path: Path, settle_s: float = 10.0, search_s: float = 20.0) -> Path:
    """Four panels: both paths; the path error; the gap in time and distance; the estimates against the leader."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    leader, follower = tracks.leader, tracks.follower
    dist, when = _nearest_on_path(leader, follower, search_s)
    t = follower[:, 0]
    fig, ax = plt.subplots(2, 2, figsize=(12, 8), constrained_layout=True)
    a = ax[0, 0]
    a.plot(leader[:, 1], leader[:, 2], 'k-', lw=2.5, alpha=0.35, label='leader')
    a.plot(follower[:, 1], follower[:, 2], 'C0-', lw=1, label='follower')
    a.set(xlabel='x [m]', ylabel='y [m]', title='paths', aspect='equal')
    a.legend()
    a = ax[0, 1]
    a.plot(t, dist * 1e3, 'C3-', lw=0.8)
    a.axvline(settle_s, color='0.6', ls=':')
    a.set(xlabel='t [s]', ylabel='distance to the leader path [mm]', title='path error')
    a = ax[1, 0]
    a.plot(t, t - when, 'C2-', lw=1, label='gap in time [s]')
    lx = np.interp(t, leader[:, 0], leader[:, 1])
    ly = np.interp(t, leader[:, 0], leader[:, 2])
    a.plot(t, np.hypot(lx - follower[:, 1], ly - follower[:, 2]), 'C1-', lw=1, label='gap in distance [m]')
    a.set(xlabel='t [s]', title='gap', ylim=(0, None))
    a.legend()
    a = ax[1, 1]
    est = tracks.estimates
    v_true, w_true = _leader_twist_at_follower(tracks, when, t)
    a.plot(t, v_true, 'k-', lw=2.5, alpha=0.35, label="leader's v where the follower is (x its rate)")
    a.plot(t, w_true, '-', color='0.3', lw=2.5, alpha=0.35, label="leader's ω there")
    if est is not None and len(est):
        a.plot(est[:, 0], est[:, 1], 'C0-', lw=0.8, label='v the law drove on [m/s]')
        a.plot(est[:, 0], est[:, 2], 'C1-', lw=0.8, label='ω the law drove on [rad/s]')
    a.set(xlabel='t [s]', title="estimates against the leader's true twist")
    a.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_follow_report(metrics: FollowMetrics, out: Path, title: str) -> tuple[Path, Path]:
    out.mkdir(parents=True, exist_ok=True)
    (out / 'follow.json').write_text(json.dumps(asdict(metrics), indent=1) + '\n')
    text = '\n'.join([f'# {title}', '', '```', *metrics.lines(), '```', '', '![follow](fig_follow.png)', ''])
    (out / 'follow.md').write_text(text)
    return out / 'follow.json', out / 'follow.md'
