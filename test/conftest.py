"""Suite-wide settings: every rclpy context in this process uses the project's DDS profile."""

from __future__ import annotations

import os

import pytest
from dds_guard import pytest_collection_modifyitems, pytest_configure  # noqa: F401 - the hooks of make test's split
from ros_harness import DDS_PROFILE, NodeProcess, next_domain_id, release_domain_id, ros_env

# Set before any test calls rclpy.init(), so in-process participants are loopback/SHM only too.
os.environ['FASTDDS_DEFAULT_PROFILES_FILE'] = str(DDS_PROFILE)
os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(DDS_PROFILE)  # the name Fast DDS 2.14 reads
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
os.environ.setdefault('MPLBACKEND', 'Agg')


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
