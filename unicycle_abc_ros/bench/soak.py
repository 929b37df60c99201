"""``make soak MINUTES=60``: the live loop for a long time, its memory and CPU, and the recorder's loss report checked.

``python -m unicycle_abc_ros.bench.soak --minutes M --out RELIABILITY.md [--intrude-at-s 35]``

plant, reference, controller and recorder run as processes on the wall clock (the paper's
scenario, 100 Hz), on a free ``ROS_DOMAIN_ID`` with the project's loopback Fast DDS profile, as
``make demo --real-time`` starts them. Every ``--sample-s`` the driver reads each process's RSS
(``/proc/<pid>/status``) and CPU time (``/proc/<pid>/stat``). With ``--intrude-at-s`` a second
``controller`` process, same node name, runs for ``--intrude-for-s`` on the same domain.

At the end every process is ended by PID (SIGINT, SIGKILL after a bound) and the bag is checked
against the recorder's report, from the bag's own contents: the recorder's count per topic equals
the bag's; every odom stamp has its ground_truth (both come from the plant's step) and every
controller_state stamp its wheel_speeds (both from the controller's step), so a message lost on
one of them shows as an unmatched stamp; and every odom and reference message the controller
used (``controller_state.odom_stamp``, ``reference_stamp``) is in the bag. The steady-state error
is the true position error (``ground_truth`` against ``reference``), RMS per window, from ``--settle-s``
on, outside the intrusion and ``--settle-s`` after it. Memory growth is reported, not judged.

The figures replace the text between ``<!-- soak:begin -->`` and ``<!-- soak:end -->`` in ``--out``
(appended if absent). Exit code 1: a loss reported or found in the bag, or the loop broke."""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from unicycle_abc_ros.bench.soak_check import BagCheck, check_bag

__all__ = ['BEGIN', 'END', 'main', 'parser', 'run', 'write_section']

BEGIN, END = '<!-- soak:begin -->', '<!-- soak:end -->'
_HEADING = '## Soak: the live loop for an hour'
_PAGE = os.sysconf('SC_PAGE_SIZE')
_TICK = os.sysconf('SC_CLK_TCK')
_LOOP = ('plant', 'reference', 'controller')
_WINDOW_S = 60.0  # steady-state RMS windows [s]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='soak', description=__doc__.split('\n\n')[0])
    p.add_argument('--minutes', type=float, default=60.0, help='loop time to run [min]')
    p.add_argument('--out', type=Path, help='markdown file whose soak section to (re)write, e.g. RELIABILITY.md')
    p.add_argument('--work', type=Path, help='directory for the bag and the logs (default: a new temporary one)')
    p.add_argument('--sample-s', type=float, default=10.0, help='RSS and CPU sampling period [s]')
    p.add_argument('--intrude-at-s', type=float, default=35.0, help='start a second controller then [s]; < 0: none')
    p.add_argument('--intrude-for-s', type=float, default=5.0, help='how long the second controller runs [s]')
    p.add_argument(
        '--settle-s',
        type=float,
        default=30.0,
        help='steady state from this long after the start and after the intrusion [s]',
    )
    p.add_argument('--keep-bag', action='store_true', help='keep the bag (it is deleted after the checks otherwise)')
    return p


# --- processes ----------------------------------------------------------------------------------


@dataclass
class Sample:
    t_s: float  # [s] since the loop started
    rss_kb: dict[str, int]
    cpu_s: dict[str, float]


def rss_kb(pid: int) -> int:
    """Resident set size of ``pid`` [kB] (VmRSS)."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    return 0


def cpu_s(pid: int) -> float:
    """User + system CPU time of ``pid`` [s]."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICK  # utime, stime (fields 14, 15 of stat)


@dataclass
class Run:
    samples: list[Sample] = field(default_factory=list)
    intrusion: tuple[float, float] | None = None  # [s] since start
    intrusion_start_ns: int = 0  # [ns], wall clock (the clock of the stamps) when the second controller started
    intrusion_end_ns: int = 0  # [ns], the same when it stopped
    wall_s: float = 0.0
    recorder_log: str = ''
    bag: Path | None = None
    error: str = ''


def _loop(args: argparse.Namespace, work: Path) -> Run:
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    from unicycle_abc_ros.contract import DEFAULT_RECORD_TOPICS, TOPIC_CONTROLLER_CONFIG, TOPIC_REFERENCE
    from unicycle_abc_ros.ros import demo
    from unicycle_abc_ros.shutdown import stop_requested

    for key, val in demo.child_env(0).items():  # this process is a participant too: local only
        if key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE'):
            os.environ.setdefault(key, val)
    domain_id, lease = demo.find_free_domain_id()
    env = demo.child_env(domain_id)
    scenario = demo.demo_scenario(argparse.Namespace(scenario=None, base=None, law=None))
    plant, reference, controller = demo.loop_processes(argparse.Namespace(real_time=True), 2, scenario)
    bag = work / 'bag'
    recorder = demo.ProcessSpec(
        'recorder', ['-o', str(bag), '--compression', 'zstd', '--ros-args', '-p', 'use_sim_time:=false']
    )
    out = Run(bag=bag)
    children: dict[str, demo.ChildProcess] = {}
    intruder = None
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = Node('soak_driver', context=ctx)
        configs: list[str] = []
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(String, TOPIC_CONTROLLER_CONFIG, lambda m: configs.append(m.data), latched)
        from rclpy.executors import SingleThreadedExecutor

        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)

        def wait(pred, what: str, timeout: float = 90.0) -> None:
            stopped = lambda: RuntimeError(f'stopped by {stop_requested().name}')  # noqa: E731
            demo.wait_for(ex, list(children.values()), pred, timeout, what, stopped=stopped)

        # As the demo on the wall clock: the reference last, once the recorder listens to the rest.
        for spec in (controller, recorder, plant):
            children[spec.name] = demo.ChildProcess(spec, env, work)
        wait(lambda: bool(configs), 'the controller to come up')
        topics = [t for t in DEFAULT_RECORD_TOPICS if t != TOPIC_REFERENCE]
        wait(lambda: demo.recorder_subscribed(node, topics), 'the recorder to subscribe')
        children['reference'] = demo.ChildProcess(reference, env, work)
        t0 = time.monotonic()
        end = t0 + 60.0 * args.minutes
        next_sample = next_progress = t0
        intrude_at = t0 + args.intrude_at_s if args.intrude_at_s >= 0 else math.inf
        intrude_until = math.inf
        intruder_dir = work / 'intruder'
        intruder_dir.mkdir(exist_ok=True)
        while time.monotonic() < end:
            if stop_requested() is not None:  # Ctrl-C: check what ran so far
                out.error = f'stopped by {stop_requested().name} after {(time.monotonic() - t0) / 60:.1f} min'
                break
            now = time.monotonic()
            if intruder is None and now >= intrude_at:
                intruder = demo.ChildProcess(controller, env, intruder_dir)  # same node name: `controller`
                out.intrusion_start_ns = time.time_ns()
                intrude_until = now + args.intrude_for_s
            if intruder is not None and out.intrusion is None and now >= intrude_until:
                intruder.stop()
                out.intrusion = (intrude_at - t0, time.monotonic() - t0)
                out.intrusion_end_ns = time.time_ns()
            if now >= next_sample:
                pids = {name: c.proc.pid for name, c in children.items()}
                out.samples.append(
                    Sample(now - t0, {n: rss_kb(p) for n, p in pids.items()}, {n: cpu_s(p) for n, p in pids.items()})
                )
                next_sample += args.sample_s
                if now >= next_progress:  # a line a minute: where it is, and each process's RSS
                    rss = ', '.join(f'{n} {kb / 1024:.1f}' for n, kb in out.samples[-1].rss_kb.items())
                    print(f'soak: {(now - t0) / 60:5.1f} / {args.minutes:g} min, RSS [MB]: {rss}', flush=True)
                    next_progress += 60.0
            for child in children.values():
                if not child.alive():
                    msg = f'{child.name} exited with {child.proc.returncode}:\n{child.tail()}'
                    raise RuntimeError(msg)
            ex.spin_once(timeout_sec=min(0.5, max(0.0, min(next_sample, end) - time.monotonic())))
        out.wall_s = time.monotonic() - t0
    except RuntimeError as err:
        out.error = str(err)
    finally:
        if intruder is not None:
            intruder.stop()
        for name in _LOOP:  # the loop first, then the recorder once it has drained
            if name in children:
                children[name].stop()
        time.sleep(0.5)
        if 'recorder' in children:
            children['recorder'].stop(timeout=60.0)  # closing an hour's bag writes its whole index
            out.recorder_log = children['recorder'].log_path.read_text(errors='replace')
        rclpy.try_shutdown(context=ctx)
        if lease is not None:
            lease.release()
    return out


# --- the checks ----------------------------------------------------------------------------------------


def _slope_per_h(t_s: Sequence[float], y: Sequence[float]) -> float:
    """Least-squares slope of ``y`` against ``t_s``, per hour."""
    if len(t_s) < 2:
        return math.nan
    return float(np.polyfit(np.asarray(t_s), np.asarray(y, dtype=float), 1)[0]) * 3600.0


def figures(run: Run, check: BagCheck | None, args: argparse.Namespace) -> list[str]:
    """The markdown lines of the section (between the markers)."""
    from unicycle_abc_ros.bench.__main__ import machine

    lines = [
        f'`make soak MINUTES={args.minutes:g}` on {datetime.now(UTC):%Y-%m-%d %H:%M} UTC: '
        f'{run.wall_s / 60:.1f} min of the live loop (paper scenario, wall clock, 100 Hz; plant, reference, '
        'controller and recorder as processes, the recorder with zstd); ' + machine() + '.',
        '',
    ]
    if run.error:
        lines += [f'**The run broke:** {run.error.splitlines()[0]}', '']
    if run.intrusion:
        a, b = run.intrusion
        lines += [f'intrusion: a second `controller` process (same node name) from {a:.0f} s to {b:.0f} s.', '']
    end_s = run.samples[-1].t_s if run.samples else 0.0
    warm = min(max(args.settle_s, args.sample_s), 0.5 * end_s)  # a short run: its second half
    steady = [s for s in run.samples if s.t_s >= warm] or run.samples
    if steady:
        lines += [
            '| process | RSS after warm-up [MB] | RSS at the end [MB] | growth, fitted [MB/h] | CPU [% of a core] |',
            '|---|---|---|---|---|',
        ]
        first, last = steady[0], steady[-1]
        span = max(last.t_s - first.t_s, 1e-9)
        for name in ('plant', 'reference', 'controller', 'recorder'):
            if name not in first.rss_kb:
                continue
            t = [s.t_s for s in steady if name in s.rss_kb]
            mb = [s.rss_kb[name] / 1024 for s in steady if name in s.rss_kb]
            cpu = 100 * (last.cpu_s[name] - first.cpu_s[name]) / span
            lines.append(f'| {name} | {mb[0]:.1f} | {mb[-1]:.1f} | {_slope_per_h(t, mb):+.2f} | {cpu:.1f} |')
        growth = {n: (last.rss_kb[n] - first.rss_kb[n]) / 1024 for n in ('plant', 'controller') if n in first.rss_kb}
        verdict = ', '.join(f'{n} {g:+.2f} MB' for n, g in growth.items())
        met = all(g < 1.0 for g in growth.values())
        lines += [
            '',
            f'RSS sampled every {args.sample_s:g} s from {warm:g} s on; growth is the least-squares slope. '
            f'Target, plant and controller grow by less than 1 MB over the run: {verdict} '
            f'({"met" if met else "NOT met"}).',
        ]
        if check is not None and check.chunks:
            rec = [s.rss_kb['recorder'] / 1024 for s in steady]
            per_h = _slope_per_h([s.t_s for s in steady], rec)
            rate = check.chunks / max(run.wall_s, 1e-9) * 3600
            lines.append(
                f'The recorder closed {check.chunks} MCAP chunks ({rate:.0f}/h, one per flush_interval_s); its '
                f'writer keeps one chunk index per chunk until the bag is closed: {1024 * per_h / rate:.2f} kB per '
                f'chunk at the growth measured. Bag: {check.bag_mb:.0f} MiB.'
            )
        lines.append('')
    if check is not None:
        total = sum(check.counts.values())
        lines += [
            f'**Losses: the recorder reported lost {check.reported_lost}** ({check.dropped_line.split("]: ", 1)[-1]}); '
            f'{total} messages in the bag, {"equal to" if check.counts == check.reported else "NOT equal to"} '
            'its count per topic. Per publisher, as the recorder saw them:',
            '',
        ]
        for topic, rows in check.streams.items():
            lines.append(
                f'- `{topic}`: ' + '; '.join(f'{lab} received {r}, lost {lo} of {n}' for lab, r, lo, n in rows)
            )
        found = ', '.join(f'{k} {v}' for k, v in check.unmatched.items())
        lines += ['', f"From the bag's own contents: {found}."]
        if check.at_exit:
            lines.append(
                f"Apart: {check.at_exit} controller_state/wheel_speeds of the second controller's first or "
                'last step without its pair (sent before the recorder matched it, or it exited before '
                "delivering the whole step: no subscriber sees a loss outside a publisher's received messages)."
            )
        lines.append('')
        lines += _error_lines(run, check, args)
    return lines


def _error_lines(run: Run, check: BagCheck, args: argparse.Namespace) -> list[str]:
    t = np.asarray(check.error_t)
    e = np.asarray(check.errors)
    keep = t >= args.settle_s
    if run.intrusion:
        a, b = run.intrusion
        keep &= ~((t >= a - 1.0) & (t < b + args.settle_s))
    if not keep.any():
        return ['Steady-state error: the run is too short for one.']
    rms = float(np.sqrt(np.mean(e[keep] ** 2)))
    windows = []
    for w0 in np.arange(0.0, t[-1] + 1e-9, _WINDOW_S):
        sel = keep & (t >= w0) & (t < w0 + _WINDOW_S)
        if sel.sum() > 0.5 * _WINDOW_S * 100 * 0.5:  # at least half a window of samples
            windows.append((w0, float(np.sqrt(np.mean(e[sel] ** 2)))))
    out = [
        f'**Steady-state position error (true: ground_truth against reference), RMS: {1e3 * rms:.3f} mm** over '
        f'{int(keep.sum())} samples from {args.settle_s:g} s on'
        + (', outside the intrusion and the settle time after it' if run.intrusion else '')
        + f'; max {1e3 * float(e[keep].max()):.3f} mm.',
    ]
    if windows:
        first, last = windows[0], windows[-1]
        out.append(
            f'Per minute: first steady minute ({first[0] / 60:.0f}) {1e3 * first[1]:.3f} mm, last ({last[0] / 60:.0f}) '
            f'{1e3 * last[1]:.3f} mm, range {1e3 * min(w for _, w in windows):.3f}–{1e3 * max(w for _, w in windows):.3f} mm.'
        )
    return out


def write_section(path: Path, lines: list[str]) -> None:
    """Replace the text between the soak markers of ``path`` (append a section if there is none)."""
    text = path.read_text() if path.exists() else ''
    body = '\n'.join([BEGIN, *lines, END])
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        text = head + body + rest.split(END, 1)[1]
    else:
        text = (
            text.rstrip('\n')
            + f'\n\n{_HEADING}\n\n'
            + (
                'Written by `make soak` (`unicycle_abc_ros/bench/soak.py`), which replaces the text between the markers.\n\n'
            )
            + body
            + '\n'
        )
    path.write_text(text)


def run(args: argparse.Namespace) -> int:
    work = args.work or Path(tempfile.mkdtemp(prefix='soak_'))
    work.mkdir(parents=True, exist_ok=True)
    print(f'soak: {args.minutes:g} min, logs and bag in {work}', flush=True)
    result = _loop(args, work)
    check = None
    if result.bag is not None and (result.bag / 'metadata.yaml').exists():
        print('soak: checking the bag ...', flush=True)
        check = check_bag(result.bag, result.recorder_log, result.intrusion_end_ns, result.intrusion_start_ns)
    lines = figures(result, check, args)
    print('\n'.join(lines), flush=True)
    if args.out is not None:
        write_section(args.out, lines)
    if check is not None and not args.keep_bag:
        for p in result.bag.iterdir():
            p.unlink()
        result.bag.rmdir()
    return 0 if check is not None and check.ok and not result.error else 1


def main(argv: list[str] | None = None) -> int:
    from unicycle_abc_ros.shutdown import quiet_signals

    with quiet_signals():
        return run(parser().parse_args(argv))


if __name__ == '__main__':
    raise SystemExit(main())
