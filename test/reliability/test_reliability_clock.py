"""Simulated-time faults: a clock that stalls and a clock that jumps back, from a test-owned /clock.

plant (node-clock mode), reference and controller all run with ``use_sim_time``; the test publishes
``/clock`` itself, 10 ms of simulated time per 10 ms wall-clock tick, and stops it or sets it back.
A stalled clock stops every timer on it, the controller's included: only a wall-clock watchdog can
still stop the robot. A clock that jumps back (a restarted simulation, a bag replayed in a loop)
leaves inputs stamped in the "future", which the controller must drop.
"""

from __future__ import annotations

import time

import pytest
from rclpy.clock import Clock, ClockType
from rclpy.qos import QoSProfile
from reliability_harness import (
    CONTROLLER,
    TIMEOUT_S,
    WARN_PERIOD_S,
    ProcessSet,
    dotted,
    record,
    ros_args,
    throttle_bound,
    warnings_naming,
)
from reliability_monitor import Monitor, zero
from ros_harness import next_domain_id, release_domain_id
from rosgraph_msgs.msg import Clock as ClockMsg

from unicycle_abc_ros.ros.conversions import clock_msg

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TICK_S = 0.01
SLACK_S = 0.35  # scheduling on a busy machine, on top of a wall-clock deadline
_WATCHDOG_PERIOD_S = 0.1  # the controller's watchdog looks this often


class OwnClock:
    """The test's /clock, published from a wall-clock timer of the monitor's node."""

    def __init__(self, mon: Monitor, start_s: float = 1.0) -> None:
        self.pub = mon.node.create_publisher(ClockMsg, '/clock', QoSProfile(depth=1))
        self.t_ns = int(start_s * 1e9)
        self.running = False
        self.last_tick_wall = 0.0
        self._timer = mon.node.create_timer(TICK_S, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _tick(self) -> None:
        if self.running:
            self.t_ns += int(TICK_S * 1e9)
            self.pub.publish(clock_msg(self.t_ns))
            self.last_tick_wall = time.monotonic()


@pytest.fixture(scope='module')
def loop(tmp_path_factory):
    domain_id = next_domain_id()
    ps = ProcessSet(domain_id, tmp_path_factory.mktemp('reliability_clock'))
    mon = Monitor(domain_id, sim=True, raw=False)
    clock = OwnClock(mon)
    sim = {'use_sim_time': True}
    try:
        ps.start('controller', 'controller', *ros_args(**sim, stamped_cmd_vel=True, **dotted(CONTROLLER)))
        ps.start('plant', 'plant', *ros_args(**sim, stamped_cmd_vel=True))
        ps.start('reference', 'reference', *ros_args(**sim, min_subscribers=2))

        def up() -> bool:
            n = mon.node
            return bool(mon.configs) and n.count_subscribers('odom') >= 2 and n.count_publishers('reference') >= 1

        assert mon.spin_until(up, 60.0, ps.alive()), 'nodes not up'
        # Every node subscribes /clock: the monitor, plant, reference, controller.
        assert mon.spin_until(lambda: clock.pub.get_subscription_count() >= 4, 30.0, ps.alive())
        clock.running = True
        mon.wait_tracking(ps.alive())
        yield ps, mon, clock
    finally:
        clock.running = False
        ps.stop_all()
        mon.close()
        release_domain_id(domain_id)


def _quiet(ps: ProcessSet, mon: Monitor) -> float:
    """Wait until the controller's last warning is a throttle period old; returns the wall time."""
    from reliability_harness import last_warning_epoch

    assert mon.spin_until(lambda: time.time() - last_warning_epoch(ps.log('controller')) > WARN_PERIOD_S, 10.0)
    return time.monotonic()


def test_stalled_clock_makes_the_wall_clock_watchdog_publish_zero_and_the_loop_resumes(loop, request):
    ps, mon, clock = loop
    mon.wait_tracking(ps.alive())
    wall0 = _quiet(ps, mon)
    stall_s = 1.5
    clock.running = False
    mon.spin_until(lambda: False, stall_s)
    stalled_at = clock.last_tick_wall
    clock.running = True
    resumed_at = time.monotonic()
    assert mon.spin_until(lambda: mon.cmds[-1].wall > resumed_at + 0.2, 5.0, ps.alive())
    during = [c for c in mon.cmds if stalled_at < c.wall < resumed_at]
    first_zero = next((c for c in during if zero(c)), None)
    # Without the watchdog nothing at all is published while the clock stands still: the last
    # command would stay in force on the base (whose own timeout runs on the stalled clock too).
    assert first_zero is not None, 'no zero command while the clock stalled'
    time_to_zero = first_zero.wall - stalled_at
    # The watchdog publishes once no control step ran for input_timeout_s of wall time, checking
    # every 0.1 s: within (0.5, 0.6] s, plus scheduling.
    assert TIMEOUT_S - 0.05 < time_to_zero < TIMEOUT_S + _WATCHDOG_PERIOD_S + SLACK_S, time_to_zero
    assert all(zero(c) for c in during if c.wall >= first_zero.wall)
    assert len([c for c in during if zero(c)]) >= 5, 'zeros are repeated while the clock stalls'
    moving = next(c for c in mon.cmds if c.wall > resumed_at and not zero(c))
    log = ps.log('controller', since=wall0)
    n = warnings_naming(log, 'clock stalled')
    assert 1 <= n <= throttle_bound(stall_s), n
    t_back = mon.now_s()
    recovered = mon.recover(t_back, ps.alive())
    record(
        'clock_stall',
        fault='simulated clock stalls',
        injected=f'/clock stopped for {stall_s} s of wall time (use_sim_time on every node)',
        asserted='zero within input_timeout_s + watchdog period + slack of the last tick (wall clock), repeated, '
        "only zero until the clock resumes; resumes; warning 'clock stalled' throttled",
        request=request,
        figures={
            'time_to_zero_wall_s': time_to_zero,
            'zeros_during_stall': len([c for c in during if zero(c)]),
            'time_to_resume_wall_s': moving.wall - resumed_at,
            'time_to_recover_s': recovered,
            'warnings': n,
            **mon.safety(wall0, time.monotonic(), wall=True),
        },
    )


def test_clock_jumping_back_drops_the_old_inputs_and_resumes_on_the_new_time_line(loop, request):
    ps, mon, clock = loop
    mon.wait_tracking(ps.alive())
    wall0 = _quiet(ps, mon)
    back_s = 1.0
    clock.t_ns -= int(back_s * 1e9)  # the next tick publishes it
    jumped = time.monotonic()
    t_jump = clock.t_ns * 1e-9
    assert mon.spin_until(lambda: mon.states and mon.states[-1].t < t_jump + 0.5 and mon.states[-1].wall > jumped, 5.0)
    mon.spin_until(lambda: False, 0.3)
    mon.truth.reset()
    after = [s for s in mon.states if s.wall > jumped and s.t < t_jump + back_s / 2]
    assert after, 'no controller_state on the new time line'
    # It dropped the inputs of the old time line: no step on the new one used an input stamped ahead
    # of its clock (the old inputs are 1 s ahead; kept, they would look fresh for a second, and every
    # new input would be rejected as older than them). It brakes until both inputs of the new time
    # line are in, which takes no step at all when both arrive before the next tick.
    for s in after:
        ahead = max(s.values['odom_stamp'], s.values['reference_stamp']) - s.t
        assert ahead <= 2 * TICK_S + 1e-6, f'a step used an input stamped {ahead:.2f} s ahead of its clock'
    braked = [s for s in after if s.values['inputs_fresh'] == 0.0]
    last_brake = braked[-1].t if braked else -1.0
    new_line = [c for c in mon.cmds if c.wall > jumped and c.t < t_jump + back_s / 2]
    assert all(zero(c) for c in new_line if c.t <= last_brake)
    fresh_again = next(s for s in after if s.values['inputs_fresh'] == 1.0 and s.t > last_brake)
    n = warnings_naming(ps.log('controller', since=wall0), 'clock jumped back')
    assert 1 <= n <= throttle_bound(time.monotonic() - wall0), n
    # The reference node keeps its t = 0, so it now samples its path 1 s earlier: a reference jump
    # of v_r * 1 s = 0.5 m along the circle, which the controller then tracks down.
    recovered = mon.recover(fresh_again.t, ps.alive())
    record(
        'clock_backwards',
        fault='simulated clock jumps back',
        injected=f'/clock set back by {back_s} s',
        asserted="warning 'clock jumped back'; no step uses an input of the old time line (stamped ahead of its "
        'clock); zero until new inputs arrive; resumes and recovers (the reference jumped 0.5 m with it)',
        request=request,
        figures={
            'braked_steps': len(braked),
            'time_to_recover_s': recovered,
            'warnings': n,
            **mon.safety(jumped, time.monotonic(), wall=True),
        },
    )


def test_no_command_of_the_whole_clock_run_was_non_finite_or_over_its_limits(loop, request):
    _, mon, _ = loop
    figures = mon.safety(0.0, time.monotonic(), wall=True)
    complete = mon.steps_with_their_command()
    assert complete >= 0.99, f'the monitor missed the commands of {1 - complete:.1%} of the steps'
    record(
        'whole_run_clock',
        fault='all clock faults, one run',
        injected='both clock faults in sequence',
        asserted='no non-finite command or wheel speed, none over its limits, ever',
        request=request,
        figures={
            'commands_checked': len(mon.cmds),
            'wheel_speeds_checked': len(mon.wheels),
            'states_with_their_command': complete,
            **figures,
        },
    )
