"""Bounded look-up of recent samples by time, and interpolation between them.

Streams from different topics arrive interleaved in log-time order, while the quantities to
compare are keyed by header stamps. :class:`StampIndex` keeps the most recent samples of one
stream so that another stream can find the one it refers to, in bounded memory.
"""

from __future__ import annotations

import bisect
import math
from typing import Generic, TypeVar

from unicycle_abc_ros.core.geometry import wrap_angle
from unicycle_abc_ros.core.types import Pose2D, Twist2D

__all__ = ['StampIndex', 'interpolate_pose', 'interpolate_twist', 'seconds_to_ns']

V = TypeVar('V')


def seconds_to_ns(t_s: float) -> int | None:
    """``t_s`` [s] as integer ns, or None if it is not a positive finite time (0 means 'none')."""
    if not (math.isfinite(t_s) and t_s > 0.0):
        return None
    return round(t_s * 1e9)


class StampIndex(Generic[V]):
    """The last ``capacity`` (at least) values, keyed by time [ns], with nearest and bracketing look-up.

    Keys normally arrive in increasing order (appended in O(1)); a late key is inserted in order.
    Memory is bounded: once more than ``2 * capacity`` values are held, the oldest half is dropped.
    """

    def __init__(self, capacity: int = 4096) -> None:
        self._cap = capacity
        self._keys: list[int] = []
        self._vals: list[V] = []
        self.first_key: int | None = None  # the first key ever added, even after trimming

    def __len__(self) -> int:
        return len(self._keys)

    @property
    def latest_key(self) -> int | None:
        return self._keys[-1] if self._keys else None

    @property
    def latest(self) -> tuple[int, V] | None:
        return (self._keys[-1], self._vals[-1]) if self._keys else None

    def add(self, key: int, value: V) -> None:
        if self.first_key is None:
            self.first_key = key
        if not self._keys or key >= self._keys[-1]:
            self._keys.append(key)
            self._vals.append(value)
        else:
            i = bisect.bisect_right(self._keys, key)
            self._keys.insert(i, key)
            self._vals.insert(i, value)
        if len(self._keys) > 2 * self._cap:
            del self._keys[: self._cap]
            del self._vals[: self._cap]

    def nearest(self, key: int, tol: int) -> V | None:
        """The value whose key is closest to ``key``, if within ``tol`` [ns]."""
        keys = self._keys
        i = bisect.bisect_left(keys, key)
        best = None
        best_d = tol + 1
        for j in (i - 1, i):
            if 0 <= j < len(keys):
                d = abs(keys[j] - key)
                if d < best_d:
                    best, best_d = self._vals[j], d
        return best

    def bracket(self, key: int) -> tuple[int, V, int, V] | None:
        """``(k0, v0, k1, v1)`` with ``k0 <= key <= k1`` and the two nearest such keys, if held."""
        keys = self._keys
        i = bisect.bisect_left(keys, key)
        if i < len(keys) and keys[i] == key:
            return keys[i], self._vals[i], keys[i], self._vals[i]
        if i == 0 or i == len(keys):
            return None
        return keys[i - 1], self._vals[i - 1], keys[i], self._vals[i]


def _fraction(k0: int, k1: int, key: int) -> float:
    return 0.0 if k1 == k0 else (key - k0) / (k1 - k0)


def interpolate_pose(k0: int, p0: Pose2D, k1: int, p1: Pose2D, key: int) -> Pose2D:
    """Linear interpolation in x, y and (along the shorter arc) theta, at time ``key``."""
    a = _fraction(k0, k1, key)
    return Pose2D(
        p0.x + a * (p1.x - p0.x),
        p0.y + a * (p1.y - p0.y),
        wrap_angle(p0.theta + a * wrap_angle(p1.theta - p0.theta)),
    )


def interpolate_twist(k0: int, w0: Twist2D, k1: int, w1: Twist2D, key: int) -> Twist2D:
    a = _fraction(k0, k1, key)
    return Twist2D(w0.v + a * (w1.v - w0.v), w0.omega + a * (w1.omega - w0.omega))
