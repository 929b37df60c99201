"""The controller as a managed (lifecycle) node: ``managed_controller``, for Nav2 and ros2_control users.

The same node class as ``controller`` (:class:`~unicycle_abc_ros.ros.controller_node.ControllerNode`,
the same control step and parameters), with rclpy.lifecycle's state machine and services
(``~/change_state``, ``~/get_state``, ...). It starts unconfigured, with its parameters declared:

- **configure** validates the parameters (unknown names, ranges, the whole set through core) and
  builds the law, publishers, subscriptions and the reset service; a bad set fails the transition
  with the reason in the log, and the node stays unconfigured;
- **activate** enables the publishers and starts the control, diagnostics, watchdog and path timers;
- **deactivate** publishes one zero command, then stops the timers: nothing more is published;
- **cleanup** resets the estimates and drops what configure built;
- **shutdown** from any state brakes (if active) and cleans up;
- an **error** in a transition brakes with a zero command (past the lifecycle publisher's gate, which
  may be closed at that point) and cleans up, so the node lands in unconfigured.

rclpy manages publishers only: the subscriptions' callbacks return at once unless the node is
active, and the timers exist only while it is. Nav2's ``lifecycle_manager`` can bring it up; this
node has no bond (the ``bond`` package is not on PyPI), so give the manager ``bond_timeout: 0.0``.
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn
from rclpy.publisher import Publisher

from unicycle_abc_ros.contract import CHILD_FRAME
from unicycle_abc_ros.core.types import Twist2D
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.ros import spin_node
from unicycle_abc_ros.ros.controller_node import ControllerNode
from unicycle_abc_ros.ros.conversions import ns_to_time_msg, twist_msg, twist_stamped_msg

__all__ = ['ManagedControllerNode', 'main']


class ManagedControllerNode(LifecycleNodeMixin, ControllerNode):
    """:class:`ControllerNode` whose configure and activate stages are lifecycle transitions."""

    managed = True

    def __init__(self, node_name: str = 'controller', **kwargs) -> None:
        ControllerNode.__init__(self, node_name, **kwargs)  # declares the parameters, starts nothing
        LifecycleNodeMixin.__init__(self)

    @property
    def configured(self) -> bool:
        return self._controller is not None

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self._configure()
        except ConfigError as err:
            self.get_logger().error(f'configure failed: {err}')
            self._cleanup()
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info('configured: inactive, publishing nothing')
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        ret = super().on_activate(state)  # enables the lifecycle publishers first
        self._activate()
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._deactivate()  # its zero goes out while the publishers are still enabled
        self.get_logger().info('deactivated: published one zero command, then stopped')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._cleanup()
        self.get_logger().info('cleaned up: estimates reset, unconfigured')
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._cleanup()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().error(f'error during a transition from {state.label}: braking to zero')
        if self.configured:
            self._force_brake()
        self._cleanup()
        return TransitionCallbackReturn.SUCCESS  # to unconfigured, from where configure may try again

    def _force_brake(self) -> None:
        """A zero command past the lifecycle gate: after an error the publishers may be disabled."""
        self._active = False
        for timer in self._timers:
            self.destroy_timer(timer)
        self._timers = []
        zero = Twist2D(0.0, 0.0)
        t_ns = self.get_clock().now().nanoseconds
        msg = twist_stamped_msg(zero, ns_to_time_msg(t_ns), CHILD_FRAME) if self._stamped else twist_msg(zero)
        Publisher.publish(self._cmd_pub, msg)


def main(args: list[str] | None = None) -> int:
    return spin_node(ManagedControllerNode, args, executor_kind=lambda node: node.executor_kind)


if __name__ == '__main__':
    raise SystemExit(main())
