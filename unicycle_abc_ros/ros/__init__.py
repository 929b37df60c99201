"""Thin rclpy shells around the core: parameters -> core objects, messages <-> core types, timers, I/O.

No mathematics lives here. :mod:`.conversions` is the only module that converts messages to and
from core types; :mod:`.params` generates every parameter declaration from the core dataclasses.
Each node module has one node class, importable so that tests and a composed executor can host
several nodes in one process, and a ``main(args=None)`` that only wires things together.
The modules without ``_node`` are their parts: the controller's input checks, paths and
diagnostics (``controller_*.py``), :mod:`.launch_support` (what ``launch/`` and the demo share) and
:mod:`.demo` (``make demo``: the nodes as processes, observed over DDS).
"""

from __future__ import annotations

import os
from collections.abc import Callable

from unicycle_abc_ros.dds import EXIT_WITH_PARENT

__all__ = ['flush_publications', 'make_executor', 'spin_node', 'spin_until']

#: How long a stopping node waits, in all, for its reliable subscribers to acknowledge what it sent [s].
FLUSH_TIMEOUT_S = 1.0


def make_executor(kind: str):
    """A new rclpy executor: ``single_threaded`` or ``events`` (EventsExecutor, rclpy >= 7.1.4)."""
    if kind == 'events':
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


def spin_until(executor, stop: Callable[[], bool], timeout_sec: float = 0.1) -> None:
    """``executor.spin_once`` until ``stop()`` or the context shuts down: what ``rclpy.spin`` does.

    The one spin loop of the package, for both executors: in rclpy 7.1.5 ``EventsExecutor.spin()``
    runs no callback at all (it busy-waits and ignores SIGINT), while its ``spin_once`` works.
    """
    import rclpy

    while not stop() and rclpy.ok():
        executor.spin_once(timeout_sec=timeout_sec)


def flush_publications(node, timeout_s: float = FLUSH_TIMEOUT_S) -> bool:
    """Wait until every reliable subscriber has acknowledged what ``node`` published, or ``timeout_s`` in all.

    A writer destroyed with samples still in flight takes them with it, so a recorder would lose the
    last odom or cmd_vel of a loop stopped in order and its replay would be incomplete. An
    acknowledged sample is in the reader's history and survives the writer. A subscriber that died
    without leaving the graph never acknowledges; the bound keeps the exit prompt then. Returns
    whether everything was acknowledged.
    """
    import time

    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    acked = True
    for pub in list(node.publishers):
        left = max(deadline - time.monotonic(), 0.0)
        try:
            acked = pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and acked
        except Exception:  # noqa: BLE001 - an rmw without the call, or a context already invalid: nothing to wait for
            acked = False
    return acked


def _refuse_unknown_parameters(node) -> None:
    """Raise ConfigError naming every override the node did not declare (a typo would run the default)."""
    from unicycle_abc_ros.errors import ConfigError
    from unicycle_abc_ros.ros import params

    unknown = params.unknown_parameters(node)
    if unknown:
        raise ConfigError(params.unknown_parameters_message(node.get_fully_qualified_name(), unknown))


def spin_node(
    make_node: Callable[[], object],
    args: list[str] | None = None,
    executor_kind: Callable[[object], str] | None = None,
    finished: Callable[[object], bool] | None = None,
    on_stop: str = 'shutting down',
) -> int:
    """Initialise rclpy, spin the node that ``make_node`` builds until SIGINT/SIGTERM, shut down in one place.

    Every node's ``main`` ends here. rclpy's own signal handlers would shut the context down
    asynchronously, so a timer callback half way through ``publish`` (or the recorder half way
    through a write) raised ``RCLError``; here rclpy installs none, and SIGINT/SIGTERM only set a
    flag (:func:`unicycle_abc_ros.shutdown.quiet_signals`) that the loop checks between callbacks,
    whenever it came: during ``rclpy.init``, the node's construction or the spin. Then the node's
    ``destroy_node`` closes what it holds, and the exit code is 0. ``finished(node)`` ends the
    loop early (the player at the end of its bag); ``on_stop`` is logged after a signal.

    ``executor_kind(node)`` names the executor (see :func:`make_executor`); default single_threaded.
    It is spun by :func:`spin_until`.

    In Jazzy (rclpy 7.1) ``rclpy.init()`` returns ``None``, so ``with rclpy.init(args=args):``
    from newer ros2/examples cannot be used; this is the equivalent try/finally, written once.

    With ``UNICYCLE_ABC_EXIT_WITH_PARENT=1`` in its environment (what :func:`~unicycle_abc_ros.dds.
    ros_env` gives the processes of the demo, the soak, the benchmarks and the tests), the node also
    ends, as on SIGTERM, once the process that started it is gone (it was re-parented): a killed
    harness leaves no node running on its domain.

    A node that cannot start because of a bad parameter or input (a :class:`UnicycleAbcError`
    such as :class:`ConfigError`, or an rclpy range or type error from ``--params-file``) is
    reported in one line, ``<prog>: error: ...``, and gives exit code 1; so is a parameter override
    (``-p`` or ``--params-file``) that the node does not declare, with the nearest declared name.
    """
    import sys
    from pathlib import Path

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from unicycle_abc_ros.errors import UnicycleAbcError
    from unicycle_abc_ros.shutdown import quiet_signals, stop_requested

    argv = sys.argv if args is None else args
    prog = Path(argv[0]).stem if argv else 'node'
    parent = os.getppid() if os.environ.get(EXIT_WITH_PARENT) == '1' else None
    node = None
    executor = None
    code = 0
    with quiet_signals():
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
            node = make_node()
            if not getattr(node, 'validates_own_parameters', False):
                _refuse_unknown_parameters(node)
            executor = make_executor(executor_kind(node) if executor_kind is not None else 'single_threaded')
            executor.add_node(node)
            orphaned = False

            def stop() -> bool:
                nonlocal orphaned
                orphaned = parent is not None and os.getppid() != parent
                return orphaned or stop_requested() is not None or (finished is not None and finished(node))

            spin_until(executor, stop)
            stopped = stop_requested()
            if stopped is not None:
                node.get_logger().info(f'{stopped.name}: {on_stop}')
            elif orphaned:
                node.get_logger().warning(f'the process that started this one ({parent}) is gone: {on_stop}')
        except ExternalShutdownException:
            pass  # in-process: another thread called rclpy.shutdown()
        except (UnicycleAbcError, ParameterException) as err:
            print(f'{prog}: error: {err}', file=sys.stderr)
            code = 1
        finally:
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            if node is not None:
                flush_publications(node)
                node.destroy_node()
            rclpy.try_shutdown()
    return code
