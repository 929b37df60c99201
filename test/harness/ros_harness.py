"""Helpers for tests that start nodes: isolated DDS environments and node processes ended by PID.

Every process gets its own ``ROS_DOMAIN_ID``, ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and
the project's Fast DDS profile (loopback UDPv4 + SHM only), so no packet leaves the machine
(see :mod:`unicycle_abc_ros.dds`).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

from unicycle_abc_ros import dds
from unicycle_abc_ros.dds import DomainLease, acquire_domain_id
from unicycle_abc_ros.processes import ChildProcess

REPO = Path(__file__).resolve().parents[2]
DDS_PROFILE = dds.profile_path()
BIN = Path(sys.executable).parent

# Domain ids in use are held under an exclusive flock, so two suites (or a suite and a
# benchmark) running at once on this machine never share a domain.
_leases: dict[int, DomainLease] = {}


def next_domain_id() -> int:
    """A domain id that no other process of this machine holds; held until :func:`release_domain_id`."""
    lease = acquire_domain_id(skip=set(_leases))
    _leases[lease.domain_id] = lease
    return lease.domain_id


def release_domain_id(domain: int) -> None:
    lease = _leases.pop(domain, None)
    if lease is not None:
        lease.release()


def ros_env(domain_id: int, **extra: str) -> dict[str, str]:
    return dds.ros_env(domain_id, **extra)


def executable(name: str) -> str:
    """Path of an installed console script of this package (what ``ros2 run`` would start)."""
    path = BIN / name
    if not path.exists():
        msg = f'{path} is not installed; run `make test`, which installs the package into .venv'
        raise FileNotFoundError(msg)
    return str(path)


class NodeProcess(ChildProcess):
    """An installed executable of this package started as its own process, ended by PID (SIGINT, then SIGKILL)."""

    def __init__(self, name: str, args: list[str], env: dict[str, str], log_dir: Path) -> None:
        super().__init__(name, [executable(name), *args], env, log_dir / f'{name}-{time.monotonic_ns()}.log')


def wait_until(
    pred: Callable[[], bool], timeout: float, step: float = 0.05, spin: Callable[[], None] | None = None
) -> bool:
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
