"""The paper's Figures 2-6 for one run, or several runs overlaid.

Each ``plot_*`` function draws onto a matplotlib ``Axes`` that the caller owns and never calls
``show()``. :func:`write_paper_figures` composes them into PNG files with matplotlib's
object API (no pyplot, so no global figure state), on the Agg canvas.

As in the paper, the robot is a solid line and the reference a dashed one. Where a run has ground
truth, Figures 2 and 4 add the true error and the true path as dotted lines: the solid ones are
what odometry sees.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from unicycle_abc_ros.analysis.metrics import TRACK_COLUMNS, TRUTH_COLUMNS, RunResult

__all__ = [
    'FIGURES',
    'plot_error',
    'plot_estimate',
    'plot_input',
    'plot_path',
    'plot_tracking',
    'write_paper_figures',
]

_C = {name: i for i, name in enumerate(TRACK_COLUMNS)}
_G = {name: i for i, name in enumerate(TRUTH_COLUMNS)}

#: File name and caption of each figure, numbered as in the paper.
FIGURES = {
    'fig2_errors.png': 'Figure 2: tracking errors x_e, y_e and theta_e (as odometry sees them; true: dotted)',
    'fig3_states.png': 'Figure 3: x, y and theta of the robot (solid) and the reference (dashed)',
    'fig4_path.png': 'Figure 4: reference path (dashed) and robot path (solid; true: dotted) in the plane',
    'fig5_inputs.png': 'Figure 5: control inputs u1 = v and u2 = omega',
    'fig6_estimates.png': 'Figure 6: estimates omega_hat_r and v_hat_r against the true values (dashed)',
}

_ERROR_LABELS = {'x_e': r'$x_e$ [m]', 'y_e': r'$y_e$ [m]', 'theta_e': r'$\theta_e$ [rad]'}
_STATE_LABELS = {
    'x': ('x', 'x_r', r'$x$ [m]'),
    'y': ('y', 'y_r', r'$y$ [m]'),
    'theta': ('theta', 'theta_r', r'$\theta$ [rad]'),
}
_INPUT_LABELS = {'u1': (1, r'$u_1 = v$ [m/s]'), 'u2': (2, r'$u_2 = \omega$ [rad/s]')}
_ESTIMATE_LABELS = {
    'omega_hat': (2, 'omega_r', r'$\hat\omega_r$ [rad/s]'),
    'v_hat': (1, 'v_r', r'$\hat v_r$ [m/s]'),
}


def _color(i: int) -> str:
    return f'C{i % 10}'


def _legend(ax: Axes) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc='best', fontsize='small')


def _truth(run: RunResult) -> np.ndarray | None:
    return run.series.truth if len(run.series.truth) else None


def plot_error(ax: Axes, runs: Sequence[RunResult], component: str) -> None:
    """Figure 2: one error component (``x_e``, ``y_e`` or ``theta_e``) against time.

    Solid: the error as odometry sees it; dotted, where the run has ground truth: the true error.
    """
    for i, run in enumerate(runs):
        tr = run.series.track
        ax.plot(tr[:, _C['t']], tr[:, _C[component]], color=_color(i), label=run.label)
        g = _truth(run)
        if g is not None:
            ax.plot(g[:, _G['t']], g[:, _G[component]], ':', color=_color(i), label=f'{run.label} true')
    ax.axhline(0.0, color='0.6', linewidth=0.8)
    ax.set_xlabel('time [s]')
    ax.set_ylabel(_ERROR_LABELS[component])
    ax.grid(True, alpha=0.3)
    _legend(ax)


def plot_tracking(ax: Axes, runs: Sequence[RunResult], axis: str) -> None:
    """Figure 3: ``x``, ``y`` or ``theta`` of the robot (solid) and of the reference (dashed)."""
    robot, ref, ylabel = _STATE_LABELS[axis]
    single = len(runs) == 1
    for i, run in enumerate(runs):
        tr = run.series.track
        t = tr[:, _C['t']]
        ax.plot(t, tr[:, _C[robot]], color=_color(i), label=f'{run.label} robot')
        ax.plot(t, tr[:, _C[ref]], '--', color='k' if single else _color(i), alpha=0.8, label=f'{run.label} reference')
    ax.set_xlabel('time [s]')
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    _legend(ax)


def plot_path(ax: Axes, runs: Sequence[RunResult]) -> None:
    """Figure 4: the robot's path (solid; dotted: the true path, with ground truth) and the reference (dashed)."""
    single = len(runs) == 1
    for i, run in enumerate(runs):
        tr = run.series.track
        ax.plot(tr[:, _C['x']], tr[:, _C['y']], color=_color(i), label=f'{run.label} robot')
        ax.plot(
            tr[:, _C['x_r']],
            tr[:, _C['y_r']],
            '--',
            color='k' if single else _color(i),
            alpha=0.8,
            label=f'{run.label} reference',
        )
        if len(tr):
            ax.plot(tr[0, _C['x']], tr[0, _C['y']], 'o', color=_color(i), markersize=4)
        g = _truth(run)
        if g is not None:
            ax.plot(g[:, _G['x']], g[:, _G['y']], ':', color=_color(i), label=f'{run.label} true')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.3)
    _legend(ax)


def plot_input(ax: Axes, runs: Sequence[RunResult], which: str) -> None:
    """Figure 5: the command ``u1`` (linear velocity) or ``u2`` (angular velocity) sent, against time."""
    col, ylabel = _INPUT_LABELS[which]
    for i, run in enumerate(runs):
        c = run.series.commands
        ax.plot(c[:, 0], c[:, col], color=_color(i), label=run.label, drawstyle='steps-post')
    ax.set_xlabel('time [s]')
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    _legend(ax)


def plot_estimate(ax: Axes, runs: Sequence[RunResult], which: str) -> None:
    """Figure 6: the estimate ``omega_hat`` or ``v_hat`` (solid) and the reference's true value (dashed)."""
    col, true_col, ylabel = _ESTIMATE_LABELS[which]
    single = len(runs) == 1
    for i, run in enumerate(runs):
        e = run.series.estimates
        ax.plot(e[:, 0], e[:, col], color=_color(i), label=run.label)
        tr = run.series.track
        if len(tr) and np.any(tr[:, _C[true_col]] != 0.0):
            ax.plot(
                tr[:, _C['t']],
                tr[:, _C[true_col]],
                '--',
                color='k' if single else _color(i),
                alpha=0.8,
                label=f'{run.label} true',
            )
    ax.set_xlabel('time [s]')
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    _legend(ax)


def _figure(nrows: int, height: float) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=(7.0, height), layout='constrained')
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(nrows, 1, i + 1) for i in range(nrows)]
    return fig, axes


def write_paper_figures(runs: Sequence[RunResult], out_dir: Path | str, dpi: int = 110) -> list[Path]:
    """Write Figures 2-6 (see :data:`FIGURES`) for ``runs`` into ``out_dir``; return their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []

    def save(fig: Figure, name: str) -> None:
        fig.suptitle(FIGURES[name].split(': ', 1)[1])
        path = out / name
        fig.savefig(path, dpi=dpi)
        paths.append(path)

    fig, axes = _figure(3, 7.0)
    for ax, comp in zip(axes, ('x_e', 'y_e', 'theta_e')):
        plot_error(ax, runs, comp)
    save(fig, 'fig2_errors.png')

    fig, axes = _figure(3, 7.5)
    for ax, axis in zip(axes, ('x', 'y', 'theta')):
        plot_tracking(ax, runs, axis)
    save(fig, 'fig3_states.png')

    fig, axes = _figure(1, 6.0)
    plot_path(axes[0], runs)
    save(fig, 'fig4_path.png')

    fig, axes = _figure(2, 5.5)
    for ax, which in zip(axes, ('u1', 'u2')):
        plot_input(ax, runs, which)
    save(fig, 'fig5_inputs.png')

    fig, axes = _figure(2, 5.5)
    for ax, which in zip(axes, ('omega_hat', 'v_hat')):
        plot_estimate(ax, runs, which)
    save(fig, 'fig6_estimates.png')
    return paths
