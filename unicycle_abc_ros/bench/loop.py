"""Benchmark 3: the live control loop over DDS (rate, jitter, CPU, odom-to-command latency).

For each loop rate it starts the real ``plant``, ``reference`` and ``controller`` processes, plus a
*probe* process that subscribes ``cmd_vel`` (TwistStamped) and ``controller_state`` raw and keeps,
per message, the middleware's receive timestamp and the header stamp. The plant runs on wall time
(no ``/clock``), so the odom header stamp, the controller's stamps and the receive timestamps all
read one clock (CLOCK_REALTIME). The plant runs ``BEAT_HZ`` slower than the controller, see there.

* **Rate and jitter**: ``cmd_vel`` receive timestamps in the window; jitter is ``|period - 1/R|``.
* **CPU**: ``utime + stime`` of each process from ``/proc/<pid>/stat`` over the window, in % of one core.
* **Latency**: ``cmd_vel`` receive time minus the header stamp of the odom message that command
  was computed from (the controller publishes it as ``controller_state.odom_stamp``, matched to
  the command by their common header stamp).

Baselines, same run, same rates: a bare rclpy timer node publishing a ``std_msgs/Header`` (what
rclpy itself holds), and a raw echo (pinger -> echo node -> probe), which is the same two DDS
hops through a Python process that odom -> controller -> probe takes, with no waiting and no law.
The bare timer's own baseline is a paced ``time.sleep`` loop in the bench process (no ROS).

The controller runs once as the installed executable (``rclpy.spin``: SingleThreadedExecutor) and
once in the launcher of :mod:`.loop_roles` with ``rclpy.experimental.events_executor.EventsExecutor``; at 100
and 500 Hz each of the two also with ``-p trigger:=odom`` (the step runs on odom arrival instead of
on the timer), right after its ``trigger: timer`` window, to show what the timer-driven design costs
in latency and what the odom trigger costs in CPU; and at 500 Hz, where this user may, all of it once
more with every process under SCHED_FIFO (``chrt -f 10``), to show what the code does when the OS
lets it run on time.

The helper processes (probe, pinger, echo, and the controller in the launcher) are
:mod:`.loop_roles`; this module starts them, measures and reports.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from unicycle_abc_ros.bench.stats import Figure, Sample
from unicycle_abc_ros.dds import acquire_domain_id, ros_env
from unicycle_abc_ros.paths import config_file
from unicycle_abc_ros.processes import ChildProcess

__all__ = ['NodeProc', 'bench_loop', 'cpu_seconds', 'executable']

# --- processes ---------------------------------------------------------------------------------

BIN = Path(sys.executable).parent
_STOP_TIMEOUT_S = 5.0
#: The plant runs this much slower than the controller [Hz], so that the phase between an odom
#: message and the controller's next tick sweeps the whole period every 1 / BEAT_HZ seconds, as it
#: does between any two unsynchronised clocks. With equal rates the phase would stay frozen at
#: whatever the start order gave, and the latency would be a random number between the processing
#: time and the processing time plus one period.
BEAT_HZ = 0.5


class NodeProc(ChildProcess):
    """A process started by a benchmark (:class:`~unicycle_abc_ros.processes.ChildProcess`), logging to
    ``<log_dir>/<name>.log``; with ``pipe`` its stdout is read here, with ``stdin`` it takes lines."""

    stop_timeout_s = _STOP_TIMEOUT_S

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        env: dict[str, str],
        log_dir: Path,
        pipe: bool = False,
        stdin: bool = False,
    ) -> None:
        super().__init__(name, argv, env, log_dir / f'{name}.log', pipe=pipe, stdin=stdin)

    def log_tail(self, n: int = 1500) -> str:
        return self.output()[-n:]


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
    return [sys.executable, '-m', 'unicycle_abc_ros.bench.loop_roles', role, *args]


# --- one measured configuration ------------------------------------------------------------------


class Window:
    """What one configuration measured: per-chunk statistics and CPU per process."""

    def __init__(self, chunks: dict[str, list[float]], cpu: dict[str, list[float]], info: dict[str, float]) -> None:
        self.chunks = chunks  # figure key -> one value per chunk of the window
        self.cpu = cpu  # process name -> % of one core, per chunk
        self.info = info  # whole-window extras (counts, decomposition)


def _chunk_stats(recv: np.ndarray, edges: np.ndarray, rate: float) -> dict[str, list[float]]:
    """Rate [Hz] and period jitter ``|period - 1/rate|`` p50/p99/max [ms] of ``recv`` [ns] per chunk."""
    period_ns = 1e9 / rate
    out: dict[str, list[float]] = {'rate': [], 'jit50': [], 'jit99': [], 'jitmax': []}
    for a, b in itertools.pairwise(edges):
        r = np.sort(recv[(recv >= a) & (recv < b)])
        out['rate'].append(len(r) / ((b - a) * 1e-9))
        if len(r) < 3:
            continue
        jit = np.abs(np.diff(r) - period_ns) * 1e-6
        out['jit50'].append(float(np.percentile(jit, 50)))
        out['jit99'].append(float(np.percentile(jit, 99)))
        out['jitmax'].append(float(jit.max()))
    return out


def _latency_chunks(recv: np.ndarray, lat_ms: np.ndarray, edges: np.ndarray) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {'lat50': [], 'lat99': []}
    for a, b in itertools.pairwise(edges):
        v = lat_ms[(recv >= a) & (recv < b)]
        if len(v):
            out['lat50'].append(float(np.percentile(v, 50)))
            out['lat99'].append(float(np.percentile(v, 99)))
    return out


def _paced_sleep(duration_s: float, rate: float, wakes: list[int]) -> None:
    """Sleep ``duration_s`` in steps of 1/rate on absolute deadlines; append each wake-up (wall clock [ns])."""
    period = 1.0 / rate
    start = time.monotonic()
    k = 1
    while k * period <= duration_s:
        delay = start + k * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        wakes.append(time.time_ns())
        k += 1


def machine_ticks() -> tuple[int, int]:
    """(busy, total) clock ticks of all cores so far, from the first line of /proc/stat."""
    fields = [int(v) for v in Path('/proc/stat').read_text().split('\n', 1)[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle + iowait
    return sum(fields[:8]) - idle, sum(fields[:8])


def _foreign_cpu(first, last) -> float:
    """CPU the whole machine was busy with, minus our processes, over the window [% of one core]."""
    (busy0, total0), (busy1, total1) = first[3], last[3]
    wall = last[1] - first[1]
    machine = 100.0 * (os.cpu_count() or 1) * (busy1 - busy0) / max(1, total1 - total0)
    ours = sum(100.0 * (last[2][n] - first[2][n]) / wall for n in first[2])
    return max(0.0, machine - ours)  # tick granularity can make the difference slightly negative


def _loop_latency(d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cmd receive time, odom stamp -> cmd receipt [ms], odom stamp -> cmd stamp [ms]) per fresh command."""
    odom_fresh = zip(d['controller_state_odom'], d['controller_state_fresh'], strict=True)
    state = dict(zip(d['controller_state_stamp'].tolist(), odom_fresh, strict=True))
    recv, lat, wait = [], [], []
    for r, s in zip(d['cmd_vel_recv'].tolist(), d['cmd_vel_stamp'].tolist(), strict=True):
        hit = state.get(s)
        if hit is None or not hit[1] >= 1.0 or not hit[0] > 0:
            continue
        odom_ns = round(float(hit[0]) * 1e9)  # a float of seconds: ~0.2 µs resolution today
        recv.append(r)
        lat.append((r - odom_ns) * 1e-6)
        wait.append((s - odom_ns) * 1e-6)
    return np.array(recv, dtype=np.int64), np.array(lat), np.array(wait)


def run_config(
    variant: str,
    rate: float,
    window_s: float,
    n_chunks: int,
    log_root: Path,
    controller_args: Sequence[str] = (),
    prefix: Sequence[str] = (),
) -> Window:
    """Start one configuration, measure ``window_s`` seconds, end every process; see the module docstring.

    ``variant``: ``base`` (pinger + echo), ``single`` (controller executable), ``events`` (launcher,
    EventsExecutor), ``single_launcher`` (launcher, SingleThreadedExecutor); with the suffix ``_odom``
    (``single_odom``, ``events_odom``) the same with ``-p trigger:=odom`` instead of the default
    ``trigger: timer``. ``controller_args`` go to the launcher (e.g. ``--profile FILE``);
    ``prefix`` goes before every command line (e.g. ``nice -n -10``, for the notes' experiments).
    """

    def start(name: str, argv: list[str], pipe: bool = False) -> NodeProc:
        procs[name] = NodeProc(name, [*prefix, *argv], env, log_dir, pipe=pipe)
        return procs[name]

    log_dir = Path(tempfile.mkdtemp(prefix=f'{variant}_{rate:g}_', dir=log_root))
    out = log_dir / 'probe.npz'
    procs: dict[str, NodeProc] = {}
    lease = acquire_domain_id()  # held under flock until every process of this configuration ended
    env = ros_env(lease.domain_id)
    rate_arg = f'rate_hz:={float(rate)!r}'
    plant_rate = rate - BEAT_HZ
    trigger = 'odom' if variant.endswith('_odom') else 'timer'
    kind = variant.removesuffix('_odom')
    try:
        if variant == 'base':
            start('echo', _helper('echo'))
            start('pinger', _helper('pinger', '--rate', str(rate)))
        else:
            plant_params = ['-p', f'rate_hz:={plant_rate!r}', '-p', 'stamped_cmd_vel:=true']
            start('plant', [executable('plant'), '--ros-args', *plant_params])
            start('reference', [executable('reference')])
            ros = ['--ros-args', '--params-file', str(config_file('controller.yaml')), '-p', rate_arg,
                   '-p', 'stamped_cmd_vel:=true', '-p', f'trigger:={trigger}']  # fmt: skip
            if kind == 'single':
                argv = [executable('controller'), *ros]
            else:
                executor = 'single' if kind == 'single_launcher' else 'events'
                argv = _helper('controller', '--executor', executor, *controller_args, *ros)
            start('controller', argv)
        mode = 'base' if variant == 'base' else 'loop'
        probe = start('probe', _helper('probe', '--mode', mode, '--out', str(out)), pipe=True)
        if not probe.wait_line('READY', 30.0):
            time.sleep(0.5)
            dead = {n: p.log_tail() for n, p in procs.items() if not p.alive()}
            msg = f'loop bench {variant} at {rate:g} Hz: no traffic within 30 s; exited: {dead or "none"}'
            raise RuntimeError(msg)
        time.sleep(min(1.0, window_s / 3))  # settle: inputs fresh, caches warm
        marks = []  # (wall clock [ns], monotonic [s], CPU seconds per process, machine ticks) per chunk edge
        wakes: list[int] = []  # base only: this process's own paced time.sleep loop at the same rate
        for k in range(n_chunks + 1):
            if k and variant == 'base':
                _paced_sleep(window_s / n_chunks, rate, wakes)
            elif k:
                time.sleep(window_s / n_chunks)
            marks.append(
                (time.time_ns(), time.monotonic(), {n: cpu_seconds(p.pid) for n, p in procs.items()}, machine_ticks())
            )
        probe.stop(timeout=30.0)  # it decodes and saves on SIGINT
    finally:
        for p in procs.values():
            p.stop()
        lease.release()
    d = np.load(out)
    edges = np.array([m[0] for m in marks], dtype=np.int64)
    t0, t1 = int(edges[0]), int(edges[-1])
    cpu = {n: [100.0 * (b[2][n] - a[2][n]) / (b[1] - a[1]) for a, b in itertools.pairwise(marks)] for n in procs}
    info: dict[str, float] = {'foreign_cpu': _foreign_cpu(marks[0], marks[-1])}
    tick: dict[str, list[float]] = {}
    if variant == 'base':
        chunks = _chunk_stats(d['ping_recv'], edges, rate)
        recv, stamp = d['pong_recv'], d['pong_stamp']
        chunks |= _latency_chunks(recv, (recv - stamp) * 1e-6, edges)
        tick = _chunk_stats(d['ping_stamp'], edges, rate)
        sleep = _chunk_stats(np.array(wakes, dtype=np.int64), edges, rate)
        chunks['sleep_jit99'] = sleep['jit99']
    else:
        period_of = plant_rate if trigger == 'odom' else rate  # trigger odom: a command per odom
        chunks = _chunk_stats(d['cmd_vel_recv'], edges, period_of)
        tick = _chunk_stats(d['cmd_vel_stamp'], edges, period_of)
        recv, lat, wait = _loop_latency(d)
        chunks |= _latency_chunks(recv, lat, edges)
        sel = (recv >= t0) & (recv < t1)
        if sel.any():
            info['wait_p50_ms'] = float(np.median(wait[sel]))
            info['out_p50_ms'] = float(np.median(lat[sel] - wait[sel]))
            in_window = (d['cmd_vel_recv'] >= t0) & (d['cmd_vel_recv'] < t1)
            info['fresh_fraction'] = float(sel.sum() / max(1, in_window.sum()))
    # The sender's own timer jitter, from the header stamps it took at the top of each callback.
    info['tick_jit99_ms'] = float(np.median(tick['jit99'])) if tick.get('jit99') else float('nan')
    return Window(chunks, cpu, info)


# --- the section -----------------------------------------------------------------------------------


def _sample(values: list[float], unit: str) -> Sample:
    return Sample(tuple(values) if values else (float('nan'),), unit)


#: Real-time scheduling for the processes of one extra 500 Hz round: SCHED_FIFO priority 10.
RT_PREFIX = ('chrt', '-f', '10')


def rt_available() -> bool:
    """Whether this user may start processes under SCHED_FIFO (root or CAP_SYS_NICE)."""
    import shutil

    if shutil.which('chrt') is None:
        return False
    return subprocess.run([*RT_PREFIX, 'true'], capture_output=True, check=False, timeout=10).returncode == 0


#: The rates at which ``trigger: odom`` is measured against ``trigger: timer``.
ODOM_RATES = (100.0, 500.0)


def bench_loop(smoke: bool = False) -> list[Figure]:
    rates = (100.0,) if smoke else (100.0, 500.0, 1000.0)
    # Chunks of one beat period (2 s), so that each chunk's latency covers every phase once.
    window_s, n_chunks = (0.5, 1) if smoke else (6.0, 3)
    rt = not smoke and rt_available()
    figs: list[Figure] = []
    with tempfile.TemporaryDirectory(prefix='bench_loop_') as tmp:
        root = Path(tmp)
        for rate in rates:
            # Each odom-triggered window right after the timer-driven one it is compared with.
            variants = (
                ['base', 'single', 'single_odom', 'events', 'events_odom']
                if rate in ODOM_RATES
                else ['base', 'single', 'events']
            )
            res = {v: run_config(v, rate, window_s, n_chunks, root) for v in variants}
            figs += _figures(rate, res)
            if rate == 500.0 and rt:
                # The same, every process under SCHED_FIFO: what the code does when the OS lets it run.
                res = {v: run_config(v, rate, window_s, n_chunks, root, prefix=RT_PREFIX) for v in variants}
                figs += _figures(rate, res, ' under SCHED_FIFO')
            elif rate == 500.0:
                skipped = 'the SCHED_FIFO round was skipped: this user may not run chrt -f'
                figs[-1] = dataclasses.replace(figs[-1], note='; '.join(n for n in (figs[-1].note, skipped) if n))
    return figs


_EXEC_NAME = {
    'single': 'SingleThreadedExecutor',
    'events': 'EventsExecutor',
}


def _figures(rate: float, res: dict[str, Window], suffix: str = '') -> list[Figure]:
    """Rows of one rate: ``trigger: timer`` against the baselines, ``trigger: odom`` against ``timer``."""
    base = res['base']
    b = {k: _sample(v, 'Hz' if k == 'rate' else 'ms') for k, v in base.chunks.items()}
    b_cpu = _sample(base.cpu['pinger'], '% core')
    at500 = rate == 500.0
    figs = [
        Figure(
            f'{rate:g} Hz{suffix}, bare rclpy timer node: period jitter p99',
            b['jit99'],
            'time.sleep loop on absolute deadlines, no ROS',
            _sample(base.chunks['sleep_jit99'], 'ms'),
        )
    ]
    for variant, w in res.items():
        if variant == 'base':
            continue
        s = {k: _sample(v, 'Hz' if k == 'rate' else 'ms') for k, v in w.chunks.items()}
        kind = variant.removesuffix('_odom')
        cpu = _sample(w.cpu['controller'], '% core')
        lat_target = ('< 1 ms' if at500 else '', s['lat50'].median < 1.0 if at500 else None)
        if variant == kind:  # trigger: timer
            name = f'{rate:g} Hz{suffix}, {_EXEC_NAME[kind]}, trigger timer'
            figs += [
                Figure(f'{name}: cmd_vel rate', s['rate'], 'bare rclpy timer node', b['rate'],
                       '500 Hz held (≥ 99 %)' if at500 else '', s['rate'].median >= 0.99 * rate if at500 else None),
                Figure(f'{name}: period jitter p50', s['jit50'], 'bare rclpy timer node', b['jit50']),
                Figure(f'{name}: period jitter p99', s['jit99'], 'bare rclpy timer node', b['jit99'],
                       '< 1 ms' if at500 else '', s['jit99'].median < 1.0 if at500 else None),
                Figure(f'{name}: period jitter max', s['jitmax'], 'bare rclpy timer node', b['jitmax']),
                Figure(f'{name}: latency odom stamp → cmd_vel receipt, p50', s['lat50'],
                       'raw echo round trip (2 hops)', b['lat50'], *lat_target),
                Figure(f'{name}: latency odom stamp → cmd_vel receipt, p99', s['lat99'],
                       'raw echo round trip (2 hops)', b['lat99']),
                Figure(f'{name}: CPU, controller process', cpu, 'bare rclpy timer node', b_cpu),
            ]  # fmt: skip
        else:  # trigger: odom, against trigger: timer with the same executor, measured just before
            t = res[kind]
            ts = {k: _sample(v, 'Hz' if k == 'rate' else 'ms') for k, v in t.chunks.items()}
            name = f'{rate:g} Hz{suffix}, {_EXEC_NAME[kind]}, trigger odom'
            timer = 'trigger timer, same executor'
            figs += [
                Figure(f'{name}: cmd_vel rate (= odom rate, {rate - BEAT_HZ:g} Hz)', s['rate'], timer, ts['rate']),
                Figure(f'{name}: latency odom stamp → cmd_vel receipt, p50', s['lat50'], timer, ts['lat50'],
                       *lat_target),
                Figure(f'{name}: latency odom stamp → cmd_vel receipt, p99', s['lat99'], timer, ts['lat99']),
                Figure(f'{name}: CPU, controller process', cpu, timer, _sample(t.cpu['controller'], '% core')),
            ]  # fmt: skip
        if variant == 'single':
            note = _window_note(f'{rate:g} Hz{suffix}', res)
            figs.append(
                Figure(
                    f'{rate:g} Hz{suffix}: CPU, plant process',
                    _sample(w.cpu['plant'], '% core'),
                    'bare rclpy timer node',
                    b_cpu,
                    note=note,
                )
            )
    return figs


def _window_note(label: str, res: dict[str, Window]) -> str:
    parts = []
    for variant, w in res.items():
        cpu = ', '.join(f'{n} {np.median(c):.0f} %' for n, c in w.cpu.items())
        text = (
            f'{variant}: CPU {cpu}; other load on the machine {w.info["foreign_cpu"]:.0f} % of a core; '
            f'sender tick jitter p99 (header stamps) {w.info["tick_jit99_ms"]:.2f} ms'
        )
        if 'wait_p50_ms' in w.info:
            text += (
                f'; latency split (p50): odom stamp → step {w.info["wait_p50_ms"]:.2f} ms, '
                f'step → cmd_vel receipt {w.info["out_p50_ms"]:.2f} ms'
            )
        parts.append(text)
    return f'{label} windows — ' + ' | '.join(parts)
