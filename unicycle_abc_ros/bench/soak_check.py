"""The soak's check of its bag against the recorder's report, from the bag's own contents
(:mod:`unicycle_abc_ros.bench.soak`): counts per topic, paired stamps, the inputs the controller used."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ['BagCheck', 'check_bag']

_MATCH_NS = 20_000_000  # a reference sample is compared with ground truth at most 20 ms older [ns]
_CLOSED = re.compile(r'closed \S+: (\d+) messages \((.*)\)')
_STREAM = re.compile(r'(\S+) \[#(\d+), gid (\w+)\] received (\d+), lost (\d+) of (\d+)')


@dataclass
class BagCheck:
    counts: dict[str, int]  # per topic, in the bag
    reported: dict[str, int]  # per topic, the recorder's closing count
    dropped_line: str  # the recorder's 'dropped: ...'
    streams: dict[str, list[tuple[str, int, int, int]]]  # topic -> (label, received, lost, numbered)
    unmatched: dict[str, int]  # content checks -> messages missing
    at_exit: int  # of those, stamps of the second controller's first and last second: a step not whole
    chunks: int
    bag_mb: float
    errors: list[float]  # true position error per reference sample [m]
    error_t: list[float]  # its time since the first reference sample [s]

    @property
    def reported_lost(self) -> int:
        return sum(lost for s in self.streams.values() for _, _, lost, _ in s)

    @property
    def ok(self) -> bool:
        return (
            'none detected' in self.dropped_line
            and self.reported_lost == 0
            and not any(self.unmatched.values())
            and self.counts == self.reported
        )


def check_bag(bag: Path, recorder_log: str, exit_ns: int = 0, start_ns: int = 0) -> BagCheck:
    from mcap.reader import make_reader

    from unicycle_abc_ros.bags import open_run
    from unicycle_abc_ros.core import integrate_unicycle, tracking_error

    m = _CLOSED.search(recorder_log)
    reported = {t: int(n) for t, n in (item.rsplit(' ', 1) for item in m.group(2).split(', '))} if m else {}
    dropped = next((line for line in recorder_log.splitlines() if 'dropped:' in line), 'no dropped line')
    streams: dict[str, list] = {}
    for line in recorder_log.splitlines():
        if 'publishers:' in line:
            for part in line.split('publishers: ', 1)[1].split('; '):
                topic, _, rest = part.partition(': ')
                streams[topic] = [
                    (f'{n} #{i}', int(r), int(lo), int(nb)) for n, i, _, r, lo, nb in _STREAM.findall(rest)
                ]
    with (bag / 'bag.mcap').open('rb') as f:
        summary = make_reader(f).get_summary()
    chunks = len(summary.chunk_indexes) if summary else 0

    odom, truth, used_odom, used_ref, ref_stamps = set(), set(), set(), set(), set()
    states, wheels = set(), set()
    gt_t, gt_pose, gt_twist, refs = [], [], [], []
    with open_run(bag, require=('odom', 'reference', 'ground_truth', 'controller_state')) as run:
        counts = {topic: s.count for topic, s in run.summary.topics.items()}
        roles = ('odom', 'reference', 'ground_truth', 'controller_state', 'wheel_speeds')
        for role, rec in run.records(roles):
            if role == 'odom':
                odom.add(rec.stamp_ns // 1000)
            elif role == 'ground_truth':
                truth.add(rec.stamp_ns // 1000)
                gt_t.append(rec.stamp_ns)
                gt_pose.append(rec.pose)
                gt_twist.append(rec.twist)
            elif role == 'reference':
                ref_stamps.add(rec.stamp_ns // 1000)
                refs.append(rec)
            elif role == 'controller_state':
                states.add(rec.stamp_ns // 1000)
                for stamp, into in ((rec.state.odom_stamp, used_odom), (rec.state.reference_stamp, used_ref)):
                    if stamp > 0:
                        into.add(int(round(stamp * 1e6)))  # [us]: a float of epoch seconds keeps ~0.2 us
            else:
                wheels.add(rec.stamp_ns // 1000)

    def between(a: set[int], b: set[int]) -> tuple[int, int]:
        return (max(min(a), min(b)), min(max(a), max(b))) if a and b else (0, -1)

    def missing(used: set[int], have: set[int]) -> int:
        lo, hi = (min(have), max(have)) if have else (0, -1)
        return sum(1 for s in used if lo <= s <= hi and s not in have and s - 1 not in have and s + 1 not in have)

    lo, hi = between(odom, truth)
    lo2, hi2 = between(states, wheels)
    # A publisher that exits may take its last step's messages with it, unacknowledged: beyond any
    # subscriber's sequence numbers. One that starts may send its first step before the recorder's
    # reader of each topic has matched it (DDS matches topic by topic; a volatile sample sent before
    # the match is never delivered), before its first recorded sequence number. Stamps of the second
    # controller's first and last second are set apart.
    exit_us, start_us = exit_ns // 1000, start_ns // 1000
    last_step = {
        s
        for s in states ^ wheels
        if (exit_ns and exit_us - 1_500_000 <= s <= exit_us + 500_000)
        or (start_ns and start_us - 500_000 <= s <= start_us + 1_500_000)
    }
    unmatched = {
        'odom without its ground_truth': sum(1 for s in odom if lo <= s <= hi and s not in truth),
        'ground_truth without its odom': sum(1 for s in truth if lo <= s <= hi and s not in odom),
        'controller_state without its wheel_speeds': sum(
            1 for s in states if lo2 <= s <= hi2 and s not in wheels and s not in last_step
        ),
        'wheel_speeds without its controller_state': sum(
            1 for s in wheels if lo2 <= s <= hi2 and s not in states and s not in last_step
        ),
        'odom the controller used, not in the bag': missing(used_odom, odom),
        'reference the controller used, not in the bag': missing(used_ref, ref_stamps),
    }

    order = np.argsort(gt_t)
    gt_ns = np.asarray(gt_t, dtype=np.int64)[order]
    errors, error_t = [], []
    t_first = refs[0].stamp_ns if refs else 0
    for ref in refs:
        k = int(np.searchsorted(gt_ns, ref.stamp_ns, side='right')) - 1
        if k < 0 or ref.stamp_ns - gt_ns[k] > _MATCH_NS:
            continue
        j = order[k]
        pose = integrate_unicycle(gt_pose[j], gt_twist[j], (ref.stamp_ns - int(gt_ns[k])) * 1e-9)
        e = tracking_error(pose, ref.pose)
        errors.append(math.hypot(e.x_e, e.y_e))
        error_t.append((ref.stamp_ns - t_first) * 1e-9)
    size = sum(p.stat().st_size for p in bag.iterdir()) / 2**20
    return BagCheck(counts, reported, dropped, streams, unmatched, len(last_step), chunks, size, errors, error_t)


# --- figures ---------------------------------------------------------------------------------------------
