"""A user's timed trajectory: samples ``(t, x, y[, theta])`` from a CSV file or a stamped ``nav_msgs/Path``.

The reference node plays it as a reference (``kind: file`` or ``kind: path``); the velocity-free
laws see only its poses. A trajectory known ahead has its future samples, so its twist comes from
central differences of its own samples, with no lag: it is published in the message's twist,
for a law that is told it (Kanayama with ``reference_twist: message``).

Between samples the pose is a cubic Hermite interpolant (slopes by central differences), so the
interpolated path is C^1; without a heading column the heading is the path's own tangent. Bad
input gets one :class:`~unicycle_abc_ros.errors.ConfigError` line that names the row.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from unicycle_abc_ros.core.geometry import wrap_angle
from unicycle_abc_ros.core.reference import ReferenceSample
from unicycle_abc_ros.core.schema import param
from unicycle_abc_ros.core.types import Pose2D, Twist2D
from unicycle_abc_ros.errors import ConfigError

__all__ = ['HEADING_TOLERANCE', 'FileReference', 'TimedTrajectory', 'load_trajectory_csv']

#: [rad] how far a given heading may differ from the path's direction of travel (or its reverse).
HEADING_TOLERANCE = math.radians(30.0)
_MOVING = 1e-3  # [m] a step shorter than this says nothing about the direction


class TimedTrajectory:
    """Poses at strictly increasing times, interpolated; at rest before the first and after the last.

    ``where`` names the source in errors (a file name, ``nav_msgs/Path``); ``rows`` the row
    number of each sample in it (a CSV's line numbers).
    """

    def __init__(
        self,
        t: np.ndarray,
        x: np.ndarray,
        y: np.ndarray,
        theta: np.ndarray | None = None,
        *,
        where: str = 'trajectory',
        rows: list[int] | None = None,
        heading_tolerance: float = HEADING_TOLERANCE,
        item: str = 'row',
    ) -> None:
        t, x, y = (np.asarray(a, dtype=float) for a in (t, x, y))
        self.item = item
        rows = rows if rows is not None else list(range(1, len(t) + 1))
        if len(t) < 2:
            msg = f'{where}: a trajectory needs at least 2 samples, got {len(t)}'
            raise ConfigError(msg)
        columns = {'t': t, 'x': x, 'y': y} | ({'theta': np.asarray(theta, dtype=float)} if theta is not None else {})
        for name, col in columns.items():
            bad = np.flatnonzero(~np.isfinite(col))
            if len(bad):
                msg = f'{where}: {item} {rows[bad[0]]}: {name} = {float(col[bad[0]])} is not a finite number'
                raise ConfigError(msg)
        back = np.flatnonzero(np.diff(t) <= 0.0)
        if len(back):
            i = back[0] + 1
            msg = f"{where}: {item} {rows[i]}: t = {t[i]:g} s is not after the previous {item}'s t = {t[i - 1]:g} s"
            raise ConfigError(msg)
        self.t, self.x, self.y = t, x, y
        self.where = where
        self.dx, self.dy = _slopes(t, x), _slopes(t, y)
        if theta is None:
            self.theta = _tangent_heading(t, self.dx, self.dy)
        else:
            self.theta = np.unwrap(np.asarray(theta, dtype=float))
            _check_heading(self, rows, heading_tolerance)
        self.dtheta = _slopes(t, self.theta)

    @property
    def duration_s(self) -> float:
        return float(self.t[-1] - self.t[0])

    def sample(self, t: float) -> ReferenceSample:
        """The reference at ``t`` [s, on the trajectory's own time axis]."""
        ts = self.t
        if t <= ts[0] or t >= ts[-1]:
            i = 0 if t <= ts[0] else -1
            return ReferenceSample(Pose2D(float(self.x[i]), float(self.y[i]), wrap_angle(float(self.theta[i]))),
                                   Twist2D(0.0, 0.0))  # fmt: skip
        k = int(np.searchsorted(ts, t, side='right')) - 1
        h = float(ts[k + 1] - ts[k])
        u = (t - float(ts[k])) / h
        x, vx = _hermite(u, h, self.x, self.dx, k)
        y, vy = _hermite(u, h, self.y, self.dy, k)
        th, w = _hermite(u, h, self.theta, self.dtheta, k)
        return ReferenceSample(Pose2D(x, y, wrap_angle(th)), Twist2D(vx * math.cos(th) + vy * math.sin(th), w))


def _slopes(t: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Derivative at each sample: central differences on a non-uniform grid, one-sided at the ends."""
    return np.gradient(f, t, edge_order=1)


def _hermite(u: float, h: float, f: np.ndarray, df: np.ndarray, k: int) -> tuple[float, float]:
    """Value and derivative of the cubic Hermite interpolant on interval ``k`` at fraction ``u``."""
    f0, f1, m0, m1 = float(f[k]), float(f[k + 1]), float(df[k]) * h, float(df[k + 1]) * h
    u2, u3 = u * u, u * u * u
    val = (2 * u3 - 3 * u2 + 1) * f0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * f1 + (u3 - u2) * m1
    der = (6 * u2 - 6 * u) * f0 + (3 * u2 - 4 * u + 1) * m0 + (-6 * u2 + 6 * u) * f1 + (3 * u2 - 2 * u) * m1
    return val, der / h


def _tangent_heading(t: np.ndarray, dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """The direction of travel at each sample, held over a stop (and the first moving one before it)."""
    speed = np.hypot(dx, dy)
    moving = speed > 1e-6
    if not moving.any():
        return np.zeros_like(t)
    heading = np.where(moving, np.arctan2(dy, dx), np.nan)
    first = int(np.flatnonzero(moving)[0])
    heading[:first] = heading[first]
    for i in range(first + 1, len(heading)):
        if not moving[i]:
            heading[i] = heading[i - 1]
    return np.unwrap(heading)


def _check_heading(traj: TimedTrajectory, rows: list[int], tolerance: float) -> None:
    """A heading the path contradicts: the step to the next row goes neither along it nor straight back."""
    for i in range(len(traj.t) - 1):
        ddx, ddy = traj.x[i + 1] - traj.x[i], traj.y[i + 1] - traj.y[i]
        if math.hypot(ddx, ddy) < _MOVING:
            continue
        travel = math.atan2(ddy, ddx)
        mid = 0.5 * (traj.theta[i] + traj.theta[i + 1])
        off = abs(wrap_angle(travel - mid))
        if min(off, math.pi - off) > tolerance:
            msg = (
                f'{traj.where}: {traj.item} {rows[i]}: theta = {wrap_angle(float(traj.theta[i])):.3f} rad, but the path heads '
                f'{travel:.3f} rad from there to {traj.item} {rows[i + 1]} ({math.degrees(off):.0f} deg apart, more than '
                f'{math.degrees(tolerance):.0f}); a unicycle moves along its heading'
            )
            raise ConfigError(msg)


def load_trajectory_csv(path: str | Path, *, heading_tolerance: float = HEADING_TOLERANCE) -> TimedTrajectory:
    """Read ``t, x, y[, theta]`` rows [s, m, m, rad]; a first line of column names is allowed, ``#`` lines skipped."""
    path = Path(path)
    if not path.is_file():
        msg = f'trajectory file {path} does not exist'
        raise ConfigError(msg)
    rows: list[int] = []
    values: list[list[float]] = []
    width = None
    with path.open(newline='') as fh:
        for line_no, row in enumerate(csv.reader(fh), 1):
            cells = [c.strip() for c in row]
            if not cells or not any(cells) or cells[0].startswith('#'):
                continue
            if width is None and not _is_number(cells[0]):
                if [c.lower() for c in cells] not in (['t', 'x', 'y'], ['t', 'x', 'y', 'theta']):
                    msg = f'{path.name}: row {line_no}: header {cells} must be t,x,y or t,x,y,theta'
                    raise ConfigError(msg)
                width = len(cells)
                continue
            width = width or len(cells)
            if len(cells) != width or width not in (3, 4):
                msg = f'{path.name}: row {line_no}: {len(cells)} columns, expected {width if width in (3, 4) else "3 or 4"} (t, x, y[, theta])'
                raise ConfigError(msg)
            try:
                values.append([float(c) for c in cells])
            except ValueError:
                bad = next(c for c in cells if not _is_number(c))
                msg = f'{path.name}: row {line_no}: {bad!r} is not a number'
                raise ConfigError(msg) from None
            rows.append(line_no)
    if not values:
        msg = f'{path.name}: no samples'
        raise ConfigError(msg)
    a = np.array(values)
    theta = a[:, 3] if a.shape[1] == 4 else None
    return TimedTrajectory(a[:, 0], a[:, 1], a[:, 2], theta, where=path.name, rows=rows,
                           heading_tolerance=heading_tolerance)  # fmt: skip


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class FileReference:
    """``kind: file``: the CSV trajectory ``file``, its time axis the reference's (t = 0 at its start)."""

    file: str = param(
        '',
        note='kind file: t,x,y[,theta] rows',
        doc='CSV trajectory [s, m, m, rad] (kind file): rows t,x,y or t,x,y,theta, t strictly increasing on the '
        "reference's time axis (0 = its start); without theta the heading is the path's tangent. Bad rows are "
        'refused with their row number.',
    )

    def load(self) -> TimedTrajectory:
        if not self.file:
            msg = 'kind file needs the parameter file: a CSV of t,x,y[,theta] rows'
            raise ConfigError(msg)
        return load_trajectory_csv(self.file)
