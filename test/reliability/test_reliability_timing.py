"""Latency compensation over real DDS, on the wall clock: delayed odometry and reference, with it on and off.

    plant --odom_raw--> fault_injector --odom--> controller --cmd_vel--> plant
    reference --reference_raw--> fault_injector --reference--> controller

All nodes on the system clock at their default 100 Hz, so that the injected delays are real ones and
the targets are the wall-clock ones of the issue. The robot starts on the reference with the
estimates at the truth (``AT_TRUTH``), so every row starts from tracking. Each row installs a delay
in the injector (``delay_s``, messages published that long after their stamp), switches
``latency_compensation`` through SetParameters, waits until the error is steady, and measures over
a window:

- steady-state error: the RMS over the window of the **true** position error ``hypot(x_e, y_e)``,
  computed by the monitor from the plant's and the reference's own topics (``odom_raw``,
  ``reference_raw``; each reference sample against the odometry carried to its stamp), never from
  the controller;
- IAE: the integral of that error over the window [m s];
- peak ``|v|``, ``|omega|`` of the commands, and the input ages the controller reported.

The two no-delay rows run a ``trigger: timer`` and a ``trigger: odom`` controller (trigger is
read-only, so the module runs two process sets one after the other, each on its own domain) and
also compare the error the controller reports at its step (controller_state ``x_e``, ``y_e``) with
the true error at that step's stamp.
"""

from __future__ import annotations

import math
import time
from bisect import bisect_right

import pytest
from nav_msgs.msg import Odometry
from reliability_harness import (
    CONTROLLER,
    TIMEOUT_S,
    V_R,
    ProcessSet,
    dotted,
    record,
    ros_args,
    warnings_naming,
)
from reliability_monitor import Monitor, zero
from ros_harness import next_domain_id, release_domain_id

from unicycle_abc_ros.core import integrate_unicycle, tracking_error
from unicycle_abc_ros.ros.conversions import odometry_sample

pytestmark = [pytest.mark.ros, pytest.mark.slow]

STEP_S = 0.01  # every node at its default 100 Hz
WINDOW_S = 1.5  # the measuring window [s, wall clock]: a seventh of the circle's period (10.5 s), 150 samples
# The adaptive law's slow mode (the estimates and the error exchanging energy through the adaptation
# gains) decays with a time constant of about 5.6 s (headless, `simulate` from a 14 mm error with the
# estimates at the truth: 4.0 mm at 2 s, 1.3 mm at 6 s, 0.58 mm at 10 s, 0.39 mm at 12 s). Any
# disturbance excites it, the start of the loop (the robot at rest while the reference leaves at v_r:
# an error of v_r times the loop's latency, 5-15 mm) first of all. Hence the waits:
#: From tracking at the start of a process set to its first window [s]: below 2 mm for the delayed rows
#: of the timer set (its no-delay row comes 15 s later), below 0.5 mm for the odom set's one row. (Live
#: the start excites less than the headless 14 mm: 0.23 mm was measured after 8 s, 0.05 mm after 12 s.)
START_SETTLE_S = {'timer': 5.0, 'odom': 8.0}
SETTLE_ON_S = 1.0  # after a change of delay with compensation on, which the prediction covers [s]
# After switching compensation off the bias of the odometry delay builds up over ~1.5 s, overshoots
# (headless, 0.2 s: 163 mm at 2 s, 172 at 2.5 s, 122 at 4 s) and settles to v_r d over ~6 s; the
# reference delay's is there at once (50 mm for 0.1 s). Waiting for the end would double the module's
# wall time: the off rows are measured 2 s after the change, and asserted as "at least half of v_r d",
# which holds from about 1 s on.
SETTLE_OFF_S = 2.0
#: Targets of the issue [m]: the steady-state error with compensation, with and without a delay.
TARGET_DELAYED_M = 2e-3
TARGET_UNDELAYED_M = 0.5e-3
TARGET_REPORTED_M = 0.5e-3  # reported error at a step against the true error at its stamp
#: Without compensation a delay d leaves a bias of about v_r d (the robot is compared with where the
#: reference was d ago); below half of it, compensation did not switch off.
BIAS_FRACTION = 0.5
#: A busy machine delays the plant's 10 ms ticks: the truth is carried over gaps up to this [s].
MAX_GAP_S = 0.05
#: Share of the window's reference samples (100 Hz) that must have a true error: the monitor and the
#: plant share the 2 cores with everything else.
MIN_SAMPLES = 0.5
#: Two Python processes and DDS on a busy 2-core machine: the slack on top of a wall-clock bound.
SLACK_S = 0.35
#: The no-delay rows claim the steady state of an undisturbed loop, 0.5 mm. A stall of the machine
#: (a brake, a step with stale inputs, a controller step or plant tick later than this) excites the
#: slow mode as the start does (a fresh-clone run: 6.3 mm RMS), so those rows measure a window with
#: none in it nor in the START_SETTLE_S before it [s]; each one waited out is reported in the row.
DISTURBED_GAP_S = 0.05
UNDISTURBED_TIMEOUT_S = 45.0  # then the machine cannot hold the loop steady, and the row fails [s]


class _Raw:
    """Every sample of the plant's and the reference's own topics, for the truth at a given instant."""

    def __init__(self, mon: Monitor) -> None:
        self.odom: list = []
        self.reference: list = []
        mon.node.create_subscription(Odometry, 'odom_raw', lambda m: self._add(self.odom, m), 500)
        mon.node.create_subscription(Odometry, 'reference_raw', lambda m: self._add(self.reference, m), 500)

    @staticmethod
    def _add(samples: list, msg: Odometry) -> None:
        s = odometry_sample(msg)
        if s is not None and (not samples or s.stamp_ns > samples[-1].stamp_ns):
            samples.append(s)

    @staticmethod
    def _at(samples: list, stamps: list[int], t_ns: int):
        """The newest sample not after ``t_ns`` (at most MAX_GAP_S older), carried to ``t_ns`` by its twist.

        The plant holds each command between its ticks, and reports the twist it holds: the arc is its motion.
        """
        i = bisect_right(stamps, t_ns) - 1
        if i < 0 or t_ns - stamps[i] > MAX_GAP_S * 1e9:
            return None
        s = samples[i]
        return integrate_unicycle(s.pose, s.twist, (t_ns - s.stamp_ns) * 1e-9)

    def errors_at(self, times_s: list[float]) -> list:
        """The true tracking error at each of ``times_s`` (None where the samples around it were not received)."""
        odom, ref = list(self.odom), list(self.reference)
        odom_ns, ref_ns = [s.stamp_ns for s in odom], [s.stamp_ns for s in ref]
        out = []
        for t_s in times_s:
            t_ns = round(t_s * 1e9)
            robot, r = self._at(odom, odom_ns, t_ns), self._at(ref, ref_ns, t_ns)
            out.append(None if robot is None or r is None else tracking_error(robot, r))
        return out

    def position_errors(self, t0: float, t1: float) -> list[tuple[float, float]]:
        """(reference stamp [s], true hypot(x_e, y_e) [m]) over ``[t0, t1]``.

        Each reference sample against the plant's odometry carried to its stamp, as ErrorObserver
        does, but after the fact: an odom sample that reached the monitor after the reference one
        still counts.
        """
        times = [s.stamp_ns * 1e-9 for s in self.reference if t0 <= s.stamp_ns * 1e-9 <= t1]
        return [(t, math.hypot(e.x_e, e.y_e)) for t, e in zip(times, self.errors_at(times), strict=True) if e]


class _Set:
    """plant, reference, fault_injector, controller (``trigger``) and a monitor, on a domain of their own."""

    def __init__(self, trigger: str, tmp) -> None:
        self.trigger = trigger
        self.domain_id = next_domain_id()
        self.ps = ProcessSet(self.domain_id, tmp)
        # The truth is computed from _Raw after the fact; the monitor's own observer (on what the
        # controller receives) only gates "tracking". Fewer subscriptions: a lighter monitor.
        self.mon = Monitor(self.domain_id, sim=False, raw=False, step_s=STEP_S)
        self.raw = _Raw(self.mon)
        self.compensation = True
        self.odom_delay_s = self.reference_delay_s = 0.0
        self.tracking_since: float | None = None  # node clock [s]
        self.started = False
        ps = self.ps
        ps.start('controller', 'controller', *ros_args(stamped_cmd_vel=True, trigger=trigger, **dotted(CONTROLLER)))
        ps.start('injector', 'fault_injector', *ros_args({'odom_in': 'odom_raw', 'reference_in': 'reference_raw'}))
        ps.start('plant', 'plant', *ros_args({'odom': 'odom_raw'}, stamped_cmd_vel=True))

    def ready(self) -> _Set:
        """Wait until the loop tracks (the first call starts the reference: the robot starts on it)."""
        ps, mon = self.ps, self.mon
        if self.started:  # the reference runs (or failed to start tracking once): never start a second one
            # No wait for "tracking" here: an uncompensated 0.2 s delay leaves ~100 mm, above its 50 mm.
            assert self.tracking_since is not None, f'the {self.trigger} set never tracked'
            assert len(ps.alive()) == len(ps.procs), 'a process of the set died'
            return self
        self.started = True

        def up() -> bool:
            n = mon.node
            return (
                bool(mon.configs)
                and n.count_subscribers('odom') >= 2
                and n.count_publishers('odom') >= 1
                and n.count_publishers('odom_raw') >= 1
                and n.count_subscribers('odom_raw') >= 2
            )

        assert mon.spin_until(up, 60.0, ps.alive()), 'controller, injector or plant not up'
        ps.start('reference', 'reference', *ros_args({'reference': 'reference_raw'}, min_subscribers=2))
        mon.wait_tracking(ps.alive())
        self.tracking_since = mon.now_s()
        return self

    def close(self) -> None:
        try:
            self.ps.stop_all()
            self.mon.close()
        finally:
            release_domain_id(self.domain_id)


class _Loops:
    """One process set at a time (two at once overload a busy 2-core machine): :meth:`use` replaces it
    with one of the other trigger, which is read-only."""

    def __init__(self, tmp_path_factory) -> None:
        self._tmp = tmp_path_factory
        self.current: _Set | None = None

    def use(self, trigger: str) -> _Set:
        if self.current is None or self.current.trigger != trigger:
            self.close()
            self.current = _Set(trigger, self._tmp.mktemp(f'reliability_timing_{trigger}'))
        return self.current.ready()

    def close(self) -> None:
        if self.current is not None:
            current, self.current = self.current, None
            current.close()


@pytest.fixture(scope='module')
def loops(tmp_path_factory):
    lp = _Loops(tmp_path_factory)
    try:
        yield lp
    finally:
        lp.close()


# --- measuring ----------------------------------------------------------------------------------------


def _position_errors(s: _Set, t0: float, t1: float) -> list[tuple[float, float]]:
    """(reference stamp [s], true hypot(x_e, y_e) [m]) over ``[t0, t1]``, from the plant's and reference's topics."""
    return s.raw.position_errors(t0, t1)


def _rms(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


def _configure(s: _Set, *, odom_delay_s: float, reference_delay_s: float, compensation: bool) -> None:
    """Install the delays (only when they change: each install restarts the injector's windows) and compensation."""
    if (odom_delay_s, reference_delay_s) != (s.odom_delay_s, s.reference_delay_s):
        faults = [
            {'kind': 'delay', 'delay_s': d, 'stream': stream}
            for stream, d in (('odom', odom_delay_s), ('reference', reference_delay_s))
            if d > 0.0
        ]
        s.mon.inject(*faults, injector_log=lambda: s.ps.log('injector'))
        s.odom_delay_s, s.reference_delay_s = odom_delay_s, reference_delay_s
    if compensation != s.compensation:
        (result,) = s.mon.set_parameters('controller', {'latency_compensation': compensation})
        assert result.successful, result.reason
        s.compensation = compensation


def _measure(s: _Set, settle_s: float, brake_ok: bool = False) -> dict[str, object]:
    """Wait ``settle_s`` (and until START_SETTLE_S after the set started tracking), then measure over WINDOW_S.

    ``brake_ok``: a brake in the window is left to the caller (:func:`_measure_undisturbed`).
    """
    mon, procs = s.mon, s.ps.alive()
    mon.spin_for(max(settle_s, s.tracking_since + START_SETTLE_S[s.trigger] - mon.now_s()), procs)
    t0 = mon.now_s()
    mon.spin_for(WINDOW_S, procs)
    t1 = mon.now_s() - 2 * STEP_S  # the monitor may not yet have the newest samples
    errors = _position_errors(s, t0, t1)
    # Reference samples at 100 Hz: every one in the window reached the monitor but a few.
    assert len(errors) >= MIN_SAMPLES * (t1 - t0) / STEP_S, f'{len(errors)} error samples in {t1 - t0:.2f} s'
    iae = sum(0.5 * (ea + eb) * (tb - ta) for (ta, ea), (tb, eb) in zip(errors, errors[1:], strict=False))
    states = [st for st in mon.states_between(t0, t1) if st.values['inputs_fresh'] == 1.0]
    assert len(states) >= MIN_SAMPLES * (t1 - t0) / STEP_S, 'the controller did not track throughout the window'
    assert brake_ok or not [c for c in mon.cmds_between(t0, t1) if zero(c)], 'braked in the window'
    odom_age = sorted(st.values['odom_age'] for st in states)
    ref_age = sorted(st.values['reference_age'] for st in states)
    safety = mon.safety(t0, t1)
    return {
        'samples': len(errors),
        'steady_state_rms_mm': _rms([e for _, e in errors]) * 1e3,
        'iae_m_s': iae,
        'max_error_mm': max(e for _, e in errors) * 1e3,
        'max_abs_v': safety['max_abs_v'],
        'max_abs_omega': safety['max_abs_omega'],
        'odom_age_p50_ms': odom_age[len(odom_age) // 2] * 1e3,
        'odom_age_max_ms': odom_age[-1] * 1e3,
        'reference_age_p50_ms': ref_age[len(ref_age) // 2] * 1e3,
        'reference_age_max_ms': ref_age[-1] * 1e3,
        'window_s': t1 - t0,
    }


def _disturbances(s: _Set, t0: float, t1: float) -> list[float]:
    """Stamps [s] in ``[t0, t1]`` of what disturbs the loop beyond the timing model (see DISTURBED_GAP_S)."""
    events = [c.t for c in s.mon.cmds_between(t0, t1) if zero(c)]
    states = s.mon.states_between(t0, t1)
    events += [st.t for st in states if st.values['inputs_fresh'] != 1.0]
    events += [b.t for a, b in zip(states, states[1:], strict=False) if b.t - a.t > DISTURBED_GAP_S]
    ticks = [o.stamp_ns * 1e-9 for o in list(s.raw.odom) if t0 <= o.stamp_ns * 1e-9 <= t1]
    events += [b for a, b in zip(ticks, ticks[1:], strict=False) if b - a > DISTURBED_GAP_S]
    return sorted(events)


def _measure_undisturbed(s: _Set, settle_s: float) -> dict[str, object]:
    """:func:`_measure` over a window with no disturbance in it nor in the START_SETTLE_S before it."""
    mon, quiet_s = s.mon, START_SETTLE_S[s.trigger]
    deadline = mon.now_s() + UNDISTURBED_TIMEOUT_S
    waited: list[float] = []
    while True:
        fig = _measure(s, settle_s, brake_ok=True)
        t1 = mon.now_s()  # the window ended a little before: the quiet time asked for is a little longer
        events = _disturbances(s, s.tracking_since, t1)
        last = events[-1] if events else -math.inf
        if last < t1 - fig['window_s'] - quiet_s:
            fig['disturbances_waited_out'] = len(waited)
            return fig
        waited.append(last)
        assert last + quiet_s < deadline, (
            f'disturbed at {[round(t - s.tracking_since, 2) for t in events[-10:]]} s after tracking started '
            f'(brakes, stale steps or gaps > {DISTURBED_GAP_S:g} s): no undisturbed window within '
            f'{UNDISTURBED_TIMEOUT_S:g} s'
        )
        mon.spin_for(max(0.0, last + quiet_s - settle_s - mon.now_s()), s.ps.alive())


def _reported_error_offsets(s: _Set, t0: float, t1: float) -> list[float]:
    """|reported - true| position error [m] at each tracking step in ``[t0, t1]``.

    Reported: controller_state ``(x_e, y_e)`` of the step. True: the plant's raw odom pose, carried
    along its twist to the step's stamp, against the raw reference carried to it by its own twist.
    """
    states = [st for st in s.mon.states_between(t0, t1) if st.values['inputs_fresh'] == 1.0]
    return [
        math.hypot(st.values['x_e'] - true.x_e, st.values['y_e'] - true.y_e)
        for st, true in zip(states, s.raw.errors_at([st.t for st in states]), strict=True)
        if true
    ]


def _row_text(stream: str, delay_s: float, compensation: bool) -> tuple[str, str]:
    what = 'odometry' if stream == 'odom' else 'reference'
    on = 'on' if compensation else 'off'
    fault = f'{what} delayed {delay_s:g} s, compensation {on}'
    injected = (
        f'{stream} published {delay_s:g} s after its stamp by fault_injector (wall clock, 100 Hz); '
        f'latency_compensation {str(compensation).lower()} via SetParameters'
    )
    return fault, injected


# --- compensation on and off, delayed odometry and reference ------------------------------------------

#: (stream, delay [s]) in the order run. With compensation on, each change of delay is covered by the
#: prediction and barely disturbs the loop, so these rows come first, right after the start-up
#: transient has decayed; then the no-delay row; then the same delays with compensation off.
DELAYS = [('odom', 0.05), ('odom', 0.1), ('odom', 0.2), ('reference', 0.05), ('reference', 0.1)]
_IDS = [f'{stream}-{d:g}s' for stream, d in DELAYS]


@pytest.mark.parametrize(('stream', 'delay_s'), DELAYS, ids=_IDS)
def test_delayed_input_with_latency_compensation_tracks_within_2mm(loops, request, stream, delay_s):
    _delayed(loops.use('timer'), request, stream, delay_s, compensation=True)


def test_no_delay_timer_trigger_tracks_within_half_a_millimetre_and_reports_the_true_error(loops, request):
    _undelayed(loops.use('timer'), 'timer', request)


@pytest.mark.parametrize(('stream', 'delay_s'), DELAYS, ids=_IDS)
def test_delayed_input_without_latency_compensation_is_biased_by_about_v_r_times_the_delay(
    loops, request, stream, delay_s
):
    _delayed(loops.use('timer'), request, stream, delay_s, compensation=False)


def _delayed(s: _Set, request, stream: str, delay_s: float, compensation: bool) -> None:
    _configure(
        s,
        odom_delay_s=delay_s if stream == 'odom' else 0.0,
        reference_delay_s=delay_s if stream == 'reference' else 0.0,
        compensation=compensation,
    )
    fig = _measure(s, SETTLE_ON_S if compensation else SETTLE_OFF_S)
    rms_m = fig['steady_state_rms_mm'] * 1e-3
    age = fig[f'{stream}_age_p50_ms'] * 1e-3
    # The controller saw the delay: the stamps it used are delay_s old, plus transport and up to a step.
    assert delay_s <= age <= delay_s + SLACK_S, f'{stream} age used {age:.3f} s for a delay of {delay_s} s'
    if compensation:
        asserted = f'steady-state error (true, RMS) <= {TARGET_DELAYED_M * 1e3:g} mm; no brake; limits'
        assert rms_m <= TARGET_DELAYED_M, f'{rms_m * 1e3:.2f} mm RMS with compensation'
    else:
        bias = V_R * delay_s
        asserted = (
            f'steady-state error > {BIAS_FRACTION:g} v_r delay = {BIAS_FRACTION * bias * 1e3:g} mm '
            '(the bias compensation removes); no brake; limits'
        )
        assert rms_m > BIAS_FRACTION * bias, f'{rms_m * 1e3:.2f} mm RMS without compensation: is it still on?'
    fault, injected = _row_text(stream, delay_s, compensation)
    row = f'timing_{stream}_delay_{delay_s:g}_{"on" if compensation else "off"}'
    record(row, request=request, fault=fault, injected=injected, asserted=asserted, figures=fig)


def test_delay_beyond_max_prediction_brakes_and_names_it(loops, request):
    s = loops.use('timer')
    mon, ps = s.mon, s.ps
    _configure(s, odom_delay_s=0.0, reference_delay_s=0.0, compensation=True)
    (result,) = mon.set_parameters('controller', {'max_prediction_s': 0.15})
    assert result.successful, result.reason
    mon.wait_tracking(ps.alive())
    wall0 = time.monotonic()
    delay_s, max_prediction_s = 0.2, 0.15
    t_fault = mon.inject({'kind': 'delay', 'delay_s': delay_s}, injector_log=lambda: ps.log('injector'))
    s.odom_delay_s = delay_s
    assert mon.spin_until(lambda: mon.cmds and zero(mon.cmds[-1]), 5.0, ps.alive()), 'never braked'
    mon.spin_for(1.0, ps.alive())
    t_end = mon.now_s()
    # The last timely odom is the last one stamped before the fault; from then on every odom reaches
    # the controller 0.2 s after its stamp, already older than max_prediction_s.
    last_timely = max(m.record.stamp_ns for m in mon.odom_in if m.record.stamp_ns * 1e-9 < t_fault) * 1e-9
    brake = mon.first_cmd(last_timely, zero)
    time_to_brake = brake.t - last_timely
    assert max_prediction_s < time_to_brake < max_prediction_s + SLACK_S, f'braked after {time_to_brake:.3f} s'
    moving = [c for c in mon.cmds_between(brake.t, t_end) if not zero(c)]
    assert not moving, f'moved while the delay exceeded max_prediction_s: {moving[:3]}'
    log = ps.log('controller', since=wall0)
    n = warnings_naming(log, 'odom is delayed')
    assert n >= 1 and warnings_naming(log, '> max_prediction_s') >= 1, log[-2000:]
    # Lifting max_prediction_s back to the timeout lets the same delayed odometry drive again.
    (result,) = mon.set_parameters('controller', {'max_prediction_s': TIMEOUT_S})
    assert result.successful, result.reason
    t_lift = mon.now_s()
    assert mon.spin_until(lambda: mon.first_cmd(t_lift, lambda c: not zero(c)) is not None, 5.0, ps.alive())
    resumed = mon.first_cmd(t_lift, lambda c: not zero(c)).t - t_lift
    record(
        'timing_beyond_max_prediction',
        request=request,
        fault='odometry delayed beyond max_prediction_s',
        injected=f'odom published {delay_s:g} s after its stamp; max_prediction_s {max_prediction_s:g} '
        f'(input_timeout_s {TIMEOUT_S:g}); compensation on',
        asserted='zero within max_prediction_s + slack of the last timely odom, zero throughout; warning '
        "'odom is delayed ... > max_prediction_s'; drives again once max_prediction_s is raised",
        figures={
            'time_to_brake_s': time_to_brake,
            'time_to_resume_s': resumed,
            'warnings': n,
            **mon.safety(t_fault - 1.0, t_end),
        },
    )


def test_no_delay_odom_trigger_tracks_within_half_a_millimetre_and_reports_the_true_error(loops, request):
    _undelayed(loops.use('odom'), 'odom', request)


def _undelayed(s: _Set, trigger: str, request) -> None:
    _configure(s, odom_delay_s=0.0, reference_delay_s=0.0, compensation=True)
    fig = _measure_undisturbed(s, SETTLE_ON_S)
    t1 = s.mon.now_s() - 2 * STEP_S
    offsets = sorted(_reported_error_offsets(s, t1 - fig['window_s'], t1))
    assert len(offsets) >= MIN_SAMPLES * fig['window_s'] / STEP_S, f'{len(offsets)} steps compared'
    fig['reported_vs_true_p50_mm'] = offsets[len(offsets) // 2] * 1e3
    fig['reported_vs_true_max_mm'] = offsets[-1] * 1e3
    rms_m = fig['steady_state_rms_mm'] * 1e-3
    assert rms_m <= TARGET_UNDELAYED_M, f'{rms_m * 1e3:.3f} mm RMS without delay, trigger {trigger}'
    assert offsets[-1] <= TARGET_REPORTED_M, f'reported error {offsets[-1] * 1e3:.3f} mm from the true one'
    record(
        f'timing_no_delay_{trigger}',
        request=request,
        fault=f'no injected delay, trigger {trigger}',
        injected=f'none (wall clock, 100 Hz, the injector relaying); trigger {trigger}; compensation on',
        asserted=f'steady-state error (true, RMS) <= {TARGET_UNDELAYED_M * 1e3:g} mm; the error controller_state '
        f'reports at each step within {TARGET_REPORTED_M * 1e3:g} mm of the true error at its stamp',
        figures=fig,
    )
