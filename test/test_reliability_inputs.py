"""Input faults over real DDS: the fault injector process between the plant and the controller.

One process set for the whole module, in lockstep simulated time (the plant is the clock master):

    plant --odom_raw--> fault_injector --odom--> controller --cmd_vel--> plant
    reference --reference_raw--> fault_injector --reference--> controller

and the test's monitor, which records every command, wheel speed and controller_state. Each test
starts from tracking, sets the injector's ``faults`` (so the fault starts when the test says),
clears it, and asserts what the fault must show; the figures go to RELIABILITY.md.

Simulated time makes every figure exact to one control step (10 ms) whatever the load of the
machine: ``input_timeout_s`` is on the node clock, so "brakes within the timeout" is measured on it.
Process faults, which stop simulated time, are in test_reliability_processes.py; clock faults in
test_reliability_clock.py.
"""

from __future__ import annotations

import math
import re
import time

import pytest
from reliability_harness import (
    AT_TRUTH,
    LIMITS,
    MAX_LINEAR,
    TIMEOUT_S,
    TRACKING_TOL,
    Monitor,
    ProcessSet,
    dotted,
    record,
    ros_args,
    throttle_bound,
    warnings_naming,
    zero,
)
from ros_harness import next_domain_id

pytestmark = [pytest.mark.ros, pytest.mark.slow]

STEP_S = 0.01  # the loop's control period [s]
SIM = {'use_sim_time': True}
RAW = {'odom': 'odom_raw', 'reference': 'reference_raw'}


@pytest.fixture(scope='module')
def loop(tmp_path_factory):
    """plant (clock master), reference, fault_injector, controller: tracking the paper circle from t = 0."""
    domain_id = next_domain_id()
    ps = ProcessSet(domain_id, tmp_path_factory.mktemp('reliability_inputs'))
    mon = Monitor(domain_id, sim=True, raw=True)
    try:
        ps.start('controller', 'controller', *ros_args(**SIM, stamped_cmd_vel=True, **dotted(LIMITS), **dotted(AT_TRUTH)))
        ps.start('injector', 'fault_injector', *ros_args({'odom_in': 'odom_raw', 'reference_in': 'reference_raw'}, **SIM))
        ps.start('reference', 'reference', *ros_args({'reference': 'reference_raw'}, **SIM, min_subscribers=2))
        up = lambda: bool(mon.configs) and mon.node.count_subscribers('odom') >= 2 and mon.node.count_publishers('odom') >= 1  # noqa: E731
        assert mon.spin_until(up, 60.0, ps.alive()), 'controller or injector not up'
        ps.start(
            'plant',
            'plant',
            *ros_args(
                RAW, publish_clock=True, lockstep_wait_for_reference=True, lockstep_min_subscribers=2, stamped_cmd_vel=True
            ),
        )
        assert mon.spin_until(lambda: (mon.truth.last_s or 0.0) > 1.0, 60.0, ps.alive()), ps.log('plant')[-2000:]
        mon.wait_tracking(ps.alive())
        yield ps, mon
    finally:
        ps.stop_all()
        mon.close()


def _stamps(stream, t0: float, t1: float) -> list[float]:
    """Header stamps [s] in ``[t0, t1]`` of the messages of ``stream``, in arrival order."""
    return [t for m in stream if t0 <= (t := m.record.stamp_ns * 1e-9) <= t1]


def _gap(stream, t0: float, t1: float) -> tuple[float, float]:
    """The longest silence in ``stream`` between stamps ``t0`` and ``t1``: (last stamp before it, first after)."""
    stamps = _stamps(stream, t0, t1)
    assert len(stamps) >= 2, 'nothing received'
    i = max(range(1, len(stamps)), key=lambda k: stamps[k] - stamps[k - 1])
    return stamps[i - 1], stamps[i]


def _wall(stream, stamp: float) -> float:
    return next(m.wall for m in stream if m.record.stamp_ns * 1e-9 >= stamp)


def _rejected(mon: Monitor, topic: str, fault: str, t0: float) -> int:
    """Messages that the controller's diagnostics report as rejected for ``fault`` since ``t0``."""
    pattern = re.compile(rf'rejected \d+ {topic} messages \(([^)]*)\)')
    total = 0
    for t, text in mon.diagnostics:
        if t >= t0 and (m := pattern.search(text)):
            total += sum(int(n) for n, kind in re.findall(r'(\d+) ([^,]+)', m.group(1)) if kind.strip() == fault)
    return total


def _used_stamps(mon: Monitor, key: str, t0: float) -> set[float]:
    """Input stamps [s] that controller_state says a step used (``odom_stamp`` or ``reference_stamp``)."""
    return {round(s.values[key], 6) for s in mon.states_between(t0) if s.values['inputs_fresh'] == 1.0}


def _warned(ps: ProcessSet, phrase: str, wall_s: float) -> int:
    """Assert the controller warned naming ``phrase``, and throttled; return the count."""
    n = warnings_naming(ps.log('controller'), phrase)
    assert 1 <= n <= throttle_bound(wall_s), f'{n} warnings naming {phrase!r} in {wall_s:.1f} s of wall time'
    return n


def _start(loop) -> tuple[ProcessSet, Monitor, float, float]:
    ps, mon = loop
    mon.wait_tracking(ps.alive())
    mon.settle(ps.alive())
    return ps, mon, mon.now_s(), time.monotonic()


# --- odometry dropouts -------------------------------------------------------------------------------


def test_short_odom_dropout_below_the_timeout_keeps_driving(loop):
    ps, mon, t0, wall0 = _start(loop)
    mon.inject({'kind': 'dropout', 'duration_s': 0.3})
    mon.spin_for(0.6, ps.alive())
    mon.inject()
    mon.settle(ps.alive())
    t1 = mon.now_s()
    before, after = _gap(mon.odom_in, t0, t1)
    assert 0.15 <= after - before < TIMEOUT_S - 2 * STEP_S, f'the dropout was {after - before:.2f} s, not 0.3 s'
    # Below input_timeout_s the last odom is still fresh: not one zero command, every step tracking.
    assert not [c for c in mon.cmds_between(before, after + 0.1) if zero(c)]
    assert all(s.values['inputs_fresh'] == 1.0 for s in mon.states_between(before, after + 0.1))
    figures = mon.safety(t0, t1)
    figures['max_error_m'] = max(e for _, e in mon.error_since(mon.truth, before))
    recovered = mon.recover(after, ps.alive())
    record(
        'odom_dropout_short',
        fault='odometry dropout, short',
        injected=f'no odom for {after - before:.2f} s (< input_timeout_s = {TIMEOUT_S} s)',
        asserted='no zero command, inputs fresh throughout; limits; estimates bounded',
        test='test_reliability_inputs.py::test_short_odom_dropout_below_the_timeout_keeps_driving',
        figures={'gap_s': after - before, 'zero_commands': 0, 'time_to_recover_s': recovered, **figures},
    )


def test_long_odom_dropout_brakes_within_the_timeout_and_resumes(loop):
    ps, mon, t0, wall0 = _start(loop)
    mon.inject({'kind': 'dropout', 'duration_s': 1.0})
    mon.spin_for(1.3, ps.alive())
    mon.inject()
    mon.settle(ps.alive())
    t1 = mon.now_s()
    before, after = _gap(mon.odom_in, t0, t1)
    assert after - before > 0.9
    brake = mon.first_cmd(before, zero)
    # Derivation: the last odom is stamped `before`; the first control step at which its age exceeds
    # 0.5 s is at before + 0.51 s (steps every 10 ms; strictly older than the timeout), so the brake
    # lands in [0.5, 0.52] s; nothing else may brake earlier.
    time_to_brake = brake.t - before
    assert TIMEOUT_S < time_to_brake <= TIMEOUT_S + 2 * STEP_S + 1e-6, time_to_brake
    assert all(zero(c) for c in mon.cmds_between(brake.t, after))
    resumed = mon.first_cmd(after, lambda c: not zero(c))
    assert resumed is not None and resumed.t - after <= 3 * STEP_S + 1e-6
    recovered = mon.recover(after, ps.alive())
    figures = mon.safety(t0, mon.now_s())
    # While braking the estimates are frozen: every state of the brake shows the same estimates.
    frozen = {(s.values['v_hat'], s.values['omega_hat']) for s in mon.states_between(brake.t, after - STEP_S)}
    assert len(frozen) == 1
    n = _warned(ps, 'odom is stale', _wall(mon.odom_in, after) - _wall(mon.odom_in, before))
    record(
        'odom_dropout_long',
        fault='odometry dropout, long',
        injected=f'no odom for {after - before:.2f} s (> input_timeout_s)',
        asserted='zero within input_timeout_s + 2 steps, zero throughout, estimates frozen, resumes, '
        "warning 'odom is stale' throttled",
        test='test_reliability_inputs.py::test_long_odom_dropout_brakes_within_the_timeout_and_resumes',
        figures={
            'time_to_brake_s': time_to_brake,
            'time_to_resume_s': resumed.t - after,
            'time_to_recover_s': recovered,
            'warnings': n,
            **figures,
        },
    )


# --- delay and jitter --------------------------------------------------------------------------------


def _lags(mon: Monitor, t0: float, t1: float) -> list[float]:
    """Receipt time minus stamp [s] of each odom the controller was sent with a stamp in ``[t0, t1]``."""
    return [m.t - m.record.stamp_ns * 1e-9 for m in mon.odom_in if t0 <= m.record.stamp_ns * 1e-9 <= t1]


def _stamp_ages_used(mon: Monitor, t0: float, t1: float) -> list[float]:
    """For every tracking step in ``[t0, t1]``: its time minus the stamp of the odom it used [s]."""
    return [s.t - s.values['odom_stamp'] for s in mon.states_between(t0, t1) if s.values['inputs_fresh'] == 1.0]


def test_odom_delay_and_jitter_below_the_timeout_keep_tracking_within_a_bias(loop):
    ps, mon, t0, wall0 = _start(loop)
    delay_s, jitter_s, duration_s = 0.15, 0.1, 3.0
    mon.inject({'kind': 'delay', 'delay_s': delay_s, 'jitter_s': jitter_s, 'duration_s': duration_s})
    mon.spin_for(duration_s + 0.4, ps.alive())
    mon.inject()
    mon.settle(ps.alive())
    t1 = t0 + duration_s
    lags = _lags(mon, t0 + 0.3, t1 - 0.3)
    # The injected lag is delay_s + U(0, jitter_s), on top of the relay's own step or two.
    assert delay_s - STEP_S <= min(lags) and max(lags) <= delay_s + jitter_s + 0.05, (min(lags), max(lags))
    # Below the timeout: it never brakes; it tracks with data up to ~0.3 s old.
    assert not [c for c in mon.cmds_between(t0 + 0.3, t1) if zero(c)]
    ages = _stamp_ages_used(mon, t0 + 0.3, t1)
    assert max(ages) <= TIMEOUT_S
    # Jitter reorders messages; the older ones are rejected, so the stamps used never go back.
    used = [s.values['odom_stamp'] for s in mon.states_between(t0, t1 + 0.3)]
    assert all(b >= a for a, b in zip(used, used[1:]))
    bias = max(e for _, e in mon.error_since(mon.truth, t0 + 1.0) if _ <= t1)
    assert bias < 0.2, 'a 0.15-0.25 s feedback delay should leave a bias of centimetres, not a divergence'
    recovered = mon.recover(t1, ps.alive())
    figures = mon.safety(t0, mon.now_s())
    record(
        'odom_delay_jitter',
        fault='odometry delay and jitter',
        injected=f'odom {delay_s} s late + U(0, {jitter_s}) s jitter for {duration_s} s (reorders messages)',
        asserted='no brake; only stamp ages <= input_timeout_s used; stamps used never go back; '
        'error bias < 0.2; recovers',
        test='test_reliability_inputs.py::test_odom_delay_and_jitter_below_the_timeout_keep_tracking_within_a_bias',
        figures={
            'lag_range_s': [min(lags), max(lags)],
            'max_error_during_m': bias,
            'max_stamp_age_used_s': max(ages),
            'time_to_recover_s': recovered,
            **figures,
        },
    )


def test_odom_delay_beyond_the_timeout_brakes_and_names_it(loop):
    ps, mon, t0, wall0 = _start(loop)
    delay_s, duration_s = 0.8, 2.0
    mon.inject({'kind': 'delay', 'delay_s': delay_s, 'duration_s': duration_s})
    mon.spin_for(duration_s + 0.5, ps.alive())
    mon.inject()
    mon.settle(ps.alive())
    # The last odom on time, and the first on time again after the window.
    on_time = [m.record.stamp_ns * 1e-9 for m in mon.odom_in if m.t - m.record.stamp_ns * 1e-9 < 0.1 and m.t >= t0 - 0.1]
    before = max(t for t in on_time if t < t0 + duration_s / 2)
    after = min(t for t in on_time if t > before + 0.5)
    brake = mon.first_cmd(before, zero)
    time_to_brake = brake.t - before
    assert TIMEOUT_S < time_to_brake <= TIMEOUT_S + 2 * STEP_S + 1e-6, time_to_brake
    # Delayed odom arrives from 0.8 s on, newer than the last accepted, so it is accepted, but its
    # stamp is older than the timeout: the controller keeps braking and never tracks on it.
    assert all(zero(c) for c in mon.cmds_between(brake.t, after))
    assert max(_stamp_ages_used(mon, t0, mon.now_s())) <= TIMEOUT_S
    resumed = mon.first_cmd(after, lambda c: not zero(c))
    assert resumed.t - after <= 3 * STEP_S + 1e-6
    recovered = mon.recover(after, ps.alive())
    wall_s = time.monotonic() - wall0
    n_stale = _warned(ps, 'odom is stale', wall_s)
    n_delayed = _warned(ps, 'odom is delayed', wall_s)
    figures = mon.safety(t0, mon.now_s())
    record(
        'odom_delay_long',
        fault='odometry delay beyond the timeout',
        injected=f'odom {delay_s} s late for {duration_s} s (> input_timeout_s)',
        asserted="zero within input_timeout_s + 2 steps of the last timely odom; zero while only late odom "
        "arrives; no step uses a stamp older than the timeout; warnings 'odom is stale', 'odom is delayed'",
        test='test_reliability_inputs.py::test_odom_delay_beyond_the_timeout_brakes_and_names_it',
        figures={
            'time_to_brake_s': time_to_brake,
            'time_to_resume_s': resumed.t - after,
            'time_to_recover_s': recovered,
            'warnings': n_stale + n_delayed,
            **figures,
        },
    )


# --- stamps: out of order, duplicate, frozen -----------------------------------------------------------


def _stamp_fault(loop, kind: str, duration_s: float = 1.0):
    ps, mon, t0, wall0 = _start(loop)
    mon.inject({'kind': kind, 'duration_s': duration_s})
    mon.spin_for(duration_s + 0.5, ps.alive())
    mon.inject()
    mon.settle(ps.alive())
    return ps, mon, t0, wall0


def _stamps_used_never_go_back(mon: Monitor, t0: float) -> None:
    used = [s.values['odom_stamp'] for s in mon.states_between(t0)]
    assert all(b >= a for a, b in zip(used, used[1:])), 'a step used an older odom than the step before'


def test_out_of_order_odom_is_rejected_and_named(loop):
    ps, mon, t0, wall0 = _stamp_fault(loop, 'reorder')
    sent = _stamps(mon.odom_in, t0, t0 + 1.0)
    backwards = sum(b < a for a, b in zip(sent, sent[1:]))
    assert backwards > 30, 'the injector did not reorder'
    _stamps_used_never_go_back(mon, t0)
    rejected = _rejected(mon, 'odom', 'out-of-order or duplicate stamp', t0)
    assert rejected >= backwards - 2, (rejected, backwards)
    # Every second message is accepted (50 Hz): fresh throughout, no brake.
    assert not [c for c in mon.cmds_between(t0, t0 + 1.2) if zero(c)]
    n = _warned(ps, 'rejected odom: out-of-order or duplicate stamp', time.monotonic() - wall0)
    figures = mon.safety(t0, mon.now_s())
    record(
        'odom_reorder',
        fault='out-of-order stamps',
        injected='odom delivered in swapped pairs for 1 s',
        asserted='each late one rejected (diagnostics count), stamps used never go back, no brake, '
        "warning 'out-of-order or duplicate stamp' throttled",
        test='test_reliability_inputs.py::test_out_of_order_odom_is_rejected_and_named',
        figures={'out_of_order_sent': backwards, 'rejected': rejected, 'warnings': n, 'zero_commands': 0, **figures},
    )


def test_duplicate_odom_stamps_are_rejected_and_named(loop):
    ps, mon, t0, wall0 = _stamp_fault(loop, 'duplicate')
    sent = _stamps(mon.odom_in, t0, t0 + 1.0)
    duplicates = sum(b == a for a, b in zip(sent, sent[1:]))
    assert duplicates > 60, 'the injector did not duplicate'
    _stamps_used_never_go_back(mon, t0)
    rejected = _rejected(mon, 'odom', 'out-of-order or duplicate stamp', t0)
    assert rejected >= duplicates - 2, (rejected, duplicates)
    assert not [c for c in mon.cmds_between(t0, t0 + 1.2) if zero(c)]
    n = _warned(ps, 'rejected odom: out-of-order or duplicate stamp', time.monotonic() - wall0)
    record(
        'odom_duplicate',
        fault='duplicate stamps',
        injected='every odom published twice for 1 s',
        asserted='each copy rejected (diagnostics count), no brake, warning throttled',
        test='test_reliability_inputs.py::test_duplicate_odom_stamps_are_rejected_and_named',
        figures={'duplicates_sent': duplicates, 'rejected': rejected, 'warnings': n, **mon.safety(t0, mon.now_s())},
    )


def test_frozen_odom_stamp_is_rejected_and_brakes_within_the_timeout(loop):
    ps, mon, t0, wall0 = _stamp_fault(loop, 'stale_stamp', duration_s=1.5)
    sent = _stamps(mon.odom_in, t0 - 0.05, t0 + 1.5)
    frozen = max(set(sent), key=sent.count)
    assert sent.count(frozen) > 100, 'the injector did not freeze the stamp'
    brake = mon.first_cmd(frozen, zero)
    time_to_brake = brake.t - frozen
    # Every copy of the frozen stamp after the first is rejected, so the first one ages out.
    assert TIMEOUT_S < time_to_brake <= TIMEOUT_S + 2 * STEP_S + 1e-6, time_to_brake
    after = min(t for t in _stamps(mon.odom_in, frozen + 1.0, math.inf) if t > frozen)
    assert all(zero(c) for c in mon.cmds_between(brake.t, after))
    resumed = mon.first_cmd(after, lambda c: not zero(c))
    recovered = mon.recover(after, ps.alive())
    n = _warned(ps, 'odom is stale', time.monotonic() - wall0)
    record(
        'odom_frozen_stamp',
        fault='frozen stamp (messages keep coming)',
        injected='odom header.stamp frozen for 1.5 s',
        asserted='copies rejected, zero within input_timeout_s + 2 steps, resumes, warnings throttled',
        test='test_reliability_inputs.py::test_frozen_odom_stamp_is_rejected_and_brakes_within_the_timeout',
        figures={
            'time_to_brake_s': time_to_brake,
            'time_to_resume_s': resumed.t - after,
            'time_to_recover_s': recovered,
            'warnings': n,
            **mon.safety(t0, mon.now_s()),
        },
    )


# --- malformed values ------------------------------------------------------------------------------


_POISON = [  # (stream, kind, field): every field of the odometry a fault can reach, both non-finite values
    ('odom', 'nan', 'x'), ('odom', 'inf', 'y'),
    ('odom', 'nan', 'qz'), ('odom', 'inf', 'qw'), ('odom', 'nan', 'qx'),
    ('odom', 'inf', 'v'), ('odom', 'nan', 'omega'),
    ('reference', 'nan', 'y'), ('reference', 'inf', 'qz'), ('reference', 'nan', 'v'),
]  # fmt: skip
_FAMILY = {'x': 'position', 'y': 'position', 'qx': 'orientation', 'qy': 'orientation', 'qz': 'orientation',
           'qw': 'orientation', 'v': 'twist', 'omega': 'twist'}  # fmt: skip


def _poisoned(stream) -> set[float]:
    fields = ('x', 'y', 'qx', 'qy', 'qz', 'qw', 'v', 'omega')
    return {
        round(m.record.stamp_ns * 1e-9, 6) for m in stream if not all(math.isfinite(getattr(m.record, f)) for f in fields)
    }


def test_non_finite_odom_and_reference_fields_are_rejected_per_field_family(loop):
    ps, mon, t0, wall0 = _start(loop)
    window, pause = 0.1, 0.1  # each poisoned for 0.1 s, then 0.1 s clean: never long enough to brake
    faults = [
        {'stream': stream, 'kind': kind, 'field': field, 'start_s': i * (window + pause), 'duration_s': window}
        for i, (stream, kind, field) in enumerate(_POISON)
    ]
    mon.inject(*faults)
    mon.spin_for(len(_POISON) * (window + pause) + 0.3, ps.alive())
    mon.inject()
    mon.settle(ps.alive())
    bad_odom, bad_ref = _poisoned(mon.odom_in), _poisoned(mon.reference_in)
    assert len(bad_odom) >= 60 and len(bad_ref) >= 25, 'the injector did not poison'
    # Not one poisoned message was used by a step.
    assert not bad_odom & _used_stamps(mon, 'odom_stamp', t0)
    assert not bad_ref & _used_stamps(mon, 'reference_stamp', t0)
    assert not [c for c in mon.cmds_between(t0, mon.now_s()) if zero(c)]
    wall_s = time.monotonic() - wall0
    n = 0
    for stream, family in {(s, _FAMILY[f]) for s, _, f in _POISON}:
        n += _warned(ps, f'rejected {stream}: non-finite {family}', wall_s)
    record(
        'non_finite',
        fault='NaN and inf in any field',
        injected='NaN or inf in odom x, y, qx, qz, qw, v, omega and reference y, qz, v; 0.1 s each',
        asserted='no poisoned message used (controller_state stamps), a warning per field family and '
        'stream, no brake (gaps < timeout), outputs finite',
        test='test_reliability_inputs.py::test_non_finite_odom_and_reference_fields_are_rejected_per_field_family',
        figures={'poisoned_sent': len(bad_odom) + len(bad_ref), 'poisoned_used': 0, 'warnings': n,
                 **mon.safety(t0, mon.now_s())},  # fmt: skip
    )


def test_non_unit_quaternion_is_rejected_beyond_the_tolerance_and_used_within_it(loop):
    ps, mon, t0, wall0 = _start(loop)
    mon.inject(
        {'kind': 'bad_quaternion', 'scale': 2.0, 'duration_s': 0.3},
        {'kind': 'bad_quaternion', 'scale': 1.005, 'start_s': 0.4, 'duration_s': 0.3},
    )
    mon.spin_for(1.0, ps.alive())
    mon.inject()
    mon.settle(ps.alive())

    def norm(r) -> float:
        return math.sqrt(r.qx**2 + r.qy**2 + r.qz**2 + r.qw**2)

    scaled = {round(m.record.stamp_ns * 1e-9, 6): norm(m.record) for m in mon.odom_in if abs(norm(m.record) - 1) > 1e-3}
    far = {t for t, n in scaled.items() if n > 1.5}
    near = {t for t, n in scaled.items() if n < 1.5}
    assert len(far) > 20 and len(near) > 20
    used = _used_stamps(mon, 'odom_stamp', t0)
    # Norm 2 (beyond quaternion_tolerance = 0.01): rejected. Norm 1.005 (within): used, normalised.
    assert not far & used
    assert len(near & used) >= 0.8 * len(near)
    n = _warned(ps, 'rejected odom: non-unit quaternion', time.monotonic() - wall0)
    assert warnings_naming(ps.log('controller'), '|q| = 1.005') == 0
    record(
        'bad_quaternion',
        fault='non-unit quaternion',
        injected='odom quaternion scaled by 2 for 0.3 s, then by 1.005 for 0.3 s',
        asserted='|q| = 2 never used and warned; |q| = 1.005 (within quaternion_tolerance 0.01) used',
        test='test_reliability_inputs.py::test_non_unit_quaternion_is_rejected_beyond_the_tolerance_and_used_within_it',
        figures={'rejected_norm_2': len(far), 'used_norm_1.005': len(near & used), 'warnings': n,
                 **mon.safety(t0, mon.now_s())},  # fmt: skip
    )


def test_wrong_frame_is_rejected_naming_expected_and_got(loop):
    ps, mon, t0, wall0 = _start(loop)
    mon.inject({'kind': 'wrong_frame', 'frame_id': 'map', 'duration_s': 0.3})
    mon.spin_for(0.6, ps.alive())
    mon.inject()
    mon.settle(ps.alive())
    wrong = {round(m.record.stamp_ns * 1e-9, 6) for m in mon.odom_in if m.record.frame_id != 'odom'}
    assert len(wrong) > 20
    assert not wrong & _used_stamps(mon, 'odom_stamp', t0)
    n = _warned(ps, "rejected odom: wrong frame: frame_id 'map', expected 'odom'", time.monotonic() - wall0)
    record(
        'wrong_frame',
        fault='wrong frame id',
        injected="odom header.frame_id 'map' for 0.3 s (expected_frame_id 'odom')",
        asserted='never used; warning names both frames',
        test='test_reliability_inputs.py::test_wrong_frame_is_rejected_naming_expected_and_got',
        figures={'rejected': len(wrong), 'used': 0, 'warnings': n, **mon.safety(t0, mon.now_s())},
    )
