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

import numpy as np

from unicycle_abc_ros.core.kinematics import integrate_unicycle
from unicycle_abc_ros.core.reference import ReferenceSample, make_reference
from unicycle_abc_ros.core.types import Twist2D
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.sim.plant import PlantConfig, UnicyclePlant

__all__ = ['LeaderReference', 'follow_track', 'make_leader']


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


def follow_track(scenario) -> tuple[np.ndarray, np.ndarray]:
    """The reference a follower's controller takes at each step of ``scenario`` (a leader, ``follow.enabled``).

    The follow reference does not depend on the follower: it comes from the leader's samples alone
    (the sensor of ``perception``, ``timing.reference_delay_s`` late) and the step times, through the
    controller's own :class:`~unicycle_abc_ros.core.follow.LeaderFollower` and timing model, as
    ``core.loop`` asks them. So a batch of followers shares it (``BatchSpec.reference_track``),
    computed once. Returns ``(track, truth)``: per step ``x_r, y_r, theta_r, v_r, omega_r, fresh``
    (``fresh`` 0 where the loop brakes: the target is stale or not yet ``standoff_m`` away), and
    the yardstick, the leader's true pose at the follow time. It assumes odometry that is never
    stale (an exact base), as the batch's own reference does.
    """
    from unicycle_abc_ros.core.controller import TrackingController
    from unicycle_abc_ros.core.loop import target_lost
    from unicycle_abc_ros.core.timing import REFERENCE, InputTiming
    from unicycle_abc_ros.sim.simulator import _Sensor

    dt = 1.0 / scenario.rate_hz
    steps = int(round(scenario.duration_s * scenario.rate_hz)) + 1
    reference = scenario.make_reference()
    follower = TrackingController(scenario.controller).follower
    if follower is None:
        msg = f'{scenario.name}: follow_track needs controller.follow.enabled'
        raise ConfigError(msg)
    timing = InputTiming(scenario.timing.config(dt))
    delay_ns = round(scenario.timing.reference_delay_s * 1e9)
    sensor = _Sensor(scenario.perception, reference)
    in_flight: list = []
    track = np.zeros((steps, 6))
    truth = np.zeros((steps, 3))
    held = (*reference.sample(0.0).pose, 0.0, 0.0, 0.0)
    for k in range(steps):
        t_ns = round(k * dt * 1e9)
        in_flight += [(s.stamp_ns + delay_ns, s) for s in sensor.samples(k, dt, reference.sample(k * dt), t_ns)]
        while in_flight and in_flight[0][0] <= t_ns:
            timing.accept(REFERENCE, in_flight.pop(0)[1], t_ns)
        stale = [r for r in timing.stale_reasons(t_ns) if REFERENCE in r.split()[:3]]
        newest = timing.last(REFERENCE)
        target = None
        if not stale and newest is not None and not target_lost(follower, newest, t_ns):
            follower.observe(newest.pose, newest.twist, newest.stamp_ns)
            if follower.ready():
                target = follower.reference(t_ns, dt)
        if target is not None:
            held = (*target.pose, *target.twist, 1.0)
        else:
            held = (*held[:3], 0.0, 0.0, 0.0)
        track[k] = held
        s_ns = follower.follow_time_ns
        truth[k] = reference.sample(0.0 if s_ns is None else s_ns * 1e-9).pose
    return track, truth
