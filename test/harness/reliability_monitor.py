"""The reliability suite's monitor: the test's own node, which records every output of the loop under test.

It records every ``cmd_vel`` (TwistStamped, so each command carries the controller's clock), every
``wheel_speeds`` and ``controller_state``, the diagnostics, and the odometry that the controller is
fed, and it computes tracking errors itself (never taken from the controller) with two
:class:`ErrorObserver`: ``truth`` on the plant's and reference's own topics (``odom_raw``,
``reference_raw`` when an injector sits in between) and ``seen`` on what the controller receives
(``odom``, ``reference``). Times are node-clock seconds (simulated time under ``use_sim_time``), the
clock the controller's timeout runs on; wall times are kept next to them. It spins an
EventsExecutor: a SingleThreadedExecutor falls behind the ~1500 messages per second of a lockstep
loop on a busy machine. It also sets parameters, resets the controller and sets the injector's
faults, and :meth:`Monitor.safety` asserts the invariants of every fault.
"""

from __future__ import annotations

import json
import math
import re
import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import NamedTuple

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.context import Context
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from reliability_harness import HOLD_S, MAX_ANGULAR, MAX_LINEAR, MAX_WHEEL, TRACKING_TOL
from ros_harness import NodeProcess
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from unicycle_abc_ros.core import TrackingError, integrate_unicycle, tracking_error
from unicycle_abc_ros.ros.conversions import controller_state_from_msg, odom_record, odometry_sample, time_msg_to_ns

_EPS = 1e-9
_INSTALLED = re.compile(r'faults from (\d+\.\d+) s')


class Cmd(NamedTuple):
    wall: float  # monotonic receipt time [s]
    t: float  # header stamp [s], the controller's clock
    v: float
    omega: float


class Wheels(NamedTuple):
    wall: float
    t: float
    left: float
    right: float


class State(NamedTuple):
    wall: float
    t: float
    values: dict[str, float]


class OdomIn(NamedTuple):
    wall: float
    t: float  # the monitor's clock at receipt [s]
    record: object  # faults.OdomRecord of the message the controller was sent


def _stamp_s(msg) -> float:
    return time_msg_to_ns(msg.header.stamp) * 1e-9


class ErrorObserver:
    """The tracking error of odom against reference, computed here.

    Each reference sample is compared with the newest odom sample not after it (at most two steps
    older), carried to the reference's stamp along the exact arc of its twist (zero length in
    lockstep, where the stamps coincide); as demo.TrackingObserver does.
    """

    def __init__(self, max_gap_s: float) -> None:
        self._max_gap_ns = int(max_gap_s * 1e9)
        self._odom: deque = deque(maxlen=200)
        self.errors: list[tuple[float, float, TrackingError]] = []  # (reference stamp [s], max |.|, error)
        self.last_odom = None  # OdometrySample
        self.last_reference = None

    @property
    def last_s(self) -> float | None:
        return self.errors[-1][0] if self.errors else None

    def reset(self) -> None:
        """Forget everything: the clock jumped back, and stamps start a new time line."""
        self._odom.clear()
        self.errors.clear()

    def on_odom(self, msg: Odometry) -> None:
        sample = odometry_sample(msg)
        if sample is not None:
            self._odom.append(sample)
            self.last_odom = sample

    def on_reference(self, msg: Odometry) -> None:
        ref = odometry_sample(msg)
        if ref is None:
            return
        self.last_reference = ref
        for odom in reversed(self._odom):
            if odom.stamp_ns <= ref.stamp_ns:
                if ref.stamp_ns - odom.stamp_ns <= self._max_gap_ns:
                    pose = integrate_unicycle(odom.pose, odom.twist, (ref.stamp_ns - odom.stamp_ns) * 1e-9)
                    e = tracking_error(pose, ref.pose)
                    self.errors.append((ref.stamp_ns * 1e-9, max(abs(c) for c in e), e))
                return


class Monitor:
    """The test's node; see the module docstring."""

    def __init__(self, domain_id: int, *, sim: bool, raw: bool, step_s: float = 0.01) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = EventsExecutor(context=self.context)
        self.node = Node('monitor', context=self.context, parameter_overrides=[Parameter('use_sim_time', value=sim)])
        self._nodes = [self.node]
        self.executor.add_node(self.node)
        n = self.node
        self.seen = ErrorObserver(2 * step_s)
        self.truth = ErrorObserver(2 * step_s) if raw else self.seen
        if raw:
            n.create_subscription(Odometry, 'odom_raw', self.truth.on_odom, 200)
            n.create_subscription(Odometry, 'reference_raw', self.truth.on_reference, 200)
        self.cmds: list[Cmd] = []
        #: [t0, t1] windows of a deliberate wind-up (freeze off): the estimates there need only be finite.
        self.windup: list[tuple[float, float]] = []
        self.wheels: list[Wheels] = []
        self.states: list[State] = []
        self.odom_in: list[OdomIn] = []
        self.reference_in: list[OdomIn] = []
        self.configs: list[str] = []
        self.diagnostics: list[tuple[float, str]] = []  # (stamp, message)
        self.diagnostic_values: list[tuple[float, dict[str, str]]] = []  # (stamp, key -> value)
        n.create_subscription(TwistStamped, 'cmd_vel', self._on_cmd, 200)
        n.create_subscription(JointState, 'wheel_speeds', self._on_wheels, 200)
        n.create_subscription(JointState, 'controller_state', self._on_state, 200)
        n.create_subscription(Odometry, 'odom', self._on_odom, 200)
        n.create_subscription(Odometry, 'reference', self._on_reference, 200)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 20)
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        n.create_subscription(String, 'controller_config', lambda m: self.configs.append(m.data), latched)
        self._clients: dict[tuple[str, type], object] = {}

    # --- callbacks ---------------------------------------------------------------------------------

    def _on_cmd(self, msg: TwistStamped) -> None:
        self.cmds.append(Cmd(time.monotonic(), _stamp_s(msg), msg.twist.linear.x, msg.twist.angular.z))

    def _on_wheels(self, msg: JointState) -> None:
        self.wheels.append(Wheels(time.monotonic(), _stamp_s(msg), *msg.velocity))

    def _on_state(self, msg: JointState) -> None:
        self.states.append(State(time.monotonic(), _stamp_s(msg), controller_state_from_msg(msg)))

    def _on_odom(self, msg: Odometry) -> None:
        self.odom_in.append(OdomIn(time.monotonic(), self.now_s(), odom_record(msg)))
        self.seen.on_odom(msg)

    def _on_reference(self, msg: Odometry) -> None:
        self.reference_in.append(OdomIn(time.monotonic(), self.now_s(), odom_record(msg)))
        self.seen.on_reference(msg)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if 'tracking' in status.name:
                self.diagnostics.append((_stamp_s(msg), status.message))
                self.diagnostic_values.append((_stamp_s(msg), {kv.key: kv.value for kv in status.values}))

    # --- spinning ----------------------------------------------------------------------------------

    def now_s(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def spin_until(self, pred: Callable[[], bool], timeout: float, procs: Iterable[NodeProcess] = ()) -> bool:
        """Spin until ``pred()`` or ``timeout`` wall seconds; a process in ``procs`` that dies fails the test."""
        procs = tuple(procs)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred():
                return True
            for proc in procs:
                assert proc.alive(), f'{proc.name} died:\n{proc.output()[-3000:]}'
            self.executor.spin_once(timeout_sec=0.01)
        return pred()

    def spin_for(self, seconds: float, procs: Iterable[NodeProcess] = ()) -> None:
        """Spin for ``seconds`` of the node clock (simulated time under use_sim_time), at most 20x that in wall time."""
        end = self.now_s() + seconds
        self.spin_until(lambda: self.now_s() >= end, max(20.0 * seconds, 5.0), procs)
        assert self.now_s() >= end, f'the clock did not advance {seconds} s (stuck at {self.now_s():.2f} s)'

    def close(self) -> None:
        for node in self._nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)

    # --- parameters --------------------------------------------------------------------------------

    def _client(self, node_name: str, srv: type):
        key = (node_name, srv)
        if key not in self._clients:
            suffix = 'set_parameters' if srv is SetParameters else 'set_parameters_atomically'
            self._clients[key] = self.node.create_client(srv, f'/{node_name}/{suffix}')
        return self._clients[key]

    def call(self, client, request, timeout: float = 10.0, attempts: int = 3):
        """Call and wait for the answer; resend if none comes in ``timeout / attempts``.

        wait_for_service sees the server's request reader, not whether its reply writer has matched
        this client's reply reader yet: a request sent in between is answered into the void (rare,
        seen once in ~30 runs on a loaded machine). Every request here is idempotent, so resending
        is safe.
        """
        assert client.wait_for_service(timeout_sec=timeout), f'{client.srv_name} not available'
        for _ in range(attempts):
            future = client.call_async(request)
            if self.spin_until(future.done, timeout / attempts):
                return future.result()
            client.remove_pending_request(future)
        raise AssertionError(f'{client.srv_name} did not answer {attempts} requests in {timeout} s')

    def set_parameters(self, node_name: str, values: dict[str, object]) -> list:
        """SetParameters: each value on its own; returns the results in order."""
        msgs = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        return list(self.call(self._client(node_name, SetParameters), SetParameters.Request(parameters=msgs)).results)

    def set_parameters_atomically(self, node_name: str, values: dict[str, object]):
        msgs = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        request = SetParametersAtomically.Request(parameters=msgs)
        return self.call(self._client(node_name, SetParametersAtomically), request).result

    def set_raw(self, node_name: str, params_msgs: list) -> list:
        """SetParameters with ready-made rcl_interfaces/Parameter messages (for values of the wrong type)."""
        return list(
            self.call(self._client(node_name, SetParameters), SetParameters.Request(parameters=params_msgs)).results
        )

    def get_parameters(self, node_name: str, names: list[str]) -> dict[str, object]:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        key = (node_name, GetParameters)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(GetParameters, f'/{node_name}/get_parameters')
        values = self.call(self._clients[key], GetParameters.Request(names=names)).values
        return {n: parameter_value_to_python(v) for n, v in zip(names, values, strict=True)}

    def reset_controller(self) -> None:
        from std_srvs.srv import Trigger

        if not hasattr(self, '_reset'):
            self._reset = self.node.create_client(Trigger, '/controller/reset')
        assert self.call(self._reset, Trigger.Request()).success

    def set_raw_atomically(self, node_name: str, params_msgs: list):
        request = SetParametersAtomically.Request(parameters=params_msgs)
        return self.call(self._client(node_name, SetParametersAtomically), request).result

    def inject(self, *faults: dict, injector_log: Callable[[], str]) -> float:
        """Replace the injector's faults; returns the node-clock time [s] from which they act.

        That is the time the injector logs when it installs them ('faults from <t> s'): its windows
        cover the messages stamped from then on, none of which it had relayed yet.
        """
        installed = _INSTALLED.findall(injector_log())
        (result,) = self.set_parameters('fault_injector', {'faults': json.dumps(list(faults))})
        assert result.successful, result.reason
        assert self.spin_until(lambda: len(_INSTALLED.findall(injector_log())) > len(installed), 5.0)
        return float(_INSTALLED.findall(injector_log())[-1])

    # --- what was seen -------------------------------------------------------------------------

    def last_state(self) -> dict[str, float]:
        return self.states[-1].values if self.states else {}

    def error_since(self, observer: ErrorObserver, t_s: float) -> list[tuple[float, float]]:
        """``(stamp [s], max(|x_e|, |y_e|, |theta_e|))`` of ``observer`` from ``t_s`` on."""
        return [(t, e) for t, e, _ in observer.errors if t >= t_s]

    def tracking(
        self, observer: ErrorObserver | None = None, tol: float = TRACKING_TOL, hold_s: float = HOLD_S
    ) -> bool:
        """Inputs fresh, and the error below ``tol`` over the last ``hold_s``."""
        observer = observer or self.truth
        last = observer.last_s
        if not self.states or self.states[-1].values.get('inputs_fresh') != 1.0 or last is None:
            return False
        recent = self.error_since(observer, last - hold_s)
        return recent[0][0] <= last - hold_s + 0.05 and all(e < tol for _, e in recent)

    def wait_tracking(
        self, procs: Iterable[NodeProcess], observer: ErrorObserver | None = None, timeout: float = 60.0
    ) -> None:
        observer = observer or self.truth
        assert self.spin_until(lambda: self.tracking(observer), timeout, procs), (
            f'not tracking: last error {observer.errors[-1:]}, state {self.last_state()}'
        )

    def recover(
        self, t_from: float, procs: Iterable[NodeProcess], observer: ErrorObserver | None = None, timeout: float = 60.0
    ) -> float:
        """Wait until tracking again; returns the time [s] from ``t_from`` to the start of the good stretch."""
        observer = observer or self.truth
        self.wait_tracking(procs, observer, timeout)
        bad = [t for t, e in self.error_since(observer, t_from) if e >= TRACKING_TOL]
        return (max(bad) if bad else t_from) - t_from

    def settle(self, procs: Iterable[NodeProcess] = (), timeout: float = 10.0) -> None:
        """Spin until every recorded stream has caught up with the clock (all stamps within two steps)."""

        def caught_up() -> bool:
            now = self.now_s()
            streams = [self.cmds, self.states, self.odom_in]
            return all(
                x and (x[-1].t if not isinstance(x[-1], OdomIn) else x[-1].record.stamp_ns * 1e-9) >= now - 0.05
                for x in streams
            )

        assert self.spin_until(caught_up, timeout, procs), 'the monitor fell behind the loop'

    def cmds_between(self, t0: float, t1: float = math.inf) -> list[Cmd]:
        return [c for c in self.cmds if t0 <= c.t <= t1]

    def states_between(self, t0: float, t1: float = math.inf) -> list[State]:
        return [s for s in self.states if t0 <= s.t <= t1]

    def first_cmd(self, after: float, pred: Callable[[Cmd], bool]) -> Cmd | None:
        return next((c for c in self.cmds if c.t >= after and pred(c)), None)

    def safety(
        self, t0: float, t1: float = math.inf, estimate_bound: float = 10.0, wall: bool = False
    ) -> dict[str, float]:
        """Assert the invariants of every fault over ``[t0, t1]``; return the figures.

        Every command and wheel speed finite and within its limit; every estimate finite and, outside
        the deliberate wind-ups in :attr:`windup`, within ``estimate_bound`` (the estimates are bounded). ``wall``: the window is in monotonic receipt
        times, for a clock that jumped (stamps no longer order the records).
        """

        def pick(records):
            return [r for r in records if t0 <= (r.wall if wall else r.t) <= t1]

        cmds, wheels, states = pick(self.cmds), pick(self.wheels), pick(self.states)
        assert cmds and wheels and states, f'nothing recorded in [{t0:.2f}, {t1:.2f}] s'
        for c in cmds:
            assert math.isfinite(c.v) and math.isfinite(c.omega), f'non-finite command {c}'
            assert abs(c.v) <= MAX_LINEAR + _EPS and abs(c.omega) <= MAX_ANGULAR + _EPS, f'command over its limits: {c}'
        for w in wheels:
            assert math.isfinite(w.left) and math.isfinite(w.right), f'non-finite wheel speeds {w}'
            assert max(abs(w.left), abs(w.right)) <= MAX_WHEEL + _EPS, f'wheel speed over its limit: {w}'
        v_hat = [s.values['v_hat'] for s in states]
        omega_hat = [s.values['omega_hat'] for s in states]
        winding = [any(a <= s.t <= b for a, b in self.windup) for s in states]
        for name, est in (('v_hat', v_hat), ('omega_hat', omega_hat)):
            assert all(math.isfinite(e) for e in est), f'{name} non-finite: [{min(est)}, {max(est)}]'
            bounded = [e for e, w in zip(est, winding, strict=True) if not w]
            assert all(abs(e) <= estimate_bound for e in bounded), f'{name} unbounded: [{min(bounded)}, {max(bounded)}]'
        return {
            'max_abs_v': max(abs(c.v) for c in cmds),
            'max_abs_omega': max(abs(c.omega) for c in cmds),
            'max_abs_wheel': max(max(abs(w.left), abs(w.right)) for w in wheels),
            'v_hat_range': [min(v_hat), max(v_hat)],
            'omega_hat_range': [min(omega_hat), max(omega_hat)],
        }

    def steps_with_their_command(self) -> float:
        """Share of the controller's steps (controller_state stamps) whose cmd_vel the monitor also got.

        The node publishes both with the same stamp every step: this shows that "every command" means
        every command, not only those a slow monitor happened to receive.
        """
        cmd_stamps = {round(c.t, 6) for c in self.cmds}
        return sum(round(s.t, 6) in cmd_stamps for s in self.states) / max(len(self.states), 1)


def zero(c: Cmd) -> bool:
    return c.v == 0.0 and c.omega == 0.0
