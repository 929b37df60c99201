"""The simulated robot: exact unicycle integration with the behaviour of a real base.

A base stops when commands stop arriving, clips to its limits, may answer late, and its
odometry is noisy. :class:`UnicyclePlant` models each of these; the plant node and the
simulator both step it.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from unicycle_abc_ros.core.kinematics import integrate_unicycle, saturate
from unicycle_abc_ros.core.types import Limits, Pose2D, Twist2D, WheelGeometry
from unicycle_abc_ros.errors import ConfigError

__all__ = ['PlantConfig', 'UnicyclePlant']


@dataclass(frozen=True)
class PlantConfig:
    initial_pose: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    command_timeout: float = 0.5  # [s], the robot stops when the last command is older
    limits: Limits = field(default_factory=Limits)
    geometry: WheelGeometry = field(default_factory=WheelGeometry)
    command_delay: float = 0.0  # [s], commands take effect this late
    noise_position_std: float = 0.0  # [m], Gaussian noise on reported x and y
    noise_heading_std: float = 0.0  # [rad], Gaussian noise on reported yaw
    noise_seed: int = 0

    def __post_init__(self) -> None:
        for name in ('command_timeout', 'command_delay', 'noise_position_std', 'noise_heading_std'):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0.0):
                msg = f'{name} must be a finite number >= 0, got {val!r}'
                raise ConfigError(msg)
        if not self.command_timeout > 0.0:
            msg = f'command_timeout must be > 0, got {self.command_timeout!r}'
            raise ConfigError(msg)
        if not all(math.isfinite(v) for v in self.initial_pose):
            msg = f'initial_pose must be finite, got {self.initial_pose!r}'
            raise ConfigError(msg)


class UnicyclePlant:
    """Unicycle (Eq. 1) driven by a zero-order-held, limited, optionally delayed command."""

    def __init__(self, config: PlantConfig) -> None:
        self.config = config
        self.pose = config.initial_pose
        self.twist = Twist2D(0.0, 0.0)  # the twist applied over the last step
        self._pending: deque[tuple[float, Twist2D]] = deque()
        self._command = Twist2D(0.0, 0.0)
        self._command_time = -math.inf
        self._rng = np.random.default_rng(config.noise_seed)

    def command(self, twist: Twist2D, t: float) -> None:
        """Receive a command at time ``t`` [s]. Non-finite commands are ignored."""
        if math.isfinite(twist.v) and math.isfinite(twist.omega):
            self._pending.append((t + self.config.command_delay, twist))

    def step(self, t: float, dt: float) -> Pose2D:
        """Advance from ``t`` to ``t + dt`` and return the true pose."""
        while self._pending and self._pending[0][0] <= t:
            due, self._command = self._pending.popleft()
            self._command_time = due
        if t - self._command_time > self.config.command_timeout:
            applied = Twist2D(0.0, 0.0)
        else:
            applied = saturate(self._command, self.config.limits, self.config.geometry).twist
        self.twist = applied
        self.pose = integrate_unicycle(self.pose, applied, dt)
        return self.pose

    def measured_pose(self) -> Pose2D:
        """The pose as odometry reports it, with the configured Gaussian noise."""
        cfg = self.config
        if cfg.noise_position_std == 0.0 and cfg.noise_heading_std == 0.0:
            return self.pose
        n = self._rng.standard_normal(3)
        return Pose2D(
            self.pose.x + cfg.noise_position_std * n[0],
            self.pose.y + cfg.noise_position_std * n[1],
            self.pose.theta + cfg.noise_heading_std * n[2],
        )
