"""The pure fault models: each does what its name says, and nothing outside its window."""

from __future__ import annotations

import math

import pytest

from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.faults import Fault, FaultInjector, OdomRecord


def _rec(k: int) -> OdomRecord:
    return OdomRecord(k * 10_000_000, 'odom', 0.1 * k, 0.0, 0.0, 0.0, 0.0, 1.0, 0.5, 0.6)


def _run(faults, n=20, dt=0.01):
    inj = FaultInjector(faults, seed=3)
    out = []
    for k in range(n):
        out += inj.push(k * dt, _rec(k))
    return inj, out


def test_no_fault_passes_every_message_through_unchanged():
    _, out = _run([])
    assert [r for _, r in out] == [_rec(k) for k in range(20)]


def test_dropout_drops_exactly_the_window():
    inj, out = _run([Fault('dropout', start_s=0.05, duration_s=0.05)])
    assert [r.stamp_ns // 10_000_000 for _, r in out] == [0, 1, 2, 3, 4, *range(10, 20)]
    assert inj.dropped == 5


def test_delay_with_jitter_publishes_later_by_bounded_amounts():
    _, out = _run([Fault('delay', delay_s=0.2, jitter_s=0.05)])
    lags = [t - r.stamp_ns * 1e-9 for t, r in out]
    assert all(0.2 <= lag <= 0.25 + 1e-12 for lag in lags)
    assert len(set(round(lag, 9) for lag in lags)) > 1


def test_reorder_delivers_stamps_out_of_order():
    _, out = _run([Fault('reorder', start_s=0.0, duration_s=0.04)], n=6)
    assert [r.stamp_ns // 10_000_000 for _, r in out] == [1, 0, 3, 2, 4, 5]


def test_duplicate_publishes_the_same_stamp_twice():
    _, out = _run([Fault('duplicate', duration_s=0.02)], n=4)
    assert [r.stamp_ns // 10_000_000 for _, r in out] == [0, 0, 1, 1, 2, 3]


def test_teleport_shift_persists_after_its_window_opens():
    _, out = _run([Fault('teleport', start_s=0.1, duration_s=0.01, dx=1.0, dy=-0.5)], n=15)
    dxs = [r.x - 0.1 * (r.stamp_ns // 10_000_000) for _, r in out]
    dys = [r.y for _, r in out]
    assert dxs[:10] == pytest.approx([0.0] * 10) and dxs[10:] == pytest.approx([1.0] * 5)
    assert dys == [0.0] * 10 + [-0.5] * 5
    assert all((r.qz, r.qw) == (0.0, 1.0) for _, r in out)


def test_teleport_turn_is_a_rigid_frame_change_about_the_jump_pose():
    # The robot drives +x at 0.1 m per message. Turned by pi about its pose at the jump (x = 1.0 at
    # message 10) and shifted by dx = 1: message k >= 10 lies at 1 + 1 - (0.1 k - 1) = 3 - 0.1 k, so
    # the jumped stream drives -x, along its jumped heading (yaw pi), at the same speed.
    _, out = _run([Fault('teleport', start_s=0.1, duration_s=0.01, dx=1.0, dtheta=math.pi)], n=15)
    xs = [r.x for _, r in out]
    assert xs[:10] == pytest.approx([0.1 * k for k in range(10)])
    assert xs[10:] == pytest.approx([3.0 - 0.1 * k for k in range(10, 15)])
    assert all(r.y == pytest.approx(0.0, abs=1e-12) for _, r in out)
    # Rotating the identity by pi about z gives (0, 0, 1, 0).
    assert (out[-1][1].qz, out[-1][1].qw) == pytest.approx((1.0, 0.0), abs=1e-12)


@pytest.mark.parametrize(('kind', 'check'), [('nan', math.isnan), ('inf', math.isinf)])
def test_non_finite_faults_poison_the_named_field(kind, check):
    _, out = _run([Fault(kind, field='omega', start_s=0.0, duration_s=0.03)], n=5)
    assert [check(r.omega) for _, r in out] == [True, True, True, False, False]


def test_bad_quaternion_and_wrong_frame_alter_only_their_fields():
    _, out = _run([Fault('bad_quaternion', scale=3.0), Fault('wrong_frame')], n=2)
    r = out[0][1]
    assert (r.qw, r.frame_id, r.x) == (3.0, 'map', 0.0)


def test_stale_stamp_freezes_the_header_stamp():
    _, out = _run([Fault('stale_stamp', start_s=0.02, duration_s=0.03)], n=7)
    assert [r.stamp_ns // 10_000_000 for _, r in out] == [0, 1, 2, 2, 2, 5, 6]


def test_unknown_fault_is_rejected_with_the_known_kinds():
    with pytest.raises(ConfigError, match='dropout'):
        Fault('gremlin')
