"""Median-and-spread timing, with a baseline measured side by side in the same run."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ['Figure', 'Sample', 'interleaved', 'sample']


@dataclass(frozen=True)
class Sample:
    """Repeated measurements of one quantity."""

    values: tuple[float, ...]
    unit: str

    @property
    def median(self) -> float:
        return statistics.median(self.values)

    @property
    def spread(self) -> tuple[float, float]:
        """The interquartile range (p25, p75); min and max for fewer than 4 values."""
        v = sorted(self.values)
        if len(v) < 4:
            return v[0], v[-1]
        q = statistics.quantiles(v, n=4)
        return q[0], q[2]

    def text(self, fmt: str = '.3g') -> str:
        lo, hi = self.spread
        return f'{self.median:{fmt}} {self.unit} [{lo:{fmt}}–{hi:{fmt}}]'


@dataclass(frozen=True)
class Figure:
    """One benchmark row: a measurement, its baseline from the same run, and their ratio."""

    name: str
    value: Sample
    baseline_name: str
    baseline: Sample | None
    target: str = ''
    met: bool | None = None
    note: str = ''

    @property
    def ratio(self) -> float | None:
        if self.baseline is None or self.baseline.median == 0:
            return None
        return self.value.median / self.baseline.median


def sample(fn: Callable[[], float], rounds: int, unit: str) -> Sample:
    return Sample(tuple(fn() for _ in range(rounds)), unit)


def interleaved(fns: dict[str, Callable[[], float]], rounds: int, unit: str) -> dict[str, Sample]:
    """Run each function once per round, alternating, so machine noise hits all alike."""
    out: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for key, fn in fns.items():
            out[key].append(fn())
    return {k: Sample(tuple(v), unit) for k, v in out.items()}


def per_call_us(fn: Callable[[], object], calls: int) -> Callable[[], float]:
    """A measurement function: microseconds per call of ``fn`` over ``calls`` calls."""

    def measure() -> float:
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        return (time.perf_counter() - t0) / calls * 1e6

    return measure
