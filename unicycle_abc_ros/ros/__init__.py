"""Thin rclpy shells around the core: parameters -> core objects, messages <-> core types, timers, I/O.

No mathematics lives here. :mod:`.conversions` is the only module that converts messages to and
from core types; :mod:`.params` generates every parameter declaration from the core dataclasses.
Each node module has one node class, importable so that tests and a composed executor can host
several nodes in one process, and a ``main(args=None)`` that only wires things together.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ['make_executor', 'spin_node', 'spin_until_signalled']


def make_executor(kind: str):
    """A new rclpy executor: ``single_threaded`` or ``events`` (EventsExecutor, rclpy >= 7.1.4)."""
    if kind == 'events':
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor()


def spin_node(
    make_node: Callable[[], object], args: list[str] | None = None, executor_kind: Callable[[object], str] | None = None
) -> int:
    """Initialise rclpy, spin the node that ``make_node`` builds, and shut down in one place.

    ``executor_kind(node)`` names the executor (see :func:`make_executor`); default single_threaded.
    It is spun with ``spin_once`` in a loop, which is what ``rclpy.spin`` does: in rclpy 7.1.5
    ``EventsExecutor.spin()`` runs no callback at all, while its ``spin_once`` works.

    In Jazzy (rclpy 7.1) ``rclpy.init()`` returns ``None``, so ``with rclpy.init(args=args):``
    from newer ros2/examples cannot be used; this is the equivalent try/finally, written once.

    A node that cannot start because of a bad parameter (a core :class:`ConfigError`, or an rclpy
    range or type error from ``--params-file``) is reported in one line and gives exit code 1.
    """
    import sys

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException

    from unicycle_abc_ros.errors import ConfigError

    node = None
    code = 0
    try:
        rclpy.init(args=args)
        node = make_node()
        executor = make_executor(executor_kind(node) if executor_kind is not None else 'single_threaded')
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ConfigError, ParameterException) as err:
        print(f'error: {err}', file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def spin_until_signalled(
    prog: str,
    make_node: Callable[[], object],
    args: list[str] | None,
    finished: Callable[[object], bool] | None = None,
) -> int:
    """Spin a node that holds a bag open (the recorder, the player) until SIGINT/SIGTERM or ``finished``.

    rclpy's signal handlers would raise KeyboardInterrupt inside a callback, half way through a
    write; these only set a flag, which the loop checks between callbacks. The node's
    ``destroy_node`` then closes what it holds. ``finished(node)`` ends the loop early.
    """
    import signal
    import sys

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from unicycle_abc_ros.errors import UnicycleAbcError

    stopped: list[int] = []
    handlers = {sig: signal.signal(sig, lambda signum, frame: stopped.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}  # fmt: skip
    node = None
    code = 0
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = make_node()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not stopped and rclpy.ok() and not (finished is not None and finished(node)):
            executor.spin_once(timeout_sec=0.1)
        if stopped:
            node.get_logger().info(f'{signal.Signals(stopped[0]).name}: closing the bag')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (UnicycleAbcError, ParameterException) as err:
        print(f'{prog}: error: {err}', file=sys.stderr)
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    return code
