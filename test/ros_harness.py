"""Helpers for tests that start nodes: isolated DDS environments and node processes ended by PID.

Every process gets its own ``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and
the project's Fast DDS profile (loopback UDPv4 + SHM only), so no packet leaves the machine.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import tempfile
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DDS_PROFILE = REPO / 'config' / 'fastdds_localhost.xml'
BIN = Path(sys.executable).parent

# Domain ids 1..100. Each one in use is held under an exclusive flock, so two suites (or a suite
# and a benchmark) running at once on this machine never share a domain.
_domain_ids = itertools.count((os.getpid() % 50) * 2)
_LOCK_DIR = Path(tempfile.gettempdir()) / 'unicycle_abc_ros_domain_locks'
_held: dict[int, object] = {}


def next_domain_id() -> int:
    """A domain id that no other process of this machine holds; held until :func:`release_domain_id`."""
    _LOCK_DIR.mkdir(exist_ok=True)
    start = next(_domain_ids)
    for i in range(100):
        domain = 1 + (start + i) % 100
        if domain in _held:
            continue
        handle = (_LOCK_DIR / f'{domain}.lock').open('w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        _held[domain] = handle
        return domain
    msg = 'all ROS domain ids 1..100 are held by other test processes on this machine'
    raise RuntimeError(msg)


def release_domain_id(domain: int) -> None:
    handle = _held.pop(domain, None)
    if handle is not None:
        handle.close()  # closing drops the flock


def ros_env(domain_id: int, **extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        ROS_DOMAIN_ID=str(domain_id),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        FASTDDS_DEFAULT_PROFILES_FILE=str(DDS_PROFILE),
        # Jazzy ships Fast DDS 2.14, which reads only the FASTRTPS_ name of this variable.
        FASTRTPS_DEFAULT_PROFILES_FILE=str(DDS_PROFILE),
        RMW_IMPLEMENTATION='rmw_fastrtps_cpp',
        PYTHONUNBUFFERED='1',
    )
    env.update(extra)
    return env


def executable(name: str) -> str:
    """Path of an installed console script of this package (what ``ros2 run`` would start)."""
    path = BIN / name
    if not path.exists():
        msg = f'{path} is not installed; run `make test`, which installs the package into .venv'
        raise FileNotFoundError(msg)
    return str(path)


class NodeProcess:
    """A node started as its own process. ``stop()`` ends it by PID: SIGINT, then SIGKILL."""

    def __init__(self, name: str, args: list[str], env: dict[str, str], log_dir: Path) -> None:
        self.name = name
        self.log_path = log_dir / f'{name}-{time.monotonic_ns()}.log'
        self._log = self.log_path.open('wb')
        self.proc = subprocess.Popen(
            [executable(name), *args],
            env=env,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def send_signal(self, sig: int) -> None:
        if self.alive():
            os.kill(self.proc.pid, sig)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 10.0) -> int:
        """End the process and return its exit code; escalates to SIGKILL after ``timeout``."""
        if self.alive():
            os.kill(self.proc.pid, sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10.0)
        self._log.close()
        return self.proc.returncode

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors='replace')


def wait_until(pred: Callable[[], bool], timeout: float, step: float = 0.05, spin: Callable[[], None] | None = None) -> bool:
    """Poll ``pred`` until it is true or ``timeout`` [s] passes; ``spin`` runs between polls."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        if spin is not None:
            spin()
        else:
            time.sleep(step)
    return pred()
