"""Benchmark 3: the live control loop over DDS (rate, jitter, CPU, odom-to-command latency).

For each loop rate it starts the real ``plant``, ``reference`` and ``controller`` processes, plus a
*probe* process that subscribes ``cmd_vel`` (TwistStamped), ``controller_state`` and ``odom`` raw
and keeps, per message, the middleware's receive timestamp and the header stamp. The plant runs
on wall time (no ``/clock``), so the odom header stamp, the controller's stamps and the receive
timestamps all read one clock (CLOCK_REALTIME).

* **Rate and jitter**: ``cmd_vel`` receive timestamps in the window; jitter is ``|period - 1/R|``.
* **CPU**: ``utime + stime`` of each process from ``/proc/<pid>/stat`` over the window, in % of one core.
* **Latency**: ``cmd_vel`` receive time minus the header stamp of the odom message that command
  was computed from (the controller publishes it as ``controller_state.odom_stamp``, matched to
  the command by their common header stamp).

Baselines, same run, same rates: a bare rclpy timer node publishing a ``std_msgs/Header`` (what
rclpy itself holds), and a raw echo (pinger -> echo node -> probe), which is the same two DDS
hops through a Python process that odom -> controller -> probe takes, with no waiting and no law.

The controller runs once as the installed executable (``rclpy.spin``: SingleThreadedExecutor) and
once in this module's launcher with ``rclpy.experimental.events_executor.EventsExecutor``; at one
rate also odom-triggered (the step runs on odom arrival instead of on the timer), to show what the
timer-driven design costs in latency.

This module doubles as the launcher of those helper processes:
``python -m unicycle_abc_ros.bench.loop {probe,pinger,echo,controller} ...``.
"""

from __future__ import annotations

import argparse
import itertools
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from unicycle_abc_ros.bench.stats import Figure, Sample
from unicycle_abc_ros.paths import config_file

__all__ = ['NodeProc', 'bench_loop', 'cpu_seconds', 'next_domain_id', 'ros_env']

# --- processes ---------------------------------------------------------------------------------

BIN = Path(sys.executable).parent
# Domain ids 1..101 (the ports of higher ids fall into the ephemeral range), offset from the test
# harness's sequence (which starts at (pid % 50) * 2) so that a bench inside pytest meets no test.
_domain_ids = itertools.count((os.getpid() % 50) * 2 + 51)
_STOP_TIMEOUT_S = 5.0


def next_domain_id() -> int:
    return 1 + next(_domain_ids) % 101


def ros_env(domain_id: int) -> dict[str, str]:
    """Environment of every process the benchmarks start: own domain, DDS on loopback/SHM only."""
    profile = str(config_file('fastdds_localhost.xml'))
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        FASTDDS_DEFAULT_PROFILES_FILE=profile,
        FASTRTPS_DEFAULT_PROFILES_FILE=profile,  # the only name Jazzy's Fast DDS 2.14 reads
        RMW_IMPLEMENTATION='rmw_fastrtps_cpp',
        PYTHONUNBUFFERED='1',
    )
    return env


class NodeProc:
    """A process started by a benchmark, ended by its PID: SIGINT, then SIGKILL after a bound."""

    def __init__(self, name: str, argv: Sequence[str], env: dict[str, str], log_dir: Path, pipe: bool = False) -> None:
        self.name = name
        self.log_path = log_dir / f'{name}.log'
        self._log = self.log_path.open('wb')
        self.proc = subprocess.Popen(
            list(argv),
            env=env,
            stdout=subprocess.PIPE if pipe else self._log,
            stderr=self._log,
            start_new_session=True,
        )
        self._buf = b''

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_line(self, text: str, timeout_s: float) -> bool:
        """Wait (bounded) until the process prints a line containing ``text`` on its piped stdout."""
        deadline = time.monotonic() + timeout_s
        fd = self.proc.stdout.fileno()
        while time.monotonic() < deadline:
            if text.encode() in self._buf:
                return True
            ready, _, _ = select.select([fd], [], [], max(0.0, min(0.2, deadline - time.monotonic())))
            if ready:
                chunk = os.read(fd, 65536)
                if not chunk:
                    return False  # exited
                self._buf += chunk
        return text.encode() in self._buf

    def stop(self, timeout_s: float = _STOP_TIMEOUT_S) -> int | None:
        if self.alive():
            os.kill(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=timeout_s)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self._log.close()
        return self.proc.returncode

    def log_tail(self, n: int = 1500) -> str:
        try:
            return self.log_path.read_text(errors='replace')[-n:]
        except OSError:
            return ''


def cpu_seconds(pid: int) -> float:
    """utime + stime of ``pid`` (all its threads) [s], from /proc/<pid>/stat."""
    text = Path(f'/proc/{pid}/stat').read_text()
    fields = text.rsplit(')', 1)[1].split()
    # After the ')' of comm: state is field 3, so utime (14) and stime (15) are at 11 and 12.
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def executable(name: str) -> str:
    path = BIN / name
    if not path.exists():
        msg = f'{path} is not installed; `make venv` installs the package into .venv'
        raise FileNotFoundError(msg)
    return str(path)


def _helper(role: str, *args: str) -> list[str]:
    return [sys.executable, '-m', 'unicycle_abc_ros.bench.loop', role, *args]


# --- helper processes (run in their own interpreter, import rclpy there) -------------------------


def _make_executor(kind: str):
    if kind == 'events':
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


def _spin(node, executor_kind: str, stopped: list[int] | None = None) -> None:
    """Spin ``node``; with ``stopped``, until a signal lands in it (our handler), else until SIGINT."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    executor = _make_executor(executor_kind)
    executor.add_node(node)
    try:
        if stopped is None:
            executor.spin()
        else:
            while not stopped and rclpy.ok():
                executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()


def _run_controller(args: argparse.Namespace, ros_args: list[str]) -> int:
    """The controller node class, spun by the chosen executor (what an ``executor`` parameter would do)."""
    import rclpy

    from unicycle_abc_ros.ros.controller_node import ControllerNode

    rclpy.init(args=['controller', *ros_args])
    node = None
    try:
        node = _odom_triggered(ControllerNode)() if args.trigger == 'odom' else ControllerNode()
        _spin(node, args.executor)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _odom_triggered(base: type) -> type:
    """Prototype of an odom-triggered step: no rate timer, the step runs in the odom callback.

    Only for measuring what the timer costs in latency; the law still integrates dt = 1/rate_hz,
    which equals the plant's period here.
    """

    class OdomTriggered(base):
        def __init__(self) -> None:
            super().__init__()
            period_ns = round(1e9 / self.get_parameter('rate_hz').value)
            for timer in list(self.timers):
                if abs(timer.timer_period_ns - period_ns) <= 1:
                    timer.cancel()

        def _on_odom(self, msg) -> None:
            super()._on_odom(msg)
            self._on_timer()

    return OdomTriggered


def _run_pinger(args: argparse.Namespace) -> int:
    """The baseline timer: publishes a std_msgs/Header stamped with the node clock at ``--rate``."""
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import Header

    rclpy.init()
    node = Node('bench_pinger')
    pub = node.create_publisher(Header, 'ping', 10)
    clock = node.get_clock()

    def tick() -> None:
        msg = Header()
        msg.stamp = clock.now().to_msg()
        pub.publish(msg)

    node.create_timer(1.0 / args.rate, tick)
    try:
        _spin(node, args.executor)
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

    rclpy.init()
    node = Node('bench_echo')
    pub = node.create_publisher(Header, 'pong', 10)
    # Best effort as the controller's inputs are, so that the hop is the same kind.
    node.create_subscription(Header, 'ping', pub.publish, QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)
    try:
        _spin(node, args.executor)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


_PROBE_TOPICS = {
    # topic: (message type, what it is for)
    'loop': {'cmd_vel': 'geometry_msgs/msg/TwistStamped', 'controller_state': 'sensor_msgs/msg/JointState',
             'odom': 'nav_msgs/msg/Odometry'},
    'base': {'ping': 'std_msgs/msg/Header', 'pong': 'std_msgs/msg/Header'},
}  # fmt: skip


def _run_probe(args: argparse.Namespace) -> int:
    """Subscribe raw, keep (receive timestamp, bytes) per message; on SIGINT decode and save to --out."""
    import importlib

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rclpy.signals import SignalHandlerOptions

    stopped: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: stopped.append(signum))
    signal.signal(signal.SIGTERM, lambda signum, frame: stopped.append(signum))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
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

    def ready_check() -> None:
        if all(len(v) >= 20 for v in got.values()):
            print('READY', flush=True)
            ready_timer.cancel()

    ready_timer = node.create_timer(0.05, ready_check)
    _spin(node, 'single', stopped)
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
    p = argparse.ArgumentParser(prog='python -m unicycle_abc_ros.bench.loop')
    sub = p.add_subparsers(dest='role', required=True)
    c = sub.add_parser('controller', help='ControllerNode spun by --executor (then --ros-args ...)')
    c.add_argument('--executor', choices=('single', 'events'), default='single')
    c.add_argument('--trigger', choices=('timer', 'odom'), default='timer')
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


# --- one measured configuration ------------------------------------------------------------------


class Window:
    """What one configuration measured: per-chunk statistics and CPU per process."""

    def __init__(self, chunks: dict[str, list[float]], cpu: dict[str, float], info: dict[str, float]) -> None:
        self.chunks = chunks  # figure key -> one value per chunk of the window
        self.cpu = cpu  # process name -> % of one core over the window
        self.info = info  # whole-window extras (counts, decomposition)


def _chunk_stats(recv: np.ndarray, t0: int, t1: int, n_chunks: int, rate: float) -> dict[str, list[float]]:
    period_ns = 1e9 / rate
    edges = np.linspace(t0, t1, n_chunks + 1)
    out: dict[str, list[float]] = {'rate': [], 'jit50': [], 'jit99': [], 'jitmax': []}
    for a, b in itertools.pairwise(edges):
        r = recv[(recv >= a) & (recv < b)]
        out['rate'].append(len(r) / ((b - a) * 1e-9))
        if len(r) < 3:
            continue
        jit = np.abs(np.diff(r) - period_ns) * 1e-6  # [ms]
        out['jit50'].append(float(np.percentile(jit, 50)))
        out['jit99'].append(float(np.percentile(jit, 99)))
        out['jitmax'].append(float(jit.max()))
    return out


def _latency_chunks(recv: np.ndarray, lat_ms: np.ndarray, t0: int, t1: int, n_chunks: int) -> dict[str, list[float]]:
    edges = np.linspace(t0, t1, n_chunks + 1)
    out: dict[str, list[float]] = {'lat50': [], 'lat99': []}
    for a, b in itertools.pairwise(edges):
        v = lat_ms[(recv >= a) & (recv < b)]
        if len(v):
            out['lat50'].append(float(np.percentile(v, 50)))
            out['lat99'].append(float(np.percentile(v, 99)))
    return out


def _loop_latency(d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cmd receive time, odom stamp -> cmd receipt [ms], odom stamp -> cmd stamp [ms]) per fresh command."""
    state = dict(zip(d['controller_state_stamp'].tolist(), zip(d['controller_state_odom'], d['controller_state_fresh'])))
    recv, lat, wait = [], [], []
    for r, s in zip(d['cmd_vel_recv'].tolist(), d['cmd_vel_stamp'].tolist()):
        hit = state.get(s)
        if hit is None or not hit[1] >= 1.0 or not hit[0] > 0:
            continue
        odom_ns = round(float(hit[0]) * 1e9)  # a float of seconds: ~0.2 µs resolution today
        recv.append(r)
        lat.append((r - odom_ns) * 1e-6)
        wait.append((s - odom_ns) * 1e-6)
    return np.array(recv, dtype=np.int64), np.array(lat), np.array(wait)


def run_config(variant: str, rate: float, window_s: float, n_chunks: int, log_root: Path) -> Window:
    """Start one configuration, measure ``window_s`` seconds, end every process; see the module docstring.

    ``variant``: ``base`` (pinger + echo), ``single`` (controller executable), ``events`` (launcher,
    EventsExecutor), ``events_odom`` (launcher, EventsExecutor, odom-triggered step).
    """
    log_dir = Path(tempfile.mkdtemp(prefix=f'{variant}_{rate:g}_', dir=log_root))
    env = ros_env(next_domain_id())
    out = log_dir / 'probe.npz'
    procs: dict[str, NodeProc] = {}
    rate_arg = f'rate_hz:={float(rate)!r}'
    try:
        if variant == 'base':
            procs['echo'] = NodeProc('echo', _helper('echo'), env, log_dir)
            procs['pinger'] = NodeProc('pinger', _helper('pinger', '--rate', str(rate)), env, log_dir)
        else:
            procs['plant'] = NodeProc(
                'plant', [executable('plant'), '--ros-args', '-p', rate_arg, '-p', 'stamped_cmd_vel:=true'], env, log_dir
            )
            procs['reference'] = NodeProc('reference', [executable('reference')], env, log_dir)
            ros = ['--ros-args', '--params-file', str(config_file('controller.yaml')), '-p', rate_arg,
                   '-p', 'stamped_cmd_vel:=true']  # fmt: skip
            if variant == 'single':
                argv = [executable('controller'), *ros]
            else:
                trigger = 'odom' if variant == 'events_odom' else 'timer'
                argv = _helper('controller', '--executor', 'events', '--trigger', trigger, *ros)
            procs['controller'] = NodeProc('controller', argv, env, log_dir)
        probe = NodeProc('probe', _helper('probe', '--mode', 'base' if variant == 'base' else 'loop', '--out', str(out)),
                         env, log_dir, pipe=True)  # fmt: skip
        procs['probe'] = probe
        if not probe.wait_line('READY', 30.0):
            dead = {n: p.log_tail() for n, p in procs.items() if not p.alive()}
            msg = f'loop bench {variant} at {rate:g} Hz: no traffic within 30 s; exited: {dead or "none"}'
            raise RuntimeError(msg)
        time.sleep(min(1.0, window_s / 3))  # settle: inputs fresh, caches warm
        cpu0 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        t0 = time.time_ns()
        w0 = time.monotonic()
        time.sleep(window_s)
        t1 = time.time_ns()
        wall = time.monotonic() - w0
        cpu1 = {n: cpu_seconds(p.pid) for n, p in procs.items()}
        cpu = {n: 100.0 * (cpu1[n] - cpu0[n]) / wall for n in procs}
        probe.stop(timeout_s=30.0)  # it decodes and saves on SIGINT
    finally:
        for p in procs.values():
            p.stop()
    d = np.load(out)
    info: dict[str, float] = {}
    if variant == 'base':
        chunks = _chunk_stats(d['ping_recv'], t0, t1, n_chunks, rate)
        recv, stamp = d['pong_recv'], d['pong_stamp']
        sel = (recv >= t0) & (recv < t1)
        chunks |= _latency_chunks(recv[sel], (recv[sel] - stamp[sel]) * 1e-6, t0, t1, n_chunks)
    else:
        chunks = _chunk_stats(d['cmd_vel_recv'], t0, t1, n_chunks, rate)
        odom = _chunk_stats(d['odom_recv'], t0, t1, n_chunks, rate)
        chunks['odom_rate'] = odom['rate']
        recv, lat, wait = _loop_latency(d)
        sel = (recv >= t0) & (recv < t1)
        chunks |= _latency_chunks(recv[sel], lat[sel], t0, t1, n_chunks)
        if sel.any():
            info['wait_p50_ms'] = float(np.median(wait[sel]))
            info['out_p50_ms'] = float(np.median(lat[sel] - wait[sel]))
            info['fresh_fraction'] = float(sel.sum() / max(1, ((d['cmd_vel_recv'] >= t0) & (d['cmd_vel_recv'] < t1)).sum()))
        seq_ok = np.diff(np.sort(d['cmd_vel_stamp'])) > 0
        info['duplicate_stamps'] = float((~seq_ok).sum())
    return Window(chunks, cpu, info)


# --- the section -----------------------------------------------------------------------------------


def _sample(values: list[float], unit: str) -> Sample:
    return Sample(tuple(values) if values else (float('nan'),), unit)


def bench_loop(smoke: bool = False) -> list[Figure]:
    rates = (100.0,) if smoke else (100.0, 500.0, 1000.0)
    window_s, n_chunks = (1.5, 3) if smoke else (6.0, 6)
    figs: list[Figure] = []
    with tempfile.TemporaryDirectory(prefix='bench_loop_') as tmp:
        root = Path(tmp)
        for rate in rates:
            variants = ['base', 'single', 'events']
            if rate == 500.0 or smoke:
                variants.append('events_odom')
            res = {v: run_config(v, rate, window_s, n_chunks, root) for v in variants}
            figs += _figures(rate, res)
    return figs


_EXEC_NAME = {
    'single': 'SingleThreadedExecutor',
    'events': 'EventsExecutor',
    'events_odom': 'EventsExecutor, odom-triggered step (prototype)',
}


def _figures(rate: float, res: dict[str, Window]) -> list[Figure]:
    base = res['base']
    b = {k: _sample(v, 'Hz' if k == 'rate' else 'ms') for k, v in base.chunks.items()}
    b_cpu = Sample((base.cpu['pinger'],), '% core')
    at500 = rate == 500.0
    figs = []
    for variant, w in res.items():
        if variant == 'base':
            continue
        s = {k: _sample(v, 'Hz' if 'rate' in k else 'ms') for k, v in w.chunks.items()}
        name = f'{rate:g} Hz, {_EXEC_NAME[variant]}'
        timer = variant != 'events_odom'
        held = s['rate'].median >= 0.99 * rate
        if timer:
            figs += [
                Figure(f'{name}: cmd_vel rate', s['rate'], 'bare rclpy timer node', b['rate'],
                       'held (≥ 99 %)' if at500 else '', held if at500 else None),
                Figure(f'{name}: period jitter p50', s['jit50'], 'bare rclpy timer node', b['jit50']),
                Figure(f'{name}: period jitter p99', s['jit99'], 'bare rclpy timer node', b['jit99'],
                       '< 1 ms' if at500 else '', s['jit99'].median < 1.0 if at500 else None),
                Figure(f'{name}: period jitter max', s['jitmax'], 'bare rclpy timer node', b['jitmax']),
            ]  # fmt: skip
        else:
            figs.append(Figure(f'{name}: cmd_vel rate (= odom rate)', s['rate'], 'bare rclpy timer node', b['rate']))
        figs += [
            Figure(f'{name}: latency odom stamp → cmd_vel receipt, p50', s['lat50'], 'raw echo round trip (2 hops)',
                   b['lat50'], '< 1 ms' if at500 and timer else '', s['lat50'].median < 1.0 if at500 and timer else None),
            Figure(f'{name}: latency odom stamp → cmd_vel receipt, p99', s['lat99'], 'raw echo round trip (2 hops)',
                   b['lat99']),
            Figure(f'{name}: CPU, controller process', Sample((w.cpu['controller'],), '% core'),
                   'bare rclpy timer node', b_cpu),
        ]  # fmt: skip
        if variant == 'single':
            figs.append(Figure(f'{rate:g} Hz: CPU, plant process', Sample((w.cpu['plant'],), '% core'),
                               'bare rclpy timer node', b_cpu,
                               note=_window_note(rate, res)))  # fmt: skip
    return figs


def _window_note(rate: float, res: dict[str, Window]) -> str:
    parts = []
    for variant, w in res.items():
        if variant == 'base':
            cpu = ', '.join(f'{n} {c:.0f} %' for n, c in w.cpu.items())
            parts.append(f'baseline CPU: {cpu}')
            continue
        cpu = ', '.join(f'{n} {c:.0f} %' for n, c in w.cpu.items())
        odom = np.median(w.chunks['odom_rate']) if w.chunks.get('odom_rate') else float('nan')
        split = ''
        if 'wait_p50_ms' in w.info:
            split = (f'; latency split (p50): odom stamp → controller stamp {w.info["wait_p50_ms"]:.3f} ms, '
                     f'then → receipt {w.info["out_p50_ms"]:.3f} ms')  # fmt: skip
        parts.append(f'{variant}: odom {odom:.0f} Hz, CPU {cpu}{split}')
    return f'{rate:g} Hz windows — ' + ' | '.join(parts)


if __name__ == '__main__':
    sys.exit(helper_main())
