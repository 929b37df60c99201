"""The one mapping between the typed metric values and the nested dicts of ``metrics.json``.

A metric dataclass is written field by field, in declaration order, under the field's name; a
field that is itself a metric dataclass becomes a nested dict. A field declared with
``field(metadata=OMIT_IF_NONE)`` is left out while it is None (the ground-truth blocks of a bag
without ground truth). Reading is the inverse, and strict: a missing or unknown key is an error,
so the typed value and the file cannot drift apart.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, TypeVar

from unicycle_abc_ros.errors import ConfigError

__all__ = ['OMIT_IF_NONE', 'from_dict', 'to_dict']

OMIT_IF_NONE = {'omit_if_none': True}

T = TypeVar('T')


def to_dict(value: Any) -> dict[str, Any]:
    """``value`` (a metric dataclass) as the nested dict that ``metrics.json`` holds."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(value):
        v = getattr(value, f.name)
        if v is None and f.metadata.get('omit_if_none'):
            continue
        out[f.name] = to_dict(v) if dataclasses.is_dataclass(v) else v
    return out


def _metric_class(hint: Any) -> type | None:
    """The dataclass in a field's type (``X`` or ``X | None``), or None for a plain value."""
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        found = [a for a in typing.get_args(hint) if dataclasses.is_dataclass(a)]
        return found[0] if found else None
    return hint if isinstance(hint, type) and dataclasses.is_dataclass(hint) else None


def from_dict(cls: type[T], data: Any, where: str = '') -> T:
    """The ``cls`` value that :func:`to_dict` wrote as ``data``; ``where`` names it in errors."""
    if not isinstance(data, dict):
        msg = f'{where or cls.__name__}: expected an object, got {type(data).__name__}'
        raise ConfigError(msg)
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = [k for k in data if k not in names]
    if unknown:
        msg = f'{where or cls.__name__}: unknown key(s) {", ".join(map(repr, unknown))}'
        raise ConfigError(msg)
    kwargs = {}
    for f in dataclasses.fields(cls):
        path = f'{where}.{f.name}' if where else f.name
        if f.name not in data:
            if f.metadata.get('omit_if_none'):
                kwargs[f.name] = None
                continue
            msg = f'{path}: missing'
            raise ConfigError(msg)
        v = data[f.name]
        sub = _metric_class(hints[f.name])
        kwargs[f.name] = from_dict(sub, v, path) if sub is not None and v is not None else v
    return cls(**kwargs)
