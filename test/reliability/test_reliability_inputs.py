"""Input faults over real DDS: the fault injector process between the plant and the controller.

One process set for the whole module, in lockstep simulated time (the plant is the clock master):

    plant --odom_raw--> fault_injector --odom--> controller --cmd_vel--> plant
    reference --reference_raw--> fault_injector --reference--> controller, plant

The plant steps when it has the controller's command and the *relayed* reference of the step
(``lockstep_wait_for_reference``), so the relay cannot fall behind the loop on a busy machine:
without that, its lag alone would age the inputs past the timeout. While the injector withholds
the reference, the plant steps on its ``lockstep_timeout_s`` (20 ms of wall time per step).

and the test's monitor, which records every command, wheel speed and controller_state. Each test
starts from tracking, sets the injector's ``faults`` (so the fault starts when the test says),
clears it, and asserts what the fault must show; the figures go to RELIABILITY.md.

Simulated time makes every figure exact to one control step whatever the load of the machine:
``input_timeout_s`` is on the node clock, so "brakes within the timeout" is measured on it. The
loop runs at 50 Hz (a lockstep step costs the same wall time at any rate, so this halves the
module's run time); test_reliability_processes.py runs the default 100 Hz in real time.
Process faults, which stop simulated time, are in test_reliability_processes.py; clock faults in
test_reliability_clock.py.

Over 500 lines on purpose: its tests run in sequence on one module-scoped process set, and the last
one checks every command of that whole run, which splitting the module would cut into separate runs.
"""

from __future__ import annotations

import math
import re
import time

import pytest
from reliability_harness import (
    CONTROLLER,
    MAX_LINEAR,
    OMEGA_R,
    TIMEOUT_S,
    V_R,
    WARN_PERIOD_S,
    ProcessSet,
    dotted,
    last_warning_epoch,
    record,
    ros_args,
    throttle_bound,
    warnings_naming,
)
from reliability_monitor import Monitor, zero
from ros_harness import next_domain_id, release_domain_id

from unicycle_abc_ros.core import wrap_angle

pytestmark = [pytest.mark.ros, pytest.mark.slow]

RATE_HZ = 50.0
STEP_S = 1.0 / RATE_HZ  # the loop's control period [s]
SIM = {'use_sim_time': True, 'rate_hz': RATE_HZ}
RAW = {'odom': 'odom_raw'}  # the plant's remaps: it publishes odom_raw, and waits for the relayed reference


@pytest.fixture(scope='module')
def loop(tmp_path_factory):
    """plant (clock master), reference, fault_injector, controller: tracking the paper circle from t = 0."""
    domain_id = next_domain_id()
    ps = ProcessSet(domain_id, tmp_path_factory.mktemp('reliability_inputs'))
    mon = Monitor(domain_id, sim=True, raw=True, step_s=STEP_S)
    try:
        ps.start('controller', 'controller', *ros_args(**SIM, stamped_cmd_vel=True, **dotted(CONTROLLER)))
        relay = {'odom_in': 'odom_raw', 'reference_in': 'reference_raw'}
        ps.start('injector', 'fault_injector', *ros_args(relay, use_sim_time=True))
        ps.start('reference', 'reference', *ros_args({'reference': 'reference_raw'}, **SIM, min_subscribers=2))

        def up() -> bool:
            n = mon.node
            return bool(mon.configs) and n.count_subscribers('odom') >= 2 and n.count_publishers('odom') >= 1

        assert mon.spin_until(up, 60.0, ps.alive()), 'controller or injector not up'
        ps.start(
            'plant',
            'plant',
            *ros_args(
                RAW,
                rate_hz=RATE_HZ,
                publish_clock=True,
                lockstep_wait_for_reference=True,
                lockstep_min_subscribers=2,
                lockstep_timeout_s=0.02,
                stamped_cmd_vel=True,
            ),
        )
        assert mon.spin_until(lambda: (mon.truth.last_s or 0.0) > 1.0, 60.0, ps.alive()), ps.log('plant')[-2000:]
        mon.wait_tracking(ps.alive())
        yield ps, mon
    finally:
        ps.stop_all()
        mon.close()
        release_domain_id(domain_id)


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


REPORT_MARGIN_S = 0.5  # [s], longer than any delivery of a message to the controller


def _rejected(mon: Monitor, topic: str, fault: str, t0: float, t1: float) -> int:
    """Messages that the controller's diagnostics report as rejected for ``fault`` from ``t0`` to ``t1``.

    Diagnostics summarise each second. A message stamped just before ``t1`` can reach the controller
    after the first report that follows ``t1`` (CI: 49 of 50 duplicates counted), so this waits for
    the first report after ``t1 + REPORT_MARGIN_S``; the fault is over by then, and later reports
    add no rejection of its kind.
    """
    until = t1 + REPORT_MARGIN_S
    assert mon.spin_until(lambda: mon.diagnostics and mon.diagnostics[-1][0] > until, 20.0), 'no diagnostics'
    pattern = re.compile(rf'rejected \d+ {topic} messages \(([^)]*)\)')
    total = 0
    for t, text in mon.diagnostics:
        if t >= t0 and (m := pattern.search(text)):
            total += sum(int(n) for n, kind in re.findall(r'(\d+) ([^,]+)', m.group(1)) if kind.strip() == fault)
    return total


def _lost(mon: Monitor, topic: str, t0: float, t1: float) -> int:
    """At most how many ``topic`` messages sent to the controller around ``[t0, t1]`` never reached it.

    Best effort drops a message when the controller's queue (depth 5) overflows while it is held off
    the CPU, or in transport: such a copy is neither used nor rejected (CI: 48 of 50 duplicates
    counted). The controller's diagnostics count what it received per period; the monitor saw what
    was sent. The monitor's window is one step wider on each side than the periods it is compared
    with, so the difference bounds the loss from above. Call after :func:`_rejected`.
    """
    reports = [t for t, _ in mon.diagnostic_values]
    r_a = max(t for t in reports if t <= t0 - 0.2)
    r_b = min(t for t in reports if t > t1 + REPORT_MARGIN_S)
    received = sum(int(v[f'received_{topic}']) for t, v in mon.diagnostic_values if r_a < t <= r_b)
    stream = mon.odom_in if topic == 'odom' else mon.reference_in
    sent = sum(r_a - STEP_S <= m.t <= r_b + STEP_S for m in stream)
    return max(0, sent - received)


def _used_stamps(mon: Monitor, key: str, t0: float) -> set[float]:
    """Input stamps [s] that controller_state says a step used (``odom_stamp`` or ``reference_stamp``)."""
    return {round(s.values[key], 6) for s in mon.states_between(t0) if s.values['inputs_fresh'] == 1.0}


def _warned(ps: ProcessSet, phrase: str, wall0: float) -> int:
    """Assert the controller warned naming ``phrase`` since ``wall0``, and throttled; return the count."""
    n = warnings_naming(ps.log('controller', since=wall0), phrase)
    wall_s = time.monotonic() - wall0
    assert 1 <= n <= throttle_bound(wall_s), f'{n} warnings naming {phrase!r} in {wall_s:.1f} s of wall time'
    return n


def _inject(ps: ProcessSet, mon: Monitor, *faults: dict) -> float:
    """Set the injector's faults; the node-clock time [s] from which they act on message stamps."""
    return mon.inject(*faults, injector_log=lambda: ps.log('injector'))


def _start(loop, tracking: bool = True) -> tuple[ProcessSet, Monitor, float]:
    """From tracking: the processes, the monitor and the wall time at the start of the test.

    It also waits until the controller's last warning is a throttle period old, so that this test's
    faults are warned about afresh (a fault that recurs within the period is only counted).
    """
    ps, mon = loop
    if tracking:
        mon.wait_tracking(ps.alive())
    quiet = lambda: time.time() - last_warning_epoch(ps.log('controller')) > WARN_PERIOD_S  # noqa: E731
    assert mon.spin_until(quiet, 10.0, ps.alive())
    # A diagnostics report before the fault, for _lost to count from.
    reported = lambda: any(t < mon.now_s() - 0.2 for t, _ in mon.diagnostic_values)  # noqa: E731
    assert mon.spin_until(reported, 10.0, ps.alive()), 'no diagnostics'
    mon.settle(ps.alive())
    return ps, mon, time.monotonic()


def _fault(loop, *faults: dict, duration_s: float, tail_s: float = 0.5) -> tuple[ProcessSet, Monitor, float, float]:
    """From tracking, inject ``faults`` for ``duration_s`` of stamps, run ``tail_s`` more, clear.

    Returns the processes, the monitor, the time [s] from which the faults acted, and the wall time
    at the start of the test.
    """
    ps, mon, wall0 = _start(loop)
    t0 = _inject(ps, mon, *faults)
    mon.spin_for(t0 + duration_s + tail_s - mon.now_s(), ps.alive())
    _inject(ps, mon)
    mon.settle(ps.alive())
    return ps, mon, t0, wall0


def _brake_figures(mon: Monitor, stream, t0: float, t1: float, label: str) -> dict[str, float]:
    """For an input that fell silent (or unusable) from ``t0`` to ``t1``: assert the brake and the resume.

    ``stream`` holds what the controller was sent. The last usable message is the last one stamped
    before ``t0``; the first after the fault is the first stamped from ``t1`` on.
    """
    before = max(t for t in _stamps(stream, t0 - 1.0, t0) if t < t0)
    after = min(_stamps(stream, t1, math.inf))
    brake = mon.first_cmd(before, zero)
    assert brake is not None and brake.t < after, f'{label}: never braked'
    # Derivation: the controller brakes at its first step at which the last usable message is
    # strictly older than input_timeout_s by its stamp. Steps fall on the 20 ms grid, as do the
    # stamps, so that is before + 0.52 s; one step more if the message reached it a step late.
    # Nothing may brake earlier: it is the last usable message.
    time_to_brake = brake.t - before
    assert TIMEOUT_S < time_to_brake <= TIMEOUT_S + 2 * STEP_S + 1e-6, f'{label}: braked after {time_to_brake:.3f} s'
    moving = [c for c in mon.cmds_between(brake.t, after - STEP_S / 2) if not zero(c)]
    assert not moving, f'{label}: moved while braking: {moving[:3]}'
    # While braking the estimates are frozen.
    frozen = {(s.values['v_hat'], s.values['omega_hat']) for s in mon.states_between(brake.t, after - STEP_S / 2)}
    assert len(frozen) == 1, f'{label}: estimates changed while braking'
    # Resumes at the first step with the new message, which can reach the controller two steps late
    # (the plant waits for the relayed reference, not for the relayed odom).
    resumed = mon.first_cmd(after, lambda c: not zero(c))
    assert resumed is not None and resumed.t - after <= 3 * STEP_S + 1e-6, f'{label}: did not resume'
    return {
        'silent_s': after - before,
        'time_to_brake_s': time_to_brake,
        'time_to_resume_s': resumed.t - after,
        '_after': after,
    }


def _finish(figures: dict) -> dict:
    return {k: v for k, v in figures.items() if not k.startswith('_')}


def _brake_row(mon: Monitor, figures: dict, recovered: float, warnings: int, t0: float) -> dict:
    safety = mon.safety(t0 - 0.5, mon.now_s())
    return {**_finish(figures), 'time_to_recover_s': recovered, 'warnings': warnings, **safety}


# --- odometry dropouts -------------------------------------------------------------------------------


def test_short_odom_dropout_below_the_timeout_keeps_driving(loop, request):
    ps, mon, t0, wall0 = _fault(loop, {'kind': 'dropout', 'duration_s': 0.3}, duration_s=0.3)
    before, after = _gap(mon.odom_in, t0 - 0.1, t0 + 0.8)
    # 15 messages dropped: 0.3 s at 50 Hz.
    assert after - before == pytest.approx(0.3 + STEP_S, abs=1e-6), 'not the dropout injected'
    # Below input_timeout_s the last odom is still fresh: not one zero command, every step tracking.
    assert not [c for c in mon.cmds_between(before, after + 0.1) if zero(c)]
    assert all(s.values['inputs_fresh'] == 1.0 for s in mon.states_between(before, after + 0.1))
    max_error = max(e for _, e in mon.error_since(mon.truth, before))
    recovered = mon.recover(after, ps.alive())
    record(
        'odom_dropout_short',
        fault='odometry dropout, short',
        injected='no odom stamped in 0.3 s (< input_timeout_s = 0.5 s)',
        asserted='no zero command, inputs fresh throughout; limits; estimates bounded',
        request=request,
        figures={
            'silent_s': after - before,
            'zero_commands': 0,
            'max_error_m': max_error,
            'time_to_recover_s': recovered,
            **mon.safety(t0 - 0.5, mon.now_s()),
        },
    )


def test_long_odom_dropout_brakes_within_the_timeout_and_resumes(loop, request):
    ps, mon, t0, wall0 = _fault(loop, {'kind': 'dropout', 'duration_s': 1.0}, duration_s=1.0)
    figures = _brake_figures(mon, mon.odom_in, t0, t0 + 1.0, 'dropout')
    recovered = mon.recover(figures['_after'], ps.alive())
    n = _warned(ps, 'odom is stale', wall0)
    record(
        'odom_dropout_long',
        fault='odometry dropout, long',
        injected='no odom stamped in 1.0 s (> input_timeout_s)',
        asserted='zero within input_timeout_s + 2 steps of the last odom, zero throughout, estimates '
        "frozen, resumes within 3 steps; warning 'odom is stale' throttled",
        request=request,
        figures=_brake_row(mon, figures, recovered, n, t0),
    )


# --- delay and jitter --------------------------------------------------------------------------------


#: The controller compares ages in integer ns (stale only beyond input_timeout_s), so an odom exactly
#: 0.5 s old is used; the ages below are float differences of ~10 s stamps (0.5000000000000018 seen).
AGE_ROUNDING_S = 1e-9


def _stamp_ages_used(mon: Monitor, t0: float, t1: float) -> list[float]:
    """For every tracking step in ``[t0, t1]``: its time minus the stamp of the odom it used [s]."""
    return [s.t - s.values['odom_stamp'] for s in mon.states_between(t0, t1) if s.values['inputs_fresh'] == 1.0]


def _stamps_used_never_go_back(mon: Monitor, t0: float) -> None:
    used = [s.values['odom_stamp'] for s in mon.states_between(t0)]
    assert all(b >= a for a, b in zip(used, used[1:])), 'a step used an older odom than the step before'


def test_odom_delay_and_jitter_below_the_timeout_keep_tracking_within_a_bias(loop, request):
    delay_s, jitter_s, duration_s = 0.15, 0.1, 3.0
    fault = {'kind': 'delay', 'delay_s': delay_s, 'jitter_s': jitter_s, 'duration_s': duration_s}
    ps, mon, t0, wall0 = _fault(loop, fault, duration_s=duration_s, tail_s=0.4)
    t1 = t0 + duration_s
    # Every step in the window used odom at least delay_s old (the fault acted), none older than the
    # timeout, and it never braked.
    ages = _stamp_ages_used(mon, t0 + 0.3, t1 - 0.05)
    assert delay_s - 1e-6 <= min(ages) and max(ages) <= TIMEOUT_S + AGE_ROUNDING_S, (min(ages), max(ages))
    assert not [c for c in mon.cmds_between(t0, t1 + 0.3) if zero(c)]
    # Jitter reorders messages; the older ones are rejected, so the stamps used never go back.
    _stamps_used_never_go_back(mon, t0)
    bias = max(e for t, e in mon.error_since(mon.truth, t0 + 1.0) if t <= t1)
    # The controller sees the robot where it was 0.15-0.25 s ago, v_r * 0.25 = 0.125 m behind, and
    # pushes to close that gap: a bias of about a decimetre, not a divergence.
    assert bias < 0.4
    recovered = mon.recover(t1, ps.alive())
    record(
        'odom_delay_jitter',
        fault='odometry delay and jitter',
        injected=f'odom published {delay_s} s + U(0, {jitter_s}) s after its stamp for {duration_s} s (reorders)',
        asserted='no brake; every step used odom >= delay_s and <= input_timeout_s old; stamps used '
        'never go back; error bias < 0.4; recovers',
        request=request,
        figures={
            'stamp_age_used_s': [min(ages), max(ages)],
            'max_error_during_m': bias,
            'time_to_recover_s': recovered,
            **mon.safety(t0 - 0.5, mon.now_s()),
        },
    )


def test_odom_delay_beyond_the_timeout_brakes_and_names_it(loop, request):
    delay_s, duration_s = 0.8, 2.0
    ps, mon, t0, wall0 = _fault(
        loop, {'kind': 'delay', 'delay_s': delay_s, 'duration_s': duration_s}, duration_s=duration_s, tail_s=delay_s
    )

    # Delayed odom arrives from 0.8 s on, newer than the last accepted, so it is accepted; but its
    # stamp is older than the timeout: the controller keeps braking and never steps on it. After the
    # window, timely odom resumes; the late copies still arriving are older, and rejected.
    # Delayed: exactly the messages stamped in the window.
    def on_time(m) -> bool:
        return not t0 <= m.record.stamp_ns * 1e-9 < t0 + duration_s

    figures = _brake_figures(mon, [m for m in mon.odom_in if on_time(m)], t0, t0 + duration_s, 'delay')
    assert max(_stamp_ages_used(mon, t0, mon.now_s())) <= TIMEOUT_S + AGE_ROUNDING_S
    recovered = mon.recover(figures['_after'], ps.alive())
    n = _warned(ps, 'odom is stale', wall0) + _warned(ps, 'odom is delayed', wall0)
    record(
        'odom_delay_long',
        fault='odometry delay beyond the timeout',
        injected=f'odom published {delay_s} s after its stamp for {duration_s} s (> input_timeout_s)',
        asserted='zero within input_timeout_s + 2 steps of the last timely odom and throughout; no step '
        "used odom older than the timeout; resumes; warnings 'odom is stale', 'odom is delayed'",
        request=request,
        figures=_brake_row(mon, figures, recovered, n, t0),
    )


# --- stamps: out of order, duplicate, frozen -----------------------------------------------------------


def test_out_of_order_odom_is_rejected_and_named(loop, request):
    ps, mon, t0, wall0 = _fault(loop, {'kind': 'reorder', 'duration_s': 1.0}, duration_s=1.0)
    sent = _stamps(mon.odom_in, t0, t0 + 1.0)
    backwards = sum(b < a for a, b in zip(sent, sent[1:]))
    assert backwards >= 20, 'the injector did not reorder'
    _stamps_used_never_go_back(mon, t0 - 0.5)
    rejected = _rejected(mon, 'odom', 'out-of-order or duplicate stamp', t0, t0 + 1.0)
    lost = _lost(mon, 'odom', t0, t0 + 1.0)
    assert lost <= backwards // 2, f'{lost} messages did not reach the controller'
    assert rejected >= backwards - lost, (rejected, backwards, lost)
    # Every second message is accepted: fresh throughout, no brake.
    assert not [c for c in mon.cmds_between(t0, t0 + 1.2) if zero(c)]
    n = _warned(ps, 'rejected odom: out-of-order or duplicate stamp', wall0)
    record(
        'odom_reorder',
        fault='out-of-order stamps',
        injected='odom delivered in swapped pairs for 1 s',
        asserted='each late one that reached the controller rejected (diagnostics count), stamps used never go back, '
        'no brake, '
        "warning 'out-of-order or duplicate stamp' throttled",
        request=request,
        figures={
            'out_of_order_sent': backwards,
            'rejected': rejected,
            'lost_at_most': lost,
            'zero_commands': 0,
            'warnings': n,
            **mon.safety(t0 - 0.5, mon.now_s()),
        },
    )


def test_duplicate_odom_stamps_are_rejected_and_named(loop, request):
    ps, mon, t0, wall0 = _fault(loop, {'kind': 'duplicate', 'duration_s': 1.0}, duration_s=1.0)
    sent = _stamps(mon.odom_in, t0, t0 + 1.0)
    duplicates = sum(b == a for a, b in zip(sent, sent[1:]))
    assert duplicates >= 45, 'the injector did not duplicate'
    _stamps_used_never_go_back(mon, t0 - 0.5)
    rejected = _rejected(mon, 'odom', 'out-of-order or duplicate stamp', t0, t0 + 1.0)
    lost = _lost(mon, 'odom', t0, t0 + 1.0)
    assert lost <= duplicates // 2, f'{lost} messages did not reach the controller'
    # A copy that never arrived is neither used nor rejected; every one that arrived is rejected.
    assert rejected >= duplicates - lost, (rejected, duplicates, lost)
    assert not [c for c in mon.cmds_between(t0, t0 + 1.2) if zero(c)]
    n = _warned(ps, 'rejected odom: out-of-order or duplicate stamp', wall0)
    record(
        'odom_duplicate',
        fault='duplicate stamps',
        injected='every odom published twice for 1 s',
        asserted='each copy that reached the controller rejected (diagnostics count), no brake, warning throttled',
        request=request,
        figures={
            'duplicates_sent': duplicates,
            'rejected': rejected,
            'lost_at_most': lost,
            'zero_commands': 0,
            'warnings': n,
            **mon.safety(t0 - 0.5, mon.now_s()),
        },
    )


def test_frozen_odom_stamp_is_rejected_and_brakes_within_the_timeout(loop, request):
    ps, mon, t0, wall0 = _fault(loop, {'kind': 'stale_stamp', 'duration_s': 1.5}, duration_s=1.5)
    sent = _stamps(mon.odom_in, t0, t0 + 1.5)
    frozen = min(sent)  # the first stamp of the window
    assert sent.count(frozen) >= 70, 'the injector did not freeze the stamp'
    # The first copy of the frozen stamp is accepted, every later copy rejected: it ages out as if
    # odom had stopped there.
    figures = _brake_figures(mon, mon.odom_in, frozen + STEP_S / 2, t0 + 1.5, 'frozen stamp')
    recovered = mon.recover(figures['_after'], ps.alive())
    n = _warned(ps, 'odom is stale', wall0)
    record(
        'odom_frozen_stamp',
        fault='frozen stamp (messages keep coming)',
        injected='odom header.stamp frozen for 1.5 s',
        asserted='copies rejected, zero within input_timeout_s + 2 steps, estimates frozen, resumes; warning throttled',
        request=request,
        figures=_brake_row(mon, figures, recovered, n, t0),
    )


# --- malformed values ------------------------------------------------------------------------------


_POISON = [  # (stream, kind, field): every field a fault can reach, each family with NaN and inf
    ('odom', 'nan', 'x'), ('odom', 'inf', 'y'),
    ('odom', 'nan', 'qz'), ('odom', 'inf', 'qw'), ('odom', 'nan', 'qx'),
    ('odom', 'inf', 'v'), ('odom', 'nan', 'omega'),
    ('reference', 'nan', 'y'), ('reference', 'inf', 'qz'), ('reference', 'nan', 'v'),
]  # fmt: skip
_FAMILY = {'x': 'position', 'y': 'position', 'qx': 'orientation', 'qy': 'orientation', 'qz': 'orientation',
           'qw': 'orientation', 'v': 'twist', 'omega': 'twist'}  # fmt: skip
_FIELDS = ('x', 'y', 'qx', 'qy', 'qz', 'qw', 'v', 'omega')


def _poisoned(stream, t0: float) -> set[float]:
    def bad(r) -> bool:
        return not all(math.isfinite(getattr(r, f)) for f in _FIELDS)

    return {round(m.record.stamp_ns * 1e-9, 6) for m in stream if m.record.stamp_ns * 1e-9 >= t0 and bad(m.record)}


def test_non_finite_odom_and_reference_fields_are_rejected_per_field_family(loop, request):
    window, pause = 0.1, 0.1  # each poisoned for 0.1 s, then 0.1 s clean: never long enough to brake
    faults = [
        {'stream': stream, 'kind': kind, 'field': field, 'start_s': i * (window + pause), 'duration_s': window}
        for i, (stream, kind, field) in enumerate(_POISON)
    ]
    ps, mon, t0, wall0 = _fault(loop, *faults, duration_s=len(_POISON) * (window + pause), tail_s=0.2)
    bad_odom, bad_ref = _poisoned(mon.odom_in, t0), _poisoned(mon.reference_in, t0)
    # 7 odom windows and 3 reference windows of 5 messages each.
    assert len(bad_odom) == 35 and len(bad_ref) == 15, (len(bad_odom), len(bad_ref))
    # Not one poisoned message was used by a step.
    assert not bad_odom & _used_stamps(mon, 'odom_stamp', t0)
    assert not bad_ref & _used_stamps(mon, 'reference_stamp', t0)
    assert not [c for c in mon.cmds_between(t0, mon.now_s()) if zero(c)]
    n = 0
    for stream, family in sorted({(s, _FAMILY[f]) for s, _, f in _POISON}):
        n += _warned(ps, f'rejected {stream}: non-finite {family}', wall0)
    record(
        'non_finite',
        fault='NaN and inf in any field',
        injected='NaN or inf in odom x, y, qx, qz, qw, v, omega and reference y, qz, v; 0.1 s each',
        asserted='no poisoned message used (controller_state stamps), a warning per field family and '
        'stream, no brake (gaps < timeout), outputs finite',
        request=request,
        figures={
            'poisoned_sent': len(bad_odom) + len(bad_ref),
            'poisoned_used': 0,
            'zero_commands': 0,
            'warnings': n,
            **mon.safety(t0 - 0.5, mon.now_s()),
        },
    )


def test_non_unit_quaternion_is_rejected_beyond_the_tolerance_and_used_within_it(loop, request):
    ps, mon, t0, wall0 = _fault(
        loop,
        {'kind': 'bad_quaternion', 'scale': 2.0, 'duration_s': 0.3},
        {'kind': 'bad_quaternion', 'scale': 1.005, 'start_s': 0.4, 'duration_s': 0.3},
        duration_s=0.7,
    )

    def norm(r) -> float:
        return math.sqrt(r.qx**2 + r.qy**2 + r.qz**2 + r.qw**2)

    scaled = {
        round(m.record.stamp_ns * 1e-9, 6): norm(m.record)
        for m in mon.odom_in
        if m.record.stamp_ns * 1e-9 >= t0 and abs(norm(m.record) - 1) > 1e-3
    }
    far = {t for t, n in scaled.items() if n > 1.5}
    near = {t for t, n in scaled.items() if n < 1.5}
    assert len(far) == len(near) == 15, (len(far), len(near))
    used = _used_stamps(mon, 'odom_stamp', t0)
    # Norm 2, beyond quaternion_tolerance = 0.01: each one rejected, none used. Norm 1.005, within:
    # none rejected, and used (normalised) as any odom is, bar those that reached the controller after
    # the next one.
    assert _rejected(mon, 'odom', 'non-unit quaternion', t0, t0 + 0.7) == len(far)
    assert not far & used
    assert len(near & used) >= 8, len(near & used)
    n = _warned(ps, 'rejected odom: non-unit quaternion', wall0)
    assert warnings_naming(ps.log('controller', since=wall0), '|q| = 1.005') == 0
    record(
        'bad_quaternion',
        fault='non-unit quaternion',
        injected='odom quaternion scaled by 2 for 0.3 s, then by 1.005 for 0.3 s',
        asserted='|q| = 2 never used, warned; |q| = 1.005 (within quaternion_tolerance = 0.01) used',
        request=request,
        figures={
            'rejected_norm_2': len(far),
            'used_norm_1.005': len(near & used),
            'warnings': n,
            **mon.safety(t0 - 0.5, mon.now_s()),
        },
    )


def test_wrong_frame_is_rejected_naming_expected_and_got(loop, request):
    ps, mon, t0, wall0 = _fault(loop, {'kind': 'wrong_frame', 'frame_id': 'map', 'duration_s': 0.3}, duration_s=0.3)
    wrong = {round(m.record.stamp_ns * 1e-9, 6) for m in mon.odom_in if m.record.frame_id != 'odom'}
    assert len(wrong) == 15
    assert not wrong & _used_stamps(mon, 'odom_stamp', t0)
    n = _warned(ps, "rejected odom: wrong frame: frame_id 'map', expected 'odom'", wall0)
    record(
        'wrong_frame',
        fault='wrong frame id',
        injected="odom header.frame_id 'map' for 0.3 s (expected_frame_id 'odom')",
        asserted='never used; warning names both frames',
        request=request,
        figures={'rejected': len(wrong), 'used': 0, 'warnings': n, **mon.safety(t0 - 0.5, mon.now_s())},
    )


# --- jumps: teleported odometry, a jumping reference ----------------------------------------------------


def _jump(loop, stream: str, label: str, **jump: float) -> tuple[ProcessSet, Monitor, float, dict]:
    """Jump ``stream`` (a teleport that persists), wait for tracking of the jumped stream, clear, wait again."""
    ps, mon, wall0 = _start(loop)
    t0 = _inject(ps, mon, {'stream': stream, 'kind': 'teleport', 'duration_s': STEP_S, **jump})
    # What the controller sees jumped: its error jumps by the teleport.
    assert mon.spin_until(lambda: (mon.seen.last_s or 0) > t0 + 0.1, 10.0, ps.alive())
    jumped = max(max(math.hypot(e.x_e, e.y_e), abs(e.theta_e)) for t, _, e in mon.seen.errors if t >= t0)
    assert jumped > 0.9, f'{label}: the jump did not reach the controller ({jumped:.2f})'
    recovered_seen = mon.recover(t0, ps.alive(), observer=mon.seen)
    t1 = _inject(ps, mon)  # the teleport ends: a second jump, back to the truth
    # Meanwhile the robot really went where the jumped stream led it.
    true_error = max(max(math.hypot(e.x_e, e.y_e), abs(e.theta_e)) for t, _, e in mon.truth.errors if t0 <= t <= t1)
    recovered = mon.recover(t1, ps.alive())
    mon.settle(ps.alive())
    n = _warned(ps, f'{stream} jumped', wall0)
    figures = {
        'error_after_jump': jumped,
        'time_to_recover_jumped_s': recovered_seen,
        'time_to_recover_after_clear_s': recovered,
        'true_error_while_jumped': true_error,
        'warnings': n,
        **mon.safety(t0 - 0.5, mon.now_s()),
    }
    return ps, mon, t0, figures


def test_odom_teleport_of_1m_stays_within_limits_warns_and_recovers(loop, request):
    _, _, _, figures = _jump(loop, 'odom', 'teleport 1 m', dx=1.0)
    record(
        'odom_teleport_1m',
        fault='odometry teleport 1 m',
        injected='odom x + 1 m from t0 on, until cleared (two jumps)',
        asserted="limits; estimates bounded; tracks the jumped odom, then the true one; warning 'odom jumped'",
        request=request,
        figures=figures,
    )


def test_odom_teleport_of_pi_rad_stays_within_limits_warns_and_recovers(loop, request):
    _, _, _, figures = _jump(loop, 'odom', 'teleport pi', dtheta=math.pi)
    record(
        'odom_teleport_pi',
        fault='odometry teleport pi rad',
        injected='odom yaw + pi from t0 on, until cleared (two jumps)',
        asserted="limits; estimates bounded; tracks the jumped odom, then the true one; warning 'odom jumped'",
        request=request,
        figures=figures,
    )


def test_reference_jump_stays_within_limits_warns_and_recovers(loop, request):
    _, _, _, figures = _jump(loop, 'reference', 'reference jump', dy=1.0)
    record(
        'reference_jump',
        fault='reference jump',
        injected='reference y + 1 m from t0 on, until cleared (two jumps)',
        asserted='limits; estimates bounded; tracks the jumped reference, then the true one; warning '
        "'reference jumped'",
        request=request,
        figures=figures,
    )


def test_reference_loss_brakes_within_the_timeout_and_resumes(loop, request):
    ps, mon, t0, wall0 = _fault(loop, {'stream': 'reference', 'kind': 'dropout', 'duration_s': 1.0}, duration_s=1.0)
    figures = _brake_figures(mon, mon.reference_in, t0, t0 + 1.0, 'reference loss')
    recovered = mon.recover(figures['_after'], ps.alive())
    n = _warned(ps, 'reference is stale', wall0)
    record(
        'reference_loss',
        fault='reference loss',
        injected='no reference stamped in 1.0 s',
        asserted="zero within input_timeout_s + 2 steps, estimates frozen, resumes; warning 'reference is stale'",
        request=request,
        figures=_brake_row(mon, figures, recovered, n, t0),
    )


# --- long saturation: estimate wind-up -------------------------------------------------------------------


def _saturate(ps: ProcessSet, mon: Monitor, seconds: float, **extra: object) -> tuple[float, float, list]:
    """Run ``seconds`` with max_linear 0.2 (v_r = 0.5 cannot be followed); returns (t_on, t_off, states)."""
    result = mon.set_parameters_atomically('controller', {'limits.max_linear': 0.2, **extra})
    assert result.successful, result.reason
    t_on = mon.now_s()
    mon.spin_for(seconds, ps.alive())
    t_off = mon.now_s()
    mon.settle(ps.alive())
    states = [s for s in mon.states_between(t_on + 2 * STEP_S, t_off) if s.values['inputs_fresh'] == 1.0]
    assert states and all(s.values['saturation_scale'] < 1.0 for s in states[len(states) // 10 :]), 'not saturated'
    assert all(abs(c.v) <= 0.2 + 1e-9 for c in mon.cmds_between(t_on + 2 * STEP_S, t_off)), 'over the tight limit'
    return t_on, t_off, states


def _excursion(states) -> tuple[float, float]:
    """Largest |v_hat - v_r| and |omega_hat - omega_r| over ``states``."""
    v = max(abs(s.values['v_hat'] - V_R) for s in states)
    return v, max(abs(s.values['omega_hat'] - OMEGA_R) for s in states)


def test_long_saturation_hedges_the_estimates_and_without_anti_windup_they_wind_up(loop, request):
    ps, mon, wall0 = _start(loop)
    seconds = 4.0
    # Hedged (the default): the robot falls 1.2 m behind; v_hat is held within the 0.2 m/s the base can
    # now drive (its default bound), and omega_hat keeps what it knew: it adapts on the errors less what
    # the limit caused, so the saturated steps adapt and still do not wind up.
    t_on, t_off, hedged_states = _saturate(ps, mon, seconds)
    saturated = [s for s in hedged_states if s.values['saturation_scale'] < 1.0]
    assert all(s.values['adapting'] == 1.0 for s in saturated)
    assert all(abs(s.values['v_hat']) <= 0.2 for s in hedged_states)
    hedged = _excursion(hedged_states)[1]
    assert hedged < 0.2
    assert mon.set_parameters('controller', {'limits.max_linear': MAX_LINEAR})[0].successful
    t_relaxed = mon.now_s()
    recovered_hedged = mon.recover(t_relaxed, ps.alive())
    safe = mon.safety(t_on, mon.now_s())
    # No anti-windup: the same saturation winds omega_hat up (the comparison the hedge is for).
    t_free, _, free_states = _saturate(ps, mon, seconds, **{'estimator.anti_windup': 'off'})
    wound = _excursion(free_states)[1]
    assert wound > 5 * max(hedged, 0.1), (hedged, wound)
    # Back to the default, from the initial estimates: wound-up estimates take tens of seconds to
    # unwind (headless: > 20 s), which the README's anti-windup exists to prevent.
    r = mon.set_parameters_atomically('controller', {'limits.max_linear': MAX_LINEAR, 'estimator.anti_windup': 'hedge'})
    assert r.successful, r.reason
    mon.reset_controller()
    t_reset = mon.now_s()
    # The deliberate wind-up, from the anti-windup off to the reset: the estimates grow without bound,
    # the faster the further behind the robot falls, so there they need only be finite (commands:
    # every check).
    mon.windup.append((t_free, t_reset + STEP_S))
    recovered_reset = mon.recover(t_reset, ps.alive())
    mon.safety(t_on, mon.now_s())
    record(
        'saturation_windup',
        fault='saturation for a long time',
        injected=f'max_linear 0.2 m/s (v_r = 0.5) for {seconds:g} s, with anti_windup hedge, then off',
        asserted='|v| <= 0.2 while tight; hedged: adapting, |v_hat| <= 0.2, omega_hat excursion < 0.2; '
        'off: omega_hat excursion > 5x; recovers after relaxing (hedged) and after reset (off)',
        request=request,
        figures={
            'omega_hat_excursion_hedged': hedged,
            'omega_hat_excursion_off': wound,
            'time_to_recover_hedged_s': recovered_hedged,
            'time_to_recover_off_after_reset_s': recovered_reset,
            **safe,
        },
    )


# --- references that break Assumption 1 ---------------------------------------------------------------------


def _new_reference(loop, seconds: float, **reference: object) -> tuple[ProcessSet, Monitor, float]:
    """Replace the reference process by one of ``reference`` starting at the robot; run ``seconds``.

    The estimates are reset to the circle's (v_hat0 = 0.5, omega_hat0 = 0.6) first, so that the
    figures do not depend on what the test before left behind.
    """
    ps, mon, wall0 = _start(loop, tracking=False)
    ps.procs['reference'].stop()
    mon.reset_controller()
    robot = mon.truth.last_odom.pose
    ps.start(
        'reference',
        'reference',
        *ros_args(
            {'reference': 'reference_raw'}, **SIM, min_subscribers=2, start__x=robot.x, start__y=robot.y, **reference
        ),
    )
    t_old = mon.truth.last_reference.stamp_ns
    assert mon.spin_until(lambda: mon.truth.last_reference.stamp_ns > t_old + 1e9 * STEP_S * 1.5, 30.0, ps.alive())
    t0 = mon.now_s()
    mon.spin_for(seconds, ps.alive())
    mon.settle(ps.alive())
    return ps, mon, t0


def _tracking_figures(mon: Monitor, t0: float, t1: float) -> dict[str, float]:
    """The error over the run, over its second half and over its last quarter (bounded: not growing)."""
    errors = mon.error_since(mon.truth, t0)
    half = [e for t, e in errors if t >= (t0 + t1) / 2]
    last = [e for t, e in errors if t >= t1 - (t1 - t0) / 4]
    assert max(e for _, e in errors) < 4.0, 'the error diverged'
    return {
        'max_error_m': max(e for _, e in errors),
        'max_error_second_half_m': max(half),
        'max_error_last_quarter_m': max(last),
    }


def test_figure_eight_with_time_varying_velocities_stays_bounded(loop, request):
    # Lemniscate of amplitude 1.5 m, period 20 s: v_r up to 0.67 m/s, omega_r in about [-1, 1] rad/s,
    # both varying: Assumption 1 (constant v_r, omega_r) does not hold. It starts heading 45 degrees
    # left of start.theta.
    seconds = 20.0
    heading = wrap_angle(mon_heading(loop) - math.pi / 4)
    ps, mon, t0 = _new_reference(loop, seconds, kind='figure_eight', amplitude=1.5, period=20.0, start__theta=heading)
    figures = {**_tracking_figures(mon, t0, t0 + seconds), **mon.safety(t0, mon.now_s())}
    record(
        'reference_figure_eight',
        fault='reference breaking Assumption 1: time-varying v_r, omega_r (figure_eight)',
        injected='a figure-eight (amplitude 1.5 m, period 20 s) from the robot pose, for 20 s, estimates '
        "reset to the circle's",
        asserted='limits; estimates bounded; error < 4 m (a stated figure, no guarantee)',
        request=request,
        figures=figures,
    )


def test_straight_line_reference_breaking_assumption_1_stays_bounded(loop, request):
    # omega_r = 0: w_bar -> 0 sits inside the singularity band for good (README), and the position
    # loop has no guarantee left. From the circle's omega_hat = 0.6 the robot first turns off the
    # line (headless, same start: 2.8 m at the worst); omega_hat then decays to 0 and the lateral
    # error stays where it is (1.3 m, constant from 8 s on). Asserted: bounded and not growing.
    seconds = 10.0
    ps, mon, t0 = _new_reference(loop, seconds, kind='line', v_r=V_R, start__theta=mon_heading(loop))
    figures = {**_tracking_figures(mon, t0, t0 + seconds), **mon.safety(t0, mon.now_s())}
    assert figures['max_error_last_quarter_m'] <= figures['max_error_second_half_m'] + 1e-9
    assert abs(figures['omega_hat_range'][1]) < 1.0
    record(
        'reference_line',
        fault="reference breaking Assumption 1: omega_r = 0 (kind 'line')",
        injected="a straight line at v_r = 0.5 from the robot pose, for 10 s, estimates reset to the circle's",
        asserted='limits; estimates bounded; error < 4 m and not growing (a stated figure, no guarantee)',
        request=request,
        figures=figures,
    )


def mon_heading(loop) -> float:
    return loop[1].truth.last_odom.pose.theta


def test_no_command_of_the_whole_run_was_non_finite_or_over_its_limits(loop, request):
    ps, mon = loop
    # Every command, wheel speed and estimate since the loop started, across every fault above (the
    # estimates wound up on purpose once, with the freeze off: there they need only be finite).
    figures = mon.safety(0.0, mon.now_s())
    complete = mon.steps_with_their_command()
    assert complete >= 0.99, f'the monitor missed the commands of {1 - complete:.1%} of the steps'
    record(
        'whole_run_inputs',
        fault='all of the above, one run',
        injected='every input fault of test_reliability_inputs.py in sequence',
        asserted='no non-finite command or wheel speed, none over its limits, ever',
        request=request,
        figures={
            'commands_checked': len(mon.cmds),
            'wheel_speeds_checked': len(mon.wheels),
            'states_with_their_command': complete,
            'sim_s': mon.now_s(),
            **figures,
        },
    )
