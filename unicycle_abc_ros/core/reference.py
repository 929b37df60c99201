"""Reference trajectories (paper Eq. 2): a circle, a straight line, a figure-eight and maneuvers.

The reference node and the simulator sample the same generators.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

from unicycle_abc_ros.core.geometry import wrap_angle
from unicycle_abc_ros.core.kinematics import integrate_unicycle
from unicycle_abc_ros.core.schema import check_ranges, group, param, part
from unicycle_abc_ros.core.types import Pose2D, Twist2D
from unicycle_abc_ros.errors import ConfigError

__all__ = [
    'REFERENCE_KINDS',
    'CircleReference',
    'FigureEightReference',
    'MANEUVERS',
    'ManeuverReference',
    'Reference',
    'ReferenceSample',
    'make_reference',
]


class ReferenceSample(NamedTuple):
    pose: Pose2D
    twist: Twist2D  # (v_r, omega_r) at that instant


class Reference(Protocol):
    def sample(self, t: float) -> ReferenceSample:
        """The reference at time ``t`` [s]. Before ``start_time`` it rests at ``start`` with zero twist."""


def _start() -> Any:
    # Both generators start the same way: one declaration, a fresh field for each.
    return group(
        Pose2D(0.0, 0.0, 0.0),
        doc='start pose in odom',
        x=part(0.0, unit='m', range='[-1e6, 1e6]', doc='Start x of the reference in odom [m].'),
        y=part(0.0, unit='m', range='[-1e6, 1e6]', doc='Start y of the reference in odom [m].'),
        theta=part(0.0, unit='rad', range='[-pi, pi]', doc='Start yaw of the reference [rad].'),
    )


def _start_time() -> Any:
    return param(
        0.0,
        unit='s',
        range='[0, 1e6]',
        note='after t = 0 during which the reference rests at its start pose',
        doc='Seconds after the first clock reading during which the reference rests at its start pose with zero '
        'twist [s].',
    )


def _v_r() -> Any:
    return param(
        0.5,
        unit='m/s',
        range='[-10, 10]',
        note='circle, line; maneuvers: cruise speed',
        doc='Reference speed [m/s] (circle, line; maneuvers: its cruise speed). 0 breaks Assumption 1.',
    )


def _omega_r() -> Any:
    return param(
        0.6,
        unit='rad/s',
        range='[-10, 10]',
        note='circle (line forces 0); maneuvers: peak',
        doc='Reference turn rate [rad/s] (circle; maneuvers: its peak turn rate). 0 breaks Assumption 1.',
    )


@dataclass(frozen=True)
class CircleReference:
    """Constant (v_r, omega_r): a circle, or a straight line when omega_r = 0 (Eq. 2, exact)."""

    v_r: float = _v_r()
    omega_r: float = _omega_r()
    start: Pose2D = _start()
    start_time: float = _start_time()

    def __post_init__(self) -> None:
        check_ranges(self)

    def sample(self, t: float) -> ReferenceSample:
        tau = t - self.start_time
        if tau < 0.0:
            return ReferenceSample(self.start, Twist2D(0.0, 0.0))
        twist = Twist2D(self.v_r, self.omega_r)
        return ReferenceSample(integrate_unicycle(self.start, twist, tau), twist)


@dataclass(frozen=True)
class FigureEightReference:
    """Lemniscate of Gerono, ``x = A sin(a t)``, ``y = (A/2) sin(2 a t)`` with ``a = 2 pi / period``.

    v_r and omega_r vary in time, so it breaks Assumption 1: a stress test, not the paper's case.
    The curve is drawn in the frame of ``start`` and starts there heading 45 degrees left of it.
    """

    amplitude: float = param(
        2.0, unit='m', range='(0, 1e3]', note='figure_eight', doc='Figure-eight half-width [m] (figure_eight only).'
    )
    period: float = param(
        40.0,
        unit='s',
        range='(0, 1e4]',
        note='figure_eight',
        doc='Figure-eight period [s] (figure_eight only). Short periods exceed any limits.',
    )
    start: Pose2D = _start()
    start_time: float = _start_time()

    def __post_init__(self) -> None:
        check_ranges(self)

    def sample(self, t: float) -> ReferenceSample:
        tau = max(t - self.start_time, 0.0)
        a = 2.0 * math.pi / self.period
        amp = self.amplitude
        sa, ca = math.sin(a * tau), math.cos(a * tau)
        s2, c2 = math.sin(2 * a * tau), math.cos(2 * a * tau)
        x, y = amp * sa, 0.5 * amp * s2
        dx, dy = amp * a * ca, amp * a * c2
        ddx, ddy = -amp * a * a * sa, -2.0 * amp * a * a * s2
        speed2 = dx * dx + dy * dy  # > 0: dx = 0 forces |dy| = amp * a
        cs, sn = math.cos(self.start.theta), math.sin(self.start.theta)
        pose = Pose2D(
            self.start.x + cs * x - sn * y,
            self.start.y + sn * x + cs * y,
            wrap_angle(self.start.theta + math.atan2(dy, dx)),
        )
        if t < self.start_time:
            return ReferenceSample(pose, Twist2D(0.0, 0.0))
        return ReferenceSample(pose, Twist2D(math.sqrt(speed2), (dx * ddy - dy * ddx) / speed2))


#: The phases of :class:`ManeuverReference`: (duration [s], speed and turn rate as fractions of its
#: ``v_r``, ``omega_r``). Straight, left, faster straight, slower right, a stop, gentle curves both ways.
MANEUVERS = (
    (6.0, 1.0, 0.0),
    (6.0, 1.0, 1.0),
    (6.0, 1.4, 0.0),
    (6.0, 0.6, -1.0),
    (4.0, 0.0, 0.0),
    (6.0, 1.0, 0.5),
    (6.0, 1.2, -0.5),
    (6.0, 0.8, 0.0),
)


def _smoothstep(u: float) -> float:
    return u * u * (3.0 - 2.0 * u)


@dataclass(frozen=True)
class ManeuverReference:
    """A reference whose speed and turn rate change, with a stop: the phases of :data:`MANEUVERS`, repeated.

    Between phases the twist blends over ``ramp_s`` by a smoothstep (C^1, so the reference's
    acceleration is bounded: ``1.5 dv / ramp_s`` at most). The pose is the exact integral of the
    twist, tabulated on a 1 ms grid and completed by one arc at the interval's mid twist (error
    below a micrometre). It breaks Assumption 1 on purpose: it is what a user's trajectory does.
    """

    v_r: float = _v_r()
    omega_r: float = _omega_r()
    ramp_s: float = param(
        1.0, unit='s', range='[0.01, 5]', note='maneuvers', doc='Blend time between phases [s] (maneuvers).'
    )
    start: Pose2D = _start()
    start_time: float = _start_time()

    def __post_init__(self) -> None:
        check_ranges(self)
        object.__setattr__(self, '_ends', _MANEUVER_ENDS)
        object.__setattr__(self, '_grid', (_GRID_S, _maneuver_grid(self.v_r, self.omega_r, self.ramp_s)))
        object.__setattr__(self, '_cycle_starts', [Pose2D(0.0, 0.0, 0.0)])  # cycle k starts at [k], filled as needed

    @property
    def cycle_s(self) -> float:
        """[s] the length of one cycle of the phases."""
        return self._ends[-1]  # type: ignore[attr-defined]

    def _twist_at(self, tau: float) -> Twist2D:
        ends = self._ends  # type: ignore[attr-defined]
        tau %= ends[-1]
        i = next(j for j in range(len(MANEUVERS)) if tau < ends[j + 1]) if tau < ends[-1] else 0
        _, fv, fw = MANEUVERS[i]
        u = (tau - ends[i]) / self.ramp_s
        if u < 1.0:  # blending in from the previous phase
            _, pv, pw = MANEUVERS[i - 1]
            b = _smoothstep(u)
            fv, fw = pv + b * (fv - pv), pw + b * (fw - pw)
        return Twist2D(self.v_r * fv, self.omega_r * fw)

    def _local(self, tau: float) -> Pose2D:
        """The pose ``tau`` into the run, in the frame of a cycle's start (cycles compose as rigid moves)."""
        h, grid = self._grid  # type: ignore[attr-defined]
        cycles, rest = divmod(tau, self.cycle_s)
        starts = self._cycle_starts  # type: ignore[attr-defined]
        while len(starts) <= cycles:
            starts.append(_compose(starts[-1], grid[-1]))
        pose = starts[int(cycles)]
        i = min(int(rest / h), len(grid) - 1)
        r = rest - i * h
        local = grid[i] if r <= 0.0 else integrate_unicycle(grid[i], self._twist_at(i * h + 0.5 * r), r)
        return _compose(pose, local)

    def sample(self, t: float) -> ReferenceSample:
        tau = t - self.start_time
        if tau < 0.0:
            return ReferenceSample(self.start, Twist2D(0.0, 0.0))
        return ReferenceSample(_compose(self.start, self._local(tau)), self._twist_at(tau))


_GRID_S = 1e-3  # [s]
_MANEUVER_ENDS = tuple(sum(d for d, _, _ in MANEUVERS[:i]) for i in range(len(MANEUVERS) + 1))


@functools.lru_cache(maxsize=16)
def _maneuver_grid(v_r: float, omega_r: float, ramp_s: float) -> tuple[Pose2D, ...]:
    """One cycle's poses every ``_GRID_S`` from the origin (each scenario load builds the reference once)."""
    ref = ManeuverReference.__new__(ManeuverReference)
    for name, val in (('v_r', v_r), ('omega_r', omega_r), ('ramp_s', ramp_s), ('_ends', _MANEUVER_ENDS)):
        object.__setattr__(ref, name, val)
    h, n = _GRID_S, int(round(_MANEUVER_ENDS[-1] / _GRID_S))
    poses = [Pose2D(0.0, 0.0, 0.0)]
    for i in range(n):
        poses.append(integrate_unicycle(poses[-1], ref._twist_at((i + 0.5) * h), h))
    return tuple(poses)


def _compose(a: Pose2D, b: Pose2D) -> Pose2D:
    """``b``, given in the frame of ``a``, in the frame ``a`` is given in."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    return Pose2D(a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, wrap_angle(a.theta + b.theta))


REFERENCE_KINDS = ('circle', 'line', 'figure_eight', 'maneuvers', 'file', 'path')


def make_reference(kind: str, **params: float) -> CircleReference | FigureEightReference | ManeuverReference:
    """Build a generator by name. ``line`` is a circle with omega_r = 0."""
    start = Pose2D(
        float(params.pop('start_x', 0.0)),
        float(params.pop('start_y', 0.0)),
        float(params.pop('start_theta', 0.0)),
    )
    try:
        if kind == 'circle':
            return CircleReference(start=start, **params)
        if kind == 'line':
            params.pop('omega_r', None)
            return CircleReference(start=start, omega_r=0.0, **params)
        if kind == 'figure_eight':
            return FigureEightReference(start=start, **params)
        if kind == 'maneuvers':
            return ManeuverReference(start=start, **params)
        if kind == 'file':
            from unicycle_abc_ros.core.trajectory import FileReference  # it builds on this module

            return FileReference(**params).load()  # type: ignore[arg-type, return-value]
        if kind == 'path':
            msg = "kind path is the reference node's: it plays the nav_msgs/Path on reference_path; elsewhere use kind file"
            raise ConfigError(msg)
    except TypeError as err:
        msg = f'bad parameters for reference {kind!r}: {err}'
        raise ConfigError(msg) from err
    msg = f'reference kind must be one of {", ".join(REFERENCE_KINDS)}; got {kind!r}'
    raise ConfigError(msg)
