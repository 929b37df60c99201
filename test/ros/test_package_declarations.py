"""The package declares what it imports: ROS packages in package.xml, third-party ones pinned with their rosdep keys,
and setup.py, setup.cfg and package.xml agree on name, version and where scripts go.
"""

from __future__ import annotations

import ast
import configparser
import re
import sys
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path

from package_harness import PKG_DIR, REPO, SKIP_PARTS, package_name, package_xml, setup_py_keywords


def _deps(root: ET.Element, *tags: str) -> set[str]:
    return {el.text.strip() for tag in tags for el in root.iter(tag) if el.text}


def _imported_top_level_names(root: Path) -> dict[str, set[str]]:
    """Top-level module name -> files under ``root`` that import it (absolute imports, any scope)."""
    found: dict[str, set[str]] = {}
    for path in sorted(root.rglob('*.py')):
        if SKIP_PARTS.intersection(path.parts):
            continue
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.partition('.')[0], set()).add(str(path.relative_to(REPO)))
    return found


_ROS_PACKAGES = {
    'rclpy',
    'ament_index_python',
    'builtin_interfaces',
    'rcl_interfaces',
    'launch',
    'launch_ros',
    'launch_testing',
    'launch_testing_ros',
    'message_filters',
    'rosbag2_py',
    'rpyutils',
    'tf2_ros',
}


def _is_ros_package(top_level: str) -> bool:
    """True for a ROS 2 package name (an exec_depend key), such as rclpy or nav_msgs."""
    return (
        top_level in _ROS_PACKAGES
        or top_level.endswith(('_msgs', '_srvs', '_interfaces'))
        or top_level.startswith(('rclpy', 'rcl_', 'rmw', 'rosidl_', 'ament_', 'tf2_', 'launch_'))
    )


def test_package_xml_declares_run_and_test_dependencies() -> None:
    root = package_xml()
    assert root.get('format') == '3'
    assert root.findtext('export/build_type') == 'ament_python'
    run_deps = _deps(root, 'exec_depend', 'depend')
    test_deps = _deps(root, 'test_depend', 'depend')

    ros_imports = {name: files for name, files in _imported_top_level_names(PKG_DIR).items() if _is_ros_package(name)}
    missing = {name: sorted(files) for name, files in ros_imports.items() if name not in run_deps}
    assert not missing, f'ROS packages imported but not declared as <exec_depend>: {missing}'

    # Tests may also use test-only ROS packages (launch_testing, ...): declared as run or test dependencies.
    test_ros = {
        name: files for name, files in _imported_top_level_names(REPO / 'test').items() if _is_ros_package(name)
    }
    missing = {name: sorted(files) for name, files in test_ros.items() if name not in run_deps | test_deps}
    assert not missing, f'ROS packages imported by tests but not declared: {missing}'

    assert 'python3-pytest' in test_deps


# rosdep keys of the third-party libraries that have one; the others are pip-only (requirements.txt).
_ROSDEP_KEYS = {'numpy': 'python3-numpy', 'pyyaml': 'python3-yaml', 'matplotlib': 'python3-matplotlib'}


def _normalise(dist: str) -> str:
    return re.sub(r'[-_.]+', '-', dist).lower()


def test_every_third_party_import_is_pinned_and_has_its_rosdep_key() -> None:
    pins = set()
    for line in (REPO / 'requirements.txt').read_text().splitlines():
        match = re.match(r'\s*([A-Za-z0-9][A-Za-z0-9._-]*)(\[[^\]]*\])?\s*==', line)
        if match:
            pins.add(_normalise(match.group(1)))
    run_deps = _deps(package_xml(), 'exec_depend', 'depend')
    providers = metadata.packages_distributions()
    own = package_name()
    for name, files in sorted(_imported_top_level_names(PKG_DIR).items()):
        if name in sys.stdlib_module_names or name == own or _is_ros_package(name):
            continue
        dists = {_normalise(d) for d in providers.get(name, [])}
        assert dists, f'{name} (imported by {sorted(files)}) is not installed in this environment'
        assert dists & pins, f'{name} (imported by {sorted(files)}) comes from {dists}, none pinned in requirements.txt'
        for dist in dists & _ROSDEP_KEYS.keys():
            assert _ROSDEP_KEYS[dist] in run_deps, f'package.xml lacks <exec_depend>{_ROSDEP_KEYS[dist]}</exec_depend>'


def test_setup_py_and_package_xml_agree_on_name_and_version() -> None:
    keywords = setup_py_keywords()
    root = package_xml()
    assert keywords['name'] == root.findtext('name').strip()
    assert keywords['version'] == root.findtext('version').strip()


def test_setup_cfg_installs_scripts_where_ros2_run_looks() -> None:
    parser = configparser.ConfigParser(interpolation=None)  # '$base' is setuptools' syntax, not configparser's
    parser.read(REPO / 'setup.cfg')
    expected = f'$base/lib/{package_name()}'
    assert parser.get('develop', 'script_dir', fallback=None) == expected  # colcon build --symlink-install
    assert parser.get('install', 'install_scripts', fallback=None) == expected  # colcon build
