"""The follow study (README, "Follow a leader"): laws x perception on ``config/scenario_follow.yaml``.

Each row follows the same leader (a base driven through the maneuvers profile) 1.5 s behind, with
the perception of its column. The error is the follower's true position against the leader's true
pose at the follow time; means and worst values are over the run after its first 10 s. What each law
is given: ``composite`` and ``kanayama, estimated twist`` the leader's poses alone (the follow time's
centred fit); ``kanayama, true twist`` the leader's own twist interpolated at the follow time
(a baseline no sensor gives); the paper's law the poses, adapting its own twist.
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path

import numpy as np

from unicycle_abc_ros.analysis.follow import follow_metrics, follow_tracks_from_sim, write_follow_figure
from unicycle_abc_ros.sim.scenario import Perception, load_scenario
from unicycle_abc_ros.sim.simulator import simulate

__all__ = ['LAWS', 'PERCEPTION', 'TARGETS', 'follow_row', 'run_follow_study']

#: (label, law, reference_twist)
LAWS = (
    ('composite (velocity-free)', 'composite', 'message'),
    ('kanayama, estimated twist', 'kanayama', 'estimated'),
    ('kanayama, true twist', 'kanayama', 'message'),
    ("paper's law (adaptive)", 'adaptive', 'message'),
)
#: (label, rate [Hz], latency [s], noise [m and rad])
PERCEPTION = (('30 Hz, 50 ms, 5 mm / 5 mrad', 30.0, 0.05, 0.005), ('10 Hz, 150 ms, 20 mm / 20 mrad', 10.0, 0.15, 0.02))
#: The issue's targets at the first perception: mean, its ratio to Kanayama told the twist, worst.
TARGETS = {'mean_m': 0.006, 'ratio': 1.5, 'worst_m': 0.030}


def follow_row(law: str, twist: str, rate_hz: float, latency_s: float, noise: float, settle_s: float = 10.0):
    """``(mean [m], worst [m], result)`` of the follow scenario with this law and perception."""
    base = load_scenario('follow')
    scenario = dataclasses.replace(
        base,
        controller=dataclasses.replace(base.controller, law=law, reference_twist=twist),
        timing=dataclasses.replace(base.timing, reference_delay_s=latency_s),
        perception=Perception(rate_hz=rate_hz, position_noise=noise, heading_noise=noise, seed=base.perception.seed),
    )
    result = simulate(scenario)
    after = result['t'] >= settle_s
    err = np.hypot(result['x'] - result['x_r'], result['y'] - result['y_r'])[after]
    return float(err.mean()), float(err.max()), result


def run_follow_study(out: Path, figure: Path) -> list[dict]:
    rows = []
    first = None
    for p_label, rate, latency, noise in PERCEPTION:
        for label, law, twist in LAWS:
            mean, worst, result = follow_row(law, twist, rate, latency, noise)
            rows.append({'perception': p_label, 'law': label, 'mean_mm': mean * 1e3, 'worst_mm': worst * 1e3})
            print(f'{p_label:32s} {label:28s} mean {mean * 1e3:8.2f} mm  worst {worst * 1e3:8.1f} mm', flush=True)
            if first is None and law == 'composite':
                first = result
    out.mkdir(parents=True, exist_ok=True)
    with (out / 'follow.csv').open('w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    told = next(r for r in rows if r['law'] == 'kanayama, true twist')['mean_mm']
    new = rows[0]
    lines = [
        '# Follow study',
        '',
        'Regenerate with `make follow-study`. Scenario `config/scenario_follow.yaml`; error against the leader at the '
        'follow time, after the first 10 s.',
        '',
        '| perception | law | mean [mm] | worst [mm] |',
        '|---|---|---|---|',
        *(f'| {r["perception"]} | {r["law"]} | {r["mean_mm"]:.2f} | {r["worst_mm"]:.1f} |' for r in rows),
        '',
        f'Targets at 30 Hz / 50 ms / 5 mm: mean {new["mean_mm"]:.2f} mm (target <= {TARGETS["mean_m"] * 1e3:g}), '
        f'{new["mean_mm"] / told:.2f}x Kanayama told the twist (target <= {TARGETS["ratio"]:g}), worst '
        f'{new["worst_mm"]:.1f} mm (target <= {TARGETS["worst_m"] * 1e3:g}).',
        '',
    ]
    (out / 'follow.md').write_text('\n'.join(lines))
    assert first is not None
    write_follow_figure(follow_tracks_from_sim(first), figure)
    print('\n'.join(follow_metrics(follow_tracks_from_sim(first)).lines()))
    return rows
