"""Quiet, orderly exit on SIGINT and SIGTERM for every executable of the package; stdlib only.

rclpy's own handlers shut the context down from the signal, asynchronously, so a timer callback
that is half way through ``publish`` raises ``RCLError: ... context is invalid``; Python's
defaults raise ``KeyboardInterrupt`` wherever the interpreter happens to be (SIGINT) or kill the
process with -15 and no clean-up at all (SIGTERM). Instead, while :func:`quiet_signals` is
active, both signals only record that a stop was asked for (:func:`stop_requested`): a node's
spin loop checks that between callbacks, then destroys the node and shuts rclpy down. For the
CLIs, whose work is one long computation with no loop to check in, ``interrupt=True`` also raises
``KeyboardInterrupt`` on the first signal, once; a second signal during the clean-up is ignored.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType

__all__ = ['SIGNALS', 'install_quiet_signals', 'quiet_signals', 'run_console_script', 'stop_requested']

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _State:
    """Signal handlers are process-wide, so is this: the mode and first signal of the active quiet_signals()."""

    active: bool = False
    interrupt: bool = False
    received: signal.Signals | None = None
    redeliver: bool = False  # the first signal's KeyboardInterrupt was swallowed: raise it again


_STATE = _State()


def stop_requested() -> signal.Signals | None:
    """The first SIGINT/SIGTERM received while :func:`quiet_signals` is active, else ``None``."""
    return _STATE.received


def _handler(signum: int, frame: FrameType | None) -> None:
    if _STATE.received is not None and not _STATE.redeliver:
        return  # a second signal: the first one's clean-up is under way
    _STATE.redeliver = False
    _STATE.received = _STATE.received or signal.Signals(signum)
    if _STATE.interrupt:
        raise KeyboardInterrupt


_previous_unraisablehook = sys.unraisablehook


def _unraisable(args) -> None:
    """A KeyboardInterrupt of ours raised in a finaliser (``__del__``, a weakref or C callback) cannot
    propagate: Python prints "Exception ignored ... Traceback" and goes on. Deliver it again instead,
    where the main code runs (CI once: analyze printed its whole report after a SIGTERM)."""
    if issubclass(args.exc_type, KeyboardInterrupt) and _STATE.interrupt and _STATE.received is not None:
        _STATE.redeliver = True
        # From another thread, once this hook has returned: raised here, it would be swallowed again.
        sig = _STATE.received
        timer = threading.Timer(0.01, os.kill, (os.getpid(), sig))
        timer.daemon = True
        timer.start()
        return
    _previous_unraisablehook(args)


def install_quiet_signals(*, interrupt: bool = False) -> dict[int, object]:
    """Make SIGINT/SIGTERM only set :func:`stop_requested` (and, with ``interrupt``, raise once).

    For a console script, before its first heavy import and for the rest of the process, so that
    no moment of its life is left to the default handlers. Returns the handlers it replaced.
    """
    _STATE.active, _STATE.interrupt, _STATE.received, _STATE.redeliver = True, interrupt, None, False
    sys.unraisablehook = _unraisable
    return {sig: signal.signal(sig, _handler) for sig in SIGNALS}


@contextmanager
def quiet_signals(*, interrupt: bool = False) -> Iterator[None]:
    """:func:`install_quiet_signals` for the duration of the block, then the previous handlers.

    Nested in an active one (the console script's), it joins that one and keeps its mode; so a
    ``main([...])`` called in-process, inside pytest, leaves pytest's handlers as they were.
    """
    if _STATE.active:
        yield
        return
    previous = install_quiet_signals(interrupt=interrupt)
    try:
        yield
    finally:
        _STATE.interrupt = False  # a signal from here on must not raise inside this clean-up
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        _STATE.active, _STATE.received = False, None


def run_console_script(load_main: Callable[[], Callable[[], int]], *, interrupt: bool) -> int:
    """Install the handlers, then import and run a ``main()``: exit code 0 once a stop was asked for.

    ``load_main`` does the heavy import, so a signal during it is handled too. A stop signal
    wins over the code ``main`` returns: whatever was under way when it came, it was asked to end.
    """
    install_quiet_signals(interrupt=interrupt)
    try:
        code = load_main()()
        _STATE.interrupt = False  # from here to the exit a signal only sets the flag
    except KeyboardInterrupt:
        _STATE.interrupt = False
        print('interrupted', file=sys.stderr, flush=True)
        code = 0
    # The interpreter's finalisation resets Python-level handlers to SIG_DFL, so a signal in
    # those last milliseconds would kill the process (-15, -2); an ignored one stays ignored.
    for sig in SIGNALS:
        signal.signal(sig, signal.SIG_IGN)
    return 0 if _STATE.received is not None else code
