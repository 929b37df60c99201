"""The ``fleet`` benchmark: how many 100 Hz controllers one machine holds, and at what jitter and CPU.

For N = 1, 2, 4, 8, 12, 16 robots, each in its own namespace (``/robot1`` ... ``/robotN``), it
starts N real ``controller`` processes (the installed executable: ``-r __ns:=/robotK``,
``-p executor:=single_threaded|events``, ``-p stamped_cmd_vel:=true``, default ``rate_hz`` 100),
one *feeder* process that hosts all N ``PlantNode`` and all N ``ReferenceNode`` instances on one
EventsExecutor (wall clock, no ``/clock``), and a *probe* that subscribes every ``/robotK/cmd_vel``
raw and keeps each message's header stamp, receive timestamp and whether it was non-zero.

One feeder, not 2N processes: a real fleet's plants are on the robots, not on this machine, and
2N more Python interpreters would measure the simulators' load more than the controllers'. Its
nodes publish odom and reference at ``FEED_HZ`` (50 Hz, diff_drive_controller's default odometry
``publish_rate``) for the same reason; the controllers still step at 100 Hz on their timers.

* **Jitter**: ``|period - 10 ms|`` between consecutive ``cmd_vel`` *header stamps*, which the
  controller takes from its clock at the top of each timer callback: the controller's own
  scheduling, not the probe's (receive-timestamp jitter is in the summary table too). Per 2-s chunk
  of the window, per controller, p50 and p99; the figures take the worst controller and the median
  one. The series of an executor stops at the first N whose **worst** controller's p99 (median over
  chunks) passes 2 ms: each robot needs its own loop on time, so the fleet is as good as its worst.
* **CPU**: ``utime + stime`` of each controller from ``/proc/<pid>/stat``, in % of one core (median
  over controllers); the fleet's, all its processes in % of all cores. Both from each process's
  scheduler time (``/proc/<pid>/stat``). ``/proc/stat``'s busy ticks, which miss a 100 Hz load
  waking between them, give only the others' load on a shared machine (the summary's "others").
* **Tracking**: the share of commands in the window that are non-zero (the controller brakes to
  exactly zero when an input is stale), for the least of the N controllers.

Baselines, same run: the figures at N = 1 are compared with a bare rclpy timer node (the loop
benchmark's ``pinger``: a 100 Hz timer publishing a stamped ``std_msgs/Header``) spun by the same
executor; those at N > 1 with N = 1 of the same executor. The two executors alternate at each N,
so that the machine's load changes hit both alike.

This module doubles as the launcher of its helper processes:
``python -m unicycle_abc_ros.bench.fleet {feeder,probe} ...``.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from unicycle_abc_ros.bench.loop import NodeProc, _chunk_stats, _foreign_cpu, cpu_seconds, executable, machine_ticks
from unicycle_abc_ros.bench.stats import Figure, Sample
from unicycle_abc_ros.dds import acquire_domain_id, ros_env
from unicycle_abc_ros.paths import config_file

__all__ = ['EXECUTORS', 'JITTER_LIMIT_MS', 'ROBOT_COUNTS', 'bench_fleet', 'run_fleet']

RATE_HZ = 100.0  # the controller's default rate_hz
FEED_HZ = 50.0  # odom and reference [Hz], see the module docstring
ROBOT_COUNTS = (1, 2, 4, 8, 12, 16)
SMOKE_COUNTS = (1, 2)
EXECUTORS = ('single_threaded', 'events')  # values of the controller's executor parameter
JITTER_LIMIT_MS = 2.0
#: No new window starts once the section has run this long [s]; with the windows' own length it
#: keeps the whole section under about 3 minutes even when the jitter never passes the limit.
TIME_CAP_S = 150.0
_EXEC_NAME = {'single_threaded': 'SingleThreadedExecutor', 'events': 'EventsExecutor'}
_PINGER_EXEC = {'single_threaded': 'single', 'events': 'events'}  # bench.loop_roles' names


def robot_namespace(k: int) -> str:
    return f'/robot{k}'


def _helper(role: str, *args: str) -> list[str]:
    return [sys.executable, '-m', 'unicycle_abc_ros.bench.fleet', role, *args]


# --- helper processes (run in their own interpreter, import rclpy there) -------------------------


def _run_feeder(args: argparse.Namespace) -> int:
    """All N plants and references in this one process, each pair in its robot's namespace."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from unicycle_abc_ros.ros import make_executor
    from unicycle_abc_ros.ros.plant_node import PlantNode
    from unicycle_abc_ros.ros.reference_node import ReferenceNode
    from unicycle_abc_ros.shutdown import quiet_signals, stop_requested

    nodes = []
    executor = None
    with quiet_signals():
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        try:
            plant = [Parameter('rate_hz', value=args.feed_rate), Parameter('stamped_cmd_vel', value=True)]
            reference = [Parameter('rate_hz', value=args.feed_rate)]
            for k in range(1, args.robots + 1):
                ns = robot_namespace(k)
                nodes += [
                    PlantNode(namespace=ns, parameter_overrides=plant),
                    ReferenceNode(namespace=ns, parameter_overrides=reference),
                ]
            # The cheaper executor, whichever the controllers use: the feeder is the harness, not the subject.
            executor = make_executor('events')
            for node in nodes:
                executor.add_node(node)
            while stop_requested() is None and rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        finally:
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown()
    return 0


def _run_probe(args: argparse.Namespace) -> int:
    """Keep (receive timestamp, bytes) of every message; on SIGINT decode and save to --out."""
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import Header

    from unicycle_abc_ros.shutdown import quiet_signals, stop_requested

    ping = args.robots == 0
    topics = ['ping'] if ping else [f'{robot_namespace(k)}/cmd_vel' for k in range(1, args.robots + 1)]
    cls = Header if ping else TwistStamped
    got: dict[str, list[tuple[int, bytes]]] = {t: [] for t in topics}

    def moving(data: bytes) -> bool:
        if ping:
            return True
        msg = deserialize_message(data, cls)
        return msg.twist.linear.x != 0.0 or msg.twist.angular.z != 0.0

    with quiet_signals():
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node('bench_fleet_probe')
        # Deep best-effort queues: the probe may lag (the stamps do not change), but must not drop.
        qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic in topics:
            store = got[topic].append

            def on_msg(data: bytes, info: dict, store=store) -> None:
                store((info['received_timestamp'], data))

            node.create_subscription(cls, topic, on_msg, qos, raw=True)

        def ready_check() -> None:
            # Every controller past its start-up braking: on a loaded machine that can take a while.
            if all(len(v) >= 20 and moving(v[-1][1]) for v in got.values()):
                print('READY', flush=True)
                ready_timer.cancel()

        ready_timer = node.create_timer(0.05, ready_check)
        executor = SingleThreadedExecutor()  # the EventsExecutor cannot take raw messages with their info
        executor.add_node(node)
        try:
            while stop_requested() is None and rclpy.ok():
                executor.spin_once(timeout_sec=0.05)
        finally:
            executor.shutdown(timeout_sec=1.0)
        out: dict[str, np.ndarray] = {}
        for i, topic in enumerate(topics):
            rows = got[topic]
            stamps = np.empty(len(rows), dtype=np.int64)
            for j, (_, data) in enumerate(rows):
                header = deserialize_message(data, cls) if ping else deserialize_message(data, cls).header
                stamps[j] = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec
            out[f'r{i}_recv'] = np.array([r for r, _ in rows], dtype=np.int64)
            out[f'r{i}_stamp'] = stamps
            out[f'r{i}_moving'] = np.array([moving(data) for _, data in rows], dtype=bool)
        np.savez(args.out, **out)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def helper_main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='python -m unicycle_abc_ros.bench.fleet')
    sub = p.add_subparsers(dest='role', required=True)
    f = sub.add_parser('feeder', help='N PlantNode + N ReferenceNode in one process')
    f.add_argument('--robots', type=int, required=True)
    f.add_argument('--feed-rate', type=float, default=FEED_HZ)
    pr = sub.add_parser('probe', help="record /robotK/cmd_vel for K = 1..N (N = 0: the pinger's ping)")
    pr.add_argument('--robots', type=int, required=True)
    pr.add_argument('--out', required=True)
    args = p.parse_args(argv)
    return {'feeder': _run_feeder, 'probe': _run_probe}[args.role](args)


# --- one measured configuration ------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class FleetWindow:
    """What one (executor, N) window measured; per-chunk lists unless said otherwise."""

    executor: str
    robots: int  # 0: the bare timer baseline
    jit99: list[list[float]]  # [controller][chunk] period jitter p99 from header stamps [ms]
    jit50: list[list[float]]  # the same, p50 [ms]
    recv_jit99: list[list[float]]  # the same p99 from the probe's receive timestamps [ms]
    rate: list[list[float]]  # [controller][chunk] cmd_vel rate [Hz]
    cpu: list[list[float]]  # [controller][chunk] % of one core
    machine: list[float]  # [chunk] % of all cores: the fleet's processes (controllers, feeder, probe)
    helpers_cpu: dict[str, float]  # feeder, probe: % of one core over the window
    foreign_cpu: float  # others' load over the window [% of one core]
    moving: list[float]  # [controller] share of non-zero commands in the window

    def per_chunk(self, values: list[list[float]], how) -> list[float]:
        """``how`` (np.max, np.median: NaN propagates) over controllers, per chunk."""
        return [float(how(col)) for col in zip(*values, strict=True)]

    @property
    def worst99(self) -> float:
        """The stop criterion: the worst controller's p99, median over chunks [ms]."""
        return float(np.median(self.per_chunk(self.jit99, np.max)))


def run_fleet(executor: str, robots: int, window_s: float, n_chunks: int, log_root: Path) -> FleetWindow:
    """Start one fleet (``robots`` = 0: the bare timer), measure ``window_s`` seconds, end every process."""

    def start(name: str, argv: list[str], pipe: bool = False) -> NodeProc:
        procs[name] = NodeProc(name, argv, env, log_dir, pipe=pipe)
        return procs[name]

    log_dir = Path(tempfile.mkdtemp(prefix=f'{executor}_{robots}_', dir=log_root))
    out = log_dir / 'probe.npz'
    procs: dict[str, NodeProc] = {}
    subjects: list[str] = []  # the processes measured: controllers, or the pinger
    lease = acquire_domain_id()  # held until every process of this window ended
    env = ros_env(lease.domain_id)
    try:
        if robots == 0:
            loop_helper = [sys.executable, '-m', 'unicycle_abc_ros.bench.loop_roles']
            start('pinger', [*loop_helper, 'pinger', '--executor', _PINGER_EXEC[executor], '--rate', f'{RATE_HZ:g}'])
            subjects.append('pinger')
        else:
            start('feeder', _helper('feeder', '--robots', str(robots)))
            for k in range(1, robots + 1):
                argv = [executable('controller'), '--ros-args', '-r', f'__ns:={robot_namespace(k)}',
                        '--params-file', str(config_file('controller.yaml')),
                        '-p', 'stamped_cmd_vel:=true', '-p', f'executor:={executor}']  # fmt: skip
                subjects.append(start(f'controller{k}', argv).name)
        probe = start('probe', _helper('probe', '--robots', str(robots), '--out', str(out)), pipe=True)
        ready_s = 30.0 + 3.0 * robots  # N interpreters start on 2 loaded cores
        if not probe.wait_line('READY', ready_s):
            time.sleep(0.5)
            dead = [n for n, p in procs.items() if not p.alive()]
            # The logs say why: a controller logs why it brakes, a process that exited its traceback.
            logs = {n: p.log_tail(400) for n, p in procs.items()}
            msg = (
                f'fleet bench {executor} N={robots}: not every controller tracking within {ready_s:.0f} s; '
                f'exited: {dead or "none"}; logs: {logs}'
            )
            raise RuntimeError(msg)
        time.sleep(min(1.0, window_s / 3))  # settle
        marks = []  # (wall clock [ns], monotonic [s], CPU seconds per process, machine ticks) per chunk edge
        for k in range(n_chunks + 1):
            if k:
                time.sleep(window_s / n_chunks)
            marks.append(
                (time.time_ns(), time.monotonic(), {n: cpu_seconds(p.pid) for n, p in procs.items()}, machine_ticks())
            )
    finally:
        # SIGINT to all first, so that they shut down in parallel; stop() then waits for each (bounded).
        for p in procs.values():
            if p.alive():
                os.kill(p.pid, signal.SIGINT)
        codes = {name: p.stop(timeout=30.0 if name == 'probe' else 5.0) for name, p in procs.items()}
        lease.release()
    if not out.is_file():
        msg = f'fleet bench {executor} N={robots}: the probe saved nothing (exit code {codes["probe"]})'
        raise RuntimeError(msg)
    d = np.load(out)
    edges = np.array([m[0] for m in marks], dtype=np.int64)
    t0, t1 = int(edges[0]), int(edges[-1])
    chunk_cpu = {n: [100.0 * (b[2][n] - a[2][n]) / (b[1] - a[1]) for a, b in itertools.pairwise(marks)] for n in procs}
    # The fleet's own processes in % of the machine, from each one's scheduler time (/proc/<pid>/stat),
    # not from /proc/stat's busy ticks: a 100 Hz load that wakes between the kernel's ticks is
    # sampled idle there (0 busy ticks in a 0.6 s window of one robot's fleet, seen in the suite).
    cores = os.cpu_count() or 1
    machine = [sum(chunk_cpu[n][k] for n in procs) / cores for k in range(len(marks) - 1)]
    stamp_stats = [_chunk_stats(d[f'r{i}_stamp'], edges, RATE_HZ) for i in range(len(subjects))]
    recv_stats = [_chunk_stats(d[f'r{i}_recv'], edges, RATE_HZ) for i in range(len(subjects))]
    moving = []
    for i in range(len(subjects)):
        sel = (d[f'r{i}_stamp'] >= t0) & (d[f'r{i}_stamp'] < t1)
        moving.append(float(d[f'r{i}_moving'][sel].mean()) if sel.any() else 0.0)
    wall = marks[-1][1] - marks[0][1]
    helpers = {n: 100.0 * (marks[-1][2][n] - marks[0][2][n]) / wall for n in procs if n not in subjects}
    return FleetWindow(
        executor=executor,
        robots=robots,
        jit99=[_full(s['jit99'], n_chunks) for s in stamp_stats],
        jit50=[_full(s['jit50'], n_chunks) for s in stamp_stats],
        recv_jit99=[_full(s['jit99'], n_chunks) for s in recv_stats],
        rate=[s['rate'] for s in stamp_stats],
        cpu=[chunk_cpu[n] for n in subjects],
        machine=machine,
        helpers_cpu=helpers,
        foreign_cpu=_foreign_cpu(marks[0], marks[-1]),
        moving=moving,
    )


def _full(values: list[float], n: int) -> list[float]:
    """A chunk with fewer than 3 commands has no jitter: it counts as NaN (a stalled controller)."""
    return values if len(values) == n else [float('nan')] * n


# --- the section -----------------------------------------------------------------------------------


def bench_fleet(smoke: bool = False) -> list[Figure]:
    """The section; ``smoke``: N = 1 and 2 with the EventsExecutor only, short windows, no stop rule."""
    counts = SMOKE_COUNTS if smoke else ROBOT_COUNTS
    # Smoke: one executor (the experimental one) keeps the test near 10 s; the stop rule would make
    # it depend on the machine's load, so smoke measures both N whatever the jitter.
    executors = ('events',) if smoke else EXECUTORS
    # Full: chunks of 2 s (200 periods each, as the loop benchmark's); smoke: one short chunk.
    window_s, n_chunks = (0.6, 1) if smoke else (6.0, 3)
    started = time.monotonic()
    load_before = os.getloadavg()
    res: dict[str, dict[int, FleetWindow]] = {ex: {} for ex in executors}
    ended: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix='bench_fleet_') as tmp:
        root = Path(tmp)
        for ex in executors:
            res[ex][0] = run_fleet(ex, 0, window_s, n_chunks, root)
        active = list(executors)
        for n in counts:
            for ex in list(active):
                if not smoke and time.monotonic() - started > TIME_CAP_S:
                    ended[ex] = f'time cap ({TIME_CAP_S:.0f} s) before N = {n}'
                    active.remove(ex)
                    continue
                w = run_fleet(ex, n, window_s, n_chunks, root)
                res[ex][n] = w
                if not smoke and not w.worst99 <= JITTER_LIMIT_MS:  # NaN (a stalled controller) fails too
                    ended[ex] = f'worst p99 {w.worst99:.2f} ms > {JITTER_LIMIT_MS:g} ms at N = {n}'
                    active.remove(ex)
        for ex in active:
            ended[ex] = f'the last N measured ({counts[-1]})'
    load_after = os.getloadavg()
    figs: list[Figure] = []
    largest: dict[str, int] = {}
    for ex in executors:
        figs += _figures(res[ex])
        # The series stops at the first N over the limit, so every N below it was within.
        largest[ex] = max((n for n, w in res[ex].items() if n and w.worst99 <= JITTER_LIMIT_MS), default=0)
    for ex in executors:
        other = 'single_threaded' if ex == 'events' and 'single_threaded' in largest else None
        figs.append(
            Figure(
                f'{RATE_HZ:g} Hz, {_EXEC_NAME[ex]}: largest N with every p99 jitter ≤ {JITTER_LIMIT_MS:g} ms',
                Sample((float(largest[ex]),), 'robots'),
                _EXEC_NAME[other] if other else '',
                Sample((float(largest[other]),), 'robots') if other else None,
            )
        )
    summary = _summary(res, ended, load_before, load_after, window_s / n_chunks)
    figs[-1] = dataclasses.replace(figs[-1], note=summary)
    return figs


def _sample(values: list[float], unit: str) -> Sample:
    finite = [v for v in values if np.isfinite(v)]
    return Sample(tuple(values) if len(finite) == len(values) and values else (float('nan'),), unit)


def _figures(windows: dict[int, FleetWindow]) -> list[Figure]:
    """Rows of one executor: N = 1 against the bare timer, N > 1 against N = 1."""
    bare = windows[0]
    ex = bare.executor
    figs: list[Figure] = []
    for n, w in windows.items():
        if n == 0:
            continue
        base, base_name = (
            (bare, f'bare rclpy timer node, {_EXEC_NAME[ex]}') if n == 1 else (windows[1], '1 robot, same executor')
        )
        name = f'{RATE_HZ:g} Hz, {_EXEC_NAME[ex]}, {n} robot{"s" if n > 1 else ""}'

        def row(
            label: str, key: str, how, unit: str, target: str = '', w=w, base=base, name=name, base_name=base_name
        ) -> Figure:
            value = _sample(w.per_chunk(getattr(w, key), how), unit)
            met = value.median <= JITTER_LIMIT_MS if target else None
            return Figure(
                f'{name}: {label}',
                value,
                base_name,
                _sample(base.per_chunk(getattr(base, key), how), unit),
                target,
                met,
            )

        figs += [
            row('period jitter p99, worst controller', 'jit99', np.max, 'ms', f'≤ {JITTER_LIMIT_MS:g} ms'),
            row('period jitter p99, median controller', 'jit99', np.median, 'ms'),
            row('period jitter p50, median controller', 'jit50', np.median, 'ms'),
            row('CPU per controller (median)', 'cpu', np.median, '% core'),
            Figure(f'{name}: CPU of all its processes', _sample(w.machine, '% machine'), base_name,
                   _sample(base.machine, '% machine')),
            Figure(f'{name}: commands non-zero (tracking), least controller',
                   _sample([100.0 * min(w.moving)], '%'), '', None),
        ]  # fmt: skip
    return figs


def _summary(
    res: dict[str, dict[int, FleetWindow]], ended: dict[str, str], load_before, load_after, chunk_s: float
) -> str:
    """The run in one table (medians over chunks), why each series ended, and the machine's load around it."""
    ncpu = os.cpu_count() or 1
    rows = [
        'Each series ended at: ' + '; '.join(f'{_EXEC_NAME[ex]}: {ended[ex]}' for ex in res) + '.',
        '',
        f'Load average (1, 5, 15 min) before the section {", ".join(f"{v:.2f}" for v in load_before)}, after '
        f'{", ".join(f"{v:.2f}" for v in load_after)} ({ncpu} cores). This run, medians over the {chunk_s:g}-s chunks '
        '(N = 0: the bare timer; jitter from header stamps unless said; CPU in % of one core, from each '
        'process\'s scheduler time; "fleet CPU": all its processes in % of all cores; "others": the machine\'s '
        "CPU beyond our processes, from /proc/stat's ticks, which miss a 100 Hz load that wakes between them):",
        '',
        '| executor | N | p99 jitter, worst [ms] | p99, median controller [ms] | p99 worst, receive stamps [ms] '
        '| p50, median [ms] | slowest rate [Hz] | CPU per controller | feeder CPU | probe CPU | fleet CPU '
        '| others | least tracking | ≤ 2 ms |',
        '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|',
    ]
    for n in sorted({n for r in res.values() for n in r}):
        for ex, windows in res.items():
            w = windows.get(n)
            if w is None:
                continue

            def med(key: str, how, w=w) -> float:
                return float(np.median(w.per_chunk(getattr(w, key), how)))

            helper = {k: f'{w.helpers_cpu[k]:.0f} %' if k in w.helpers_cpu else '–' for k in ('feeder', 'probe')}
            rows.append(
                f'| {_EXEC_NAME[ex]} | {n or "0 (bare timer)"} | {w.worst99:.2f} | {med("jit99", np.median):.2f} '
                f'| {med("recv_jit99", np.max):.2f} | {med("jit50", np.median):.2f} | {med("rate", np.min):.1f} '
                f'| {med("cpu", np.median):.1f} % | {helper["feeder"]} | {helper["probe"]} '
                f'| {float(np.median(w.machine)):.0f} % | {w.foreign_cpu:.0f} % '
                f'| {f"{100.0 * min(w.moving):.0f} %" if n else "–"} '
                f'| {"yes" if w.worst99 <= JITTER_LIMIT_MS else "**no**"} |'
            )
    return '\n'.join(rows)


if __name__ == '__main__':
    sys.exit(helper_main())
