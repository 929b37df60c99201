"""Running sums that every concern builds on: signal stats, settling, moments, decimated series, the loop clock.

Each keeps O(1) state (the decimator O(max_points)), so the analysis streams a bag of any length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from unicycle_abc_ros.core.geometry import wrap_angle

__all__ = [
    'NS',
    'PENDING_CAP',
    'Decimator',
    'LoopClock',
    'Moments',
    'SettlingTracker',
    'SignalMetrics',
    'SignalStats',
    'Spread',
    'Unwrap',
]

NS = 1e-9  # [s/ns]
PENDING_CAP = 20_000  # samples that may wait for their partner stream before they are given up


@dataclass(frozen=True)
class SignalMetrics:
    """RMS, max |e|, IAE and ISE of one signal ``e`` in unit U (None without samples; definitions in
    :mod:`unicycle_abc_ros.analysis.metrics`)."""

    rms: float | None  # [U], sqrt(sum e_k^2 / N)
    max_abs: float | None  # [U], max |e_k|
    iae: float | None  # [U s], int |e| dt, trapezoid rule
    ise: float | None  # [U^2 s], int e^2 dt, trapezoid rule


class SignalStats:
    """:class:`SignalMetrics` from running sums."""

    def __init__(self) -> None:
        self.n = 0
        self._sum_sq = 0.0
        self._max_abs = 0.0
        self._iae = 0.0
        self._ise = 0.0
        self._t: float | None = None
        self._v = 0.0

    def add(self, t: float, v: float) -> None:
        self.n += 1
        a = abs(v)
        self._sum_sq += v * v
        self._max_abs = max(self._max_abs, a)
        if self._t is not None and t > self._t:
            dt = t - self._t
            self._iae += 0.5 * (abs(self._v) + a) * dt
            self._ise += 0.5 * (self._v * self._v + v * v) * dt
        self._t, self._v = t, v

    def result(self) -> SignalMetrics:
        if self.n == 0:
            return SignalMetrics(None, None, None, None)
        return SignalMetrics(math.sqrt(self._sum_sq / self.n), self._max_abs, self._iae, self._ise)


class SettlingTracker:
    """Settling time of |e| into ``band``, measured from the first sample."""

    def __init__(self, band: float) -> None:
        self.band = band
        self._t0: float | None = None
        self._ever_out = False
        self._out = False  # the latest sample was outside the band
        self._settled_at: float | None = None

    def add(self, t: float, v: float) -> None:
        if self._t0 is None:
            self._t0 = t
        if abs(v) > self.band:
            self._ever_out = True
            self._out = True
            self._settled_at = None
        elif self._out:
            self._out = False
            self._settled_at = t

    def result(self) -> float | None:
        """[s]: 0 if never outside the band, None if the run ends outside it (or has no sample)."""
        if self._t0 is None or self._out:
            return None
        if not self._ever_out:
            return 0.0
        return self._settled_at - self._t0


class Spread(NamedTuple):
    """Mean, population standard deviation, min and max of a sample (all None without one)."""

    mean: float | None
    std: float | None
    min: float | None
    max: float | None


class Moments:
    """Running mean, population standard deviation, min and max (Welford)."""

    def __init__(self) -> None:
        self.n = 0
        self._mean = 0.0
        self._m2 = 0.0
        self.min = math.inf
        self.max = -math.inf

    def add(self, v: float) -> None:
        self.n += 1
        d = v - self._mean
        self._mean += d / self.n
        self._m2 += d * (v - self._mean)
        self.min = min(self.min, v)
        self.max = max(self.max, v)

    def result(self, scale: float = 1.0) -> Spread:
        """The spread, each value times ``scale`` (a unit change: 1e3 for s -> ms)."""
        if self.n == 0:
            return Spread(None, None, None, None)
        return Spread(self._mean * scale, math.sqrt(self._m2 / self.n) * scale, self.min * scale, self.max * scale)


class Decimator:
    """Keeps every ``stride``-th row (and the last), so a series of ``expected`` rows fits ``max_points``."""

    def __init__(self, width: int, expected: int, max_points: int) -> None:
        self.width = width
        self.stride = max(1, math.ceil(expected / max(1, max_points - 1)))
        self._rows: list[tuple[float, ...]] = []
        self._i = 0
        self._last: tuple[float, ...] | None = None

    def add(self, row: tuple[float, ...]) -> None:
        if self._i % self.stride == 0:
            self._rows.append(row)
            self._last = None
        else:
            self._last = row
        self._i += 1

    def array(self) -> np.ndarray:
        rows = self._rows + ([self._last] if self._last is not None else [])
        return np.array(rows, dtype=np.float64).reshape(-1, self.width)


class Unwrap:
    """Continuous angle from wrapped samples, for plotting."""

    def __init__(self) -> None:
        self._prev: float | None = None
        self._acc = 0.0

    def __call__(self, theta: float) -> float:
        if self._prev is None:
            self._acc = theta
        else:
            self._acc += wrap_angle(theta - self._prev)
        self._prev = theta
        return self._acc


class LoopClock:
    """Loop time [s] from a header stamp [ns], relative to the first stamp it was asked about.

    One instance is shared by every concern of a run, so all figure times have the same origin.
    """

    def __init__(self) -> None:
        self.t0_ns: int | None = None

    def __call__(self, ns: int) -> float:
        if self.t0_ns is None:
            self.t0_ns = ns
        return (ns - self.t0_ns) * NS
