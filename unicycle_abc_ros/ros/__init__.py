"""Thin rclpy shells around the core: parameters -> core objects, messages <-> core types, timers, I/O.

No mathematics lives here. :mod:`.conversions` is the only module that converts messages to and
from core types; :mod:`.params` generates every parameter declaration from the core dataclasses.
Each node module has one node class, importable so that tests and a composed executor can host
several nodes in one process, and a ``main(args=None)`` that only wires things together.
:mod:`.demo` is the one module here that is not a node: ``make demo``, which starts the nodes as
processes and observes them over DDS.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ['make_executor', 'spin_node']


def make_executor(kind: str):
    """A new rclpy executor: ``single_threaded`` or ``events`` (EventsExecutor, rclpy >= 7.1.4)."""
    if kind == 'events':
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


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
    It is spun with ``spin_once`` in a loop, which is what ``rclpy.spin`` does: in rclpy 7.1.5
    ``EventsExecutor.spin()`` runs no callback at all, while its ``spin_once`` works.

    In Jazzy (rclpy 7.1) ``rclpy.init()`` returns ``None``, so ``with rclpy.init(args=args):``
    from newer ros2/examples cannot be used; this is the equivalent try/finally, written once.

    A node that cannot start because of a bad parameter or input (a :class:`UnicycleAbcError`
    such as :class:`ConfigError`, or an rclpy range or type error from ``--params-file``) is
    reported in one line, ``<prog>: error: ...``, and gives exit code 1.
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
    node = None
    executor = None
    code = 0
    with quiet_signals():
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
            node = make_node()
            executor = make_executor(executor_kind(node) if executor_kind is not None else 'single_threaded')
            executor.add_node(node)
            while stop_requested() is None and rclpy.ok() and not (finished is not None and finished(node)):
                executor.spin_once(timeout_sec=0.1)
            stopped = stop_requested()
            if stopped is not None:
                node.get_logger().info(f'{stopped.name}: {on_stop}')
        except ExternalShutdownException:
            pass  # in-process: another thread called rclpy.shutdown()
        except (UnicycleAbcError, ParameterException) as err:
            print(f'{prog}: error: {err}', file=sys.stderr)
            code = 1
        finally:
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return code
