"""The reliability suite's harness: the suite's controller settings, process sets, their logs, figures.

:mod:`reliability_monitor` is the test's own node, which records every output of the loop. Measured
figures go to the JSON file named by ``RELIABILITY_RESULTS`` (if set), from which
``tools/render_reliability.py`` writes the table of RELIABILITY.md.
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from pathlib import Path

from ros_harness import NodeProcess, ros_env

# The limits every controller in the suite runs with: finite, so that "never over a limit" has teeth.
MAX_LINEAR, MAX_ANGULAR, MAX_WHEEL = 1.0, 2.0, 40.0  # [m/s], [rad/s], [rad/s]
LIMITS = {'limits.max_linear': MAX_LINEAR, 'limits.max_angular': MAX_ANGULAR, 'limits.max_wheel': MAX_WHEEL}
TIMEOUT_S = 0.5  # the controller's input_timeout_s (its default)
WARN_PERIOD_S = 0.5  # the controllers' warning_period_s here: the per-fault throttle [s, wall clock]
TRACKING_TOL = 0.05  # "tracking": max(|x_e|, |y_e|, |theta_e|) below this [m, rad]
HOLD_S = 0.5  # ... for this long [s]
V_R, OMEGA_R = 0.5, 0.6  # the paper's circle, which the suite's reference drives
# The controller starts with its estimates at the truth, and the robot on the reference, so that it
# tracks from t = 0 and every fault starts from tracking.
AT_TRUTH = {'estimator.v_hat0': V_R, 'estimator.omega_hat0': OMEGA_R}
#: Every controller of the suite: finite limits, estimates at the truth, a short warning throttle so
#: that each test, which lasts a second or two, sees its own warnings.
CONTROLLER = {**LIMITS, **AT_TRUTH, 'warning_period_s': WARN_PERIOD_S}


def ros_args(remap: dict[str, str] | None = None, **values: object) -> list[str]:
    """``--ros-args -r a:=b ... -p name:=value ...``; ``__`` in a name stands for ``.``."""
    out = ['--ros-args']
    for src, dst in (remap or {}).items():
        out += ['-r', f'{src}:={dst}']
    for name, val in values.items():
        if isinstance(val, bool):
            text = str(val).lower()
        elif isinstance(val, float):
            text = repr(val)
        else:
            text = str(val)
        out += ['-p', f'{name.replace("__", ".")}:={text}']
    return out


def dotted(values: dict[str, object]) -> dict[str, object]:
    """``{'limits.max_linear': 1.0}`` -> ``{'limits__max_linear': 1.0}``, for :func:`ros_args`."""
    return {k.replace('.', '__'): v for k, v in values.items()}


_PROFILE_VARIABLES = (
    'FASTDDS_DEFAULT_PROFILES_FILE',
    'FASTRTPS_DEFAULT_PROFILES_FILE',
)  # Fast DDS 2.14 reads the second


class ProcessSet:
    """Node processes on one domain, each ended by PID at :meth:`stop_all`."""

    def __init__(self, domain_id: int, log_dir: Path, profile: Path | None = None) -> None:
        self.domain_id = domain_id
        self.log_dir = log_dir
        self.procs: dict[str, NodeProcess] = {}
        self.logs: dict[str, list[Path]] = {}  # every log of a name, restarts included
        # Another Fast DDS profile for the processes than the project's (config/fastdds_localhost_udp.xml).
        self._profile = {} if profile is None else {v: str(profile) for v in _PROFILE_VARIABLES}

    def start(self, key: str, executable: str, *args: str) -> NodeProcess:
        proc = NodeProcess(executable, list(args), ros_env(self.domain_id, **self._profile), self.log_dir)
        self.procs[key] = proc
        self.logs.setdefault(key, []).append(proc.log_path)
        return proc

    def alive(self) -> tuple[NodeProcess, ...]:
        return tuple(p for p in self.procs.values() if p.alive())

    def log(self, key: str, since: float = -math.inf) -> str:
        """What the process ``key`` (all its incarnations) has written, from monotonic time ``since`` on.

        ROS log lines carry the wall clock (``[WARN] [<epoch s>] ...``); lines are kept by that stamp.
        """
        text = ''.join(p.read_text(errors='replace') for p in self.logs.get(key, []))
        if since == -math.inf:
            return text
        epoch = time.time() - (time.monotonic() - since)
        return '\n'.join(line for line in text.splitlines() if _log_time(line) >= epoch)

    def stop_all(self) -> None:
        for proc in self.procs.values():
            proc.stop()


_LOG_TIME = re.compile(r'^\[\w+\] \[(\d+\.\d+)\]')


def _log_time(line: str) -> float:
    m = _LOG_TIME.match(line)
    return float(m.group(1)) if m else -math.inf


def last_warning_epoch(log: str) -> float:
    """Wall-clock (epoch) time of the last WARN line of ``log``; -inf if none."""
    times = [_log_time(line) for line in log.splitlines() if line.startswith('[WARN]')]
    return max(times, default=-math.inf)


def warnings_naming(log: str, phrase: str) -> int:
    """How many WARN lines of ``log`` contain ``phrase``."""
    return sum(1 for line in log.splitlines() if '[WARN]' in line and phrase in line)


def throttle_bound(wall_s: float) -> int:
    """The most warnings of one fault a throttle of WARN_PERIOD_S allows in ``wall_s``, plus slack of 2."""
    return int(wall_s / WARN_PERIOD_S) + 2


# --- figures --------------------------------------------------------------------------------------


def record(row: str, *, request, fault: str, injected: str, asserted: str, figures: dict[str, object]) -> None:
    """Add one row of RELIABILITY.md to the JSON file named by RELIABILITY_RESULTS (if set); print it.

    The row names the test that produced it from pytest's ``request`` (its node id).
    """
    test = request.node.nodeid.removeprefix('test/')
    entry = {'fault': fault, 'injected': injected, 'asserted': asserted, 'test': test, 'figures': figures}
    print(f'RELIABILITY {row}: {json.dumps(figures)}')
    path = os.environ.get('RELIABILITY_RESULTS')
    if not path:
        return
    p = Path(path)
    data = json.loads(p.read_text()) if p.exists() else {}
    data[row] = entry
    p.write_text(json.dumps(data, indent=1) + '\n')  # figures keep the order the test gave them


# --- a node held by Fast DDS -----------------------------------------------------------------------

#: A node steps every 10 ms; a silence this long in its stamps means its one thread was held.
BLOCKED_S = 0.5
HELD_EARLY_S = 0.1


def _block(stamps: list[float], t0: float, t1: float) -> tuple[float, float] | None:
    """The longest silence over BLOCKED_S in ``stamps`` (s, one node's output) from about ``t0`` to ``(t0, t1]``.

    It may begin up to HELD_EARLY_S before ``t0``: a node can be held from just before the kill that
    ``t0`` marks. An older silence is something else (the monitor not yet hearing a restarted node).

    Fast DDS's shared-memory transport can hold a publishing thread for 1-2.5 s around the death of a peer killed by
    SIGKILL (4 of 76 runs here; see RELIABILITY.md). The node cannot act while it is
    held, so the tests measure such a block, report it, and assert what the node does once freed.
    """
    ts = sorted(t for t in stamps if t <= t1)
    gaps = [
        (b - a, a, b)
        for a, b in zip(ts, ts[1:], strict=False)
        if b - a > BLOCKED_S and b > t0 and a >= t0 - HELD_EARLY_S
    ]
    return max(gaps)[1:] if gaps else None


def acted_in_time(stamps: list[float], t_from: float, t_acted: float, bound_s: float, what: str) -> float:
    """Assert that a node acted (braked, stopped) at ``t_acted`` within ``bound_s`` of ``t_from``, or,
    if Fast DDS held it meanwhile (see :func:`_block`), at its first step once free. Returns the held time [s]."""
    block = _block(stamps, t_from, t_acted)
    if block is None:
        assert t_acted - t_from < bound_s, f'{what} {t_acted - t_from:.3f} s after {t_from:.3f} s'
        return 0.0
    assert t_acted == block[1], f'held from {block[0]:.3f} to {block[1]:.3f} s, {what} at {t_acted:.3f} s'
    return block[1] - block[0]
