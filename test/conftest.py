"""Suite-wide settings: every rclpy context in this process uses the project's DDS profile."""

from __future__ import annotations

import os

import pytest
from ros_harness import DDS_PROFILE, NodeProcess, next_domain_id, release_domain_id, ros_env

# Set before any test calls rclpy.init(), so in-process participants are loopback/SHM only too.
os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] = str(DDS_PROFILE)
os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(DDS_PROFILE)  # the name Fast DDS 2.14 reads
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
os.environ.setdefault('MPLBACKEND', 'Agg')


def pytest_collection_modifyitems(items):
    """For ``make test`` (``-n 2 --dist loadgroup``): every DDS test on one worker, in order; the rest on the other."""
    for item in items:
        item.add_marker(pytest.mark.xdist_group('dds' if item.get_closest_marker('ros') is not None else 'pure'))


def pytest_runtest_setup(item):
    """The worker of the pure tests runs at nice 19, so it takes only the CPU that the DDS tests leave.

    The DDS tests time wall-clock loops: beside a worker at normal priority (a core of simulation and
    hypothesis) they failed by the dozen; at nice 19 the scheduler gives that worker about 1.5 % of a
    core while they want it, and all of the time they spend waiting. One worker, alone: no change.
    """
    if os.environ.get('PYTEST_XDIST_WORKER') and item.get_closest_marker('ros') is None and os.nice(0) < 19:
        os.nice(19 - os.nice(0))


@pytest.fixture
def domain_id():
    """A ROS domain id that no other test on this machine uses at the same time."""
    domain = next_domain_id()
    yield domain
    release_domain_id(domain)


@pytest.fixture
def spawn(tmp_path, domain_id):
    """Start node processes on this test's domain; every one is ended by PID at teardown."""
    procs: list[NodeProcess] = []

    def _spawn(name: str, *args: str, **env: str) -> NodeProcess:
        proc = NodeProcess(name, list(args), ros_env(domain_id, **env), tmp_path)
        procs.append(proc)
        return proc

    yield _spawn
    for proc in procs:
        proc.stop()


@pytest.fixture
def ros(domain_id):
    """A test node in its own rclpy context on this test's domain, and an executor to spin it."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node('test_node', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    yield node, ex
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
