"""Thin rclpy shells around the core: parameters -> core objects, messages <-> core types, timers, I/O.

No mathematics lives here. :mod:`.conversions` is the only module that converts messages to and
from core types; :mod:`.params` generates every parameter declaration from the core dataclasses.
Each node module has one node class, importable so that tests and a composed executor can host
several nodes in one process, and a ``main(args=None)`` that only wires things together.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ['spin_node']


def spin_node(make_node: Callable[[], object], args: list[str] | None = None) -> int:
    """Initialise rclpy, spin the node that ``make_node`` builds, and shut down in one place.

    Jazzy's ``rclpy.init()`` returns ``None`` (``with rclpy.init(args=args):`` needs rclpy 8, Kilted),
    so this is the try/finally form of the Jazzy ros2/examples, written once for every node.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    node = None
    try:
        rclpy.init(args=args)
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
