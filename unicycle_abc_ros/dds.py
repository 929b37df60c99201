"""The DDS environment every process of ours runs in: loopback-only Fast DDS, a private domain.

Used by the demo, the benchmarks and the tests, so that DDS traffic never leaves this machine
and two runs on one machine never share a ``ROS_DOMAIN_ID``. Standard library only.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import tempfile
from pathlib import Path
from typing import IO

from unicycle_abc_ros.paths import config_file

__all__ = ['EXIT_WITH_PARENT', 'DomainLease', 'acquire_domain_id', 'profile_path', 'ros_env']

#: Environment variable: ``1`` makes a node exit cleanly once its parent process is gone.
EXIT_WITH_PARENT = 'UNICYCLE_ABC_EXIT_WITH_PARENT'
_LOCK_DIR = Path(tempfile.gettempdir()) / 'unicycle_abc_ros_domain_locks'
_start = itertools.count((os.getpid() % 50) * 2)


def profile_path() -> Path:
    """``config/fastdds_localhost.xml``: builtin transports off, UDPv4 on 127.0.0.1, SHM."""
    return config_file('fastdds_localhost.xml')


def ros_env(
    domain_id: int, base: dict[str, str] | None = None, *, keep_user_choices: bool = False, **extra: str
) -> dict[str, str]:
    """An environment for a node process on ``domain_id`` whose DDS traffic stays on this machine.

    ``keep_user_choices`` (the demo and the soak, which a user starts): a discovery range, a Fast DDS
    profile or an RMW that ``base`` (default: this process's environment) already names is kept.
    """
    env = dict(os.environ if base is None else base)
    profile = profile_path()
    chosen = {
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
    }
    if profile.is_file():  # an install without config/ has no profile to point to
        # Jazzy ships Fast DDS 2.14, which reads only the FASTRTPS_ name of this variable.
        chosen.update(FASTDDS_DEFAULT_PROFILES_FILE=str(profile), FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))
    for key, value in chosen.items():
        if keep_user_choices:
            env.setdefault(key, value)
        else:
            env[key] = value
    env.update(
        ROS_DOMAIN_ID=str(domain_id),
        PYTHONUNBUFFERED='1',
        # A node started by one of our harnesses ends when that parent dies (see ros.spin_node):
        # an orphan would keep the domain busy, unseen, after the lease on it was released.
        **{EXIT_WITH_PARENT: '1'},
    )
    env.update(extra)
    return env


class DomainLease:
    """A domain id held under an exclusive flock until :meth:`release` (or process exit)."""

    def __init__(self, domain_id: int, handle: IO[str]) -> None:
        self.domain_id = domain_id
        self._handle: IO[str] | None = handle

    def release(self) -> None:
        if self._handle is not None:
            self._handle.close()  # closing drops the flock
            self._handle = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def acquire_domain_id(skip: set[int] | frozenset[int] = frozenset()) -> DomainLease:
    """A ROS domain id in 1..100 that no other process on this machine holds."""
    _LOCK_DIR.mkdir(exist_ok=True)
    first = next(_start)
    for i in range(100):
        domain = 1 + (first + i) % 100
        if domain in skip:
            continue
        handle = (_LOCK_DIR / f'{domain}.lock').open('w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        return DomainLease(domain, handle)
    msg = 'all ROS domain ids 1..100 are held by other processes on this machine'
    raise RuntimeError(msg)
