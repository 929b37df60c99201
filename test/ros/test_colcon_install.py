"""The package builds with colcon into the tree that ``ros2 run`` looks up, and what ``ros2 run`` then starts works.

No ROS install is needed: colcon-core, colcon-ros and colcon-python-setup-py come from PyPI (requirements.txt).
colcon-ros reads ``<build_type>ament_python</build_type>`` from package.xml and runs setup.py with the
interpreter colcon itself runs on, so the installed scripts get the venv's python as their shebang.
"""

from __future__ import annotations

import configparser
import json
import os
import shutil
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from package_harness import BIN, LEAKY_ENV, REPO, RUN_TIMEOUT_S, SKIP_PARTS, declared_console_scripts, package_name

# What a colcon build needs from the checkout: the three setup files, the ament index marker,
# the Python package and the config that data_files ships.
PACKAGE_SOURCES = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'unicycle_abc_ros', 'config', 'launch')

COLCON_TIMEOUT_S = 120.0  # a clean build takes about 1 s; the bound only stops a hung build


def _entry_points_txt(path: Path) -> dict[str, str]:
    parser = configparser.ConfigParser(interpolation=None, delimiters=('=',))
    parser.optionxform = str  # keep executable names as written
    parser.read(path)
    return {name: target.strip() for name, target in parser['console_scripts'].items()}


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
        if (REPO / rel).is_file() and not SKIP_PARTS.intersection(rel.parts) and rel.suffix != '.pyc':
            keep.append(rel)
    return sorted(set(keep))


def _hermetic_env(tmp: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in LEAKY_ENV}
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
        self.prefix = self.install / package_name()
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
    src = ws / 'src' / package_name()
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
    pkg = package_name()
    prefix = colcon_install.prefix
    declared = declared_console_scripts()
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
    pkg = package_name()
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
