"""Benchmark 4: the recorder's highest loss-free rate, and bytes per message with and without zstd.

One ``recorder`` process (the installed executable, default parameters) records while a
publisher process steps the rate up: ``R`` messages/s on **each** topic of the default set
(odom, reference, cmd_vel, wheel_speeds, controller_state, plus the latched controller_config
once), then ``R`` on a single flood topic (nav_msgs/Odometry, the contract's largest message).
Each step lasts a few seconds, then the publisher pauses until the recorder is idle again.

Counting is exact and needs no clocks: the header stamp's ``sec`` field of every message carries
its step's number, so after the bag is closed each stored message is assigned to its step, and a
step is loss-free when the bag holds every message the publisher sent in it. The publisher uses
the nodes' QoS (reliable, KEEP_LAST 10) and publishes pre-serialized bytes, so that it is not the
bottleneck; it reports what it actually sent, which can fall below ``R`` at the top steps.

Baseline, same run: rosbags' plain ``Writer`` (MCAP, no DDS, no flushing) writing the same
serialized messages, read back from the recorded bag, in messages/s.
"""

from __future__ import annotations

import argparse
import json
import re
import struct
import sys
import tempfile
import time
from pathlib import Path

from unicycle_abc_ros.bench.loop import NodeProc, cpu_seconds, executable
from unicycle_abc_ros.bench.stats import Figure, Sample
from unicycle_abc_ros.dds import acquire_domain_id, ros_env

__all__ = ['bench_recorder']

DEFAULT_SET = ('odom', 'reference', 'cmd_vel', 'wheel_speeds', 'controller_state')
FLOOD = 'flood'
_LOST = re.compile(r'messages lost|lost messages')

# --- the publisher process (imports rclpy) --------------------------------------------------------


_CYCLE = 500  # distinct messages per topic, from 5 s of the paper scenario, published in turn


def _messages(topics: tuple[str, ...], steps: int) -> list[dict[str, tuple[type, list[bytes]]]]:
    """Per step: per topic its message class and ``_CYCLE`` serialized messages, stamped ``(step, t)``.

    The content is the paper scenario's, as the nodes would publish it, so that compression sees
    realistic data (identical messages would compress far better than a real run does).
    """
    import dataclasses

    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from unicycle_abc_ros.contract import CONTROLLER_STATE_FIELDS, WHEEL_JOINTS
    from unicycle_abc_ros.core.types import Pose2D, Twist2D, WheelSpeeds
    from unicycle_abc_ros.ros.conversions import (
        controller_state_msg,
        odometry_msg,
        pose_covariance,
        twist_covariance,
        twist_stamped_msg,
        wheel_joint_state,
    )
    from unicycle_abc_ros.sim.scenario import load_scenario
    from unicycle_abc_ros.sim.simulator import simulate

    sc = load_scenario('paper')
    run = simulate(dataclasses.replace(sc, duration_s=(_CYCLE - 1) / sc.rate_hz))
    pose_cov, twist_cov = pose_covariance(0.0, 0.0), twist_covariance(0.0, 0.0)
    classes = {'odom': Odometry, FLOOD: Odometry, 'reference': Odometry, 'cmd_vel': TwistStamped,
               'wheel_speeds': JointState, 'controller_state': JointState}  # fmt: skip

    def build(topic: str, k: int, stamp: Time):
        def c(name: str) -> float:
            return float(run[name][k])

        if topic in ('odom', FLOOD):
            return odometry_msg(
                Pose2D(c('x'), c('y'), c('theta')),
                Twist2D(c('v'), c('omega')),
                stamp,
                'odom',
                'base_link',
                pose_cov,
                twist_cov,
            )
        if topic == 'reference':
            ref_pose, ref_twist = Pose2D(c('x_r'), c('y_r'), c('theta_r')), Twist2D(c('v_r'), c('omega_r'))
            return odometry_msg(ref_pose, ref_twist, stamp, 'odom', 'reference_link')
        if topic == 'cmd_vel':
            return twist_stamped_msg(Twist2D(c('v'), c('omega')), stamp, 'base_link')
        if topic == 'wheel_speeds':
            return wheel_joint_state(WheelSpeeds(c('wheel_left'), c('wheel_right')), WHEEL_JOINTS, stamp)
        t_s = stamp.sec + stamp.nanosec * 1e-9
        values = {f: c(f) for f in CONTROLLER_STATE_FIELDS} | {'odom_stamp': t_s, 'reference_stamp': t_s}
        return controller_state_msg(values, stamp)

    out = []
    for step in range(1, steps + 1):
        per_topic: dict[str, tuple[type, list[bytes]]] = {t: (classes[t], []) for t in topics}
        for k in range(len(run.data)):
            stamp = Time(sec=step, nanosec=round(float(run['t'][k]) * 1e9) % 1_000_000_000)
            for t in topics:
                per_topic[t][1].append(serialize_message(build(t, k, stamp)))
        out.append(per_topic)
    return out


def _run_publisher(args: argparse.Namespace) -> int:
    """Step through ``--rates``; on each line ``go`` from stdin run the next step, print its counts."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node('bench_publisher')
    topics = DEFAULT_SET if args.set == 'default' else (FLOOD,)
    rates = [float(r) for r in args.rates.split(',')]
    per_step = _messages(topics, len(rates))
    pubs = {t: node.create_publisher(cls, t, args.depth) for t, (cls, _) in per_step[0].items()}
    if args.set == 'default':
        latched = QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
        )
        config_pub = node.create_publisher(String, 'controller_config', latched)
        config_pub.publish(String(data=json.dumps({'rate_hz': 100.0, 'source': 'bench'})))
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and not all(p.get_subscription_count() for p in pubs.values()):
        time.sleep(0.05)
    print('MATCHED' if all(p.get_subscription_count() for p in pubs.values()) else 'UNMATCHED', flush=True)
    try:
        for i, rate in enumerate(rates):
            if sys.stdin.readline().strip() != 'go':
                break
            data = [(pubs[t].publish, raws) for t, (_, raws) in per_step[i].items()]
            sent = 0
            t0 = time.perf_counter()
            end = t0 + args.step_s
            while True:
                now = time.perf_counter()
                if now >= end:
                    break
                due = int((now - t0) * rate) + 1
                # Catch up in a burst if behind: the offered rate is what counts, see the module doc.
                while sent < due:
                    k = sent % _CYCLE
                    for publish, raws in data:
                        publish(raws[k])
                    sent += 1
                wait = t0 + sent / rate - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
            elapsed = time.perf_counter() - t0
            print(json.dumps({'step': i + 1, 'rate': rate, 'sent_per_topic': sent, 'seconds': elapsed}), flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# --- the bench process (no rclpy) ------------------------------------------------------------------


def _idle_cpu_s(pid: int, seconds: float = 1.0, period_s: float = 0.25) -> float:
    """CPU [s] that ``pid`` uses per ``period_s`` while idle (its timers, graph polls, DDS threads)."""
    cpu0 = cpu_seconds(pid)
    time.sleep(seconds)
    return (cpu_seconds(pid) - cpu0) * period_s / seconds


def _wait_idle(pid: int, timeout_s: float, quiet_cpu_s: float = 0.01, period_s: float = 0.25) -> bool:
    """Wait (bounded) until ``pid`` uses less than ``quiet_cpu_s`` per ``period_s``, twice in a row.

    Give ``quiet_cpu_s`` above the process's own idle use (:func:`_idle_cpu_s`): on a loaded machine
    a recorder's idle use can exceed any fixed threshold, and the wait would run into its timeout.
    """
    deadline = time.monotonic() + timeout_s
    last, quiet = cpu_seconds(pid), 0
    while time.monotonic() < deadline:
        time.sleep(period_s)
        now = cpu_seconds(pid)
        quiet = quiet + 1 if now - last < quiet_cpu_s else 0
        last = now
        if quiet >= 2:
            return True
    return False


def _stamp_sec(data: bytes) -> int:
    # CDR: 4-byte encapsulation header, then the message's first field, header.stamp.sec (int32).
    little = data[1] == 1
    return struct.unpack_from('<i' if little else '>i', data, 4)[0]


def _bag_counts(bag: Path) -> tuple[dict[tuple[str, int], int], int, int]:
    """``{(topic, step): messages}``, the total count and the MCAP bytes of a closed bag."""
    from rosbags.rosbag2 import Reader

    counts: dict[tuple[str, int], int] = {}
    total = 0
    with Reader(bag) as reader:
        for conn, _, data in reader.messages():
            topic = conn.topic.lstrip('/')
            total += 1
            if topic == 'controller_config':
                continue
            key = (topic, _stamp_sec(data))
            counts[key] = counts.get(key, 0) + 1
    size = sum(f.stat().st_size for f in bag.glob('*.mcap'))
    return counts, total, size


class _Steps:
    """What one recorder run gave: per step, the offered rate and whether the bag holds everything."""

    def __init__(self) -> None:
        self.rows: list[dict] = []  # {set, step, rate, offered_hz, sent, stored_min, lossless}
        self.bag_total = 0
        self.bag_bytes = 0
        self.bag: Path | None = None


def _record(
    sets: list[tuple[str, list[float]]], step_s: float, root: Path, compression: str, tag: str, depth: int = 10
) -> _Steps:
    """One recorder; for each (set, rates) one publisher stepping up until the recorder reports a loss."""
    log_dir = Path(tempfile.mkdtemp(prefix=f'rec_{tag}_', dir=root))
    out = _Steps()
    out.bag = log_dir / 'bag'
    topics = [t for name, _ in sets for t in ((*DEFAULT_SET, 'controller_config') if name == 'default' else (FLOOD,))]
    sent: dict[tuple[str, int], dict] = {}
    with acquire_domain_id() as lease:  # held under flock until the recorder and the publishers ended
        env = ros_env(lease.domain_id)
        argv = [executable('recorder'), *topics, '-o', str(out.bag), '--compression', compression]
        rec = NodeProc('recorder', argv, env, log_dir)
        quiet = None  # [s per 0.25 s]: the recorder is done writing below this
        try:
            for name, rates in sets:
                mark = len(rec.log_tail(1 << 30))  # losses of an earlier set must not stop this one
                argv = [sys.executable, '-m', 'unicycle_abc_ros.bench.recorder', 'publisher', '--set', name,
                        '--rates', ','.join(f'{r:g}' for r in rates), '--step-s', str(step_s),
                        '--depth', str(depth)]  # fmt: skip
                pub = _Publisher(argv, env, log_dir, name)
                try:
                    if quiet is None:  # while the publisher starts: the recorder's own idle use, once it is up
                        deadline = time.monotonic() + 30.0
                        while 'recording' not in rec.log_tail(1 << 30) and time.monotonic() < deadline:
                            time.sleep(0.05)
                        quiet = max(0.01, 2.0 * _idle_cpu_s(rec.pid, 0.5))
                    if not pub.matched(40.0):
                        msg = f'recorder bench: the recorder never subscribed the {name} topics\n{rec.log_tail()}'
                        raise RuntimeError(msg)
                    for step, _ in enumerate(rates, start=1):
                        cpu0 = cpu_seconds(rec.pid)
                        sent[(name, step)] = pub.step(step_s + 60.0)
                        _wait_idle(rec.pid, 30.0, quiet)
                        sent[(name, step)]['recorder_cpu_s'] = cpu_seconds(rec.pid) - cpu0
                        if _LOST.search(rec.log_tail(1 << 30)[mark:]):
                            break  # the recorder saw a sequence gap: higher rates can only lose more
                finally:
                    pub.proc.stop()
            _wait_idle(rec.pid, 30.0, quiet or 0.01)
        finally:
            rec.stop(timeout=30.0)
    counts, out.bag_total, out.bag_bytes = _bag_counts(out.bag)
    for (name, step), row in sent.items():
        topics_here = DEFAULT_SET if name == 'default' else (FLOOD,)
        stored = min(counts.get((t, step), 0) for t in topics_here)
        out.rows.append(
            {
                'set': name,
                'step': step,
                'rate': row['rate'],
                'offered_hz': row['sent_per_topic'] / row['seconds'],
                'sent': row['sent_per_topic'],
                'stored_min': stored,
                'lossless': stored >= row['sent_per_topic'],
                'topics': len(topics_here),
                'cpu_us_per_msg': 1e6 * row['recorder_cpu_s'] / max(1, stored * len(topics_here)),
            }
        )
    return out


class _Publisher:
    """The publisher process: ``step`` runs its next rate step and returns what it sent."""

    def __init__(self, argv: list[str], env: dict[str, str], log_dir: Path, name: str) -> None:
        self.proc = NodeProc(f'publisher_{name}', argv, env, log_dir, pipe=True, stdin=True)

    def matched(self, timeout_s: float) -> bool:
        line = self.proc.next_line(timeout_s)
        return line == 'MATCHED'

    def step(self, timeout_s: float) -> dict:
        self.proc.send('go')
        line = self.proc.next_line(timeout_s)
        if not line:
            msg = f'recorder bench: the publisher stopped answering\n{self.proc.log_tail()}'
            raise RuntimeError(msg)
        return json.loads(line)


def _raw_writer_rate(bag: Path, root: Path, n_messages: int) -> float:
    """messages/s of rosbags' plain Writer (MCAP) writing ``bag``'s first messages again, no DDS."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    msgs = []
    with Reader(bag) as reader:
        conns = {c.id: c for c in reader.connections}
        for conn, t, data in reader.messages():
            msgs.append((conn.id, t, bytes(data)))
            if len(msgs) >= n_messages:
                break
    path = Path(tempfile.mkdtemp(dir=root)) / 'raw'
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    wconn = {
        cid: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest)
        for cid, c in conns.items()
    }
    t0 = time.perf_counter()
    for cid, t, data in msgs:
        writer.write(wconn[cid], t, data)
    writer.close()
    return len(msgs) / (time.perf_counter() - t0)


def bench_recorder(smoke: bool = False) -> list[Figure]:
    if smoke:
        rates_default, rates_flood, step_s = [100.0], [200.0], 0.5
    else:
        rates_default = [100.0, 200.0, 500.0, 1000.0, 2000.0, 3000.0, 5000.0]
        rates_flood = [500.0, 1000.0, 2000.0, 3000.0, 5000.0, 10000.0, 20000.0]
        step_s = 3.0
    with tempfile.TemporaryDirectory(prefix='bench_recorder_') as tmp:
        root = Path(tmp)
        main = _record([('default', rates_default), ('flood', rates_flood)], step_s, root, 'none', 'none')
        zstd = _record([('default', [rates_default[-1] if smoke else 500.0])], step_s, root, 'zstd', 'zstd')
        plain = _record([('default', [rates_default[-1] if smoke else 500.0])], step_s, root, 'none', 'plain')
        n_raw, rounds = (5_000, 3) if smoke else (30_000, 5)
        base = Sample(tuple(_raw_writer_rate(main.bag, root, n_raw) for _ in range(rounds)), 'msgs/s')
    return _figures(main, zstd, plain, base)


def _best(rows: list[dict], name: str) -> tuple[Sample | None, str]:
    here = [r for r in rows if r['set'] == name]
    ok = [r for r in here if r['lossless']]
    lines = '; '.join(
        f'{r["rate"]:g} Hz: sent {r["sent"]} (offered {r["offered_hz"]:.0f} Hz), stored {r["stored_min"]}'
        + ('' if r['lossless'] else ' **loss**')
        + f', recorder CPU {r["cpu_us_per_msg"]:.0f} µs/msg'
        for r in here
    )
    if not ok:
        return None, lines
    top = max(ok, key=lambda r: r['offered_hz'])
    return Sample((top['offered_hz'] * top['topics'],), 'msgs/s'), lines


def _figures(main: _Steps, zstd: _Steps, plain: _Steps, base: Sample) -> list[Figure]:
    figs = []
    for name, label in (('default', 'default topic set (5 topics at R each)'), ('flood', 'single flood topic')):
        best, lines = _best(main.rows, name)
        if best is None:
            best = Sample((0.0,), 'msgs/s')
        top = [r for r in main.rows if r['set'] == name]
        capped = bool(top) and top[-1]['lossless']
        note = f'{label} steps — {lines}'
        if capped:
            note += '; the top step was still loss-free: the bound is the step list'
        figs.append(
            Figure(f'recorder, highest loss-free rate, {label}', best, 'rosbags Writer (MCAP), no DDS', base, note=note)
        )
    bpm_z = zstd.bag_bytes / max(1, zstd.bag_total)
    bpm_n = plain.bag_bytes / max(1, plain.bag_total)
    loss = ', '.join(f'{r["rate"]:g} Hz {"loss-free" if r["lossless"] else "LOSS"}' for r in zstd.rows)
    figs.append(
        Figure(
            'recorder, bytes per message, zstd',
            Sample((bpm_z,), 'B/msg'),
            'compression none',
            Sample((bpm_n,), 'B/msg'),
            note=f'zstd run ({zstd.bag_total} messages, {zstd.bag_bytes} B): {loss}; none run: '
            f'{plain.bag_total} messages, {plain.bag_bytes} B',
        )
    )
    return figs


def helper_main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='python -m unicycle_abc_ros.bench.recorder')
    sub = p.add_subparsers(dest='role', required=True)
    pub = sub.add_parser('publisher')
    pub.add_argument('--set', choices=('default', 'flood'), required=True)
    pub.add_argument('--rates', required=True, help='comma-separated rates per topic [Hz]')
    pub.add_argument('--step-s', type=float, default=3.0)
    pub.add_argument('--depth', type=int, default=10, help="publisher history depth (the nodes' is 10)")
    args = p.parse_args(argv)
    return _run_publisher(args)


if __name__ == '__main__':
    sys.exit(helper_main())
