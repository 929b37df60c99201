"""Each node's parameters, read from the declarations, and the whole-set check through core.

A node's parameters are the declarations of a few dataclasses (:data:`NODES`): a parameter
``gains.k1`` exists because :class:`~unicycle_abc_ros.core.ControllerConfig` has a group ``gains``
whose class declares ``k1``. Nothing here restates a default, a range or a description.

The ROS range is the coarse, inclusive one rclpy applies before any callback; the authority is the
whole-set check, which builds the core configs and the node's shell dataclass (each
``__post_init__`` checks the declared ranges) and turns a :class:`~unicycle_abc_ros.errors.ConfigError`
into a rejection with its message.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping, Sequence
from typing import Any, NamedTuple

from unicycle_abc_ros.core.controller import ControllerConfig
from unicycle_abc_ros.core.reference import CircleReference, FigureEightReference, ManeuverReference, make_reference
from unicycle_abc_ros.core.schema import Group, Param, declarations
from unicycle_abc_ros.core.timing import TimingConfig
from unicycle_abc_ros.core.trajectory import FileReference, TimedTrajectory
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.parameters.shells import ControllerShell, PlantShell, ReferenceShell
from unicycle_abc_ros.sim.plant_config import PlantConfig

__all__ = [
    'NODES',
    'Entry',
    'NodeParameters',
    'ParamSpec',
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


class ParamSpec(NamedTuple):
    """One ROS parameter: its name, default (which fixes its type), description and range."""

    name: str
    default: Any  # bool | int | float | str | list[str]
    description: str
    range: tuple[float, float] | None = None  # inclusive [from, to]; None: unconstrained
    read_only: bool = False
    constraints: str = ''  # ParameterDescriptor.additional_constraints


class Entry(NamedTuple):
    """One declaration as a node has it: a leaf parameter or the group (YAML block) above some."""

    name: str  # dotted
    decl: Param | Group
    read_only: bool  # for a group: of no meaning


class NodeParameters(NamedTuple):
    """Which dataclasses make up a node's parameters, in this order."""

    sources: tuple[tuple[type, tuple[str, ...]], ...]  # (class, field names that are no parameter)
    all_read_only: bool  # the node reads its parameters once, at start

    def entries(self) -> list[Entry]:
        seen: dict[str, Param | Group] = {}
        out = []
        for cls, skip in self.sources:
            for name, decl in declarations(cls):
                if name.split('.')[0] in skip:
                    continue
                if name in seen:  # the reference generators share start and start_time
                    if seen[name] != decl:
                        msg = f'{name!r} is declared twice, differently ({cls.__name__})'
                        raise ConfigError(msg)
                    continue
                seen[name] = decl
                read_only = self.all_read_only or (isinstance(decl, Param) and decl.read_only)
                out.append(Entry(name, decl, read_only))
        return out

    def specs(self) -> list[ParamSpec]:
        return [_spec(e) for e in self.entries() if isinstance(e.decl, Param)]


#: Every node's parameters. The controller's are dynamic unless declared read-only; step_s is rate_hz's.
NODES = {
    'controller': NodeParameters(((ControllerConfig, ()), (TimingConfig, ('step_s',)), (ControllerShell, ())), False),
    'plant': NodeParameters(((PlantShell, ()), (PlantConfig, ())), True),
    'reference': NodeParameters(
        (
            (ReferenceShell, ()),
            (CircleReference, ()),
            (FigureEightReference, ()),
            (ManeuverReference, ()),
            (FileReference, ()),
        ),
        True,
    ),
}


def _spec(entry: Entry) -> ParamSpec:
    decl = entry.decl
    assert isinstance(decl, Param)
    rng = decl.range
    default = list(decl.default) if isinstance(decl.default, tuple) else decl.default
    if decl.choices:
        constraints = 'one of: ' + ', '.join(decl.choices)
    elif rng is not None and (rng.lo_open or rng.hi_open):
        constraints = f'in {rng}'  # rclpy checks the closed range; the whole-set check rejects the bound
    else:
        constraints = ''
    coarse = None if rng is None or rng.unbounded else rng.coarse
    return ParamSpec(entry.name, default, decl.doc, coarse, entry.read_only, constraints)


def specs_of(cls: type, read_only: bool = False) -> list[ParamSpec]:
    """The parameters of one declared dataclass (ConfigError names a field without a declaration)."""
    return NodeParameters(((cls, ()),), read_only).specs()


def controller_specs() -> list[ParamSpec]:
    """Every controller parameter: ControllerConfig and TimingConfig (dynamic) and the shell's own."""
    return NODES['controller'].specs()


def plant_specs() -> list[ParamSpec]:
    """Every plant parameter, all read-only: the fields of PlantConfig and the shell's own."""
    return NODES['plant'].specs()


def reference_specs() -> list[ParamSpec]:
    """Every reference parameter, all read-only: the union of the generators' fields, and the shell's."""
    return NODES['reference'].specs()


# --- whole-set validation: flat values -> core objects ----------------------------------------


def _default_of(field: dataclasses.Field) -> Any:
    if field.default is not dataclasses.MISSING:
        return field.default
    return field.default_factory()  # type: ignore[misc]


def _is_namedtuple(obj: object) -> bool:
    return isinstance(obj, tuple) and hasattr(obj, '_fields')


def flatten_defaults(cls: type, prefix: str = '') -> Iterator[tuple[str, Any]]:
    """``(dotted name, default)`` for every leaf field of dataclass ``cls``, nested ones included."""
    for field in dataclasses.fields(cls):
        name = prefix + field.name
        default = _default_of(field)
        if dataclasses.is_dataclass(default):
            yield from flatten_defaults(type(default), name + '.')
        elif _is_namedtuple(default):
            for sub, val in zip(default._fields, default, strict=True):
                yield f'{name}.{sub}', val
        else:
            yield name, default


def build_config(cls: type, values: Mapping[str, Any], prefix: str = '') -> Any:
    """Build dataclass ``cls`` from flat dotted ``values``; its ``__post_init__`` validates it.

    Raises :class:`ConfigError` for a missing or invalid value.
    """
    kwargs = {}
    try:
        for field in dataclasses.fields(cls):
            name = prefix + field.name
            default = _default_of(field)
            if dataclasses.is_dataclass(default):
                kwargs[field.name] = build_config(type(default), values, name + '.')
            elif _is_namedtuple(default):
                kwargs[field.name] = type(default)(*(values[f'{name}.{sub}'] for sub in default._fields))
            elif isinstance(default, tuple):  # a string array: ROS gives a list
                kwargs[field.name] = tuple(values[name])
            else:
                kwargs[field.name] = values[name]
        return cls(**kwargs)
    except KeyError as err:
        msg = f'missing parameter {err.args[0]!r} for {cls.__name__}'
        raise ConfigError(msg) from err
    except TypeError as err:
        msg = f'invalid {cls.__name__}: {err}'
        raise ConfigError(msg) from err


def controller_config_from_values(values: Mapping[str, Any]) -> ControllerConfig:
    return build_config(ControllerConfig, values)


def controller_shell_from_values(values: Mapping[str, Any]) -> ControllerShell:
    return build_config(ControllerShell, values)


def timing_config_from_values(values: Mapping[str, Any]) -> TimingConfig:
    """The controller's timing model from its flat parameters (ConfigError if invalid).

    The step is ``1 / rate_hz``, a shell parameter: the whole shell is checked on the way, so that
    the node's set validation covers its own values too.
    """
    shell = controller_shell_from_values(values)
    try:
        return TimingConfig(
            step_s=1.0 / float(shell.rate_hz),
            input_timeout_s=float(values['input_timeout_s']),
            latency_compensation=bool(values['latency_compensation']),
            max_prediction_s=float(values['max_prediction_s']),
            trigger=str(values['trigger']),
        )
    except KeyError as err:
        msg = f'missing parameter {err.args[0]!r} for TimingConfig'
        raise ConfigError(msg) from err
    except TypeError as err:
        msg = f'invalid TimingConfig: {err}'
        raise ConfigError(msg) from err


def plant_config_from_values(values: Mapping[str, Any]) -> PlantConfig:
    """The simulated base from the plant's flat parameters; the shell's own are checked too."""
    build_config(PlantShell, values)
    return build_config(PlantConfig, values)


_REFERENCE_CLASSES = {
    'circle': CircleReference,
    'line': CircleReference,
    'figure_eight': FigureEightReference,
    'maneuvers': ManeuverReference,
    'file': FileReference,
}


def reference_from_values(
    values: Mapping[str, Any],
) -> CircleReference | FigureEightReference | ManeuverReference | TimedTrajectory | None:
    """The core generator that the reference parameters describe (ConfigError if invalid); None for
    ``kind: path``, whose trajectory arrives on a topic."""
    build_config(ReferenceShell, values)
    kind = values['kind']
    if kind == 'path':
        return None
    cls = _REFERENCE_CLASSES.get(kind)
    if cls is None:
        return make_reference(kind)  # raises ConfigError naming the valid kinds
    params = {
        name: values[name]
        for name, _ in flatten_defaults(cls)
        if not name.startswith('start.') and not (kind == 'line' and name == 'omega_r')
    }
    return make_reference(
        kind,
        start_x=values['start.x'],
        start_y=values['start.y'],
        start_theta=values['start.theta'],
        **params,
    )


def unknown_parameters_message(node_name: str, unknown: Sequence[tuple[str, str | None]]) -> str:
    """One line that names every unknown parameter with its nearest known one."""
    parts = [
        f'{name!r} (did you mean {near!r}?)' if near else f'{name!r} (nothing similar; `ros2 param list {node_name}`)'
        for name, near in unknown
    ]
    if len(unknown) == 1:
        return f'unknown parameter {parts[0]}: refused, since its default would run in its place'
    return f'unknown parameters {", ".join(parts)}: refused, since their defaults would run in their place'
