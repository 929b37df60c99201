"""The helper processes of benchmark 3 (:mod:`.loop`), each run in its own interpreter, which imports rclpy there.

``python -m unicycle_abc_ros.bench.loop_roles {probe,pinger,echo,controller} ...``:

* **controller**: the ControllerNode class spun by ``--executor`` (``single`` or ``events``), its
  parameters after ``--ros-args``; ``--profile FILE`` cProfiles the spin loop.
* **pinger**: the baseline timer, a ``std_msgs/Header`` stamped with the node clock at ``--rate``.
* **echo**: the baseline hop, every raw ``ping`` republished on ``pong`` at once.
* **probe**: subscribes raw (``--mode loop``: ``cmd_vel`` and ``controller_state``; ``--mode
  base``: ``ping`` and ``pong``), keeps the middleware's receive timestamp and the bytes of each
  message, prints ``READY`` once traffic flows, and on SIGINT decodes and saves them to ``--out``.

Each one records SIGINT and SIGTERM itself and stops spinning on them.
"""

from __future__ import annotations

import argparse
import signal
import sys

import numpy as np

__all__ = ['helper_main']


def _init_rclpy(args: list[str] | None = None) -> list[int]:
    """``rclpy.init`` with our own SIGINT/SIGTERM handlers, which only record the signal."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    stopped: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: stopped.append(signum))
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    return stopped


def _spin(node, executor_kind: str, stopped: list[int]) -> None:
    """Spin ``node`` with one executor until a signal lands in ``stopped``."""
    from rclpy.executors import ExternalShutdownException

    from unicycle_abc_ros.ros import make_executor, spin_until

    executor = make_executor(executor_kind)
    executor.add_node(node)
    try:
        spin_until(executor, lambda: bool(stopped), timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()


def _run_controller(args: argparse.Namespace, ros_args: list[str]) -> int:
    """The controller node class, spun by the chosen executor (``trigger`` etc. come in ``ros_args``)."""
    import rclpy

    from unicycle_abc_ros.ros.controller_node import ControllerNode

    stopped = _init_rclpy(['controller', *ros_args])
    node = None
    profile = None
    try:
        node = ControllerNode()
        if args.profile:
            import cProfile

            profile = cProfile.Profile()
            profile.enable()
        _spin(node, args.executor, stopped)
    finally:
        if profile is not None:
            profile.disable()
            profile.dump_stats(args.profile)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _run_pinger(args: argparse.Namespace) -> int:
    """The baseline timer: publishes a std_msgs/Header stamped with the node clock at ``--rate``."""
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Header

    stopped = _init_rclpy()
    node = Node('bench_pinger')
    pub = node.create_publisher(Header, 'ping', 10)
    clock = node.get_clock()

    def tick() -> None:
        msg = Header()
        msg.stamp = clock.now().to_msg()
        pub.publish(msg)

    node.create_timer(1.0 / args.rate, tick)
    try:
        _spin(node, args.executor, stopped)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _run_echo(args: argparse.Namespace) -> int:
    """The baseline hop: republishes every raw ``ping`` on ``pong`` at once, byte for byte."""
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Header

    stopped = _init_rclpy()
    node = Node('bench_echo')
    pub = node.create_publisher(Header, 'pong', 10)
    # Best effort as the controller's inputs are, so that the hop is the same kind.
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    node.create_subscription(Header, 'ping', pub.publish, best_effort, raw=True)
    try:
        _spin(node, args.executor, stopped)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


_PROBE_TOPICS = {
    # topic: (message type, what it is for)
    # Not odom: every subscription costs the probe CPU that the loop under test then lacks.
    'loop': {'cmd_vel': 'geometry_msgs/msg/TwistStamped', 'controller_state': 'sensor_msgs/msg/JointState'},
    'base': {'ping': 'std_msgs/msg/Header', 'pong': 'std_msgs/msg/Header'},
}


def _run_probe(args: argparse.Namespace) -> int:
    """Subscribe raw, keep (receive timestamp, bytes) per message; on SIGINT decode and save to --out."""
    import importlib

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message

    stopped = _init_rclpy()
    node = rclpy.create_node('bench_probe')
    topics = _PROBE_TOPICS[args.mode]
    classes = {}
    got: dict[str, list[tuple[int, bytes]]] = {t: [] for t in topics}
    # Deep best-effort queues: the probe may lag behind (its receive stamps come from the
    # middleware, so lagging does not change them), but it must not drop.
    qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.BEST_EFFORT)
    for topic, msgtype in topics.items():
        pkg, _, name = msgtype.split('/')
        classes[topic] = getattr(importlib.import_module(f'{pkg}.msg'), name)
        store = got[topic].append

        def on_msg(data: bytes, info: dict, store=store) -> None:
            store((info['received_timestamp'], data))

        node.create_subscription(classes[topic], topic, on_msg, qos, raw=True)

    def tracking() -> bool:
        """Whether the newest controller_state says the inputs were fresh (the controller tracks)."""
        if 'controller_state' not in got:
            return True
        msg = deserialize_message(got['controller_state'][-1][1], classes['controller_state'])
        return dict(zip(msg.name, msg.position, strict=False)).get('inputs_fresh', 0.0) >= 1.0

    def ready_check() -> None:
        # Traffic on every topic, and (loop) the controller past its start-up braking: on a loaded
        # machine it can brake for a while before odom and reference are both fresh.
        if all(len(v) >= 20 for v in got.values()) and tracking():
            print('READY', flush=True)
            ready_timer.cancel()

    ready_timer = node.create_timer(0.05, ready_check)
    _spin(node, 'single', stopped)  # the EventsExecutor cannot take raw messages with their info
    out: dict[str, np.ndarray] = {}
    for topic, rows in got.items():
        recv = np.array([r for r, _ in rows], dtype=np.int64)
        stamps = np.empty(len(rows), dtype=np.int64)
        extra = np.full((len(rows), 2), np.nan)
        for i, (_, data) in enumerate(rows):
            msg = deserialize_message(data, classes[topic])
            header = msg if topic in ('ping', 'pong') else msg.header
            stamps[i] = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
            if topic == 'controller_state':
                values = dict(zip(msg.name, msg.position, strict=False))
                extra[i] = values.get('odom_stamp', np.nan), values.get('inputs_fresh', np.nan)
        out[f'{topic}_recv'] = recv
        out[f'{topic}_stamp'] = stamps
        if topic == 'controller_state':
            out['controller_state_odom'] = extra[:, 0]
            out['controller_state_fresh'] = extra[:, 1]
    np.savez(args.out, **out)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def helper_main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ros_args: list[str] = []
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        argv, ros_args = argv[:i], argv[i:]
    p = argparse.ArgumentParser(prog='python -m unicycle_abc_ros.bench.loop_roles')
    sub = p.add_subparsers(dest='role', required=True)
    c = sub.add_parser('controller', help='ControllerNode spun by --executor (then --ros-args ...)')
    c.add_argument('--executor', choices=('single', 'events'), default='single')
    c.add_argument('--profile', metavar='FILE', help='cProfile the spin loop into FILE (for notes.md)')
    for role in ('pinger', 'echo'):
        s = sub.add_parser(role)
        s.add_argument('--executor', choices=('single', 'events'), default='single')
        s.add_argument('--rate', type=float, default=100.0)
    pr = sub.add_parser('probe')
    pr.add_argument('--mode', choices=tuple(_PROBE_TOPICS), required=True)
    pr.add_argument('--out', required=True)
    args = p.parse_args(argv)
    if args.role == 'controller':
        return _run_controller(args, ros_args)
    return {'pinger': _run_pinger, 'echo': _run_echo, 'probe': _run_probe}[args.role](args)


if __name__ == '__main__':
    sys.exit(helper_main())
