"""The parameter schema of every node, ROS-free: read from the declarations, and the whole-set check.

Every parameter is declared once, beside the value it sets: the core configs and the shells'
dataclasses (:mod:`.shells`) declare each field with :func:`~unicycle_abc_ros.core.schema.param`.
:mod:`.specs` reads those declarations into each node's parameter list and builds the core objects
from a flat set of values; :mod:`unicycle_abc_ros.ros.params` turns the list into ROS descriptors;
:mod:`.generate` writes ``config/{controller,plant,reference}.yaml`` and the README tables from it
(``python -m unicycle_abc_ros.parameters --write``; ``--check`` fails on drift).

Infinite limits and estimator bounds are written as ``.inf`` / ``-.inf`` in YAML, exactly as core
spells "unlimited"; there is no magic zero.
"""

from __future__ import annotations

from unicycle_abc_ros.parameters.shells import EXECUTORS, ControllerShell, PlantShell, ReferenceShell
from unicycle_abc_ros.parameters.specs import (
    NODES,
    Entry,
    NodeParameters,
    ParamSpec,
    build_config,
    controller_config_from_values,
    controller_shell_from_values,
    controller_specs,
    flatten_defaults,
    plant_config_from_values,
    plant_specs,
    reference_from_values,
    reference_specs,
    specs_of,
    timing_config_from_values,
    unknown_parameters_message,
)

__all__ = [
    'EXECUTORS',
    'NODES',
    'ControllerShell',
    'Entry',
    'NodeParameters',
    'ParamSpec',
    'PlantShell',
    'ReferenceShell',
    'build_config',
    'controller_config_from_values',
    'controller_shell_from_values',
    'controller_specs',
    'flatten_defaults',
    'plant_config_from_values',
    'plant_specs',
    'reference_from_values',
    'reference_specs',
    'specs_of',
    'timing_config_from_values',
    'unknown_parameters_message',
]
