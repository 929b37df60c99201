"""Declare each config field once: default, unit, range, description, read-only.

The idea of generate_parameter_library, in plain dataclasses. A field is declared where it lives::

    k1: float = param(1.25, unit='1/s', range='[1e-6, 100]', doc='Orientation gain ...')

:func:`param` returns an ordinary ``dataclasses.field`` whose metadata holds a :class:`Param`;
``__post_init__`` calls :func:`check_ranges`, so the range that a config enforces is the declared
one, and :mod:`unicycle_abc_ros.parameters` generates the ROS descriptors, ``config/*.yaml`` and the
README tables from the same records. Rules between fields (``min < max``, a name from a list) stay
hand-written in ``__post_init__``.

A range is written as in mathematics, ``'(0, 100]'``: a round bracket excludes its bound, a square
one includes it, and ``inf`` inside a square bracket means "unlimited is allowed".
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from unicycle_abc_ros.errors import ConfigError

__all__ = ['Group', 'Param', 'Range', 'check_ranges', 'declarations', 'group', 'param', 'part']

_KEY = 'unicycle_abc_ros.schema'  # the metadata key of a declared field


def _fmt(x: float) -> str:
    if math.isinf(x):
        return 'inf' if x > 0 else '-inf'
    if abs(x) == math.pi:
        return 'pi' if x > 0 else '-pi'
    if isinstance(x, int):
        return str(x)
    plain = f'{x:.15g}'.replace('e+0', 'e').replace('e-0', 'e-').replace('e+', 'e')
    short = f'{x:.0e}'.replace('e+0', 'e').replace('e-0', 'e-').replace('e+', 'e')
    return short if float(short) == x and len(short) + 1 < len(plain) else plain  # 1e6, not 1000000


def _number(token: str) -> float:
    token = token.strip()
    sign, body = (-1, token[1:]) if token.startswith('-') else (1, token)
    if body == 'pi':
        return sign * math.pi
    try:
        return int(token)
    except ValueError:
        return float(token)


@dataclass(frozen=True)
class Range:
    """An interval of allowed values; ``lo_open`` / ``hi_open`` exclude that end."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False

    def __post_init__(self) -> None:
        if math.isnan(self.lo) or math.isnan(self.hi) or self.lo > self.hi:
            msg = f'a range needs lo <= hi, got {self.lo!r}, {self.hi!r}'
            raise ConfigError(msg)

    @classmethod
    def parse(cls, text: str) -> Range:
        """``'(0, 100]'`` -> ``Range(0, 100, lo_open=True)``; bounds may be ``inf`` or ``pi``."""
        s = text.strip()
        parts = s[1:-1].split(',')
        if len(s) < 5 or s[0] not in '[(' or s[-1] not in '])' or len(parts) != 2:
            msg = f"a range is written like '(0, 100]', got {text!r}"
            raise ConfigError(msg)
        return cls(_number(parts[0]), _number(parts[1]), s[0] == '(', s[-1] == ')')

    def __contains__(self, val: object) -> bool:
        if not isinstance(val, numbers.Real):
            return False
        x = float(val)
        above = x > self.lo if self.lo_open else x >= self.lo
        return above and (x < self.hi if self.hi_open else x <= self.hi)

    def __str__(self) -> str:
        return f'{"(" if self.lo_open else "["}{_fmt(self.lo)}, {_fmt(self.hi)}{")" if self.hi_open else "]"}'

    @property
    def unbounded(self) -> bool:
        """Whether it allows every number, infinities included (only NaN is out)."""
        return self == Range(-math.inf, math.inf)

    @property
    def coarse(self) -> tuple[float, float]:
        """The inclusive ``(from, to)`` an rclpy descriptor can hold: an open end becomes closed.

        rclpy then lets the bound itself through, and the config's own check rejects it with this
        range in the message.
        """
        return (self.lo, self.hi)

    def relation(self) -> str:
        """``'> 0 and <= 100'``: the finite ends as comparisons."""
        ends = []
        if math.isfinite(self.lo):
            ends.append(f'{">" if self.lo_open else ">="} {_fmt(self.lo)}')
        if math.isfinite(self.hi):
            ends.append(f'{"<" if self.hi_open else "<="} {_fmt(self.hi)}')
        return ' and '.join(ends)


@dataclass(frozen=True)
class Param:
    """One declared value. ``doc`` says what breaks when it is wrong; ``note`` is the short form
    that the YAML comment shows and a range error quotes."""

    default: Any
    doc: str
    unit: str = ''
    range: Range | None = None
    read_only: bool = False
    note: str = ''
    choices: tuple[str, ...] = ()  # a str value's allowed names (checked by hand, listed from here)

    def __post_init__(self) -> None:
        rng, default = self.range, self.default
        numeric = isinstance(default, (int, float)) and not isinstance(default, bool)
        if numeric and rng is None:
            msg = f'a number needs a declared range (default {default!r}: {self.doc[:40]!r})'
            raise ConfigError(msg)
        if rng is not None and not (numeric and default in rng):
            msg = f'default {default!r} must be a number in its range {rng} ({self.doc[:40]!r})'
            raise ConfigError(msg)
        if self.choices and default not in self.choices:
            msg = f'default {default!r} must be one of {self.choices}'
            raise ConfigError(msg)

    def substituted(self, subs: Mapping[str, str]) -> Param:
        """This declaration with ``{key}`` in its unit, doc and note filled from ``subs``."""
        if not subs:
            return self
        unit = self.unit.format(**subs)
        return dataclasses.replace(
            self, unit=unit, doc=self.doc.format(unit=unit, **subs), note=self.note.format(unit=unit, **subs)
        )


@dataclass(frozen=True)
class Group:
    """A field holding a nested config (or a NamedTuple of declared parts): a YAML block.

    ``subs`` fills the ``{key}`` placeholders of the nested declarations: one SpeedLimits class
    serves the linear axis (``{u}`` = m) and the angular one (``{u}`` = rad).
    """

    doc: str = ''
    subs: tuple[tuple[str, str], ...] = ()
    parts: tuple[tuple[str, Param], ...] = ()  # a NamedTuple field's declared parts


def param(
    default: Any,
    *,
    doc: str,
    unit: str = '',
    range: str | Range | None = None,
    read_only: bool = False,
    note: str = '',
    choices: tuple[str, ...] = (),
) -> Any:
    """A dataclass field with ``default``, declared: see the module docstring."""
    rng = Range.parse(range) if isinstance(range, str) else range
    decl = Param(default, doc, unit, rng, read_only, note, tuple(choices))
    return dataclasses.field(default=default, metadata={_KEY: decl})


def part(default: Any, *, doc: str, unit: str = '', range: str | None = None, note: str = '') -> Param:
    """The declaration of one part of a NamedTuple field, for :func:`group`."""
    return Param(default, doc, unit, Range.parse(range) if range else None, note=note)


def group(default: Any, *, doc: str = '', subs: Mapping[str, str] | None = None, **parts: Param) -> Any:
    """A dataclass field holding a nested config (``default`` is its class) or a NamedTuple.

    A NamedTuple (``Pose2D``) cannot declare its own fields: ``parts`` does, by name.
    """
    if parts:
        names = tuple(default._fields)
        if tuple(parts) != names or any(parts[n].default != v for n, v in zip(names, default)):
            msg = f'the parts of {default!r} must be declared in order, with its values as defaults'
            raise ConfigError(msg)
        decl = Group(doc, (), tuple(parts.items()))
        return dataclasses.field(default=default, metadata={_KEY: decl})
    return dataclasses.field(default_factory=default, metadata={_KEY: Group(doc, tuple((subs or {}).items()))})


def _default_of(field: dataclasses.Field) -> Any:
    if field.default is not dataclasses.MISSING:
        return field.default
    factory: Any = field.default_factory
    return factory()


def declarations(
    cls: type, prefix: str = '', subs: Mapping[str, str] | None = None
) -> Iterator[tuple[str, Param | Group]]:
    """``(dotted name, declaration)`` of every field of dataclass ``cls``, in field order.

    A group comes before its members; leaves carry the dataclass default. A field without a
    declaration raises :class:`ConfigError`, so none can be left out of the generated files.
    """
    for field in dataclasses.fields(cls):
        name = prefix + field.name
        decl = field.metadata.get(_KEY)
        if decl is None:
            msg = f'{cls.__name__}.{field.name}: parameter {name!r} has no description (declare it with param)'
            raise ConfigError(msg)
        if isinstance(decl, Param):
            yield name, decl.substituted(subs or {})
            continue
        yield name, decl
        if decl.parts:
            for sub, part in decl.parts:
                yield f'{name}.{sub}', part
        else:
            yield from declarations(type(_default_of(field)), name + '.', {**(subs or {}), **dict(decl.subs)})


_CHECKED: dict[type, tuple[tuple[str, Param, Range], ...]] = {}


def _checked(cls: type) -> tuple[tuple[str, Param, Range], ...]:
    """The ranged declarations of ``cls`` (parts by dotted name), computed once per class."""
    if cls in _CHECKED:
        return _CHECKED[cls]
    out = []
    for field in dataclasses.fields(cls):
        decl = field.metadata.get(_KEY)
        if isinstance(decl, Param) and decl.range is not None:
            out.append((field.name, decl, decl.range))
        elif isinstance(decl, Group):
            out += [(f'{field.name}.{sub}', part, part.range) for sub, part in decl.parts if part.range is not None]
    _CHECKED[cls] = tuple(out)
    return _CHECKED[cls]


def check_ranges(obj: Any, prefix: str = '') -> None:
    """Raise :class:`ConfigError` for the first declared number of ``obj`` outside its range.

    The message names the field (``prefix`` + its name) and the range. An int field takes only
    integers; a float field takes ints and floats, not bool and not NaN. Nested configs check
    themselves when they are built.
    """
    for name, decl, rng in _checked(type(obj)):
        head, _, part = name.partition('.')
        val = getattr(obj, head)
        if part:
            val = getattr(val, part)
        whole = isinstance(decl.default, int)
        kind = numbers.Integral if whole else numbers.Real
        if isinstance(val, kind) and not isinstance(val, bool) and val in rng:
            continue
        why = f' ({decl.note})' if decl.note else ''
        if whole:
            what = 'an integer'
        else:
            finite = not (math.isinf(rng.lo) and not rng.lo_open) and not (math.isinf(rng.hi) and not rng.hi_open)
            what = ('a finite number' if finite else 'a number') + (f' {rng.relation()}' if rng.relation() else '')
            what += ', i.e.'
        msg = f'{prefix}{name} must be {what} in {rng}{why}, got {val!r}'
        raise ConfigError(msg)
