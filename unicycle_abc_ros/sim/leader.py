"""A leader robot for the follow scenarios: a base on the plant model, driven through a profile.

``reference: {kind: leader, profile: {kind: maneuvers, ...}}`` in a scenario makes the reference a
:class:`LeaderReference`: the profile's twist (any reference kind: its velocity is the leader's
command) is sent, at ``command_rate_hz``, to a :class:`~unicycle_abc_ros.sim.plant.UnicyclePlant`
on the scenario's plant model (the follower's base, limits included), and the leader is where that
base drives. So a profile the base cannot follow (a step in speed on a base with acceleration limits)
is followed as the base does it, and the follower sees a real robot's motion, not the profile.
"""

from __future__ import annotations

import dataclasses
import math

from unicycle_abc_ros.core.kinematics import integrate_unicycle
from unicycle_abc_ros.core.reference import ReferenceSample, make_reference
from unicycle_abc_ros.core.types import Twist2D
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.sim.plant import PlantConfig, UnicyclePlant

__all__ = ['LeaderReference', 'make_leader']


class LeaderReference:
    """The leader's true pose and twist at any time (``sample``); integrated on demand, then kept."""

    def __init__(self, profile, plant: PlantConfig, command_rate_hz: float = 200.0) -> None:
        if not (math.isfinite(command_rate_hz) and command_rate_hz > 0.0):
            msg = f'leader command_rate_hz must be > 0, got {command_rate_hz!r}'
            raise ConfigError(msg)
        self.profile = profile
        start = profile.sample(0.0).pose
        self._plant = UnicyclePlant(dataclasses.replace(plant, initial_pose=start))
        self._dt = 1.0 / command_rate_hz
        self._poses = [start]  # at k dt
        self._twists = []  # applied over [k dt, (k + 1) dt]

    def _extend(self, k: int) -> None:
        plant, dt = self._plant, self._dt
        while len(self._twists) <= k:
            t = len(self._twists) * dt
            plant.command(self.profile.sample(t).twist, t)
            plant.step(t, dt)
            plant.take_odometry()
            self._twists.append(plant.twist)
            self._poses.append(plant.pose)

    def sample(self, t: float) -> ReferenceSample:
        if t <= 0.0:
            return ReferenceSample(self._poses[0], Twist2D(0.0, 0.0))
        k = int(t / self._dt)
        self._extend(k)
        twist = self._twists[k]
        return ReferenceSample(integrate_unicycle(self._poses[k], twist, t - k * self._dt), twist)


def make_leader(params: dict, plant: PlantConfig) -> LeaderReference:
    """A :class:`LeaderReference` from a scenario's ``reference`` block (``kind: leader``)."""
    params = dict(params)
    params.pop('kind', None)
    profile = dict(params.pop('profile', {'kind': 'maneuvers'}))
    rate = float(params.pop('command_rate_hz', 200.0))
    if params:
        msg = f'unknown keys in the leader reference: {", ".join(sorted(params))} (known: profile, command_rate_hz)'
        raise ConfigError(msg)
    kind = profile.pop('kind', 'maneuvers')
    if kind == 'leader':
        msg = 'a leader profile cannot be a leader'
        raise ConfigError(msg)
    return LeaderReference(make_reference(kind, **profile), plant, rate)
