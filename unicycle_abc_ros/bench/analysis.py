"""Benchmark 5: ``analyze`` on a one-hour 100 Hz bag, messages/s and peak memory.

The bag is the paper scenario run for 3600 s by the simulator (``simulate --duration 3600``
computes it in seconds), written as the simulator's own ``write_bag`` writes it: the same
topics, types, connections and bytes. Serializing 1.8 million messages through rosbags'
typestore one by one would take minutes, so this writes them from per-topic CDR templates whose
variable fields are filled in with numpy; the section checks, on the short bag, that every
message is byte-identical to what ``write_bag`` writes.

Each measurement runs in its own subprocess, which reports its own peak RSS (``VmHWM``
from ``/proc/self/status``) and a timestamp every 4096 messages, so that the rate of
each tenth of the bag is one sample (median and spread from one pass):

* ``analyze BAG --out DIR --quiet`` (the real CLI, figures included), its progress hook timed;
* the baseline: a plain rosbags ``AnyReader`` loop that deserializes every message and does
  nothing else.

Both run on the hour bag and on a short one; memory that does not grow with the bag is the
hour/short ratio of peak RSS.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from unicycle_abc_ros.bench.stats import Figure, Sample

__all__ = ['bench_analysis', 'write_run_bag_fast']

_PROGRESS_EVERY = 4096
_NS = 1_000_000_000

# --- the fast bag writer ------------------------------------------------------------------------

# Sentinels whose packed bytes occur once in each template (checked), to find the variable fields.
_SENT_T_NS = 1_234_567_890 * _NS + 987_654_321
_SENT_THETA = 0.987654321


def _sentinel(k: int) -> float:
    return 1000.0 + k + 0.123456789


def _templates():
    """Per topic: (template bytes, [(offset, numpy dtype, field)]) from one message written by RunBagWriter."""
    from rosbags.rosbag2 import Reader

    from unicycle_abc_ros import contract
    from unicycle_abc_ros.bags.writer import RunBagWriter
    from unicycle_abc_ros.core.types import Pose2D, Twist2D, WheelSpeeds

    n_state = len(contract.CONTROLLER_STATE_FIELDS)
    with tempfile.TemporaryDirectory() as tmp:
        w = RunBagWriter(Path(tmp) / 'template')
        pose, twist = Pose2D(_sentinel(0), _sentinel(1), _SENT_THETA), Twist2D(_sentinel(2), _sentinel(3))
        w.odom(_SENT_T_NS, pose, twist)
        w.reference(_SENT_T_NS, pose, twist)
        w.ground_truth(_SENT_T_NS, pose, twist)
        w.cmd_vel(_SENT_T_NS, twist)
        w.wheel_speeds(_SENT_T_NS, WheelSpeeds(_sentinel(4), _sentinel(5)))
        w.controller_state(_SENT_T_NS, [_sentinel(10 + i) for i in range(n_state)])
        w.close()
        with Reader(Path(tmp) / 'template') as reader:
            raw = {conn.topic.lstrip('/'): bytes(data) for conn, _, data in reader.messages()}
    sec, nsec = divmod(_SENT_T_NS, _NS)
    stamp = [(struct.pack('<i', sec), '<i4', 'sec'), (struct.pack('<I', nsec), '<u4', 'nsec')]
    half = 0.5 * _SENT_THETA

    def d(v: float, field: str):
        return struct.pack('<d', v), '<f8', field

    odom = [*stamp, d(_sentinel(0), 'x'), d(_sentinel(1), 'y'), d(math.sin(half), 'qz'), d(math.cos(half), 'qw'),
            d(_sentinel(2), 'v'), d(_sentinel(3), 'omega')]  # fmt: skip
    fields = {
        'odom': odom,
        'reference': odom,
        'ground_truth': odom,
        'cmd_vel': [d(_sentinel(2), 'v'), d(_sentinel(3), 'omega')],
        'wheel_speeds': [*stamp, d(_sentinel(4), 'left'), d(_sentinel(5), 'right')],
        'controller_state': [*stamp, *(d(_sentinel(10 + i), f's{i}') for i in range(n_state))],
    }
    out = {}
    for topic, specs in fields.items():
        data = raw[topic]
        if data[1] != 1:
            msg = f'{topic}: expected little-endian CDR'
            raise RuntimeError(msg)
        located = []
        for pattern, dtype, field in specs:
            if data.count(pattern) != 1:
                msg = f'{topic}.{field}: sentinel found {data.count(pattern)} times in the template'
                raise RuntimeError(msg)
            located.append((data.index(pattern), dtype, field))
        out[topic] = (data, located)
    return out


def _columns(result) -> dict[str, dict[str, np.ndarray]]:
    """The values of every variable field per topic, as simulator.write_bag computes them."""
    from unicycle_abc_ros import contract

    t_ns = np.rint(result['t'] * 1e9).astype(np.int64)
    sec, nsec = np.divmod(t_ns, _NS)

    def quat(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # math.sin/cos, as RunBagWriter uses them: numpy's may differ in the last bit.
        return (
            np.array([math.sin(0.5 * v) for v in theta.tolist()]),
            np.array([math.cos(0.5 * v) for v in theta.tolist()]),
        )

    v, w = result['v'], result['omega']
    prev_v, prev_w = np.concatenate([[0.0], v[:-1]]), np.concatenate([[0.0], w[:-1]])
    qz, qw = quat(result['theta'])
    rqz, rqw = quat(result['theta_r'])
    stamp = {'sec': sec.astype(np.int32), 'nsec': nsec.astype(np.uint32)}
    state = {name: result[name] for name in contract.CONTROLLER_STATE_FIELDS}  # as write_bag: the state columns
    return {
        't_ns': {'t_ns': t_ns},
        'odom': {**stamp, 'x': result['x'], 'y': result['y'], 'qz': qz, 'qw': qw, 'v': prev_v, 'omega': prev_w},
        'reference': {
            **stamp,
            'x': result['x_r'],
            'y': result['y_r'],
            'qz': rqz,
            'qw': rqw,
            'v': result['v_r'],
            'omega': result['omega_r'],
        },
        # The ideal base: the truth is the odometry, its twist the command applied over the last step.
        'ground_truth': {**stamp, 'x': result['x'], 'y': result['y'], 'qz': qz, 'qw': qw, 'v': prev_v, 'omega': prev_w},
        'cmd_vel': {'v': v, 'omega': w},
        'wheel_speeds': {**stamp, 'left': result['wheel_left'], 'right': result['wheel_right']},
        'controller_state': {**stamp, **{f's{i}': state[n] for i, n in enumerate(contract.CONTROLLER_STATE_FIELDS)}},
    }


def write_run_bag_fast(result, path: Path, block: int = 20_000) -> int:
    """Write ``result`` as ``simulator.write_bag`` does, byte for byte, from CDR templates; return the message count."""
    from unicycle_abc_ros.bags.writer import RunBagWriter
    from unicycle_abc_ros.core.controller import config_to_dict

    class RawWriter(RunBagWriter):
        def raw(self, topic: str, t_ns: int, data: bytes) -> None:
            self._writer.write(self._conn[topic], t_ns, data)

    templates = _templates()
    cols = _columns(result)
    sc = result.scenario
    writer = RawWriter(path)
    order = (
        'odom',
        'reference',
        'ground_truth',
        'cmd_vel',
        'wheel_speeds',
        'controller_state',
    )  # write_bag's order per row
    n = len(cols['t_ns']['t_ns'])
    count = 1
    try:
        tm = sc.timing  # the same configuration record as simulator.write_bag's
        writer.controller_config(
            0,
            config_to_dict(sc.controller)
            | {
                'rate_hz': sc.rate_hz,
                'stamped_cmd_vel': False,
                'source': 'simulate',
                'trigger': 'timer',
                'latency_compensation': tm.latency_compensation,
                'max_prediction_s': tm.max_prediction_s,
                'input_timeout_s': tm.input_timeout_s,
            },
        )
        for lo in range(0, n, block):
            hi = min(n, lo + block)
            rows = {}
            for topic in order:
                tpl, fields = templates[topic]
                arr = np.frombuffer(tpl * (hi - lo), dtype=np.uint8).reshape(hi - lo, len(tpl)).copy()
                for off, dtype, field in fields:
                    vals = np.ascontiguousarray(cols[topic][field][lo:hi], dtype=dtype)
                    size = vals.dtype.itemsize
                    arr[:, off : off + size] = vals.view(np.uint8).reshape(hi - lo, size)
                rows[topic] = arr
            t_block = cols['t_ns']['t_ns'][lo:hi].tolist()
            for i, t_ns in enumerate(t_block):
                for topic in order:
                    writer.raw(topic, t_ns, rows[topic][i].tobytes())
            count += len(order) * (hi - lo)
    finally:
        writer.close()
    return count


def _same_messages(a: Path, b: Path) -> bool:
    from rosbags.rosbag2 import Reader

    with Reader(a) as ra, Reader(b) as rb:
        ma = [(c.topic, t, bytes(d)) for c, t, d in ra.messages()]
        mb = [(c.topic, t, bytes(d)) for c, t, d in rb.messages()]
    return ma == mb


# --- the measured subprocesses -----------------------------------------------------------------


def _peak_rss_kib() -> int:
    """This process's peak RSS [KiB]: VmHWM, which starts afresh at exec.

    Not ``getrusage(RUSAGE_SELF).ru_maxrss``: Linux keeps that across fork and execve, so a child
    would report the bench process's own size.
    """
    for line in Path('/proc/self/status').read_text().splitlines():
        if line.startswith('VmHWM:'):
            return int(line.split()[1])
    return 0


def _report(marks: list[tuple[int, float]], extra: dict) -> None:
    doc = {'marks': marks, 'maxrss_kib': _peak_rss_kib(), **extra}
    print('RESULT ' + json.dumps(doc), flush=True)


def _run_analyze(bag: str, out: str) -> int:
    """``analyze BAG --out OUT --quiet`` in this process, with its progress hook timed."""
    from unicycle_abc_ros.cli import analyze as cli

    marks: list[tuple[int, float]] = []
    streaming_kib: list[int] = []

    class TimedProgress:
        def __init__(self, name: str, enabled: bool = True) -> None:
            del name, enabled

        def __call__(self, done: int, total: int) -> None:
            marks.append((done, time.perf_counter()))
            if done >= total:  # the stream is read: what the streaming analysis needed, before figures
                streaming_kib.append(_peak_rss_kib())

    cli.Progress = TimedProgress  # the CLI looks it up at call time
    t0 = time.perf_counter()
    marks.append((0, t0))
    with open('/dev/null', 'w') as devnull:
        stdout, sys.stdout = sys.stdout, devnull
        try:
            code = cli.main([bag, '--out', out, '--quiet'])
        finally:
            sys.stdout = stdout
    _report(marks, {'wall_s': time.perf_counter() - t0, 'code': code, 'streaming_kib': streaming_kib[-1]})
    return code


def _run_baseline(bag: str) -> int:
    """A plain rosbags AnyReader loop: deserialize every message, nothing else."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    marks: list[tuple[int, float]] = []
    t0 = time.perf_counter()
    marks.append((0, t0))
    n = 0
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        deserialize = reader.deserialize
        for conn, _, data in reader.messages():
            deserialize(data, conn.msgtype)
            n += 1
            if n % _PROGRESS_EVERY == 0:
                marks.append((n, time.perf_counter()))
    marks.append((n, time.perf_counter()))
    _report(marks, {'wall_s': time.perf_counter() - t0, 'code': 0, 'streaming_kib': _peak_rss_kib()})
    return 0


def _measure(kind: str, bag: Path, out: Path) -> dict:
    args = [sys.executable, '-m', 'unicycle_abc_ros.bench.analysis', kind, str(bag)]
    if kind == 'analyze':
        args.append(str(out))
    proc = subprocess.run(args, capture_output=True, text=True, timeout=900, check=False)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith('RESULT ')]
    if proc.returncode != 0 or not lines:
        msg = f'{kind} on {bag} failed (exit {proc.returncode}): {proc.stderr[-2000:]}'
        raise RuntimeError(msg)
    return json.loads(lines[-1][len('RESULT ') :])


def _segment_rates(marks: list[list[float]], segments: int = 10) -> list[float]:
    """messages/s over each tenth of the messages, from (done, time) marks."""
    done = np.array([m[0] for m in marks], dtype=float)
    t = np.array([m[1] for m in marks])
    total = done[-1]
    if total <= 0 or len(done) < 3:
        return [total / max(1e-9, t[-1] - t[0])]
    edges = np.linspace(0, total, min(segments, len(done) - 1) + 1)
    te = np.interp(edges, done, t)
    pairs = zip(edges[:-1], edges[1:], te[:-1], te[1:], strict=True)
    return [float((b - a) / max(1e-9, tb - ta)) for a, b, ta, tb in pairs]


# --- the section -----------------------------------------------------------------------------------


def _simulate(seconds: float):
    from unicycle_abc_ros.sim.scenario import load_scenario
    from unicycle_abc_ros.sim.simulator import simulate

    sc = dataclasses.replace(load_scenario('paper'), duration_s=seconds)
    t0 = time.perf_counter()
    result = simulate(sc)
    return result, time.perf_counter() - t0


def bench_analysis(smoke: bool = False) -> list[Figure]:
    from unicycle_abc_ros.sim.simulator import write_bag

    # The short bag is long enough that every bounded buffer of the analysis (the decimated
    # series, the stamp indexes) is full: the growth from it to the long one is what is unbounded.
    check_s, short_s, long_s = (5.0, 5.0, 20.0) if smoke else (60.0, 600.0, 3600.0)
    with tempfile.TemporaryDirectory(prefix='bench_analysis_') as tmp:
        root = Path(tmp)
        check, _ = _simulate(check_s)
        n_check = 6 * len(check.data) + 1  # six topics per step (ground_truth among them), and the config
        t0 = time.perf_counter()
        write_bag(check, root / 'check_ref')
        ref_rate = n_check / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        write_run_bag_fast(check, root / 'check')
        fast_rate = n_check / (time.perf_counter() - t0)
        if not _same_messages(root / 'check_ref', root / 'check'):
            msg = 'the templated writer does not reproduce simulator.write_bag byte for byte'
            raise RuntimeError(msg)
        if short_s != check_s:
            write_run_bag_fast(_simulate(short_s)[0], root / 'short')
        else:
            (root / 'check').rename(root / 'short')
        long, sim_s = _simulate(long_s)
        t0 = time.perf_counter()
        n_long = write_run_bag_fast(long, root / 'long')
        gen_s = time.perf_counter() - t0
        del long
        size_mb = sum(f.stat().st_size for f in (root / 'long').glob('*.mcap')) / 2**20
        runs = {}
        for which in ('long', 'short'):  # the figure and its baseline side by side, per bag
            for kind in ('baseline', 'analyze'):
                runs[(kind, which)] = _measure(kind, root / which, root / f'out_{kind}_{which}')
    info = {'n_long': n_long, 'gen_s': gen_s, 'sim_s': sim_s, 'size_mb': size_mb, 'long_s': long_s,
            'short_s': short_s, 'check_s': check_s, 'ref_rate': ref_rate, 'fast_rate': fast_rate}  # fmt: skip
    return _figures(runs, info)


def _figures(runs: dict, info: dict) -> list[Figure]:
    rates = {k: Sample(tuple(_segment_rates(v['marks'])), 'msgs/s') for k, v in runs.items()}

    def mib(kind: str, which: str, key: str = 'maxrss_kib') -> Sample:
        return Sample((runs[(kind, which)][key] / 1024,), 'MiB')

    a, b = rates[('analyze', 'long')], rates[('baseline', 'long')]
    long_s, short_s = info['long_s'], info['short_s']
    label = f'{long_s / 3600:g} h' if long_s >= 3600 else f'{long_s:g} s'
    short = f'{short_s / 60:g} min' if short_s >= 60 else f'{short_s:g} s'
    stream_long, stream_short = mib('analyze', 'long', 'streaming_kib'), mib('analyze', 'short', 'streaming_kib')
    walls = {k: v['wall_s'] for k, v in runs.items()}
    note = (
        f'{label} bag: {info["n_long"]} messages, {info["size_mb"]:.0f} MiB (MCAP, uncompressed), simulated in '
        f'{info["sim_s"]:.1f} s, written in {info["gen_s"]:.1f} s by the templated writer; whole-process wall time: '
        f'analyze {walls[("analyze", "long")]:.1f} s (figures included), baseline {walls[("baseline", "long")]:.1f} s '
        f'({short} bag: {walls[("analyze", "short")]:.1f} s, {walls[("baseline", "short")]:.1f} s). Rates are per '
        "tenth of the messages of one pass; peak RSS is each process's own VmHWM"
    )
    return [
        Figure(f'analyze, {label} 100 Hz bag, throughput', a, 'AnyReader deserialize-only loop', b,
               'within 2× of baseline (ratio ≥ 0.5)', a.median / b.median >= 0.5, note=note),
        Figure(f'analyze, {label} bag, peak memory while streaming (before figures)', stream_long,
               f'same, {short} bag', stream_short, 'does not grow (ratio ≤ 1.1)',
               stream_long.median <= 1.1 * stream_short.median),
        Figure(f'analyze, {label} bag, peak memory of the whole CLI (figures included)', mib('analyze', 'long'),
               f'same, {short} bag', mib('analyze', 'short')),
        Figure(f'analyze, {label} bag, peak memory of the whole CLI', mib('analyze', 'long'),
               'AnyReader loop, same bag', mib('baseline', 'long')),
        Figure(f'AnyReader loop, {label} bag, peak memory', mib('baseline', 'long'), f'same, {short} bag',
               mib('baseline', 'short')),
        Figure(f'bag generation, templated CDR writer, {info["check_s"]:g} s bag',
               Sample((info['fast_rate'],), 'msgs/s'),
               'simulator.write_bag (RunBagWriter), same bag', Sample((info['ref_rate'],), 'msgs/s'),
               note=f'identical bytes (checked); on the {label} bag the templated writer ran at '
                    f'{info["n_long"] / info["gen_s"]:.3g} msgs/s'),
    ]  # fmt: skip


def helper_main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='python -m unicycle_abc_ros.bench.analysis')
    sub = p.add_subparsers(dest='role', required=True)
    a = sub.add_parser('analyze')
    a.add_argument('bag')
    a.add_argument('out')
    b = sub.add_parser('baseline')
    b.add_argument('bag')
    args = p.parse_args(argv)
    if args.role == 'analyze':
        return _run_analyze(args.bag, args.out)
    return _run_baseline(args.bag)


if __name__ == '__main__':
    sys.exit(helper_main())
