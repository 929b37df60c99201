"""The split of ``make test``: the tests that touch DDS run one at a time, the rest on both cores.

Every test that asks for a ``domain_id`` (and so ``spawn``, ``ros`` and the live-loop fixtures)
is marked ``ros`` at collection, beside those marked by hand. ``make test`` runs ``-m 'not ros'``
with pytest-xdist, then ``-m ros`` serially, so that no live loop's timing is measured beside
another test's load. Under ``UNICYCLE_ABC_NO_DDS=1`` (the parallel group) acquiring a domain or
``rclpy.init`` raises: a DDS test left unmarked fails there instead of running beside the others.
"""

from __future__ import annotations

import os

import pytest

GUARD = 'UNICYCLE_ABC_NO_DDS'
REFUSED = 'uses DDS but is not marked `ros` (make test runs unmarked tests in parallel)'


def pytest_collection_modifyitems(items) -> None:
    for item in items:
        if 'domain_id' in getattr(item, 'fixturenames', ()):
            item.add_marker(pytest.mark.ros)


def pytest_configure(config) -> None:
    if os.environ.get(GUARD) != '1':
        return
    import rclpy

    from unicycle_abc_ros import dds

    def refuse(*_args, **_kwargs):
        raise RuntimeError(f'this test {REFUSED}')

    rclpy.init = refuse
    dds.DomainLease.__init__ = refuse  # every domain id, the demo's and the benchmarks' included
