"""Process faults over real DDS, on the wall clock: plant, controller and recorder killed mid-run.

The processes use the loopback-UDP profile without shared memory (``config/fastdds_localhost_udp.xml``):
a SIGKILLed subscriber's SHM port can stop the other subscribers of its topics (eProsima/Fast-DDS#5469).

One process set for the module: plant, reference, controller (the default 100 Hz, real time:
a dead clock master would stop simulated time, and the plant's command_timeout is what stops the
robot when the controller dies) and a recorder, with the test's monitor. The module also fuzzes the
controller's parameters through its SetParameters service while it drives.
"""

from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from reliability_harness import (
    CONTROLLER,
    TIMEOUT_S,
    ProcessSet,
    acted_in_time,
    dotted,
    record,
    ros_args,
)
from reliability_monitor import Monitor, zero
from ros_harness import next_domain_id, release_domain_id
from rosbags.highlevel import AnyReader

from unicycle_abc_ros.analysis import recover
from unicycle_abc_ros.paths import config_dir

pytestmark = [pytest.mark.ros, pytest.mark.slow]

# Two Python processes and DDS on a busy 2-core machine: the slack allowed on top of a wall-clock
# timeout (the controller steps every 10 ms; the rest is scheduling).
SLACK_S = 0.35


def _controller_args() -> list[str]:
    return ros_args(stamped_cmd_vel=True, **dotted(CONTROLLER))


def _plant_args(x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> list[str]:
    return ros_args(stamped_cmd_vel=True, initial_pose__x=x, initial_pose__y=y, initial_pose__theta=theta)


@pytest.fixture(scope='module')
def loop(tmp_path_factory):
    domain_id = next_domain_id()
    tmp = tmp_path_factory.mktemp('reliability_processes')
    # Loopback UDP without SHM for the processes: Fast DDS 2.14's SHM transport can stop the other
    # subscribers of a topic when one is SIGKILLed (eProsima/Fast-DDS#5469; see the profile's comment).
    ps = ProcessSet(domain_id, tmp, profile=config_dir() / 'fastdds_localhost_udp.xml')
    mon = Monitor(domain_id, sim=False, raw=False)
    try:
        ps.start('recorder', 'recorder', 'odom', 'cmd_vel', '-o', str(tmp / 'bag'))
        ps.start('controller', 'controller', *_controller_args())
        ps.start('plant', 'plant', *_plant_args())
        up = lambda: bool(mon.configs) and mon.node.count_subscribers('odom') >= 3  # noqa: E731
        assert mon.spin_until(up, 60.0, ps.alive()), 'controller, plant or recorder not up'
        # The reference starts once the controller and the monitor hear it: the robot starts on it.
        ps.start('reference', 'reference', *ros_args(min_subscribers=2))
        mon.wait_tracking(ps.alive())
        yield ps, mon, tmp
    finally:
        ps.stop_all()
        mon.close()
        release_domain_id(domain_id)


def _wall_of(stream, pred) -> float | None:
    return next((x.wall for x in stream if pred(x)), None)


# --- parameter fuzzing ----------------------------------------------------------------------------------

_NAN, _INF = math.nan, math.inf
#: (parameter, invalid value): each is rejected on its own, by its descriptor's range or type, by
#: read-only, or by core's whole-set validation (NaN passes a range check; core catches it).
_INVALID = [
    ('gains.k1', -1.0), ('gains.k1', 0.0), ('gains.k1', _NAN), ('gains.k2', -3.5), ('gains.k2', _INF),
    ('gains.gamma_omega', -1.0), ('gains.gamma_v', 0.0), ('gains.gamma_v', _NAN),
    ('kanayama.kx', -1.0), ('kanayama.ky', 0.0), ('kanayama.ktheta', _NAN),
    ('geometry.wheel_radius', 0.0), ('geometry.wheel_radius', -0.033), ('geometry.wheel_radius', _NAN),
    ('geometry.wheel_separation', 0.0), ('geometry.wheel_separation', _NAN),
    ('limits.max_linear', _NAN), ('limits.max_linear', 0.0), ('limits.max_angular', -2.0),
    ('limits.max_angular', _NAN), ('limits.max_wheel', _NAN), ('limits.max_wheel', -40.0),
    ('singularity_threshold', 0.0), ('singularity_threshold', _NAN), ('singularity_threshold', -0.1),
    ('estimator.v_hat0', _NAN), ('estimator.v_hat0', 1e3), ('estimator.omega_hat0', _INF),
    ('estimator.v_hat_max', -1.0), ('estimator.v_hat_min', 1.0), ('estimator.omega_hat_min', _NAN),
    ('input_timeout_s', 0.0), ('input_timeout_s', -0.5), ('input_timeout_s', 100.0), ('input_timeout_s', _NAN),
    ('rate_hz', 0.0), ('rate_hz', 50.0), ('stamped_cmd_vel', False),
    ('law', 'gremlin'), ('quaternion_tolerance', -1.0), ('jump_warn_distance_m', 0.0), ('warning_period_s', 0.0),
    ('gains.k1', 'fast'), ('limits.max_linear', 1),
]  # fmt: skip


def _msg(name: str, value: object) -> ParameterMsg:
    """A Parameter message of the type of ``value`` (so that wrong types can be sent too)."""
    v = ParameterValue()
    if isinstance(value, bool):
        v.type, v.bool_value = ParameterType.PARAMETER_BOOL, value
    elif isinstance(value, int):
        v.type, v.integer_value = ParameterType.PARAMETER_INTEGER, value
    elif isinstance(value, float):
        v.type, v.double_value = ParameterType.PARAMETER_DOUBLE, value
    else:
        v.type, v.string_value = ParameterType.PARAMETER_STRING, str(value)
    return ParameterMsg(name=name, value=v)


def test_random_invalid_parameter_sets_are_rejected_with_reasons_and_the_node_keeps_its_set(loop, request):
    ps, mon, _ = loop
    mon.wait_tracking(ps.alive())
    names = sorted({n for n, _ in _INVALID})
    before = mon.get_parameters('controller', names)
    configs = len(mon.configs)
    t0 = mon.now_s()
    rng = np.random.default_rng(6)
    reasons: set[str] = set()
    rejected = 0
    n_sets = 30
    for k in range(n_sets):
        picks = rng.choice(len(_INVALID), size=int(rng.integers(1, 5)), replace=False)
        chosen = {}
        for i in picks:  # one value per name in a set
            chosen.setdefault(_INVALID[i][0], _INVALID[i][1])
        results = mon.set_raw('controller', [_msg(n, v) for n, v in chosen.items()])
        assert len(results) == len(chosen)
        for (name, value), result in zip(chosen.items(), results, strict=True):
            assert not result.successful, f'set {k}: {name} = {value!r} was accepted'
            assert len(result.reason) > 10, f'set {k}: {name} = {value!r} rejected without a reason'
            reasons.add(result.reason)
            rejected += 1
        if k % 5 == 0:  # the same set plus one valid change, atomically: all or nothing
            atomic = {**chosen, 'gains.k2': 3.0}
            result = mon.set_raw_atomically('controller', [_msg(n, v) for n, v in atomic.items()])
            assert not result.successful and result.reason
        mon.executor.spin_once(timeout_sec=0.0)
    mon.spin_for(0.3, ps.alive())
    t1 = mon.now_s()
    # The node kept driving on the previous valid set: every parameter as before, no new config,
    # commands all the way through (about 100 a second), non-zero, from fresh inputs.
    assert mon.get_parameters('controller', names) == pytest.approx(before, nan_ok=True)
    assert len(mon.configs) == configs
    cmds = mon.cmds_between(t0, t1)
    assert len(cmds) >= 0.8 * 100 * (t1 - t0) and not [c for c in cmds if zero(c)]
    assert all(s.values['inputs_fresh'] == 1.0 for s in mon.states_between(t0, t1))
    record(
        'parameter_fuzzing',
        fault='invalid parameter sets',
        injected=f'{n_sets} random sets of 1-4 invalid values (negative or zero gains, zero wheel radius, NaN '
        'limits, rate 0 and other read-only, out-of-range, wrong type) via SetParameters; every 5th also '
        'atomically with one valid change',
        asserted='every value rejected with a reason; every parameter unchanged; controller_config not '
        're-published; commands kept coming, non-zero, from fresh inputs',
        request=request,
        figures={
            'sets': n_sets,
            'values_rejected': rejected,
            'distinct_reasons': len(reasons),
            'commands_during': len(cmds),
            'fuzz_wall_s': t1 - t0,
            **mon.safety(t0, t1),
        },
    )


# --- recorder killed ----------------------------------------------------------------------------------


def test_recorder_killed_with_sigkill_loses_only_about_the_last_second(loop, request):
    ps, mon, tmp = loop
    mon.spin_for(1.0, ps.alive())  # the recorder has run for the whole module so far
    killed = time.monotonic()
    ps.procs['recorder'].stop(signal.SIGKILL)
    assert not (tmp / 'bag' / 'metadata.yaml').exists()
    result = recover.recover(tmp / 'bag', tmp / 'recovered')
    with AnyReader([tmp / 'recovered']) as reader:
        saved = {
            conn.topic: {
                reader.deserialize(raw, conn.msgtype).header.stamp.sec * 10**9
                + reader.deserialize(raw, conn.msgtype).header.stamp.nanosec
                for conn, _, raw in reader.messages(connections=[conn])
            }
            for conn in reader.connections
        }
    sent = {
        '/odom': [(m.wall, m.record.stamp_ns) for m in mon.odom_in if m.wall < killed],
        '/cmd_vel': [(c.wall, round(c.t * 1e9)) for c in mon.cmds if c.wall < killed],
    }
    lost, lost_s = {}, {}
    for topic, msgs in sent.items():
        have = saved[topic]
        # From the first message the recorder kept (it subscribes once it discovers a publisher),
        # nothing older than a second before the kill is missing: it syncs every 0.5 s.
        first = min(have)
        msgs = [(w, s) for w, s in msgs if s >= first]
        old_missing = [s for w, s in msgs if w < killed - 1.0 and not _near(s, have)]
        assert not old_missing, f'{topic}: {len(old_missing)} messages older than 1 s lost'
        missing = [w for w, s in msgs if not _near(s, have)]
        lost[topic] = len(missing)
        lost_s[topic] = killed - min(missing) if missing else 0.0
        assert lost_s[topic] <= 1.0 + 0.2
    record(
        'recorder_sigkill',
        fault='recorder killed with SIGKILL mid-run',
        injected='SIGKILL to the recorder (odom and cmd_vel at 100 Hz) after the module ran',
        asserted='no metadata.yaml; recover rebuilds a readable bag; nothing older than 1 s before the kill lost',
        request=request,
        figures={'messages_saved': result.total, 'messages_lost': lost, 'lost_span_s': lost_s},
    )


def _near(stamp_ns: int, have: set[int]) -> bool:
    # cmd_vel stamps went through the monitor's float seconds: equal within a microsecond.
    return stamp_ns in have or any(stamp_ns + d in have for d in range(-1000, 1001, 1))


# --- plant killed and restarted ----------------------------------------------------------------------


def test_killed_plant_brakes_within_the_timeout_and_a_restarted_plant_resumes(loop, request):
    ps, mon, _ = loop
    mon.wait_tracking(ps.alive())
    t_kill = mon.now_s()  # every command before the kill moves: the loop tracks
    ps.procs['plant'].stop(signal.SIGKILL)
    killed = time.monotonic()
    t_dead = mon.now_s()  # the plant stamps nothing after this (the system clock, as its stamps)
    assert mon.spin_until(lambda: mon.cmds and zero(mon.cmds[-1]), 5.0)
    brake = mon.first_cmd(t_kill, zero)
    assert mon.spin_until(lambda: any(s.t == brake.t for s in mon.states), 2.0), 'no controller_state of the brake'
    # Measured between header stamps, which read one clock here (plant and controller on the system
    # clock of one machine): from the stamp of the last odom the controller used (controller_state
    # odom_stamp of its last tracking step before the brake) to the stamp of the first zero command.
    # Not the last odom the monitor got: the controller's best-effort subscription may have missed
    # the plant's last messages before the SIGKILL, and its timeout runs from what it had.
    used = [s for s in mon.states if s.t < brake.t and s.values['inputs_fresh'] == 1.0]
    last_odom = used[-1].values['odom_stamp']
    # An odom the plant sent before it died; maybe one the monitor never got: a SIGKILL can land
    # between the plant's deliveries of one message (once: the controller's newest was 10 ms newer).
    assert t_kill - 1.0 < last_odom <= t_dead
    time_to_brake = brake.t - last_odom
    assert time_to_brake > TIMEOUT_S, f'braked {time_to_brake:.3f} s after the last odom: too early'
    held = acted_in_time([c.t for c in mon.cmds], last_odom, brake.t, TIMEOUT_S + SLACK_S, 'braked')
    mon.spin_for(0.3)
    assert all(zero(c) for c in mon.cmds_between(brake.t))
    # Restarted where the robot stood: the robot of a real base does not move while its driver is down.
    pose = mon.truth.last_odom.pose
    ps.start('plant', 'plant', *_plant_args(pose.x, pose.y, pose.theta))
    restarted = time.monotonic()
    assert mon.spin_until(lambda: any(m.wall > restarted for m in mon.odom_in), 30.0, ps.alive())
    back = _wall_of(mon.odom_in, lambda m: m.wall > restarted)
    assert mon.spin_until(lambda: mon.cmds and not zero(mon.cmds[-1]), 5.0, ps.alive())
    # (The controller may hear the new plant before the monitor does, so this is timed from the kill.)
    resumed = _wall_of(mon.cmds, lambda c: c.wall > restarted and not zero(c))
    t_back = mon.now_s()
    recovered = mon.recover(t_back, ps.alive())
    record(
        'plant_killed',
        fault='plant killed and restarted',
        injected='SIGKILL to the plant process; a new plant at the last pose',
        asserted='zero within input_timeout_s + slack of the last odom (at its first step, if Fast DDS held the '
        'controller), zero until odom is back, resumes',
        request=request,
        figures={
            'time_to_brake_s': time_to_brake,
            'plant_down_s': back - killed,
            'controller_held_s': held,
            'moving_again_after_kill_wall_s': resumed - killed,
            'time_to_recover_s': recovered,
            **mon.safety(0.0, mon.now_s()),
        },
    )


# --- controller killed and restarted -------------------------------------------------------------------


def test_killed_controller_lets_the_plant_timeout_stop_the_robot_and_a_fresh_controller_resumes(loop, request):
    ps, mon, _ = loop
    mon.wait_tracking(ps.alive())
    ps.procs['controller'].stop(signal.SIGKILL)
    killed = time.monotonic()
    # The plant's command_timeout (0.5 s on its clock) stops the robot: odom twist zero.
    assert mon.spin_until(lambda: mon.truth.last_odom.twist == (0.0, 0.0), 5.0)
    # The stop: the last odom, in stamp order, with zero twist where the one before it moved. Once
    # the controller is dead nothing moves the robot again, so that transition is the kill's. (Not the
    # first zero twist near the kill: the plant's odom before its first command has one too.)
    odom = sorted(mon.odom_in, key=lambda m: m.record.stamp_ns)
    still = lambda m: m.record.v == 0.0 and m.record.omega == 0.0  # noqa: E731
    stops = [i for i in range(1, len(odom)) if still(odom[i]) and not still(odom[i - 1])]
    assert stops, f'no odom went from moving to still; last twists {[(m.record.v, m.record.omega) for m in odom[-5:]]}'
    stopped, last_moving = odom[stops[-1]], odom[stops[-1] - 1]
    assert stopped.wall > killed - 0.1, 'the robot stopped before the controller was killed'
    # Measured between stamps (one clock): from the last command the plant applied (odom reports the
    # twist it applied, which is that command exactly; the plant may have missed the very last ones
    # the monitor got) to the first odom with zero twist.
    t_stopped = stopped.record.stamp_ns * 1e-9
    applied_twist = (last_moving.record.v, last_moving.record.omega)
    seen = [c.t for c in mon.cmds if (c.v, c.omega) == applied_twist]
    if seen:
        applied = max(seen)
    else:
        # SIGKILL can land between the controller's deliveries of one command: the plant got it, the
        # monitor never will. It was then sent after the last command the monitor saw (which precedes
        # the stop), so timing from that one can only overstate the stop's delay, never hide an early one
        # by more than that one step.
        applied = max(c.t for c in mon.cmds if c.t < t_stopped)
        assert t_stopped - applied < 0.5 + SLACK_S + 0.05, 'no command near the stop in the monitor'
    time_to_stop = t_stopped - applied
    assert time_to_stop > 0.5, f'stopped {time_to_stop:.3f} s after the last command: too early'
    held = acted_in_time([m.record.stamp_ns * 1e-9 for m in odom], applied, t_stopped, 0.5 + SLACK_S, 'stopped')
    stop_after_kill = stopped.wall - killed
    if not held:
        assert stop_after_kill < 0.5 + SLACK_S, stop_after_kill
    n_before = len(mon.cmds)
    ps.start('controller', 'controller', *_controller_args())
    started = time.monotonic()
    assert mon.spin_until(lambda: any(not zero(c) for c in mon.cmds[n_before:]), 30.0, ps.alive())
    fresh = mon.cmds[n_before:]
    first_moving = next(i for i, c in enumerate(fresh) if not zero(c))
    assert mon.spin_until(lambda: any(s.values['inputs_fresh'] == 1.0 for s in mon.states_between(fresh[0].t)), 5.0)
    # A fresh controller publishes zero until both inputs are fresh, then tracks. Checked step by step
    # (command and state share a stamp): its state publisher may match the monitor a few steps after
    # its cmd_vel publisher does, so the first state seen need not be its first.
    assert all(zero(c) for c in fresh[:first_moving])
    state_at = {s.t: s for s in mon.states_between(fresh[0].t)}
    paired = [(c, state_at[c.t]) for c in fresh if c.t in state_at]
    assert any(not zero(c) for c, _ in paired), 'no moving command with its state'
    assert all(zero(c) or s.values['inputs_fresh'] == 1.0 for c, s in paired), 'moved on stale inputs'
    t_back = mon.now_s()
    recovered = mon.recover(t_back, ps.alive())
    record(
        'controller_killed',
        fault='controller killed and restarted',
        injected='SIGKILL to the controller; a new controller process (estimates from v_hat0, omega_hat0)',
        asserted="the plant's command_timeout stops the robot within 0.5 s + slack of the last command (at its "
        'first step, if Fast DDS held the plant); the new controller sends only zeros until its inputs are '
        'fresh, then tracks',
        request=request,
        figures={
            'time_to_stop_s': time_to_stop,
            'robot_stopped_after_kill_wall_s': stop_after_kill,
            'plant_held_s': held,
            'zeros_from_new_controller': first_moving,
            'controller_start_to_moving_s': fresh[first_moving].wall - started,
            'controller_down_s': fresh[0].wall - killed if fresh else math.nan,
            'time_to_recover_s': recovered,
            **mon.safety(0.0, mon.now_s()),
        },
    )


def test_no_command_of_the_whole_process_run_was_non_finite_or_over_its_limits(loop, request):
    _, mon, _ = loop
    figures = mon.safety(0.0, mon.now_s())
    complete = mon.steps_with_their_command()
    assert complete >= 0.99, f'the monitor missed the commands of {1 - complete:.1%} of the steps'
    record(
        'whole_run_processes',
        fault='all process faults, one run',
        injected='parameter fuzzing, recorder, plant and controller killed, in sequence',
        asserted='no non-finite command or wheel speed, none over its limits, ever',
        request=request,
        figures={
            'commands_checked': len(mon.cmds),
            'wheel_speeds_checked': len(mon.wheels),
            'states_with_their_command': complete,
            **figures,
        },
    )
