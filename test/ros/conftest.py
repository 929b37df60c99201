"""Fixtures of the ros tests."""

from __future__ import annotations

import pytest


@pytest.fixture
def probe(domain_id):
    """A :class:`probe_harness.Probe` on this test's domain, closed at teardown."""
    from probe_harness import Probe

    p = Probe(domain_id)
    yield p
    p.close()
