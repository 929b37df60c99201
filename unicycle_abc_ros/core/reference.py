"""Reference trajectories (paper Eq. 2): a circle, a straight line and a figure-eight.

The reference node and the simulator sample the same generators.
"""

from __future__ import annotations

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


@dataclass(frozen=True)
class CircleReference:
    """Constant (v_r, omega_r): a circle, or a straight line when omega_r = 0 (Eq. 2, exact)."""

    v_r: float = param(
        0.5,
        unit='m/s',
        range='[-10, 10]',
        note='circle and line',
        doc='Reference speed [m/s] (circle, line). 0 breaks Assumption 1.',
    )
    omega_r: float = param(
        0.6,
        unit='rad/s',
        range='[-10, 10]',
        note='circle (line forces 0)',
        doc='Reference turn rate [rad/s] (circle). 0 breaks Assumption 1.',
    )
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


REFERENCE_KINDS = ('circle', 'line', 'figure_eight')


def make_reference(kind: str, **params: float) -> CircleReference | FigureEightReference:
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
    except TypeError as err:
        msg = f'bad parameters for reference {kind!r}: {err}'
        raise ConfigError(msg) from err
    msg = f'reference kind must be one of {", ".join(REFERENCE_KINDS)}; got {kind!r}'
    raise ConfigError(msg)
