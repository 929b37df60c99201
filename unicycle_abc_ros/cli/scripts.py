"""The console scripts of ``setup.py``: SIGINT/SIGTERM handling goes in before the first heavy import.

Importing a node module (rclpy, numpy) takes most of a second, and ``analyze`` more; a signal in
that time would otherwise print a ``KeyboardInterrupt`` traceback (SIGINT) or kill the process
with -15 (SIGTERM). See :mod:`unicycle_abc_ros.shutdown`.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from unicycle_abc_ros.shutdown import run_console_script

__all__ = [
    'analyze',
    'controller',
    'demo',
    'fault_injector',
    'managed_controller',
    'plant',
    'player',
    'recorder',
    'recover',
    'reference',
    'replay',
    'robustness',
    'simulate',
    'target_sensor',
    'tune',
]


def _script(module: str, *, node: bool) -> Callable[[], int]:
    # Nodes (and demo) check the flag between callbacks, never stopped mid-publish; a CLI's work
    # is one computation, so the first signal interrupts it.
    def main() -> int:
        return run_console_script(lambda: importlib.import_module(module).main, interrupt=not node)

    return main


controller = _script('unicycle_abc_ros.ros.controller_node', node=True)
managed_controller = _script('unicycle_abc_ros.ros.managed_controller_node', node=True)
plant = _script('unicycle_abc_ros.ros.plant_node', node=True)
reference = _script('unicycle_abc_ros.ros.reference_node', node=True)
recorder = _script('unicycle_abc_ros.ros.recorder_node', node=True)
player = _script('unicycle_abc_ros.ros.player_node', node=True)
fault_injector = _script('unicycle_abc_ros.ros.fault_injector_node', node=True)
target_sensor = _script('unicycle_abc_ros.ros.target_sensor_node', node=True)
demo = _script('unicycle_abc_ros.ros.demo', node=True)
simulate = _script('unicycle_abc_ros.cli.simulate', node=False)
tune = _script('unicycle_abc_ros.cli.tune', node=False)
analyze = _script('unicycle_abc_ros.cli.analyze', node=False)
replay = _script('unicycle_abc_ros.cli.replay', node=False)
recover = _script('unicycle_abc_ros.cli.recover', node=False)
robustness = _script('unicycle_abc_ros.cli.robustness', node=False)
