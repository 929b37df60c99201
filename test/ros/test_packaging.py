"""The package builds with colcon into the tree that ``ros2 run`` looks up, and declares what it imports.

No ROS install is needed: colcon-core, colcon-ros and colcon-python-setup-py come from PyPI (requirements.txt).
colcon-ros reads ``<build_type>ament_python</build_type>`` from package.xml and runs setup.py with the
interpreter colcon itself runs on, so the installed scripts get the venv's python as their shebang.
"""

from __future__ import annotations

import ast
import configparser
import json
import os
import re
import shutil
import stat
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PKG_DIR = REPO / 'unicycle_abc_ros'
BIN = Path(sys.executable).parent

# What a colcon build needs from the checkout: the three setup files, the ament index marker,
# the Python package and the config that data_files ships.
PACKAGE_SOURCES = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'unicycle_abc_ros', 'config', 'launch')
_SKIP_PARTS = {'__pycache__', '.venv', 'build', 'install', 'log', '.pytest_cache', '.hypothesis'}

# Variables that would make the build depend on the caller's shell: a sourced ROS or colcon
# workspace, user colcon defaults and mixins, or another interpreter's PYTHONPATH.
_LEAKY_ENV = (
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

COLCON_TIMEOUT_S = 120.0  # a clean build takes about 1 s; the bound only stops a hung build
RUN_TIMEOUT_S = 60.0

# --------------------------------------------------------------------------------------------
# Reading the package's declarations
# --------------------------------------------------------------------------------------------


def _package_xml() -> ET.Element:
    return ET.parse(REPO / 'package.xml').getroot()


def _package_name() -> str:
    return _package_xml().findtext('name').strip()


def _deps(root: ET.Element, *tags: str) -> set[str]:
    return {el.text.strip() for tag in tags for el in root.iter(tag) if el.text}


def _setup_py_keywords() -> dict[str, object]:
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


def _declared_console_scripts() -> dict[str, str]:
    """``name -> module:function`` for every console_script in setup.py."""
    scripts = _setup_py_keywords()['entry_points']['console_scripts']
    return dict(_split_entry_point(spec) for spec in scripts)


def _split_entry_point(spec: str) -> tuple[str, str]:
    name, _, target = spec.partition('=')
    return name.strip(), target.strip()


def _entry_points_txt(path: Path) -> dict[str, str]:
    parser = configparser.ConfigParser(interpolation=None, delimiters=('=',))
    parser.optionxform = str  # keep executable names as written
    parser.read(path)
    return {name: target.strip() for name, target in parser['console_scripts'].items()}


def _imported_top_level_names(root: Path) -> dict[str, set[str]]:
    """Top-level module name -> files under ``root`` that import it (absolute imports, any scope)."""
    found: dict[str, set[str]] = {}
    for path in sorted(root.rglob('*.py')):
        if _SKIP_PARTS.intersection(path.parts):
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


# --------------------------------------------------------------------------------------------
# colcon build into a temporary workspace
# --------------------------------------------------------------------------------------------


def _package_files() -> list[Path]:
    """The package's files, relative to the repo: tracked plus untracked-but-not-ignored, as a clone would have."""
    try:
        out = subprocess.run(
            ['git', 'ls-files', '--cached', '--others', '--exclude-standard', '-z', '--', *PACKAGE_SOURCES],
            cwd=REPO,
            capture_output=True,
            check=True,
            timeout=30,
        ).stdout.decode()
        files = [Path(p) for p in out.split('\0') if p]
    except (OSError, subprocess.SubprocessError):  # not a git checkout (an sdist, a copied tree)
        files = [p.relative_to(REPO) for src in PACKAGE_SOURCES for p in sorted((REPO / src).rglob('*'))]
        files += [Path(src) for src in PACKAGE_SOURCES if (REPO / src).is_file()]
    keep = []
    for rel in files:
        # a tracked file that is deleted in the working tree is still listed by --cached
        if (REPO / rel).is_file() and not _SKIP_PARTS.intersection(rel.parts) and rel.suffix != '.pyc':
            keep.append(rel)
    return sorted(set(keep))


def _hermetic_env(tmp: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in _LEAKY_ENV}
    env['PATH'] = os.pathsep.join([str(BIN), env.get('PATH', '/usr/bin:/bin')])
    env['COLCON_HOME'] = str(tmp / 'colcon_home')  # no user defaults.yaml or mixins
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    env.setdefault('MPLBACKEND', 'Agg')
    return env


class ColconInstall:
    """A workspace built by ``colcon build``, and the environment that sourcing its setup.sh gives."""

    def __init__(self, ws: Path, env: dict[str, str], build_output: str) -> None:
        self.ws = ws
        self.install = ws / 'install'
        self.prefix = self.install / _package_name()
        self.build_output = build_output
        self.env = env

    @property
    def site_packages(self) -> Path:
        return self.prefix / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' / 'site-packages'

    def sourced_env(self) -> dict[str, str]:
        """``. install/setup.sh`` in a POSIX shell, as a ROS user does before ``ros2 run``."""
        dump = 'import json, os; print(json.dumps(dict(os.environ)))'
        proc = subprocess.run(
            [
                'sh',
                '-c',
                '. "$0" >/dev/null && exec "$1" -c "$2"',
                str(self.install / 'setup.sh'),
                sys.executable,
                dump,
            ],
            env=self.env,
            capture_output=True,
            text=True,
            timeout=RUN_TIMEOUT_S,
            check=False,
        )
        assert proc.returncode == 0, f'sourcing setup.sh failed:\n{proc.stderr}'
        return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory) -> ColconInstall:
    colcon = BIN / 'colcon'
    if not colcon.exists():
        pytest.fail(
            f'{colcon} is missing: colcon-core, colcon-ros and colcon-python-setup-py are pinned in requirements.txt'
        )
    tmp = tmp_path_factory.mktemp('colcon')
    ws = tmp / 'ws'
    src = ws / 'src' / _package_name()
    for rel in _package_files():
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / rel, src / rel)
    env = _hermetic_env(tmp)
    cmd = [
        str(colcon),
        '--log-base',
        str(ws / 'log'),
        'build',
        '--base-paths',
        'src',
        '--build-base',
        'build',
        '--install-base',
        'install',
    ]
    try:
        proc = subprocess.run(
            cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=COLCON_TIMEOUT_S, check=False
        )
    except subprocess.TimeoutExpired as err:
        pytest.fail(f'colcon build did not finish within {COLCON_TIMEOUT_S} s:\n{err.stdout}\n{err.stderr}')
    output = f'$ {" ".join(cmd)}\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}'
    assert proc.returncode == 0, output
    return ColconInstall(ws, env, output)


# The lookup that `ros2 run <package> <executable>` does (ros2run/api: get_executable_paths), run in
# the environment that sourcing install/setup.sh gives: the ament index on AMENT_PREFIX_PATH names
# the package's prefix, and every executable file under <prefix>/lib/<package> is an executable.
_ROS2_RUN_LOOKUP = textwrap.dedent("""
    import json, os, sys
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    import unicycle_abc_ros
    pkg = sys.argv[1]
    prefix = get_package_prefix(pkg)
    found = []
    for dirpath, dirnames, filenames in os.walk(os.path.join(prefix, 'lib', pkg)):
        dirnames[:] = sorted(d for d in dirnames if d[0] not in '._')
        found += [os.path.join(dirpath, f) for f in sorted(filenames) if os.access(os.path.join(dirpath, f), os.X_OK)]
    print(json.dumps({'prefix': prefix, 'share': get_package_share_directory(pkg), 'executables': found,
                      'module_file': unicycle_abc_ros.__file__}))
""")


@pytest.mark.slow
def test_colcon_build_installs_what_ros2_run_looks_up(colcon_install: ColconInstall) -> None:
    pkg = _package_name()
    prefix = colcon_install.prefix
    declared = _declared_console_scripts()
    assert declared, 'setup.py declares no console_scripts'

    # colcon-ros built it as ament_python: the package's hooks put it on AMENT_PREFIX_PATH.
    hooks = prefix / 'share' / pkg / 'hook'
    assert (hooks / 'ament_prefix_path.dsv').is_file(), colcon_install.build_output

    # The ament index marker that get_package_prefix() (and so `ros2 run`) searches for.
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg).is_file()

    # The egg-info that setuptools built lists exactly the console_scripts that setup.py declares.
    egg_info = colcon_install.ws / 'build' / pkg / f'{pkg}.egg-info' / 'entry_points.txt'
    assert _entry_points_txt(egg_info) == declared

    # One executable file per console_script in <prefix>/lib/<pkg>, the directory setup.cfg names.
    lib = prefix / 'lib' / pkg
    for name in declared:
        script = lib / name
        assert script.is_file(), f'{script} was not installed; contents of {lib}: {sorted(os.listdir(lib))}'
        assert script.stat().st_mode & stat.S_IXUSR, f'{script} is not executable'
        assert script.read_text().startswith('#!'), f'{script} has no shebang line'

    # Share: package.xml and every file of config/, scenarios and the DDS profile among them.
    share = prefix / 'share' / pkg
    assert (share / 'package.xml').read_bytes() == (REPO / 'package.xml').read_bytes()
    shipped = {p.name for p in (REPO / 'config').iterdir() if p.is_file()}
    installed = {p.name for p in (share / 'config').iterdir()}
    assert installed == shipped
    assert 'fastdds_localhost.xml' in installed
    assert any(name.endswith('.yaml') for name in installed), f'no scenario YAML installed: {sorted(installed)}'
    # Where `ros2 launch unicycle_abc_ros <file>` looks: share/<pkg>/launch, every launch file of the checkout.
    launch_files = {p.name for p in (REPO / 'launch').glob('*.launch.py')}
    assert {'sim.launch.py', 'controller.launch.py'} <= launch_files
    assert {p.name for p in (share / 'launch').iterdir()} == launch_files

    # What ros2 run itself resolves after `. install/setup.sh`.
    env = colcon_install.sourced_env()
    assert str(colcon_install.site_packages) in env.get('PYTHONPATH', '').split(os.pathsep)
    proc = subprocess.run(
        # cwd outside the checkout: `python -c` puts the cwd first on sys.path, which would shadow the install
        [sys.executable, '-c', _ROS2_RUN_LOOKUP, pkg],
        env=env,
        cwd=colcon_install.ws,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    lookup = json.loads(proc.stdout.strip().splitlines()[-1])
    assert Path(lookup['prefix']) == prefix
    assert Path(lookup['share']) == share
    assert {Path(p).name for p in lookup['executables']} == set(declared)
    # The installed copy of the package is the one imported, not the checkout's editable install.
    assert Path(lookup['module_file']).is_relative_to(colcon_install.site_packages), lookup['module_file']


@pytest.mark.slow
def test_colcon_installed_simulate_starts(colcon_install: ColconInstall) -> None:
    pkg = _package_name()
    script = colcon_install.prefix / 'lib' / pkg / 'simulate'
    # Exactly what `ros2 run unicycle_abc_ros simulate --help` executes: the file itself, whose
    # shebang is the interpreter colcon ran on, with PYTHONPATH from setup.sh.
    proc = subprocess.run(
        [str(script), '--help'],
        env=colcon_install.sourced_env(),
        cwd=colcon_install.ws,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        check=False,
    )
    assert proc.returncode == 0, f'stdout:\n{proc.stdout}\nstderr:\n{proc.stderr}'
    assert 'usage' in proc.stdout.lower(), proc.stdout


# --------------------------------------------------------------------------------------------
# Declarations
# --------------------------------------------------------------------------------------------


def test_package_xml_declares_run_and_test_dependencies() -> None:
    root = _package_xml()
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
    run_deps = _deps(_package_xml(), 'exec_depend', 'depend')
    providers = metadata.packages_distributions()
    own = _package_name()
    for name, files in sorted(_imported_top_level_names(PKG_DIR).items()):
        if name in sys.stdlib_module_names or name == own or _is_ros_package(name):
            continue
        dists = {_normalise(d) for d in providers.get(name, [])}
        assert dists, f'{name} (imported by {sorted(files)}) is not installed in this environment'
        assert dists & pins, f'{name} (imported by {sorted(files)}) comes from {dists}, none pinned in requirements.txt'
        for dist in dists & _ROSDEP_KEYS.keys():
            assert _ROSDEP_KEYS[dist] in run_deps, f'package.xml lacks <exec_depend>{_ROSDEP_KEYS[dist]}</exec_depend>'


def test_setup_py_and_package_xml_agree_on_name_and_version() -> None:
    keywords = _setup_py_keywords()
    root = _package_xml()
    assert keywords['name'] == root.findtext('name').strip()
    assert keywords['version'] == root.findtext('version').strip()


def test_setup_cfg_installs_scripts_where_ros2_run_looks() -> None:
    parser = configparser.ConfigParser(interpolation=None)  # '$base' is setuptools' syntax, not configparser's
    parser.read(REPO / 'setup.cfg')
    expected = f'$base/lib/{_package_name()}'
    assert parser.get('develop', 'script_dir', fallback=None) == expected  # colcon build --symlink-install
    assert parser.get('install', 'install_scripts', fallback=None) == expected  # colcon build


# --------------------------------------------------------------------------------------------
# The ROS-free layers stay ROS-free
# --------------------------------------------------------------------------------------------

# Run in a fresh interpreter: imports every module of the ROS-free layers one at a time and reports,
# for each, the ROS modules that first appeared in sys.modules while importing it.
_IMPORT_GUARD = textwrap.dedent("""
    import importlib, json, pkgutil, sys

    def ros_modules():
        out = set()
        for name in list(sys.modules):
            top = name.partition('.')[0]
            if (top.startswith(('rclpy', 'rcl_', 'rmw', 'rosidl')) or top.endswith(('_msgs', '_srvs', '_interfaces'))):
                out.add(name)
        return out

    seen, report, imported = ros_modules(), {}, []
    if seen:  # already loaded by site or sitecustomize: still a violation of "not in sys.modules"
        report['<interpreter start-up>'] = sorted(seen)

    def visit(name):
        module = importlib.import_module(name)
        imported.append(name)
        new = ros_modules() - seen
        if new:
            report[name] = sorted(new)
            seen.update(new)
        for info in pkgutil.iter_modules(getattr(module, '__path__', []), name + '.'):
            visit(info.name)

    for root, optional in json.loads(sys.argv[1]):
        try:
            importlib.import_module(root)
        except ModuleNotFoundError as err:
            if optional and err.name == root:
                continue
            raise
        visit(root)
    print(json.dumps({'report': report, 'imported': imported, 'loaded_at_end': sorted(ros_modules())}))
""")

# (module, optional): analysis is written in a later issue.
_ROS_FREE = [
    ('unicycle_abc_ros.core', False),
    ('unicycle_abc_ros.sim', False),
    ('unicycle_abc_ros.analysis', True),
    ('unicycle_abc_ros.contract', False),
    ('unicycle_abc_ros.errors', False),
    ('unicycle_abc_ros.parameters', False),  # the parameter schema: the tuner reads its gain ranges
    ('unicycle_abc_ros.tuning', False),
    ('unicycle_abc_ros.processes', False),
    ('unicycle_abc_ros.recording', False),
    ('unicycle_abc_ros.sim.plant_config', False),
    ('unicycle_abc_ros.dds', False),
]


def _ros_modules_imported_by_ros_free_layers(pythonpath: Path) -> dict[str, object]:
    env = {k: v for k, v in os.environ.items() if k not in _LEAKY_ENV}
    env['PYTHONPATH'] = str(pythonpath)
    env.setdefault('MPLBACKEND', 'Agg')
    proc = subprocess.run(
        [sys.executable, '-c', _IMPORT_GUARD, json.dumps(_ROS_FREE)],
        cwd=pythonpath,
        env=env,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_core_sim_analysis_import_without_rclpy() -> None:
    result = _ros_modules_imported_by_ros_free_layers(REPO)
    assert 'unicycle_abc_ros.core.laws' in result['imported']  # the walk reached the submodules
    assert result['report'] == {}, (
        f'ROS modules imported by the ROS-free layers (module -> new ROS modules): {result["report"]}'
    )
    assert result['loaded_at_end'] == []


def test_import_guard_reports_rclpy_added_to_core(tmp_path: Path) -> None:
    # A copy of the package whose core imports rclpy, shadowing the checkout on PYTHONPATH. A stub
    # rclpy stands in for the real one, so the check does not depend on rclpy being installed.
    shutil.copytree(PKG_DIR, tmp_path / 'unicycle_abc_ros', ignore=shutil.ignore_patterns('__pycache__'))
    (tmp_path / 'rclpy').mkdir()
    (tmp_path / 'rclpy' / '__init__.py').write_text('')
    core_init = tmp_path / 'unicycle_abc_ros' / 'core' / '__init__.py'
    core_init.write_text(core_init.read_text() + '\nimport rclpy  # noqa: E402, F401\n')

    result = _ros_modules_imported_by_ros_free_layers(tmp_path)
    assert result['report'] == {'unicycle_abc_ros.core': ['rclpy']}


def test_make_test_runs_the_dds_tests_serially_and_a_dds_test_left_unmarked_fails_in_the_parallel_group(tmp_path):
    make = (REPO / 'Makefile').read_text()
    assert "UNICYCLE_ABC_NO_DDS=1 $(PY) -m pytest -n 2 -m 'not ros'" in make and '$(PY) -m pytest -m ros' in make
    (tmp_path / 'test_probe.py').write_text(
        textwrap.dedent("""
            import pytest
            import rclpy

            @pytest.fixture
            def domain_id():
                return 1

            def test_asks_for_a_domain(domain_id):  # marked ros at collection: not in this group
                pass

            def test_starts_rclpy_unmarked():
                rclpy.init()

            def test_takes_a_domain_unmarked():
                from unicycle_abc_ros import dds
                dds.acquire_domain_id()

            def test_pure():
                assert 1 + 1 == 2
        """)
    )
    env = {**os.environ, 'UNICYCLE_ABC_NO_DDS': '1', 'PYTHONPATH': str(REPO / 'test/harness')}
    cmd = [
        sys.executable,
        '-m',
        'pytest',
        '-q',
        '-p',
        'no:cacheprovider',
        '-p',
        'dds_guard',
        '-m',
        'not ros',
        'test_probe.py',
    ]
    out = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120).stdout
    assert '2 failed, 1 passed, 1 deselected' in out, out
    assert out.count('is not marked `ros`') >= 2, out
