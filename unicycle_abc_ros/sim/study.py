"""Tracking without the reference's velocity: laws x references x perception, headless.

``make study`` (``python -m unicycle_abc_ros.cli.study``) runs every law of :data:`LAWS` on every
reference of :data:`REFERENCES` under each perception of :data:`PERCEPTIONS`, on the ideal base at
100 Hz, and writes ``docs/study/study.md`` (the README's table), ``study.csv`` and the figure.
Each row states what its law was given: the reference message's twist (the truth) or only its
poses. ``--estimators`` adds the estimator comparison (lag against noise).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from unicycle_abc_ros.core.controller import ControllerConfig
from unicycle_abc_ros.core.reference import make_reference
from unicycle_abc_ros.core.reference_estimation import ReferenceEstimatorConfig, make_estimator
from unicycle_abc_ros.core.types import Pose2D
from unicycle_abc_ros.sim.scenario import Perception, Scenario, load_scenario
from unicycle_abc_ros.sim.simulator import STEADY_WINDOW_S, SimResult, simulate

__all__ = [
    'LAWS',
    'PERCEPTIONS',
    'REFERENCES',
    'Figures',
    'figures',
    'law_config',
    'perceived',
    'run_case',
    'run_study',
]

#: law label -> (what it is given, the controller's changes from the scenario's)
LAWS = {
    'paper': ('poses', {'law': 'adaptive'}),
    'composite': ('poses', {'law': 'composite'}),
    'kanayama_true': ('true twist', {'law': 'kanayama', 'reference_twist': 'message'}),
    'kanayama_estimated': ('poses', {'law': 'kanayama', 'reference_twist': 'estimated'}),
}
#: reference label -> scenario
REFERENCES = {'circle': 'paper', 'line': 'line', 'figure_eight': 'figure_eight', 'maneuvers': 'maneuvers'}
#: perception label -> (Perception, reference delay [s], the estimator's noise settings)
PERCEPTIONS = {
    'ideal': (Perception(), 0.0, {}),
    '30Hz_50ms_5mm': (
        Perception(rate_hz=30.0, position_noise=0.005, heading_noise=0.005, seed=1),
        0.05,
        {'position_noise': 0.005, 'heading_noise': 0.005},
    ),
}
SETTLE_S = 10.0  # [s], "after the first 10 s"
#: Each estimator along its one smoothing setting, for the lag-against-noise table.
ESTIMATOR_SWEEP = (
    ('kalman_accel', 'turn_change', (0.3, 1.0, 3.0, 10.0, 30.0)),
    ('kalman', 'turn_change', (0.1, 0.3, 1.0, 2.0, 5.0)),
    ('window', 'window_s', (0.15, 0.3, 0.6, 1.0, 2.0)),
)


def law_config(base: ControllerConfig, label: str, estimator: dict) -> ControllerConfig:
    """``base`` running law ``label`` of :data:`LAWS`, its estimator told the sensor's noise."""
    _, changes = LAWS[label]
    cfg = dataclasses.replace(base, **changes)
    if estimator:
        cfg = dataclasses.replace(cfg, reference_estimator=dataclasses.replace(cfg.reference_estimator, **estimator))
    return cfg


def perceived(scenario: Scenario, label: str) -> Scenario:
    """``scenario`` seen through perception ``label`` of :data:`PERCEPTIONS`."""
    perception, delay, _ = PERCEPTIONS[label]
    timing = dataclasses.replace(scenario.timing, reference_delay_s=delay)
    return dataclasses.replace(scenario, perception=perception, timing=timing)


@dataclass(frozen=True)
class Figures:
    """The figures of one run [m, m s]: all from the true robot against the true reference."""

    steady_rms: float  # RMS position error over the last STEADY_WINDOW_S
    mean_after: float  # mean position error after SETTLE_S
    max_after: float  # worst position error after SETTLE_S
    iae: float  # integral of the position error over the run
    stopped: str


def figures(result: SimResult) -> Figures:
    t = result['t']
    e = result.true_error()
    pos = np.hypot(e[:, 0], e[:, 1])
    late = t >= SETTLE_S
    steady = t >= t[-1] - STEADY_WINDOW_S + 1e-9
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    return Figures(
        float(np.sqrt(np.mean(pos[steady] ** 2))),
        float(np.mean(pos[late])) if late.any() else math.nan,
        float(np.max(pos[late])) if late.any() else math.nan,
        float(np.sum(pos) * dt),
        result.stopped,
    )


def run_case(reference: str, law: str, perception: str) -> tuple[Figures, SimResult]:
    sc = perceived(load_scenario(REFERENCES[reference]), perception)
    sc = dataclasses.replace(sc, controller=law_config(sc.controller, law, PERCEPTIONS[perception][2]))
    result = simulate(sc)
    return figures(result), result


def estimator_lag(method: str, noise_m: float, *, seed: int = 0, **settings: float) -> dict:
    """Lag and noise of one estimator on a step in turn rate (a line that turns into a circle), 30 Hz.

    ``lag_s``: when the omega estimate first reaches 63 % of the step; ``omega_rms``: the RMS of its
    omega error over the last 5 s of 15 (settled), at ``noise_m`` m / ``noise_m`` rad of pose noise.
    ``settings``: further :class:`ReferenceEstimatorConfig` fields (``turn_change``, ``window_s``).
    """
    floor = max(noise_m, 1e-4)
    cfg = ReferenceEstimatorConfig(method=method, position_noise=floor, heading_noise=floor, **settings)
    est = make_estimator(cfg)
    rng = np.random.default_rng(seed)
    line = make_reference('line', v_r=0.5)
    rate, t_step, w = 30.0, 5.0, 0.6
    ts, ws = [], []
    pose_step = line.sample(t_step).pose
    circle = make_reference('circle', v_r=0.5, omega_r=w, start_x=pose_step.x, start_y=pose_step.y,
                            start_theta=pose_step.theta)  # fmt: skip
    for j in range(int(15.0 * rate) + 1):
        t = j / rate
        pose = line.sample(t).pose if t < t_step else circle.sample(t - t_step).pose
        n = rng.normal(0.0, noise_m, 3)
        est.update(Pose2D(pose.x + n[0], pose.y + n[1], pose.theta + n[2]), round(t * 1e9))
        b = est.estimate()
        ts.append(t)
        ws.append(b.twist.omega if b else 0.0)
    ts_a, ws_a = np.array(ts), np.array(ws)
    after = (ts_a >= t_step) & (ws_a >= 0.63 * w)
    lag = float(ts_a[after][0] - t_step) if after.any() else math.inf
    settled = ts_a >= 10.0
    rms = float(np.sqrt(np.mean((ws_a[settled] - w) ** 2)))
    return {'method': method, 'noise_m': noise_m, **settings, 'lag_s': lag, 'omega_rms': rms}


def _progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def run_study(out: Path, figure: Path | None) -> list[dict]:
    rows = []
    cases = [(r, p, law) for p in PERCEPTIONS for r in REFERENCES for law in LAWS]
    t0 = time.monotonic()
    results = {}
    for i, (ref, per, law) in enumerate(cases, 1):
        f, res = run_case(ref, law, per)
        results[ref, per, law] = res
        given = LAWS[law][0]
        rows.append({'reference': ref, 'perception': per, 'law': law, 'given': given, **dataclasses.asdict(f)})
        _progress(f'[{i}/{len(cases)}] {ref:12s} {per:14s} {law:18s} steady {1e3 * f.steady_rms:8.3f} mm  '
                  f'mean {1e3 * f.mean_after:8.3f} mm  max {1e3 * f.max_after:8.2f} mm  ({time.monotonic() - t0:.0f} s)')  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    with (out / 'study.csv').open('w', newline='') as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lags = [estimator_lag(m, 0.005, **{knob: v}) for m, knob, values in ESTIMATOR_SWEEP for v in values]
    (out / 'study.md').write_text(_markdown(rows, lags))
    if figure is not None:
        _figure(results, figure)
    return rows


def _markdown(rows: list[dict], lags: list[dict]) -> str:
    lines = [
        '<!-- generated by `make study` (python -m unicycle_abc_ros.sim.study); do not edit -->',
        '',
        f'True position error [mm]: RMS over the last {STEADY_WINDOW_S:g} s; mean and worst after the first '
        f'{SETTLE_S:g} s. Ideal base, controller at 100 Hz.',
        '',
        '| perception | reference | law | given | steady RMS | mean after 10 s | worst after 10 s | IAE [m s] |',
        '|---|---|---|---|---|---|---|---|',
    ]
    for r in rows:
        note = f' (stopped: {r["stopped"]})' if r['stopped'] else ''
        lines.append(
            f'| {r["perception"]} | {r["reference"]} | {r["law"]} | {r["given"]} | {1e3 * r["steady_rms"]:.3f} | '
            f'{1e3 * r["mean_after"]:.3f} | {1e3 * r["max_after"]:.2f} | {r["iae"]:.3f}{note} |'
        )
    lines += [
        '',
        'Estimators on a step in turn rate (0 to 0.6 rad/s at 0.5 m/s), poses at 30 Hz with 5 mm / 5 mrad noise, '
        "along each one's smoothing setting: the time to 63 % of the step, and the RMS error of the turn rate once "
        'settled.',
        '',
        '| estimator | setting | lag to 63 % [s] | omega RMS settled [rad/s] |',
        '|---|---|---|---|',
    ]
    for g in lags:
        knob = 'window_s' if g['method'] == 'window' else 'turn_change'
        lines.append(f'| {g["method"]} | {knob} {g[knob]:g} | {g["lag_s"]:.3f} | {g["omega_rms"]:.4f} |')
    return '\n'.join(lines) + '\n'


def _figure(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(PERCEPTIONS), len(REFERENCES), figsize=(16, 7), sharex=False, squeeze=False)
    for i, per in enumerate(PERCEPTIONS):
        for j, ref in enumerate(REFERENCES):
            ax = axes[i][j]
            for law in LAWS:
                res = results[ref, per, law]
                e = res.true_error()
                ax.semilogy(res['t'], np.maximum(np.hypot(e[:, 0], e[:, 1]) * 1e3, 1e-4), label=f'{law} ({LAWS[law][0]})',
                            lw=1)  # fmt: skip
            ax.set_title(f'{ref}, {per}', fontsize=9)
            ax.set_ylim(1e-3, 2e3)
            ax.grid(True, which='major', alpha=0.3)
            if j == 0:
                ax.set_ylabel('true position error [mm]')
            if i == len(PERCEPTIONS) - 1:
                ax.set_xlabel('t [s]')
    axes[0][0].legend(fontsize=7, loc='upper right')
    fig.suptitle("Tracking without the reference's velocity: the paper's law, the composite law, Kanayama told or not")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
