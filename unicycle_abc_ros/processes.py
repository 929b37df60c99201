"""Child processes that the demo, the soak, the benchmarks and the tests start; standard library only.

One mechanism for all of them: a process in a session of its own (a Ctrl-C in the terminal
reaches only its parent, which ends it), its output in a log file, and ended by its PID, never by
name: a signal (SIGINT, for the clean shutdown of :func:`~unicycle_abc_ros.ros.spin_node`), then
SIGKILL after a bound. The environment comes from :func:`unicycle_abc_ros.dds.ros_env`, which
also makes a node end once its parent is gone.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path

__all__ = ['ChildProcess']


class ChildProcess:
    """A started process, ended by PID: ``stop()`` sends ``sig`` (SIGINT), then SIGKILL after ``timeout``.

    Its stdout and stderr go to ``log_path``. With ``pipe``, stdout is read here instead
    (:meth:`wait_line`, :meth:`next_line`) and only stderr goes to the log; with ``stdin`` it takes
    lines from :meth:`send`.
    """

    stop_timeout_s = 10.0  # [s], default bound on each wait of stop()

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        env: dict[str, str],
        log_path: Path,
        *,
        pipe: bool = False,
        stdin: bool = False,
    ) -> None:
        self.name = name
        self.log_path = log_path
        self._log = log_path.open('wb')
        self.proc = subprocess.Popen(
            list(argv),
            env=env,
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
            stdout=subprocess.PIPE if pipe else self._log,
            stderr=self._log if pipe else subprocess.STDOUT,
            start_new_session=True,
        )
        self._buf = b''
        self._eof = False

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def send_signal(self, sig: int) -> None:
        if self.alive():
            os.kill(self.proc.pid, sig)

    def stop(self, sig: int = signal.SIGINT, timeout: float | None = None) -> int:
        """End the process and return its exit code; SIGKILL if it has not exited after ``timeout`` [s]."""
        timeout = self.stop_timeout_s if timeout is None else timeout
        if self.alive():
            os.kill(self.proc.pid, sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=max(timeout, 10.0))
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):  # a pipe the process already broke
                    stream.close()
        self._log.close()
        return self.proc.returncode

    def output(self) -> str:
        """Everything it wrote to its log so far."""
        if not self._log.closed:
            self._log.flush()
        try:
            return self.log_path.read_text(errors='replace')
        except OSError:
            return ''

    def tail(self, lines: int = 15) -> str:
        """The last ``lines`` lines of its log."""
        return '\n'.join(self.output().splitlines()[-lines:])

    # --- piped stdout and stdin ----------------------------------------------------------------

    def _fill(self, deadline: float) -> bool:
        """Read what stdout has, waiting until ``deadline`` at most; False at end of file."""
        if self._eof:
            return False
        fd = self.proc.stdout.fileno()
        ready, _, _ = select.select([fd], [], [], max(0.0, min(0.2, deadline - time.monotonic())))
        if ready:
            chunk = os.read(fd, 65536)
            if not chunk:
                self._eof = True
                return False
            self._buf += chunk
        return True

    def wait_line(self, text: str, timeout_s: float) -> bool:
        """Wait (bounded) until the process has printed ``text`` on its piped stdout."""
        deadline = time.monotonic() + timeout_s
        while text.encode() not in self._buf and time.monotonic() < deadline:
            if not self._fill(deadline):
                break
        return text.encode() in self._buf

    def next_line(self, timeout_s: float) -> str | None:
        """The next whole line not yet taken from stdout, waiting (bounded) for it; None on timeout or exit."""
        deadline = time.monotonic() + timeout_s
        while b'\n' not in self._buf and time.monotonic() < deadline:
            if not self._fill(deadline):
                break
        if b'\n' not in self._buf:
            return None
        line, self._buf = self._buf.split(b'\n', 1)
        return line.decode(errors='replace')

    def send(self, line: str) -> None:
        self.proc.stdin.write(line.encode() + b'\n')
        self.proc.stdin.flush()
