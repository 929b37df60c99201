"""Synthetic runs written as real rosbag2/MCAP bags, for the analysis, replay and recorder tests.

Bags are written with rosbags' Writer and the Jazzy typestore under absolute topic names, as
``ros2 bag record`` and the recorder store them, with log times and header stamps chosen
separately so that timing metrics can be pinned.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from unicycle_abc_ros import contract
from unicycle_abc_ros.core import (
    ControllerConfig,
    Pose2D,
    TrackingController,
    Twist2D,
    config_to_dict,
    integrate_unicycle,
    robot_pose_from_error,
    tracking_error,
)
from unicycle_abc_ros.core.types import TrackingError

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
_INF = QosTime(9223372036, 854775807)
STATE_FIELDS = contract.CONTROLLER_STATE_FIELDS
NS = 1_000_000_000


def qos(latched: bool = False) -> Qos:
    return Qos(
        QosHistory.KEEP_LAST,
        10,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
        _INF,
        _INF,
        QosLiveliness.AUTOMATIC,
        _INF,
        False,
    )


def _time(ns: int):
    return T['builtin_interfaces/msg/Time'](sec=ns // NS, nanosec=ns % NS)


def _header(ns: int, frame: str = ''):
    return T['std_msgs/msg/Header'](stamp=_time(ns), frame_id=frame)


def _vec(x=0.0, y=0.0, z=0.0):
    return T['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)


def odometry(stamp_ns: int, pose: Pose2D, twist: Twist2D = Twist2D(0.0, 0.0), child: str = 'base_link'):
    g = 'geometry_msgs/msg/'
    return T['nav_msgs/msg/Odometry'](
        header=_header(stamp_ns, 'odom'),
        child_frame_id=child,
        pose=T[g + 'PoseWithCovariance'](
            pose=T[g + 'Pose'](
                position=T[g + 'Point'](x=pose.x, y=pose.y, z=0.0),
                orientation=T[g + 'Quaternion'](x=0.0, y=0.0, z=math.sin(pose.theta / 2), w=math.cos(pose.theta / 2)),
            ),
            covariance=np.zeros(36),
        ),
        twist=T[g + 'TwistWithCovariance'](
            twist=T[g + 'Twist'](linear=_vec(twist.v), angular=_vec(z=twist.omega)), covariance=np.zeros(36)
        ),
    )


def joint_state(stamp_ns: int, names, position=(), velocity=()):
    return T['sensor_msgs/msg/JointState'](
        header=_header(stamp_ns),
        name=list(names),
        position=np.asarray(position, dtype=np.float64),
        velocity=np.asarray(velocity, dtype=np.float64),
        effort=np.zeros(0),
    )


class SyntheticBag:
    """Writes a run topic by topic; ``prefix`` is prepended to the contract names ('/' as rosbag2 does)."""

    def __init__(self, path: Path, prefix: str = '/', stamped_cmd: bool = False, topics=None) -> None:
        self.path = Path(path)
        self.w = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.w.open()
        types = dict(contract.TOPIC_TYPES)
        if stamped_cmd:
            types[contract.TOPIC_CMD_VEL] = 'geometry_msgs/msg/TwistStamped'
        self.types = types
        self.conn = {}
        for topic, msgtype in types.items():
            if topics is not None and topic not in topics:
                continue
            self.conn[topic] = self.w.add_connection(
                prefix + topic,
                msgtype,
                typestore=TS,
                offered_qos_profiles=[qos(latched=topic == contract.TOPIC_CONTROLLER_CONFIG)],
            )

    def write(self, topic: str, log_ns: int, msg) -> None:
        self.w.write(self.conn[topic], log_ns, TS.serialize_cdr(msg, self.types[topic]))

    def odom(self, log_ns, stamp_ns, pose, twist=Twist2D(0.0, 0.0)):
        self.write(contract.TOPIC_ODOM, log_ns, odometry(stamp_ns, pose, twist))

    def reference(self, log_ns, stamp_ns, pose, twist=Twist2D(0.0, 0.0)):
        self.write(contract.TOPIC_REFERENCE, log_ns, odometry(stamp_ns, pose, twist, 'reference_link'))

    def cmd(self, log_ns, twist: Twist2D, stamp_ns=None):
        tw = T['geometry_msgs/msg/Twist'](linear=_vec(twist.v), angular=_vec(z=twist.omega))
        if self.types[contract.TOPIC_CMD_VEL].endswith('TwistStamped'):
            tw = T['geometry_msgs/msg/TwistStamped'](
                header=_header(stamp_ns if stamp_ns is not None else log_ns), twist=tw
            )
        self.write(contract.TOPIC_CMD_VEL, log_ns, tw)

    def wheels(self, log_ns, stamp_ns, left, right):
        self.write(
            contract.TOPIC_WHEEL_SPEEDS, log_ns, joint_state(stamp_ns, contract.WHEEL_JOINTS, velocity=(left, right))
        )

    def state(self, log_ns, stamp_ns, **values):
        row = [float(values.get(f, 0.0)) for f in STATE_FIELDS]
        self.write(contract.TOPIC_CONTROLLER_STATE, log_ns, joint_state(stamp_ns, STATE_FIELDS, position=row))

    def config(self, log_ns, config: ControllerConfig, rate_hz: float = 100.0, **extra):
        data = config_to_dict(config) | {'rate_hz': rate_hz} | extra
        self.write(contract.TOPIC_CONTROLLER_CONFIG, log_ns, T['std_msgs/msg/String'](data=json.dumps(data)))

    def close(self) -> Path:
        self.w.close()
        return self.path


def circle_pose(t: float, v_r: float = 0.5, omega_r: float = 0.6) -> Pose2D:
    """The paper's circular reference from pose (0, 0, 0): exact, not integrated."""
    th = omega_r * t
    r = v_r / omega_r
    return Pose2D(r * math.sin(th), r * (1.0 - math.cos(th)), th)


# -- the run with known errors, used by the metrics tests (values derived in test_analysis_metrics.py) --

KNOWN_N = 401  # samples k = 0..400 at t_k = 0.01 k s


def known_error(k: int) -> TrackingError:
    """x_e = 0.1 m up to k = 100, y_e = -0.05 m up to k = 200, theta_e = 0.2 rad up to k = 50, then 0."""
    return TrackingError(0.1 if k <= 100 else 0.0, -0.05 if k <= 200 else 0.0, 0.2 if k <= 50 else 0.0)


def write_known_run(path: Path, log_clock=None) -> Path:
    """A run whose every metric can be worked out by hand (see test_analysis_metrics.py).

    ``log_clock`` maps a loop time [ns] to the recorder's log time [ns] (default: the same clock).
    """
    log = log_clock or (lambda ns: ns)
    bag = SyntheticBag(path)
    bag.config(log(0), ControllerConfig(), 100.0, stamped_cmd_vel=False)
    for k in range(KNOWN_N):
        t_ns = 10_000_000 * k
        ref = circle_pose(t_ns / NS)
        e = known_error(k)
        bag.reference(log(t_ns), t_ns, ref, Twist2D(0.5, 0.6))
        bag.odom(log(t_ns), t_ns, robot_pose_from_error(ref, e))
        # Commands: log times alternate +1 ms, so periods are 11 ms and 9 ms.
        bag.cmd(log(t_ns + 1_000_000 * (k % 2)), Twist2D(0.6 if k <= 100 else 0.5, 0.6))
        bag.wheels(log(t_ns), t_ns, -20.0 if k == 200 else 10.0, 12.0)
        fresh = k >= 5
        # The controller computed step k 2 ms after odom k (its stamp); the recorder got it 0.5 ms later.
        bag.state(
            log(t_ns + 2_500_000),
            t_ns + 2_000_000,
            x_e=e.x_e + (0.003 if k == 300 else 0.0),
            y_e=e.y_e,
            theta_e=e.theta_e,
            v_hat=0.49 * k / 400,
            omega_hat=0.606 * k / 400,
            saturation_scale=0.8 if 40 <= k < 80 else 1.0,
            inputs_fresh=1.0 if fresh else 0.0,
            odom_stamp=t_ns / NS,
            reference_stamp=t_ns / NS,
        )
    return bag.close()


def write_closed_loop(
    path: Path,
    steps: int = 300,
    config: ControllerConfig | None = None,
    *,
    reference_lag: int = 1,
    braking_steps: int = 3,
    tamper: dict | None = None,
    stamped_cmd: bool = False,
    claim_lag: int | None = None,
    omit_odom: frozenset[int] = frozenset(),
    late_cmd: frozenset[int] = frozenset(),
    burst: range = range(0),
    stall_at: int | None = None,
) -> Path:
    """A closed loop run through the core controller exactly as the node runs it.

    At step k the controller uses the newest odom (stamp t_k) and a reference that is
    ``reference_lag`` samples old, as happens when the reference arrives just after the timer;
    the first ``braking_steps`` steps have no fresh input and send zero. ``tamper`` maps a step
    to a change of its recorded cmd_vel (to prove that replay notices). ``claim_lag`` (default
    ``reference_lag``) is the lag written into ``reference_stamp``: a different value records a lie.
    ``omit_odom`` lists steps whose odom message the recorder did not get; ``late_cmd`` steps
    whose (unstamped) cmd_vel the recorder logged after the next step's controller_state; ``burst``
    steps whose messages the recorder got at once after a stall: every cmd_vel, then every state.
    ``stall_at``: the recorder stalled for 80 ms between that step's cmd_vel and its state, so the
    state and everything after it is logged 80 ms late.
    """
    held: list[tuple] = []  # the burst's (cmd, state) writes
    shift = 0  # [ns], added to every log time from the stall on
    claim_lag = reference_lag if claim_lag is None else claim_lag
    config = config or ControllerConfig()
    rate_hz = 100.0
    dt = 1.0 / rate_hz
    ctl = TrackingController(config)
    bag = SyntheticBag(path, stamped_cmd=stamped_cmd)
    start_ns = 1_700_000_000 * NS  # epoch-like stamps, as a live run has
    bag.config(start_ns, config, rate_hz, stamped_cmd_vel=stamped_cmd)
    ref0 = circle_pose(0.0)
    pose = robot_pose_from_error(ref0, TrackingError(0.5, 0.4, 0.5))
    refs = []
    for k in range(steps):
        t_ns = start_ns + 10_000_000 * k
        ref = circle_pose(k * dt)
        refs.append((t_ns, ref))
        bag.reference(t_ns + 300_000 + shift, t_ns, ref, Twist2D(0.5, 0.6))
        if k not in omit_odom:
            bag.odom(t_ns + 400_000 + shift, t_ns, pose)
        step_ns = t_ns + 2_000_000
        if k < braking_steps or k < reference_lag:
            cmd = Twist2D(0.0, 0.0)
            est = ctl.estimates
            values = dict(inputs_fresh=0.0, v_hat=est.v_hat, omega_hat=est.omega_hat)
        else:
            r_ns, r_pose = refs[k - reference_lag]
            err = tracking_error(pose, r_pose)
            st = ctl.step(err, dt, Twist2D(0.5, 0.6) if ctl.needs_reference_twist else None)
            cmd = st.command
            values = dict(
                x_e=err.x_e,
                y_e=err.y_e,
                theta_e=err.theta_e,
                v_hat=st.estimates.v_hat,
                omega_hat=st.estimates.omega_hat,
                u1_raw=st.law.v,
                u2_raw=st.law.omega,
                saturation_scale=st.scale,
                adapting=float(st.adapted),
                inputs_fresh=1.0,
                odom_stamp=t_ns / NS,
                reference_stamp=refs[k - claim_lag][0] / NS,
            )
        sent = cmd
        if tamper and k in tamper:
            sent = Twist2D(cmd.v + tamper[k], cmd.omega)
        if k in burst:
            held.append(((sent, step_ns), (step_ns, values)))
            if k == burst[-1]:  # logged at once with the last one's, in the order the stalled recorder took them
                late_ns = step_ns + 50_000
                for i, ((c, c_stamp), _) in enumerate(held):
                    bag.cmd(late_ns + 1_000 * i, c, stamp_ns=c_stamp)
                for i, (_, (st_stamp, st_values)) in enumerate(held):
                    bag.state(late_ns + 100_000 + 1_000 * i, st_stamp, **st_values)
        else:
            bag.cmd(step_ns + (10_070_000 if k in late_cmd else 50_000) + shift, sent, stamp_ns=step_ns)
            if k == stall_at:
                shift = 80_000_000
            bag.state(step_ns + 60_000 + shift, step_ns, **values)
        pose = integrate_unicycle(pose, cmd, dt)
    return bag.close()


# -- the reference runs whose metrics.json is pinned in test/analysis/data/reference_metrics.json --

REPO = Path(__file__).resolve().parents[2]
SHIPPED_BAGS = ('reference_sim', 'reference_live')


def write_truth_run(path: Path) -> Path:
    """A run with ground truth on the contract topic: truth stamped 5 ms after each odom (so the drift
    interpolates it), starting 20 ms late (two odom stamps before it: unmatched), a reference that
    ends 80 ms before the odom (held for 50 ms, then unaligned)."""
    bag = SyntheticBag(path, topics={'odom', 'reference', 'ground_truth'})
    for k in range(60):
        t_ns = 10_000_000 * k
        ref = circle_pose(t_ns / NS)
        if k < 52:
            bag.reference(t_ns, t_ns, ref, Twist2D(0.5, 0.6))
        bag.odom(t_ns + 1_000_000, t_ns, robot_pose_from_error(ref, TrackingError(0.05, -0.02, 0.01 * (k % 7))))
        if k >= 2:
            s_ns = t_ns + 5_000_000
            true = robot_pose_from_error(circle_pose(s_ns / NS), TrackingError(0.07, -0.01, 0.02))
            bag.write(contract.TOPIC_GROUND_TRUTH, s_ns + 500_000, odometry(s_ns, true, Twist2D(0.5, 0.6)))
    return bag.close()


def write_reference_runs(base: Path) -> list[Path]:
    """The bags of the pinned reference metrics, in order: synthetic ones written under ``base``, then
    the shipped bags. Their labels are the directory names."""
    epoch = 1_700_000_000 * NS
    return [
        write_known_run(base / 'known'),
        write_known_run(base / 'known_wall_clock', log_clock=lambda ns: epoch + ns // 4),
        write_closed_loop(
            base / 'closed_loop',
            steps=300,
            stamped_cmd=True,
            omit_odom=frozenset({50, 51}),
            late_cmd=frozenset({80}),
            burst=range(120, 125),
            stall_at=200,
        ),
        write_truth_run(base / 'truth'),
        *(REPO / 'bags' / name for name in SHIPPED_BAGS),
    ]
