"""docs/figures/tune_convergence.png and tune_estimates.png from two `tune` output directories.

.venv/bin/python tools/tune_figures.py docs/tuning/paper_adaptive docs/tuning/paper_kanayama
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from unicycle_abc_ros.cli.tune import build_problem, parser
from unicycle_abc_ros.sim.scenario import load_scenario
from unicycle_abc_ros.sim.tune_report import check_run, plot_convergence, plot_estimates


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('runs', type=Path, nargs='+', help='tune --out directories')
    p.add_argument('--figures', type=Path, default=Path('docs/figures'))
    args = p.parse_args(argv)
    fig = Figure(figsize=(6.4, 4.0))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for run in args.runs:
        summary = json.loads((run / 'summary.json').read_text())
        history = np.loadtxt(run / 'history.csv', delimiter=',', skiprows=1, ndmin=2)
        plot_convergence(ax, history, summary['law'])
    ax.set_title('tune --scenario paper, |u1| <= 0.93, |u2| <= 1.0, wheel <= 30')
    fig.tight_layout()
    fig.savefig(args.figures / 'tune_convergence.png', dpi=110)
    for run in args.runs:
        summary = json.loads((run / 'summary.json').read_text())
        if summary['law'] != 'adaptive':
            continue
        argv_run = shlex.split(summary['command'])[1:]  # the recorded command, re-parsed
        problem, scenario = build_problem(parser().parse_args(argv_run))
        tuned, _ = check_run(problem, scenario, summary['gains'])
        paper, _ = check_run(problem, load_scenario(summary['scenario']), summary['start_gains'])
        fig = Figure(figsize=(6.4, 5.0))
        FigureCanvasAgg(fig)
        ax_v, ax_w = fig.subplots(2, 1, sharex=True)
        plot_estimates(ax_v, ax_w, [('tuned', tuned), ('paper gains', paper)], problem.v_r, problem.omega_r)
        ax_v.set_title('adaptive law, paper start: the estimates of v_r and omega_r')
        fig.tight_layout()
        fig.savefig(args.figures / 'tune_estimates.png', dpi=110)
    return 0


if __name__ == '__main__':
    sys.exit(main())
