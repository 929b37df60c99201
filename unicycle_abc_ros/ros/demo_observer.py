"""The demo's observer: the paper's figures, tracking compared live over DDS, and the verdict it prints
(:mod:`unicycle_abc_ros.ros.demo`)."""

from __future__ import annotations

import math
import time
from typing import NamedTuple

from unicycle_abc_ros.core.geometry import tracking_error
from unicycle_abc_ros.core.kinematics import integrate_unicycle
from unicycle_abc_ros.core.types import Pose2D, TrackingError

__all__ = ['PAPER', 'Summary', 'TrackingObserver', 'print_summary', 'report_tracking']


class _Paper(NamedTuple):
    v_r: float = 0.5  # [m/s]
    omega_r: float = 0.6  # [rad/s]
    reference_start: Pose2D = Pose2D(0.0, 0.0, 0.0)
    initial_error: TrackingError = TrackingError(0.5, 0.4, 0.5)
    k1: float = 1.25
    k2: float = 3.5
    settle_s: float = 8.0  # errors below `tolerance` from here on (paper, Fig. 2)
    tolerance: float = 0.02
    estimate_tolerance: float = 0.01  # relative, on v_hat and omega_hat at the end (absolute where the truth is 0)


PAPER = _Paper()


class Summary(NamedTuple):
    max_error_after_settle: TrackingError  # max |.| of each component from settle_s on
    v_hat: float  # last estimate from controller_state
    omega_hat: float
    reference_elapsed_s: float  # reference time covered [s]
    wall_elapsed_s: float  # wall time for it [s]
    pairs: int  # reference samples with an odom to compare against


_PENDING = 200  # reference samples kept waiting for odometry (2 s at 100 Hz); older ones are not compared


class TrackingObserver:
    """Observes odom, reference and controller_state; computes the tracking error on its own.

    Each reference sample is compared with the odom pose carried to the reference's stamp by the
    exact unicycle arc of the odom's twist (zero length in lockstep, where the stamps coincide).
    Times are reference time: seconds since the reference started to move, that is since its last
    resting sample (zero twist, while a ``start_time`` runs), or since the first sample seen if it
    was moving already (the reference node's ``min_subscribers`` makes that its t = 0).
    """

    def __init__(self, node, rate_hz: float = 100.0) -> None:
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile
        from sensor_msgs.msg import JointState

        from unicycle_abc_ros.contract import TOPIC_CONTROLLER_STATE, TOPIC_ODOM, TOPIC_REFERENCE

        self.node = node
        self._max_gap_ns = int(2e9 / rate_hz)
        self._odom = []  # OdometrySample, in arrival order
        self._pending = []  # reference samples waiting for the odometry of their instant
        self.errors: list[tuple[float, TrackingError]] = []
        self.states: list[dict[str, float]] = []
        self.reference_count = 0
        self.t0_ns: int | None = None  # the reference's start of motion, or the first sample seen
        self.moving = False
        self.last_reference = None  # the newest reference sample (an OdometrySample)
        self.t0_wall: float | None = None
        self.last_ns: int | None = None
        qos = QoSProfile(depth=200)
        node.create_subscription(Odometry, TOPIC_ODOM, self._on_odom, qos)
        node.create_subscription(Odometry, TOPIC_REFERENCE, self._on_reference, qos)
        node.create_subscription(JointState, TOPIC_CONTROLLER_STATE, self._on_state, qos)

    def _on_odom(self, msg) -> None:
        from unicycle_abc_ros.ros.conversions import odometry_sample

        sample = odometry_sample(msg)
        if sample is not None:
            self._odom.append(sample)
            del self._odom[:-200]
            self._compare()

    @property
    def last_odom(self):
        """The newest odometry sample (an OdometrySample), or None."""
        return self._odom[-1] if self._odom else None

    def _on_reference(self, msg) -> None:
        from unicycle_abc_ros.ros.conversions import odometry_sample

        ref = odometry_sample(msg)
        if ref is None:
            return
        self.reference_count += 1
        self.last_reference = ref
        resting = ref.twist.v == 0.0 and ref.twist.omega == 0.0
        if self.t0_ns is None or (resting and not self.moving):
            self.t0_ns, self.t0_wall = ref.stamp_ns, time.monotonic()
            self.errors.clear()
            self._pending.clear()
        self.moving = self.moving or not resting
        self.last_ns = ref.stamp_ns
        self._pending.append(ref)
        del self._pending[:-_PENDING]
        self._compare()

    def _compare(self) -> None:
        """Compare each waiting reference sample once the odometry of its instant is known.

        That is once an odom stamped at or after it has arrived (odom comes in stamp order): the two
        topics' callbacks run in no fixed order, so a reference can be processed before the odom of
        its instant, and comparing it at once would skip it (a loaded run compared none after 8 s).
        """
        newest = self._odom[-1].stamp_ns if self._odom else None
        while self._pending and newest is not None and newest >= self._pending[0].stamp_ns:
            ref = self._pending.pop(0)
            odom = self._odom_at(ref.stamp_ns)
            if odom is not None:
                pose = integrate_unicycle(odom.pose, odom.twist, (ref.stamp_ns - odom.stamp_ns) * 1e-9)
                self.errors.append(((ref.stamp_ns - self.t0_ns) * 1e-9, tracking_error(pose, ref.pose)))

    def _odom_at(self, stamp_ns: int):
        for sample in reversed(self._odom):  # the newest odom not after the reference sample
            if sample.stamp_ns <= stamp_ns:
                return sample if stamp_ns - sample.stamp_ns <= self._max_gap_ns else None
        return None

    def _on_state(self, msg) -> None:
        from unicycle_abc_ros.ros.conversions import controller_state_from_msg

        self.states.append(controller_state_from_msg(msg))
        del self.states[:-1000]

    @property
    def elapsed_s(self) -> float:
        """Reference time covered so far [s]."""
        return 0.0 if self.t0_ns is None else (self.last_ns - self.t0_ns) * 1e-9

    def summary(self, settle_s: float = PAPER.settle_s) -> Summary:
        late = [e for t, e in self.errors if t >= settle_s]
        worst = TrackingError(*(max((abs(e[i]) for e in late), default=math.nan) for i in range(3)))
        state = self.states[-1] if self.states else {}
        wall = math.nan if self.t0_wall is None else time.monotonic() - self.t0_wall
        return Summary(
            worst,
            state.get('v_hat', math.nan),
            state.get('omega_hat', math.nan),
            self.elapsed_s,
            wall,
            len(self.errors),
        )


# --- the demo ------------------------------------------------------------------------------------


def report_tracking(observer: TrackingObserver) -> None:
    if not observer.errors:
        return
    t, e = observer.errors[-1]
    state = observer.states[-1] if observer.states else {}
    est = (
        f'v_hat = {state["v_hat"]:.4f}   omega_hat = {state["omega_hat"]:.4f}'
        if 'v_hat' in state
        else 'estimates: waiting for controller_state'
    )
    print(
        f't = {t:5.1f} s   x_e = {e.x_e:+.4f} m   y_e = {e.y_e:+.4f} m   theta_e = {e.theta_e:+.4f} rad   {est}',
        flush=True,
    )


_ZERO = 1e-9  # a true velocity below this is zero (the figure-eight's omega_r at its crossing: 1e-16)


def _off(estimate: float, true: float, unit: str) -> tuple[float, str]:
    """How far an estimate is off, and that as text: relative, or absolute where the truth is 0 (a line)."""
    if abs(true) > _ZERO:
        err = abs(estimate - true) / abs(true)
        return err, f'{100 * err:.2f} % off'
    err = abs(estimate - true)
    return err, f'{err:.4f} {unit} off'


def print_summary(s: Summary, v_r: float = PAPER.v_r, omega_r: float = PAPER.omega_r) -> int:
    e = s.max_error_after_settle
    (v_err, v_text), (w_err, w_text) = _off(s.v_hat, v_r, 'm/s'), _off(s.omega_hat, omega_r, 'rad/s')
    errors_ok = all(x < PAPER.tolerance for x in e)
    estimates_ok = v_err < PAPER.estimate_tolerance and w_err < PAPER.estimate_tolerance
    if math.isnan(e.x_e):
        errors = f'none: the run is shorter than {PAPER.settle_s:g} s [NOT CONVERGED]'
    else:
        errors = (
            f'|x_e| = {e.x_e:.4f} m, |y_e| = {e.y_e:.4f} m, |theta_e| = {e.theta_e:.4f} rad '
            f'[{"ok" if errors_ok else "NOT CONVERGED"}]'
        )
    print(
        f'\nmax error from {PAPER.settle_s:g} s on (paper: each < {PAPER.tolerance}): {errors}\n'
        f'final estimates: v_hat = {s.v_hat:.4f} (v_r = {v_r:.4g}, {v_text}), '
        f'omega_hat = {s.omega_hat:.4f} (omega_r = {omega_r:.4g}, {w_text}) '
        f'[{"ok" if estimates_ok else "NOT CONVERGED"}]\n'
        f'{s.reference_elapsed_s:.1f} s of loop time in {s.wall_elapsed_s:.1f} s wall '
        f'({s.reference_elapsed_s / s.wall_elapsed_s:.1f}x real time), {s.pairs} samples compared',
        flush=True,
    )
    return 0 if errors_ok and estimates_ok else 1
