"""The parameter schema (:mod:`unicycle_abc_ros.parameters`) declared on rclpy nodes: descriptors
with ranges, declaration, and the overrides a node does not declare (typos).

A descriptor's range is the closed one rclpy can hold; where the declared range excludes a bound
(``(0, 1]``), ``additional_constraints`` says so and the node's whole-set check rejects the bound.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType

from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.parameters import (  # the schema, re-exported for the nodes
    EXECUTORS,
    ParamSpec,
    build_config,
    controller_config_from_values,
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
    'EXECUTORS', 'ParamSpec', 'build_config', 'controller_config_from_values', 'controller_specs', 'declare',
    'descriptor', 'flatten_defaults', 'plant_config_from_values', 'plant_specs', 'reference_from_values',
    'reference_specs', 'specs_of', 'timing_config_from_values', 'unknown_parameters', 'unknown_parameters_message',
    'values_of',
]  # fmt: skip


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    desc = ParameterDescriptor(
        name=spec.name,
        type=_ros_type(spec.default),
        description=spec.description,
        additional_constraints=spec.constraints,
        read_only=spec.read_only,
    )
    if spec.range is not None:
        lo, hi = spec.range
        if isinstance(spec.default, bool):
            msg = f'{spec.name}: a bool parameter cannot have a range'
            raise ConfigError(msg)
        if isinstance(spec.default, int):
            desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return desc


def _ros_type(default: Any) -> int:
    if isinstance(default, bool):
        return ParameterType.PARAMETER_BOOL
    if isinstance(default, int):
        return ParameterType.PARAMETER_INTEGER
    if isinstance(default, float):
        return ParameterType.PARAMETER_DOUBLE
    if isinstance(default, str):
        return ParameterType.PARAMETER_STRING
    if isinstance(default, list) and all(isinstance(v, str) for v in default):
        return ParameterType.PARAMETER_STRING_ARRAY
    msg = f'no ROS parameter type for default {default!r}'
    raise ConfigError(msg)


def declare(node: Any, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on ``node`` (overrides from --params-file apply) and return the values."""
    for spec in specs:
        node.declare_parameter(spec.name, spec.default, descriptor(spec))
    return values_of(node, specs)


def values_of(node: Any, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    return {spec.name: node.get_parameter(spec.name).value for spec in specs}


# --- parameters the node does not know: typos ----------------------------------------------------


def unknown_parameters(node: Any) -> list[tuple[str, str | None]]:
    """``(name, nearest declared name or None)`` for every override that names no declared parameter.

    rclpy applies an override (``--params-file`` or ``-p``) only when the node declares that name; with
    ``allow_undeclared_parameters=False`` the rest is dropped without a word, so ``gains.kk2: 3.0``
    would leave k2 at its default. rclpy keeps the overrides meant for this node (the params-file
    sections that match its name, ``/**``, and ``-p``) in ``Node._parameter_overrides``; there is no
    public accessor in Jazzy. Call it after the last declaration.
    """
    declared = list(node.list_parameters([], 0).names)
    known = set(declared)
    out = []
    for name in sorted(set(node._parameter_overrides) - known):  # noqa: SLF001 - see the docstring
        near = difflib.get_close_matches(name, declared, n=1, cutoff=0.6)
        out.append((name, near[0] if near else None))
    return out
