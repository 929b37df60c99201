"""Write ``config/{controller,plant,reference}.yaml`` and the README's parameter tables from the declarations.

``python -m unicycle_abc_ros.parameters --write`` after changing a declaration; ``--check`` exits 1
when a file differs from what the declarations give (the tests run it). Only the fixed prose of each
file (its header, a few comment blocks) lives here; every value, unit, range and read-only mark
comes from :mod:`.specs`.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

from unicycle_abc_ros.core.schema import Group, Param
from unicycle_abc_ros.parameters.specs import NODES

__all__ = ['LAYOUTS', 'check', 'main', 'readme_table', 'render_readme', 'write', 'yaml_text']

ROOT = Path(__file__).resolve().parents[2]  # the source checkout
_INDENT = '    '  # under /**: ros__parameters:


class Layout(NamedTuple):
    """The fixed prose of one node's defaults file."""

    header: str  # comment lines above /**
    before: dict[str, str]  # dotted name -> comment lines above that key
    footer: str = ''  # comment lines after the last key, at parameter depth


_GENERATED = '# Generated from the declarations: python -m unicycle_abc_ros.parameters --write (do not edit).\n'

LAYOUTS = {
    'controller': Layout(
        header="""# Controller node defaults: the paper's scenario (gains k1 = 1.25, k2 = 3.5, estimates from 0).
#   controller --ros-args --params-file config/controller.yaml
#   ros2 run unicycle_abc_ros controller --ros-args --params-file $(ros2 pkg prefix unicycle_abc_ros)/share/unicycle_abc_ros/config/controller.yaml
# Every value here is also the built-in default; the descriptions (what breaks when a value is
# wrong) are in the parameter descriptors: ros2 param describe /controller gains.k1.
# Write floats with a decimal point: a parameter declared as double rejects an integer.
# Unlimited and unbounded are spelled .inf / -.inf, as in core. A range (0, 1] excludes 0.
# Dynamic: everything except the parameters marked read-only. A change is validated as a whole
# set through core and applied between two control steps; an invalid set is rejected with its reason.
""",
        before={
            'limits': """# Permissive by default: from the paper's initial error the law asks for about 0.9 m/s and
# 0.85 rad/s at its peak (and more from worse starts), which a TurtleBot3 cannot do.
""",
        },
        footer="""# A real TurtleBot3 Burger (its datasheet: 0.22 m/s, 2.84 rad/s; wheel 61 rpm = 6.4 rad/s),
# driven through Jazzy's diff_drive_controller:
# stamped_cmd_vel: true
# limits:
#   max_linear: 0.22
#   max_angular: 2.84
#   max_wheel: 6.4
# linear_limiter: {max_velocity: 0.22, min_velocity: -0.22}  # its speed limiter: the command is shaped by it
# angular_limiter: {max_velocity: 2.84, min_velocity: -2.84}
# (`ros2 launch unicycle_abc_ros controller.launch.py base:=turtlebot3_burger` sets all of these
# from config/base_turtlebot3_burger.yaml)
""",
    ),
    'plant': Layout(
        header="""# Plant (simulated base) defaults. Every parameter is read-only: set it at start.
#   plant --ros-args --params-file config/plant.yaml
# Unlimited is spelled .inf. Write floats with a decimal point. A range (0, 1] excludes 0.
""",
        before={
            'linear_limiter': """# A real base (every value below is ideal; config/base_*.yaml sets them for real bases).
# Speed limiter as diff_drive_controller's linear.x / angular.z: v and omega limited
# separately (changes the curvature), jerk, then acceleration, then velocity; .inf = off.
""",
            'publish_clock': """# Simulated time: with publish_clock the plant is the clock master and steps in lockstep with
# the controller (use_sim_time: true on every other node), faster than real time.
""",
        },
    ),
    'reference': Layout(
        header="""# Reference node defaults: the paper's circle. Every parameter is read-only: set it at start.
#   reference --ros-args --params-file config/reference.yaml
# t = 0 is the node clock at the first timer tick (with use_sim_time: the first /clock reading;
# with min_subscribers: the first tick with that many subscribers).
""",
        before={},
    ),
}

_PLAIN = re.compile(r'[A-Za-z_][A-Za-z0-9_/.-]*')
_YAML_WORDS = {'true', 'false', 'yes', 'no', 'on', 'off', 'null', 'y', 'n', '~'}


def yaml_value(val: Any) -> str:
    """``val`` as a YAML scalar that PyYAML and rcl read back as the same type and value."""
    if isinstance(val, bool):
        return 'true' if val else 'false'
    if isinstance(val, int):
        return str(val)
    if isinstance(val, float):
        if math.isinf(val):
            return '.inf' if val > 0 else '-.inf'
        text = repr(val)
        mantissa, e, exp = text.partition('e')
        return f'{mantissa}.0e{exp}' if e and '.' not in mantissa else text  # YAML 1.1 needs the point
    if isinstance(val, (list, tuple)):
        return '[' + ', '.join(yaml_value(v) for v in val) + ']'
    if isinstance(val, str) and _PLAIN.fullmatch(val) and val.lower() not in _YAML_WORDS:
        return val
    return "'" + str(val).replace("'", "''") + "'"


def _comment(decl: Param, read_only: bool, show_read_only: bool) -> str:
    head = [f'[{decl.unit}]'] if decl.unit else []
    if decl.range is not None and not decl.range.unbounded:
        head.append(str(decl.range))
    if read_only and show_read_only:
        head.append('read-only')
    tail = decl.note or ' | '.join(decl.choices)
    return '; '.join(p for p in (', '.join(head), tail) if p)


def _block(text: str, indent: str) -> list[str]:
    return [indent + line if line else line for line in text.splitlines()]


def yaml_text(node: str) -> str:
    """The defaults file of ``node`` (controller, plant, reference)."""
    layout = LAYOUTS[node]
    entries = NODES[node].entries()
    show_read_only = not NODES[node].all_read_only
    lines = ['/**:', '  ros__parameters:']
    for entry in entries:
        depth = entry.name.count('.')
        indent = _INDENT + '  ' * depth
        key = entry.name.rsplit('.', 1)[-1]
        if entry.name in layout.before:
            lines += _block(layout.before[entry.name], indent)
        if isinstance(entry.decl, Group):
            lines.append(f'{indent}{key}:' + (f'  # {entry.decl.doc}' if entry.decl.doc else ''))
            continue
        comment = _comment(entry.decl, entry.read_only, show_read_only)
        lines.append(f'{indent}{key}: {yaml_value(entry.decl.default)}' + (f'  # {comment}' if comment else ''))
    lines += _block(layout.footer, _INDENT)
    return layout.header + _GENERATED + '\n'.join(lines) + '\n'


def _cell(text: str) -> str:
    return text.replace('|', '\\|')


def readme_table(node: str) -> str:
    """The README table of ``node``: name | default | unit | range | dynamic | description."""
    rows = ['| name | default | unit | range | dynamic | description |', '|---|---|---|---|---|---|']
    for entry in NODES[node].entries():
        decl = entry.decl
        if not isinstance(decl, Param):
            continue
        if decl.choices:
            rng = 'one of ' + ', '.join(f'`{c}`' for c in decl.choices)
        else:
            rng = f'`{decl.range}`' if decl.range else ''
        cells = [
            f'`{entry.name}`',
            f'`{yaml_value(decl.default)}`',
            decl.unit,
            rng,
            'no' if entry.read_only else 'yes',
            decl.doc,
        ]
        rows.append('| ' + ' | '.join(_cell(c) for c in cells) + ' |')
    return '\n'.join(rows) + '\n'


def _markers(node: str) -> tuple[str, str]:
    return f'<!-- parameters:{node}:begin -->', f'<!-- parameters:{node}:end -->'


def render_readme(text: str) -> str:
    """``text`` with every node's table between its markers replaced by the generated one."""
    for node in LAYOUTS:
        begin, end = _markers(node)
        pattern = re.compile(re.escape(begin) + r'.*?' + re.escape(end), re.DOTALL)
        if len(pattern.findall(text)) != 1:
            msg = f'README.md needs exactly one {begin} ... {end} block'
            raise ValueError(msg)
        text = pattern.sub(lambda _m, b=begin, e=end, n=node: f'{b}\n{readme_table(n)}{e}', text)
    return text


def _targets(root: Path) -> dict[Path, str]:
    """Every generated file and the text it must hold."""
    out = {root / 'config' / f'{node}.yaml': yaml_text(node) for node in LAYOUTS}
    readme = root / 'README.md'
    out[readme] = render_readme(readme.read_text(encoding='utf-8'))
    return out


def check(root: Path = ROOT) -> list[Path]:
    """The generated files whose text differs from what the declarations give."""
    return [path for path, text in _targets(root).items() if path.read_text(encoding='utf-8') != text]


def write(root: Path = ROOT) -> list[Path]:
    """Rewrite every generated file that drifted; the paths written."""
    stale = check(root)
    targets = _targets(root)
    for path in stale:
        path.write_text(targets[path], encoding='utf-8')
    return stale


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='python -m unicycle_abc_ros.parameters', description=__doc__.split('\n')[0])
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument('--write', action='store_true', help='rewrite the config files and README tables')
    mode.add_argument('--check', action='store_true', help='exit 1 if any of them differs from the declarations')
    p.add_argument('--root', type=Path, default=ROOT, help='source checkout (default: %(default)s)')
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        paths = write(args.root) if args.write else check(args.root)
    except (OSError, ValueError) as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    for path in paths:
        print(f'{"wrote" if args.write else "differs from the declarations"}: {path}')
    if args.check and paths:
        print('run: python -m unicycle_abc_ros.parameters --write', file=sys.stderr)
        return 1
    return 0
