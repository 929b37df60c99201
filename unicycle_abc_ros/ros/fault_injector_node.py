"""The fault injector node: relays odom and reference, and spoils them as :mod:`unicycle_abc_ros.faults` says.

    fault_injector --ros-args -r odom_in:=odom_raw -r reference_in:=reference_raw \\
        -p faults:="[{kind: dropout, duration_s: 1.0}, {kind: nan, field: qw, stream: reference}]"

It subscribes ``odom_in`` and ``reference_in`` and republishes each message on ``odom`` and
``reference`` (remap any of the four), after the stream's
:class:`~unicycle_abc_ros.faults.FaultInjector`: dropped, delayed, reordered, duplicated, or with
fields altered. ``faults`` is a YAML (or JSON) list of :class:`~unicycle_abc_ros.faults.Fault`
fields, each with an optional ``stream: odom | reference`` (default odom). It may be set at run
time: each new list replaces the old, and its ``start_s`` count from the moment it was set, so a
test injects a fault exactly when it wants by setting ``faults``; ``[]`` clears.

Stream time is the message's own **header stamp**, not its arrival, and "the moment it was set" is
the node clock then, or just after the newest stamp already relayed if that is later (a busy relay
may have relayed messages stamped ahead of its clock). A window then covers exactly the messages
stamped in it, none of them relayed yet, and a delayed message is published ``delay_s`` after its
stamp, however late the relay itself got it. So the node clock must read the stamps' clock (one
machine, or ``use_sim_time`` with the publishers). The log line ``faults from <t> s`` gives that
moment to the nanosecond.

A thin shell: the fault models are pure and clock-free; this node only converts messages
(:mod:`.conversions`), reads the node clock, and publishes what is due. Delayed messages wait in a
queue that a timer drains every few milliseconds.
"""

from __future__ import annotations

import heapq
import itertools

from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from unicycle_abc_ros.contract import TOPIC_ODOM, TOPIC_REFERENCE
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.faults import STREAMS, FaultInjector, parse_faults
from unicycle_abc_ros.ros import params, spin_node
from unicycle_abc_ros.ros.conversions import odom_record, odometry_from_record

__all__ = ['FaultInjectorNode', 'fault_injector_specs', 'main']

#: Reliable in, so that the relay itself loses nothing: every loss downstream is an injected one.
RELAY_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
_PUBLISH_DEPTH = 100  # a slow subscriber may lag a second at 100 Hz before the writer drops for it
_RELEASE_PERIOD_S = 0.005  # how often delayed messages are checked for release [s, node clock]
_NEW_TIME_LINE_NS = 1_000_000_000  # a stamp this far behind the newest one starts a new time line
_TOPICS = {'odom': ('odom_in', TOPIC_ODOM), 'reference': ('reference_in', TOPIC_REFERENCE)}


def fault_injector_specs() -> list[params.ParamSpec]:
    return [
        params.ParamSpec(
            'faults',
            '[]',
            'YAML/JSON list of faults, each a mapping of unicycle_abc_ros.faults.Fault fields plus an '
            'optional stream (odom or reference). Setting it replaces the faults in force and restarts '
            'their clock: start_s counts from the change. An invalid list is rejected with the reason '
            'and the previous one stays.',
        ),
        params.ParamSpec(
            'seed',
            0,
            'Seed of the jitter generator, applied at the next change of faults; the same seed and '
            'input give the same delays.',
            (0, 2**31 - 1),
        ),
    ]


class FaultInjectorNode(Node):
    """Relays ``odom_in`` -> ``odom`` and ``reference_in`` -> ``reference`` through the configured faults."""

    def __init__(self, **kwargs) -> None:
        super().__init__('fault_injector', **kwargs)
        self._specs = fault_injector_specs()
        values = params.declare(self, self._specs)
        self._injectors: dict[str, FaultInjector] = {}
        self._t0_ns = 0
        self._latest_stamp_ns = 0  # the newest header stamp relayed, any stream
        self._install(parse_faults(values['faults']), int(values['seed']))
        # Per stream, so that one stream's delayed messages never hold up the other's: (due [ns], order, msg).
        self._pending: dict[str, list[tuple[int, int, Odometry]]] = {stream: [] for stream in STREAMS}
        self._order = itertools.count()
        self._pubs = {}
        for stream, (topic_in, topic_out) in _TOPICS.items():
            self._pubs[stream] = self.create_publisher(Odometry, topic_out, _PUBLISH_DEPTH)
            self.create_subscription(Odometry, topic_in, lambda m, s=stream: self._on_message(s, m), RELAY_QOS)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self._release_timer = self.create_timer(_RELEASE_PERIOD_S, self._release)
        self._release_timer.cancel()  # runs only while messages wait

    @property
    def injectors(self) -> dict[str, FaultInjector]:
        return self._injectors

    def _install(self, faults: dict[str, list], seed: int) -> None:
        self._injectors = {stream: FaultInjector(faults[stream], seed=seed + i) for i, stream in enumerate(STREAMS)}
        self._t0_ns = max(self.get_clock().now().nanoseconds, self._latest_stamp_ns + 1)
        summary = '; '.join(f'{stream}: {", ".join(f.kind for f in fs)}' for stream, fs in faults.items() if fs)
        sec, nsec = divmod(self._t0_ns, 1_000_000_000)
        self.get_logger().info(f'faults from {sec}.{nsec:09d} s: {summary or "none"}')

    def _on_message(self, stream: str, msg: Odometry) -> None:
        now_ns = self.get_clock().now().nanoseconds
        original = odom_record(msg)
        if original.stamp_ns < self._latest_stamp_ns - _NEW_TIME_LINE_NS:  # the stamps' clock restarted
            self._latest_stamp_ns = original.stamp_ns
        self._latest_stamp_ns = max(self._latest_stamp_ns, original.stamp_ns)
        t_s = (original.stamp_ns - self._t0_ns) * 1e-9
        for publish_at_s, record in self._injectors[stream].push(t_s, original):
            out = msg if record == original else odometry_from_record(record, msg)
            due_ns = self._t0_ns + int(round(publish_at_s * 1e9))
            pending = self._pending[stream]
            if due_ns <= now_ns and not pending:  # in order behind any message of the stream still waiting
                self._pubs[stream].publish(out)
            else:
                heapq.heappush(pending, (due_ns, next(self._order), out))
                if self._release_timer.is_canceled():
                    self._release_timer.reset()

    def _release(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        for stream, pending in self._pending.items():
            while pending and pending[0][0] <= now_ns:
                self._pubs[stream].publish(heapq.heappop(pending)[2])
        if not any(self._pending.values()):
            self._release_timer.cancel()

    def _validate_parameters(self, changed: list[Parameter]) -> SetParametersResult:
        for p in changed:
            if p.name == 'faults':
                try:
                    parse_faults(p.value)
                except ConfigError as err:
                    return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, changed: list[Parameter]) -> None:
        values = params.values_of(self, self._specs)
        self._install(parse_faults(values['faults']), int(values['seed']))


def main(args: list[str] | None = None) -> int:
    return spin_node(FaultInjectorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
