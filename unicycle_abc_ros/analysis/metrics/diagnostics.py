"""The controller's diagnostics checked against the errors rebuilt here.

Each fresh step's reported error (x_e, y_e, theta_e) is compared (``time_aligned``) with the error
rebuilt at the step's own instant (its stamp: robot and reference interpolated there), and, for
steps that predicted nothing (``odom_prediction = reference_prediction = 0``), with the error of
the very messages it used (``same_inputs``). ``replay`` checks the prediction itself.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

from unicycle_abc_ros.analysis.align import seconds_to_ns
from unicycle_abc_ros.analysis.metrics.alignment import ReferenceAlignment
from unicycle_abc_ros.analysis.metrics.stats import PENDING_CAP
from unicycle_abc_ros.bags import StateRecord
from unicycle_abc_ros.core.geometry import tracking_error, wrap_angle
from unicycle_abc_ros.core.types import TrackingError

__all__ = ['Diagnostics', 'DiagnosticsCheck', 'ErrorBound']


@dataclass(frozen=True)
class ErrorBound:
    """The largest difference between two error streams, per component."""

    x_e_m: float  # [m]
    y_e_m: float  # [m]
    theta_e_rad: float  # [rad], wrapped

    @property
    def largest(self) -> float:
        """The largest of the three (mixed units: a pass/fail figure against round-off)."""
        return max(self.x_e_m, self.y_e_m, self.theta_e_rad)


@dataclass(frozen=True)
class Diagnostics:
    """How far the controller's reported errors are from the rebuilt ones (bounds None if nothing was checked)."""

    checked_steps: int  # steps compared with the error of the messages they used
    predicted_steps: int  # steps that carried their inputs to the step instant (not compared so)
    unmatched_steps: int  # steps whose odom or reference message is not in the bag
    same_inputs_max_abs: ErrorBound | None
    time_aligned_steps: int  # steps compared with the error at their own instant
    time_aligned_max_abs: ErrorBound | None


class _Pending(NamedTuple):
    rec: StateRecord
    odom_ns: int | None
    reference_ns: int | None


def _reached(latest: int | None, key: int) -> bool:
    return latest is not None and latest >= key


def _diff(e: TrackingError, got: tuple[float, float, float]) -> tuple[float, float, float]:
    return abs(e.x_e - got[0]), abs(e.y_e - got[1]), abs(wrap_angle(e.theta_e - got[2]))


class DiagnosticsCheck:
    """Compares each fresh step, once odom and reference have reached its stamps, with the rebuilt errors."""

    def __init__(self, align: ReferenceAlignment, tolerance_ns: int) -> None:
        self._align = align
        self._tol_ns = tolerance_ns  # [ns], match of a step's input stamps to the messages
        self._pending: deque[_Pending] = deque()
        self._checked = 0
        self._predicted = 0
        self._unmatched = 0
        self._same = [0.0, 0.0, 0.0]
        self._aligned_checked = 0
        self._aligned_diff = [0.0, 0.0, 0.0]

    def add_state(self, rec: StateRecord) -> None:
        s = rec.state
        if s.inputs_fresh == 1.0:
            self._pending.append(_Pending(rec, seconds_to_ns(s.odom_stamp), seconds_to_ns(s.reference_stamp)))
            self.drain(final=False)

    def drain(self, final: bool) -> None:
        """Compare diagnostics with errors rebuilt from the very messages each step used, and at its instant."""
        odom, ref = self._align.odom, self._align.reference
        while self._pending:
            p = self._pending[0]
            t_ns = p.rec.stamp_ns  # the step's instant
            ready = _reached(odom.latest_key, max(t_ns, p.odom_ns or 0)) and _reached(
                ref.latest_key, max(t_ns, p.reference_ns or 0)
            )
            if not (ready or final or len(self._pending) > PENDING_CAP):
                return
            self._pending.popleft()
            s = p.rec.state
            got = (s.x_e, s.y_e, s.theta_e)
            predicted = (s.odom_prediction > 0.0) or (s.reference_prediction > 0.0)  # NaN (old bags): no
            if predicted:
                self._predicted += 1
            elif p.odom_ns is not None and p.reference_ns is not None:
                pose = odom.nearest(p.odom_ns, self._tol_ns)
                reference = ref.nearest(p.reference_ns, self._tol_ns)
                if pose is None or reference is None:
                    self._unmatched += 1
                else:
                    self._checked += 1
                    e = tracking_error(pose, reference[0])
                    for i, d in enumerate(_diff(e, got)):
                        self._same[i] = max(self._same[i], d)
            e_al = self._align.error_at(t_ns)
            if e_al is not None:
                self._aligned_checked += 1
                for i, d in enumerate(_diff(e_al, got)):
                    self._aligned_diff[i] = max(self._aligned_diff[i], d)

    def result(self) -> Diagnostics:
        return Diagnostics(
            self._checked,
            self._predicted,
            self._unmatched,
            ErrorBound(*self._same) if self._checked else None,
            self._aligned_checked,
            ErrorBound(*self._aligned_diff) if self._aligned_checked else None,
        )
