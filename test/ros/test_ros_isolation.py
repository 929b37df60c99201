"""ROS stays where it belongs: the ROS-free layers import without rclpy, and a test that uses DDS cannot run in
``make test``'s parallel group unmarked.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

from package_harness import LEAKY_ENV, PKG_DIR, REPO, RUN_TIMEOUT_S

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

# (module, optional).
_ROS_FREE = [
    ('unicycle_abc_ros.core', False),
    ('unicycle_abc_ros.sim', False),
    ('unicycle_abc_ros.analysis', False),
    ('unicycle_abc_ros.bags', False),
    ('unicycle_abc_ros.contract', False),
    ('unicycle_abc_ros.errors', False),
    ('unicycle_abc_ros.parameters', False),  # the parameter schema: the tuner reads its gain ranges
    ('unicycle_abc_ros.cli', False),  # every command that is not a node
    ('unicycle_abc_ros.processes', False),
    ('unicycle_abc_ros.recording', False),
    ('unicycle_abc_ros.sim.plant_config', False),
    ('unicycle_abc_ros.dds', False),
]


def _ros_modules_imported_by_ros_free_layers(pythonpath: Path) -> dict[str, object]:
    env = {k: v for k, v in os.environ.items() if k not in LEAKY_ENV}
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
