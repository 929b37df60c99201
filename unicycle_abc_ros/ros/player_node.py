"""``player``: publish a bag's topics back onto ROS with ``/clock``, like ``ros2 bag play --clock``.

    ros2 run unicycle_abc_ros player bags/reference_live --topics odom reference --rate 2
    ros2 run unicycle_abc_ros controller --ros-args -p use_sim_time:=true   # runs on the recording

Each recorded message is re-published byte for byte (raw), at its recorded log time scaled by
``rate``, with the QoS its publishers offered (so a latched ``controller_config`` stays latched).
With ``clock`` on, ``/clock`` carries the bag's time at ``clock_hz``, published before the
messages of each tick, so nodes with ``use_sim_time`` run on the recorded timeline.

Names: a bag topic ``/odom`` is published as the relative name ``odom``, so a namespace
(``--ros-args -r __ns:=/robot1``) or a remap (``--ros-args -r odom:=odom_recorded``) moves it.
``topics`` selects what to play (all topics if not given); ``playback_duration_s`` (``--playback-duration``)
only the first seconds of it. The node ends when that has been played.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg

from unicycle_abc_ros.bags import iter_raw_messages
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.ros import params, spin_node
from unicycle_abc_ros.ros.recorder_node import message_class, qos_to_rclpy

__all__ = ['PlayerNode', 'main', 'player_specs']

_CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)  # reaches best-effort readers too
_ACK_TIMEOUT_S = 2.0  # at the end, how long to wait for reliable subscribers to acknowledge [s]


def player_specs() -> list[params.ParamSpec]:
    return [
        params.ParamSpec(
            'bag', '',
            'rosbag2 directory to play. Empty or missing: the node refuses to start.',
            read_only=True,
        ),
        params.ParamSpec(
            'rate', 1.0,
            'Speed factor: 2 plays twice as fast as recorded. Too fast for the consumers and their '
            'queues overflow; the bag time on /clock advances by the same factor.',
            (0.01, 1000.0), read_only=True,
        ),
        params.ParamSpec(
            'clock', True,
            'Publish /clock with the bag time, for nodes that run with use_sim_time. Off: those nodes '
            'wait forever for time to start.',
            read_only=True,
        ),
        params.ParamSpec(
            'clock_hz', 100.0,
            'How often /clock is published and messages are released [Hz, wall time]. Lower values '
            'release messages in coarser bursts.',
            (1.0, 1000.0), read_only=True,
        ),
        params.ParamSpec(
            'wait_for_subscribers', 0,
            'Hold playback (and /clock) until every played topic has at least this many subscribers, '
            'for at most 30 s; then start_delay_s runs. 0: do not wait. With too few, a consumer that '
            'is discovered late misses the start of the bag.',
            (0, 100), read_only=True,
        ),
        params.ParamSpec(
            'playback_duration_s', 0.0,
            'Play only this much of the bag from its start [s, bag time], as ros2 bag play '
            '--playback-duration. 0: the whole bag.',
            (0.0, 1e9), read_only=True,
        ),
        params.ParamSpec(
            'start_delay_s', 1.0,
            'Wall time to wait before the first message, so that subscribers can be discovered; with '
            'too little, the first messages reach no one.',
            (0.0, 60.0), read_only=True,
        ),
    ]  # fmt: skip


_SUBSCRIBER_WAIT_S = 30.0  # [s, wall], cap on wait_for_subscribers


class PlayerNode(Node):
    """Plays a bag onto ROS; ``finished`` completes when every selected message has been published."""

    def __init__(self, **kwargs) -> None:
        super().__init__('player', **kwargs)
        values = params.declare(self, player_specs())
        self.declare_parameter(
            'topics',
            Parameter.Type.STRING_ARRAY,
            ParameterDescriptor(
                name='topics',
                type=ParameterType.PARAMETER_STRING_ARRAY,
                description='Bag topics to play (relative names match /name). Not set: every topic.',
                read_only=True,
            ),
        )
        try:
            topics = list(self.get_parameter('topics').value)
        except ParameterUninitializedException:
            topics = None
        if not values['bag']:
            msg = 'parameter bag is empty: give the bag to play (player BAG, or -p bag:=DIR)'
            raise ConfigError(msg)
        self._rate = float(values['rate'])
        summary, self._messages = iter_raw_messages(values['bag'], topics)
        self.summary = summary
        self._pubs = {}
        for name, info in summary.topics.items():  # only the selected topics
            qos = qos_to_rclpy(list(info.qos), depth=max(10, max((q.depth for q in info.qos), default=0)))
            self._pubs[name] = self.create_publisher(message_class(info.msgtype), name.lstrip('/'), qos)
        self._clock_pub = self.create_publisher(ClockMsg, '/clock', _CLOCK_QOS) if values['clock'] else None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._start_delay_ns = round(values['start_delay_s'] * 1e9)
        self._wait_for = int(values['wait_for_subscribers'])
        self._wait_deadline = self._steady.now().nanoseconds + round(_SUBSCRIBER_WAIT_S * 1e9)
        self._wall_start = None if self._wait_for else self._steady.now().nanoseconds + self._start_delay_ns
        self._bag_start = summary.start_ns
        # The last bag instant to play: the end of the bag, or of the playback duration.
        limit = values['playback_duration_s']
        self._end_ns = min(summary.end_ns, summary.start_ns + round(limit * 1e9)) if limit > 0.0 else summary.end_ns
        self._next = next(self._messages, None)
        self.published = 0
        self.finished = Future()
        self.create_timer(1.0 / values['clock_hz'], self._tick, clock=self._steady)
        self.get_logger().info(
            f'playing {", ".join(self._pubs)} from {summary.path} ({summary.duration_s:.2f} s) at rate {self._rate:g}'
        )

    def _tick(self) -> None:
        if self.finished.done():
            return
        wall = self._steady.now().nanoseconds
        if self._wall_start is None:
            ready = all(pub.get_subscription_count() >= self._wait_for for pub in self._pubs.values())
            if not ready and wall < self._wait_deadline:
                return
            if not ready:
                self.get_logger().warning(
                    f'fewer than {self._wait_for} subscribers after {_SUBSCRIBER_WAIT_S:g} s: playing anyway'
                )
            self._wall_start = wall + self._start_delay_ns
        if wall < self._wall_start:
            return
        # Bag time now; it stops at the last message, so /clock never runs past the recording.
        bag_now = min(self._bag_start + round((wall - self._wall_start) * self._rate), self._end_ns)
        if self._clock_pub is not None:
            sec, nsec = divmod(bag_now, 1_000_000_000)
            msg = ClockMsg()
            msg.clock.sec, msg.clock.nanosec = sec, nsec
            self._clock_pub.publish(msg)
        while self._next is not None and self._next.log_ns <= bag_now:
            pub = self._pubs.get(self._next.topic)
            if pub is not None:
                pub.publish(self._next.data)
                self.published += 1
            self._next = next(self._messages, None)
        if self._next is not None and self._next.log_ns > self._end_ns:
            self._next = None  # past the playback duration
        if self._next is None:
            # Reliable subscribers may still be receiving the last burst; do not leave before they have it.
            for pub in self._pubs.values():
                if not pub.wait_for_all_acked(Duration(seconds=_ACK_TIMEOUT_S)):
                    self.get_logger().warning(f'{pub.topic_name}: not every subscriber acknowledged the last messages')
            self.get_logger().info(f'played {self.published} messages')
            self.finished.set_result(True)

    def destroy_node(self) -> None:
        self._messages.close()
        super().destroy_node()


def _cli_overrides(argv: list[str]) -> list[Parameter]:
    p = argparse.ArgumentParser(prog='player', description='Play a bag onto ROS with /clock.')
    p.add_argument('bag', nargs='?', type=Path, help='rosbag2 directory')
    p.add_argument('--rate', type=float, help='speed factor (default 1)')
    p.add_argument('--topics', nargs='+', help='topics to play (default: all)')
    p.add_argument('--no-clock', action='store_true', help='do not publish /clock')
    p.add_argument('--clock-hz', type=float, help='/clock rate [Hz] (default 100)')
    p.add_argument('--delay', type=float, help='wall seconds to wait before playing (default 1)')
    p.add_argument(
        '--playback-duration', type=float, metavar='S', help='play only the first S seconds of bag time (default: all)'
    )
    args = p.parse_args(argv)
    out = []
    if args.bag is not None:
        out.append(Parameter('bag', Parameter.Type.STRING, str(args.bag)))
    if args.rate is not None:
        out.append(Parameter('rate', Parameter.Type.DOUBLE, args.rate))
    if args.topics:
        out.append(Parameter('topics', Parameter.Type.STRING_ARRAY, args.topics))
    if args.no_clock:
        out.append(Parameter('clock', Parameter.Type.BOOL, False))
    if args.clock_hz is not None:
        out.append(Parameter('clock_hz', Parameter.Type.DOUBLE, args.clock_hz))
    if args.delay is not None:
        out.append(Parameter('start_delay_s', Parameter.Type.DOUBLE, args.delay))
    if args.playback_duration is not None:
        out.append(Parameter('playback_duration_s', Parameter.Type.DOUBLE, args.playback_duration))
    return out


def main(args: list[str] | None = None) -> int:
    from rclpy.utilities import remove_ros_args

    argv = sys.argv if args is None else ['player', *args]
    try:
        overrides = _cli_overrides(remove_ros_args(argv)[1:])
    except SystemExit as exc:
        return int(exc.code or 0)
    return spin_node(
        lambda: PlayerNode(parameter_overrides=overrides),
        argv,
        finished=lambda node: node.finished.done(),
        on_stop='closing the bag',
    )


if __name__ == '__main__':
    raise SystemExit(main())
