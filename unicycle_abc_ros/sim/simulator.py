"""The headless closed loop: reference, controller at a fixed rate with zero-order hold, exact plant.

It is the loop a node runs, minus DDS: at each tick ``t_k = k dt`` the controller sees the
robot and reference poses, computes one command, and the plant drives that command for
``dt`` along an exact arc (Eq. 1). No numerical integrator approximates the plant.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from unicycle_abc_ros import contract
from unicycle_abc_ros.core.controller import TrackingController, config_to_dict
from unicycle_abc_ros.core.geometry import tracking_error
from unicycle_abc_ros.core.kinematics import integrate_unicycle
from unicycle_abc_ros.errors import SingularityError
from unicycle_abc_ros.sim.scenario import Scenario

__all__ = ['SIGNALS', 'SimResult', 'Summary', 'simulate', 'summarize', 'write_bag']

#: Columns of :attr:`SimResult.data`, one row per control step.
SIGNALS = (
    't', 'x', 'y', 'theta', 'x_r', 'y_r', 'theta_r', 'v_r', 'omega_r',
    'x_e', 'y_e', 'theta_e', 'v', 'omega', 'wheel_left', 'wheel_right',
    'u1_raw', 'u2_raw', 'z', 'w_bar', 'phi', 'v_hat', 'omega_hat', 'lyapunov',
    'scale', 'adapted',
)  # fmt: skip
_COL = {name: i for i, name in enumerate(SIGNALS)}
# controller_state field -> SIGNALS column, for the fields the simulator has as signals.
_STATE_COLUMNS = {
    'x_e': 'x_e', 'y_e': 'y_e', 'theta_e': 'theta_e', 'z': 'z', 'w_bar': 'w_bar', 'phi': 'phi',
    'v_hat': 'v_hat', 'omega_hat': 'omega_hat', 'lyapunov': 'lyapunov', 'u1_raw': 'u1_raw',
    'u2_raw': 'u2_raw', 'saturation_scale': 'scale', 'adapting': 'adapted',
}  # fmt: skip


@dataclass(frozen=True)
class SimResult:
    scenario: Scenario
    data: np.ndarray  # shape (steps, len(SIGNALS)); units as in contract
    stopped: str = ''  # why the run ended early, or '' if it ran to the end

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, _COL[name]]


def simulate(scenario: Scenario) -> SimResult:
    """Run ``scenario`` and return every signal at every control step."""
    dt = 1.0 / scenario.rate_hz
    steps = int(round(scenario.duration_s * scenario.rate_hz)) + 1
    reference = scenario.make_reference()
    controller = TrackingController(scenario.controller)
    give_twist = controller.needs_reference_twist
    pose = scenario.robot_start()
    rows = []
    stopped = ''
    for k in range(steps):
        t = k * dt
        ref = reference.sample(t)
        err = tracking_error(pose, ref.pose)
        try:
            st = controller.step(err, dt, ref.twist if give_twist else None)
        except SingularityError as exc:
            stopped = f't = {t:.2f} s: {exc}'
            break
        out = st.law
        rows.append((
            t, *pose, *ref.pose, *ref.twist, *err, *st.command, *st.wheels,
            out.v, out.omega, out.z, out.w_bar, out.phi, *st.estimates, out.lyapunov,
            st.scale, float(st.adapted),
        ))  # fmt: skip
        pose = integrate_unicycle(pose, st.command, dt)
    data = np.array(rows, dtype=np.float64).reshape(-1, len(SIGNALS))
    return SimResult(scenario, data, stopped)


@dataclass(frozen=True)
class Summary:
    """The figures the paper's Simulation Studies section is judged by."""

    settle_from_s: float  # [s]
    max_abs_error_after: tuple[float, float, float]  # [m, m, rad], max |x_e|, |y_e|, |theta_e| from settle_from_s
    final_estimates: tuple[float, float]  # (v_hat, omega_hat) at the end
    true_velocities: tuple[float, float]  # (v_r, omega_r) of the reference at the end
    v_range: tuple[float, float]  # [m/s], min/max of u1 sent
    omega_range: tuple[float, float]  # [rad/s], min/max of u2 sent
    duration_s: float
    stopped: str

    def lines(self) -> list[str]:
        ex, ey, et = self.max_abs_error_after
        vh, wh = self.final_estimates
        vr, wr = self.true_velocities
        out = [
            f'ran {self.duration_s:.2f} s' + (f'  (STOPPED: {self.stopped})' if self.stopped else ''),
            f'max |x_e|, |y_e|, |theta_e| from {self.settle_from_s:g} s: {ex:.4f} m, {ey:.4f} m, {et:.4f} rad',
            f'final v_hat = {vh:.4f} m/s (v_r = {vr:g}), omega_hat = {wh:.4f} rad/s (omega_r = {wr:g})',
            f'u1 in [{self.v_range[0]:.3f}, {self.v_range[1]:.3f}] m/s, '
            f'u2 in [{self.omega_range[0]:.3f}, {self.omega_range[1]:.3f}] rad/s',
        ]
        return out


def summarize(result: SimResult, settle_from_s: float = 8.0) -> Summary:
    t = result['t']
    late = t >= settle_from_s
    if not late.any():
        late = slice(-1, None)

    def amax(name):
        return float(np.max(np.abs(result[name][late]))) if len(t) else float('nan')

    last = result.data[-1] if len(t) else np.full(len(SIGNALS), np.nan)
    return Summary(
        settle_from_s,
        (amax('x_e'), amax('y_e'), amax('theta_e')),
        (float(last[_COL['v_hat']]), float(last[_COL['omega_hat']])),
        (float(last[_COL['v_r']]), float(last[_COL['omega_r']])),
        (float(result['v'].min()), float(result['v'].max())),
        (float(result['omega'].min()), float(result['omega'].max())),
        float(t[-1]) if len(t) else 0.0,
        result.stopped,
    )


def write_bag(result: SimResult, path: Path | str, *, compress: bool = False) -> Path:
    """Write ``result`` as a rosbag2/MCAP run, stamped in simulated time from t = 0."""
    from unicycle_abc_ros.core.types import Pose2D, Twist2D, WheelSpeeds
    from unicycle_abc_ros.rosbag_io import RunBagWriter

    sc = result.scenario
    writer = RunBagWriter(path, compress=compress)
    try:
        cfg = config_to_dict(sc.controller) | {'rate_hz': sc.rate_hz, 'stamped_cmd_vel': False, 'source': 'simulate'}
        writer.controller_config(0, cfg)
        c = _COL
        prev_twist = Twist2D(0.0, 0.0)
        for row in result.data:
            t_ns = int(round(row[c['t']] * 1e9))
            t_s = t_ns * 1e-9
            # Odometry reports the twist applied up to this instant, as a real base does.
            writer.odom(t_ns, Pose2D(row[c['x']], row[c['y']], row[c['theta']]), prev_twist)
            writer.reference(
                t_ns,
                Pose2D(row[c['x_r']], row[c['y_r']], row[c['theta_r']]),
                Twist2D(row[c['v_r']], row[c['omega_r']]),
            )
            cmd = Twist2D(row[c['v']], row[c['omega']])
            writer.cmd_vel(t_ns, cmd)
            writer.wheel_speeds(t_ns, WheelSpeeds(row[c['wheel_left']], row[c['wheel_right']]))
            state = {name: row[c[col]] for name, col in _STATE_COLUMNS.items()}
            state |= {'inputs_fresh': 1.0, 'odom_stamp': t_s, 'reference_stamp': t_s}
            writer.controller_state(t_ns, [state[name] for name in contract.CONTROLLER_STATE_FIELDS])
            prev_twist = cmd
    finally:
        writer.close()
    return Path(path)
