"""Reference trajectories (paper Eq. 2): a circle, a straight line and a figure-eight.

The reference node and the simulator sample the same generators.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

from unicycle_abc_ros.core.geometry import wrap_angle
from unicycle_abc_ros.core.kinematics import integrate_unicycle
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


def _finite(name: str, val: float) -> None:
    if not (isinstance(val, (int, float)) and math.isfinite(val)):
        msg = f'{name} must be a finite number, got {val!r}'
        raise ConfigError(msg)


@dataclass(frozen=True)
class CircleReference:
    """Constant (v_r, omega_r): a circle, or a straight line when omega_r = 0 (Eq. 2, exact)."""

    v_r: float = 0.5  # [m/s]
    omega_r: float = 0.6  # [rad/s]
    start: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    start_time: float = 0.0  # [s]

    def __post_init__(self) -> None:
        for name in ('v_r', 'omega_r', 'start_time'):
            _finite(name, getattr(self, name))
        for name, val in zip(('x', 'y', 'theta'), self.start):
            _finite(f'start.{name}', val)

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

    amplitude: float = 2.0  # [m]
    period: float = 40.0  # [s]
    start: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    start_time: float = 0.0  # [s]

    def __post_init__(self) -> None:
        for name in ('amplitude', 'period', 'start_time'):
            _finite(name, getattr(self, name))
        if self.amplitude <= 0.0 or self.period <= 0.0:
            msg = f'amplitude and period must be > 0, got {self.amplitude!r}, {self.period!r}'
            raise ConfigError(msg)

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
