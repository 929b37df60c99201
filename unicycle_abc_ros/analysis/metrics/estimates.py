"""Estimates and convergence: the adaptive law's final v_hat and omega_hat against the reference twist."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from unicycle_abc_ros.analysis.metrics.stats import Decimator, LoopClock
from unicycle_abc_ros.bags import OdomRecord, StateRecord
from unicycle_abc_ros.core.types import Twist2D

__all__ = ['EstimateStats', 'Estimates']


@dataclass(frozen=True)
class Estimates:
    """The last finite estimates of controller_state and the reference twist they should converge to.

    ``v_r`` and ``omega_r`` are the last reference twist, None if the reference never moved.
    """

    v_hat_final: float | None  # [m/s]
    omega_hat_final: float | None  # [rad/s]
    v_r: float | None  # [m/s]
    omega_r: float | None  # [rad/s]
    v_hat_rel_error: float | None  # [1], (v_hat_final - v_r) / v_r
    omega_hat_rel_error: float | None  # [1], (omega_hat_final - omega_r) / omega_r


def _rel(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b == 0.0 else (a - b) / b


class EstimateStats:
    """The final estimates, the reference twist, and the plotted estimates (t [s], v_hat, omega_hat)."""

    def __init__(self, clock: LoopClock, expected: int, max_points: int) -> None:
        self._t = clock
        self._final: tuple[float, float] | None = None
        self._twist_last: Twist2D | None = None
        self._twist_known = False  # the reference moved at some point
        self._series = Decimator(3, expected, max_points)

    def add_reference(self, rec: OdomRecord) -> None:
        self._twist_last = rec.twist
        if rec.twist.v != 0.0 or rec.twist.omega != 0.0:
            self._twist_known = True

    def add_state(self, rec: StateRecord) -> None:
        s = rec.state
        if math.isfinite(s.v_hat) and math.isfinite(s.omega_hat):
            self._final = (s.v_hat, s.omega_hat)
            self._series.add((self._t(rec.stamp_ns), s.v_hat, s.omega_hat))

    def result(self) -> Estimates:
        est = self._final
        v_r = self._twist_last.v if self._twist_known else None
        w_r = self._twist_last.omega if self._twist_known else None
        v_hat, w_hat = est if est else (None, None)
        return Estimates(v_hat, w_hat, v_r, w_r, _rel(v_hat, v_r), _rel(w_hat, w_r))

    def series(self) -> np.ndarray:
        return self._series.array()
