"""What the packaging tests share: the checkout, and readers of the package's declarations (package.xml, setup.py).

No ROS needed: everything here reads files.
"""

from __future__ import annotations

import ast
import xml.etree.ElementTree as ET

from ros_harness import BIN, REPO

__all__ = [
    'BIN',
    'LEAKY_ENV',
    'PKG_DIR',
    'REPO',
    'RUN_TIMEOUT_S',
    'SKIP_PARTS',
    'declared_console_scripts',
    'package_name',
    'package_xml',
    'setup_py_keywords',
]

PKG_DIR = REPO / 'unicycle_abc_ros'
#: Parts of a path that are no source of the package: caches, the venv, colcon's outputs.
SKIP_PARTS = {'__pycache__', '.venv', 'build', 'install', 'log', '.pytest_cache', '.hypothesis'}

# Variables that would make the build depend on the caller's shell: a sourced ROS or colcon
# workspace, user colcon defaults and mixins, or another interpreter's PYTHONPATH.
LEAKY_ENV = (
    'AMENT_PREFIX_PATH',
    'CMAKE_PREFIX_PATH',
    'COLCON_PREFIX_PATH',
    'COLCON_CURRENT_PREFIX',
    'COLCON_DEFAULTS_FILE',
    'COLCON_HOME',
    'COLCON_LOG_PATH',
    'PYTHONPATH',
    'PYTHONSTARTUP',
)

RUN_TIMEOUT_S = 60.0


def package_xml() -> ET.Element:
    return ET.parse(REPO / 'package.xml').getroot()


def package_name() -> str:
    return package_xml().findtext('name').strip()


def setup_py_keywords() -> dict[str, object]:
    """The literal keyword arguments of the ``setup(...)`` call, with module-level string constants resolved."""
    tree = ast.parse((REPO / 'setup.py').read_text())
    constants: dict[str, object] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            try:
                constants[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass

    class _Resolve(ast.NodeTransformer):
        def visit_Name(self, node: ast.Name) -> ast.AST:
            if node.id in constants:
                return ast.copy_location(ast.Constant(constants[node.id]), node)
            return node

    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'setup':
            keywords: dict[str, object] = {}
            for kw in node.keywords:
                try:
                    keywords[kw.arg] = ast.literal_eval(_Resolve().visit(kw.value))
                except ValueError:
                    continue  # computed values (find_packages(), glob()) are not needed here
            return keywords
    msg = 'setup.py has no setup(...) call'
    raise AssertionError(msg)


def declared_console_scripts() -> dict[str, str]:
    """``name -> module:function`` for every console_script in setup.py."""
    scripts = setup_py_keywords()['entry_points']['console_scripts']
    return dict(_split_entry_point(spec) for spec in scripts)


def _split_entry_point(spec: str) -> tuple[str, str]:
    name, _, target = spec.partition('=')
    return name.strip(), target.strip()
