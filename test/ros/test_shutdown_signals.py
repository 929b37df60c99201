"""Every executable exits quietly with code 0 on SIGINT or SIGTERM, whenever the signal arrives.

The installed console scripts run as processes. Each test starts several instances of one
executable at once and signals each at its own moment: as soon as its handlers are in (the
imports), at a random moment of its start (imports, ``rclpy.init``, the node's construction), or
at a random moment while it runs and publishes at a high rate, some with a second signal once the
first one's shutdown has begun. The random delays come from a seed that every failure names.
Quiet means: exit code 0, and no ``Traceback``, ``RCLError`` or ``Exception`` in the output.
"""

from __future__ import annotations

import os
import re
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from ros_harness import REPO, NodeProcess, wait_until

from unicycle_abc_ros.shutdown import quiet_signals, stop_requested

FORBIDDEN = ('Traceback', 'RCLError', 'Exception')
INT, TERM = signal.SIGINT, signal.SIGTERM
BAG = REPO / 'bags' / 'reference_sim'  # 30 s of the paper loop, shipped
NODE_STOPPING = re.compile(r'\]: (SIGINT|SIGTERM): ')  # spin_node's one log line after a signal


def quiet_exit_problems(code: int | None, output: str) -> list[str]:
    """What makes an exit not quiet: a code other than 0, a traceback or an exception in the output."""
    problems = [] if code == 0 else [f'exit code {code}']
    return problems + [f'{word!r} in the output' for word in FORBIDDEN if word in output]


def handlers_installed(pid: int) -> bool:
    """Whether the process catches SIGTERM: the console script's handlers are in (no Python default does)."""
    try:
        status = Path(f'/proc/{pid}/status').read_text()
    except FileNotFoundError:
        return False
    caught = int(next(line.split()[1] for line in status.splitlines() if line.startswith('SigCgt:')), 16)
    return bool(caught >> (signal.SIGTERM - 1) & 1)


@dataclass(frozen=True)
class Shot:
    """When to signal one process: ``window`` [s] (a uniform random delay) after its handlers are
    in, or with ``running`` after its ready line; ``again``: a second signal once it is stopping."""

    sig: signal.Signals
    window: tuple[float, float] = (0.0, 0.0)
    running: bool = False
    again: signal.Signals | None = None

    def __str__(self) -> str:
        moment = 'running' if self.running else 'starting'
        again = f' then {self.again.name}' if self.again else ''
        return f'{self.sig.name}{again} {self.window[0]:g}-{self.window[1]:g} s after {moment}'


@dataclass
class Target:
    proc: NodeProcess
    shot: Shot
    at: float | None = None  # [monotonic s] when to send the first signal
    sent: list[signal.Signals] = field(default_factory=list)

    def describe(self, seed: int) -> str:
        return f'{self.proc.name} ({self.shot}, sent {[s.name for s in self.sent]}, seed {seed})'


def fire(
    targets: list[Target],
    rng: np.random.Generator,
    ready: re.Pattern[str] | None,
    stopping: re.Pattern[str],
    timeout: float,
    watch: Callable[[], None] = lambda: None,
) -> None:
    """Signal every target at its moment and wait (at most ``timeout`` [s]) until all have exited."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(t.proc.alive() for t in targets):
        watch()
        now = time.monotonic()
        for t in targets:
            if not t.proc.alive():
                continue
            if t.at is None:
                started = ready.search(t.proc.output()) if t.shot.running and ready else handlers_installed(t.proc.pid)
                if started:
                    t.at = now + rng.uniform(*t.shot.window)
            elif not t.sent and now >= t.at:
                t.proc.send_signal(t.shot.sig)
                t.sent.append(t.shot.sig)
            elif t.shot.again and len(t.sent) == 1 and stopping.search(t.proc.output()):
                t.proc.send_signal(t.shot.again)
                t.sent.append(t.shot.again)
        time.sleep(0.005)


def assert_quiet(targets: list[Target], seed: int) -> None:
    for t in targets:
        assert not t.proc.alive(), f'{t.describe(seed)} has not exited'
        wanted = 1 + (t.shot.again is not None)
        assert len(t.sent) == wanted, f'{t.describe(seed)} exited before its signals:\n{t.proc.output()[-2000:]}'
        code, out = t.proc.stop(), t.proc.log_path.read_text(errors='replace')
        problems = quiet_exit_problems(code, out)
        assert not problems, f'{t.describe(seed)}: {problems}\n{out[-3000:]}'


def stop_quietly(helpers: list[NodeProcess]) -> None:
    for h in helpers:
        code = h.stop(INT)
        out = h.log_path.read_text(errors='replace')
        assert not quiet_exit_problems(code, out), f'helper {h.name}: {quiet_exit_problems(code, out)}\n{out[-3000:]}'


def test_the_quiet_exit_check_catches_the_reported_traceback():
    # What the plant printed once on SIGINT, before spin_node kept rclpy's handlers out.
    captured = (
        'Traceback (most recent call last):\n'
        '  File "plant_node.py", line 150, in _on_timer\n'
        '    self._odom_pub.publish(msg)\n'
        "rclpy._rclpy_pybind11.RCLError: Failed to publish: publisher's context is invalid\n"
    )
    assert quiet_exit_problems(1, captured) == ['exit code 1', "'Traceback' in the output", "'RCLError' in the output"]
    assert quiet_exit_problems(-15, '') == ['exit code -15']
    assert quiet_exit_problems(0, '[INFO] [plant]: SIGINT: shutting down\n') == []


def test_quiet_signals_records_the_first_signal_and_restores_the_handlers():
    before = signal.getsignal(signal.SIGTERM)
    with quiet_signals():
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)  # a second one, during "shutdown": recorded nowhere, raises nothing
        assert wait_until(lambda: stop_requested() is not None, 1.0)
        assert stop_requested() is signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before and stop_requested() is None


_SWALLOWED = """
import os, signal, sys, time
from unicycle_abc_ros.shutdown import run_console_script

class Finalised:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(10**6):  # the handler runs in here, and its KeyboardInterrupt cannot leave __del__
            pass

def main():
    x = Finalised()
    del x
    time.sleep(10)
    print('not interrupted', flush=True)
    return 3

sys.exit(run_console_script(lambda: main, interrupt=True))
"""


def test_an_interrupt_swallowed_by_a_finaliser_is_delivered_again_quietly(tmp_path):
    # CI once: a SIGTERM landed in a finaliser during analyze's imports; Python printed "Exception
    # ignored ... Traceback ... KeyboardInterrupt" and the CLI ran to its end.
    import subprocess
    import sys

    script = tmp_path / 'swallowed.py'
    script.write_text(_SWALLOWED)
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=30, check=False)
    out = done.stdout + done.stderr
    assert done.returncode == 0, out
    assert 'Traceback' not in out and 'not interrupted' not in out, out
    assert out.splitlines() == ['interrupted'], out
    assert time.monotonic() - t0 < 8.0, 'the sleep was not interrupted'


# Per node: its arguments (``{dir}``: the test's tmp_path, ``{i}``: the instance), its ready
# line, and the helpers it needs to have something to publish (started first, ended quietly too).
PLANT_1KHZ = ('plant', ('--ros-args', '-p', 'rate_hz:=1000.0'), r'\[plant\]: plant at')
REFERENCE = ('reference', ('--ros-args', '-p', 'rate_hz:=200.0'), r'\[reference\]: circle reference')
NODES = {
    'plant': (PLANT_1KHZ[1], PLANT_1KHZ[2], ()),
    'reference': (('--ros-args', '-p', 'rate_hz:=1000.0'), REFERENCE[2], ()),
    'controller': (('--ros-args', '-p', 'rate_hz:=500.0'), r'\[controller\]: law=', (PLANT_1KHZ, REFERENCE)),
    'recorder': (('-o', '{dir}/bag{i}'), r'\[recorder\]: subscribed /odom', (PLANT_1KHZ,)),
    'player': ((str(BAG), '--rate', '4'), r'\[player\]: playing ', ()),
    'fault_injector': ((), r'\[fault_injector\]: faults from', (PLANT_1KHZ, REFERENCE)),
}
NODE_SHOTS = (
    Shot(INT),  # the first moment a handler can be in: the imports
    Shot(TERM, (0.05, 1.0)),  # somewhere in the imports, rclpy.init or the construction
    Shot(INT, (0.2, 0.8), running=True),
    Shot(TERM, (0.2, 0.8), running=True),
    Shot(TERM, (0.2, 0.8), running=True, again=INT),
)


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize('name', list(NODES))
def test_node_exits_0_quietly_on_sigint_or_sigterm_at_any_moment(name, spawn, tmp_path):
    args, ready, helper_specs = NODES[name]
    # All at once, to keep the wall time down; the mid-run shots wait for the ready line anyway.
    helpers = [spawn(helper, *helper_args) for helper, helper_args, _ in helper_specs]
    seed = time.time_ns() % 2**32
    targets = [
        Target(spawn(name, *(a.format(dir=tmp_path, i=i) for a in args)), shot) for i, shot in enumerate(NODE_SHOTS)
    ]
    fire(targets, np.random.default_rng(seed), re.compile(ready), NODE_STOPPING, timeout=40.0)
    assert_quiet(targets, seed)
    for h, (_, _, helper_ready) in zip(helpers, helper_specs):
        assert re.search(helper_ready, h.output()), f'helper {h.name} never came up:\n{h.output()[-2000:]}'
    stop_quietly(helpers)
    if name == 'recorder':  # it was recording when signalled mid-run, and closed the bag
        for t in targets[2:]:
            closed = re.search(r'closed .*: (\d+) messages', t.proc.log_path.read_text())
            assert closed and int(closed[1]) > 0, t.describe(seed)


def _children(pid: int) -> set[int]:
    found = set()
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / 'stat').read_text()
            except OSError:
                continue
            if int(stat.rsplit(')', 1)[1].split()[1]) == pid:  # field 4, after the command in parentheses
                found.add(int(entry.name))
    return found


def _running(pid: int) -> bool:
    try:
        return (Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]) != 'Z'
    except OSError:
        return False


@pytest.mark.ros
@pytest.mark.slow
def test_demo_stops_its_children_and_exits_0_quietly_on_sigint_or_sigterm(spawn):
    shots = (
        Shot(TERM, (0.3, 3.0)),  # while it starts its children
        Shot(INT, (0.2, 1.0), running=True),
        Shot(TERM, (0.2, 1.0), running=True, again=INT),
    )
    seed = time.time_ns() % 2**32
    # No --domain-id: each demo leases a free domain of its own.
    targets = [Target(spawn('demo', '--duration', '600'), shot) for shot in shots]
    children: dict[int, set[int]] = {t.proc.pid: set() for t in targets}
    scanned = [0.0]

    def watch() -> None:  # every 0.1 s: a scan of /proc costs a few ms
        if time.monotonic() - scanned[0] > 0.1:
            scanned[0] = time.monotonic()
            for t in targets:
                if t.proc.alive():
                    children[t.proc.pid] |= _children(t.proc.pid)

    try:
        fire(targets, np.random.default_rng(seed), re.compile(r'^t = ', re.M), re.compile('interrupted'), 60.0, watch)
        assert_quiet(targets, seed)
        for t in targets:
            assert 'interrupted' in t.proc.log_path.read_text(), t.describe(seed)
            left = [pid for pid in children[t.proc.pid] if _running(pid)]
            assert not left, f'{t.describe(seed)} left its children {left} running'
        assert children[targets[1].proc.pid], 'the running demo had no children'
    finally:
        for pid in set().union(*children.values()):
            if _running(pid):
                os.kill(pid, signal.SIGKILL)


@pytest.mark.ros
@pytest.mark.slow
def test_cli_exits_0_with_one_interrupted_line_on_sigint_or_sigterm(spawn, tmp_path):
    # The moments are after the handlers are in: the imports take ~0.4 s (simulate) to ~1.4 s
    # (analyze) here; simulate's 6000 s take ~7 s, analyze ~3 s, replay ~2 s in all.
    long_sim = ('--scenario', 'paper', '--duration', '6000')
    cases = [
        ('simulate', (*long_sim, '--no-bag'), Shot(INT)),
        ('simulate', (*long_sim, '--no-bag'), Shot(TERM, (0.5, 1.0))),
        ('simulate', (*long_sim, '--out', str(tmp_path / 'sim')), Shot(INT, (1.0, 2.0), again=TERM)),
        ('analyze', (str(BAG), '--out', str(tmp_path / 'an1')), Shot(TERM, (0.1, 0.5))),
        ('analyze', (str(BAG), '--out', str(tmp_path / 'an2')), Shot(INT, (1.8, 2.4))),
        ('replay', (str(BAG),), Shot(TERM, (0.9, 1.4), again=INT)),
        ('recover', (str(BAG), '--out', str(tmp_path / 'rec')), Shot(INT)),
    ]
    seed = time.time_ns() % 2**32
    targets = [Target(spawn(name, *args), shot) for name, args, shot in cases]
    fire(targets, np.random.default_rng(seed), None, re.compile('interrupted'), 40.0)
    assert_quiet(targets, seed)
    for t in targets:
        lines = t.proc.log_path.read_text().splitlines()
        assert lines and lines[-1] == 'interrupted' and lines.count('interrupted') == 1, t.describe(seed)


# --- a harness that dies -----------------------------------------------------------------------------


_PARENT = """
import subprocess, sys, time
child = subprocess.Popen(sys.argv[2:], stdout=open(sys.argv[1], 'w'), stderr=subprocess.STDOUT)
print(child.pid, flush=True)
time.sleep(600)
"""


@pytest.mark.ros
def test_node_of_a_killed_harness_closes_its_bag_and_exits_instead_of_running_on(tmp_path):
    # The harness (here a bare Python parent) is SIGKILLed, so it stops nothing: the recorder it
    # started must notice that it was re-parented, close its bag and exit, as on SIGTERM.
    import subprocess
    import sys

    from ros_harness import executable, next_domain_id, release_domain_id, ros_env

    domain = next_domain_id()
    try:
        bag = tmp_path / 'bag'
        log = tmp_path / 'recorder.log'
        parent = subprocess.Popen(
            [sys.executable, '-c', _PARENT, str(log), executable('recorder'), 'chatter', '-o', str(bag)],
            env=ros_env(domain),
            stdout=subprocess.PIPE,
            text=True,
        )
        child = int(parent.stdout.readline())
        try:
            assert wait_until(lambda: 'recording' in log.read_text(errors='replace'), 30.0), log.read_text()
            parent.kill()
            parent.wait(timeout=10)
            gone = wait_until(lambda: not Path(f'/proc/{child}').exists(), 10.0)
        finally:
            if Path(f'/proc/{child}').exists():
                os.kill(child, signal.SIGKILL)  # only if the test failed: never leave it running
        text = log.read_text(errors='replace')
        assert gone, f'the orphaned recorder is still running:\n{text[-2000:]}'
        assert 'is gone: closing the bag' in text and f'closed {bag}' in text, text[-2000:]
        assert not [p for p in FORBIDDEN if p in text], text[-2000:]
    finally:
        release_domain_id(domain)
