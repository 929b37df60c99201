"""The installed executables as separate processes over real DDS, as ``ros2 run`` would start them.

Every test (or module fixture) has its own ROS domain, localhost discovery and the loopback
Fast DDS profile (see ros_harness), bounds every wait and ends every process by PID. Errors are
computed by the test's own observer from odom and reference, never taken from the controller.

Long closed loops run in lockstep simulated time (the plant is the clock master), which is
several times faster than real time; tests that kill a process run on the wall clock, because a
dead clock master stops simulated time.
"""

from __future__ import annotations

import math
import signal
import time

import pytest
import rclpy
from geometry_msgs.msg import Twist, TwistStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from reliability_harness import acted_in_time
from ros_harness import NodeProcess, next_domain_id, release_domain_id, ros_env
from std_msgs.msg import String

from unicycle_abc_ros.core import Pose2D, TrackingError, Twist2D, integrate_unicycle, robot_pose_from_error
from unicycle_abc_ros.ros.demo import PAPER, TrackingObserver

pytestmark = [pytest.mark.ros, pytest.mark.slow]

PAPER_START = robot_pose_from_error(PAPER.reference_start, PAPER.initial_error)


def _p(**values) -> list[str]:
    """``--ros-args -p name:=value`` for each value (``__`` in a name stands for ``.``)."""
    out = ['--ros-args']
    for name, val in values.items():
        text = str(val).lower() if isinstance(val, bool) else repr(val) if isinstance(val, float) else str(val)
        out += ['-p', f'{name.replace("__", ".")}:={text}']
    return out


def _plant_args(start: Pose2D = PAPER_START, **extra) -> list[str]:
    return _p(initial_pose__x=start.x, initial_pose__y=start.y, initial_pose__theta=start.theta, **extra)


LOCKSTEP = {'publish_clock': True, 'lockstep_wait_for_reference': True, 'lockstep_min_subscribers': 2}


class Watcher:
    """The test's own node: a TrackingObserver plus cmd_vel and controller_config, with wall times."""

    def __init__(self, domain_id: int, sim: bool, namespace: str = '', stamped: bool = False) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Node] = []
        self.sim = sim
        self.cmds: list[tuple[float, Twist2D]] = []  # (monotonic receipt time, command)
        self.cmd_stamps: list[int] = []
        self.configs: list[str] = []
        self.observer = self.add_namespace(namespace, stamped)

    def add_namespace(self, namespace: str, stamped: bool = False) -> TrackingObserver:
        node = Node(
            'watcher',
            namespace=namespace or None,
            context=self.context,
            parameter_overrides=[Parameter('use_sim_time', value=self.sim)],
        )
        self.nodes.append(node)
        self.executor.add_node(node)
        observer = TrackingObserver(node)
        node.create_subscription(TwistStamped if stamped else Twist, 'cmd_vel', self._on_cmd(stamped), 100)
        node.create_subscription(
            String,
            'controller_config',
            lambda m: self.configs.append(m.data),
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL),
        )
        return observer

    def _on_cmd(self, stamped: bool):
        def callback(msg) -> None:
            if stamped:
                self.cmd_stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
                msg = msg.twist
            self.cmds.append((time.monotonic(), Twist2D(msg.linear.x, msg.angular.z)))

        return callback

    def spin_until(self, pred, timeout: float, procs: tuple[NodeProcess, ...] = ()) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred():
                return True
            for proc in procs:
                assert proc.alive(), f'{proc.name} died:\n{proc.output()[-3000:]}'
            self.executor.spin_once(timeout_sec=0.02)
        return pred()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def close(self) -> None:
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)


def _start_lockstep_loop(start, watcher, *, stamped=False, ns_args=(), reference_args=None, plant_start=PAPER_START):
    """reference + controller first, the clock master last, so that time starts with all listening."""
    sim = {'use_sim_time': True}
    reference = start('reference', *(reference_args or _p(**sim)), *ns_args)
    controller = start('controller', *_p(**sim, stamped_cmd_vel=stamped), *ns_args)
    assert watcher.spin_until(lambda: bool(watcher.configs), 60.0, (reference, controller)), 'controller not up'
    watcher.spin_for(0.5)
    plant = start('plant', *_plant_args(plant_start, **LOCKSTEP, stamped_cmd_vel=stamped), *ns_args)
    return reference, controller, plant


def _max_error(errors, t_from: float, t_to: float = math.inf) -> float:
    window = [e for t, e in errors if t_from <= t <= t_to]
    assert window, f'no compared samples in [{t_from}, {t_to}] s'
    return max(max(abs(c) for c in e) for e in window)


# --- the paper scenario, once per module, in lockstep simulated time --------------------------

PAPER_DURATION_S = 20.0


@pytest.fixture(scope='module')
def paper_run(tmp_path_factory):
    """Run the paper's closed loop for 20 s of simulated time; yields what the watcher saw."""
    domain_id = next_domain_id()
    log_dir = tmp_path_factory.mktemp('paper_loop')
    procs: list[NodeProcess] = []

    def start(name, *args):
        procs.append(NodeProcess(name, list(args), ros_env(domain_id), log_dir))
        return procs[-1]

    # Stamped commands through the plant, which enforces their freshness (see the stamped test below).
    watcher = Watcher(domain_id, sim=True, stamped=True)
    try:
        _, _, plant = _start_lockstep_loop(start, watcher, stamped=True)
        obs = watcher.observer
        assert watcher.spin_until(lambda: obs.t0_ns is not None, 60.0, tuple(procs)), plant.output()[-2000:]
        wall0 = time.monotonic()
        assert watcher.spin_until(lambda: obs.elapsed_s >= PAPER_DURATION_S, 120.0, tuple(procs))
        wall = time.monotonic() - wall0
        yield {
            'observer': obs,
            'wall_s': wall,
            'cmds': list(watcher.cmds),
            'sim_s': obs.elapsed_s,
            'cmd_stamps': list(watcher.cmd_stamps),
        }
    finally:
        for proc in procs:
            proc.stop()
        watcher.close()
        release_domain_id(domain_id)


def test_closed_loop_errors_stay_below_2cm_from_8s(paper_run):
    obs = paper_run['observer']
    # Lockstep: odom and reference share stamps, so almost every reference sample is compared.
    assert len(obs.errors) >= 0.95 * obs.reference_count
    assert _max_error(obs.errors, 0.0, 0.5) > 0.3  # it really started from the paper's error
    assert _max_error(obs.errors, PAPER.settle_s) < PAPER.tolerance


def test_closed_loop_estimates_converge_to_the_reference_velocities(paper_run):
    # Paper: v_hat -> v_r = 0.5 and omega_hat -> omega_r = 0.6. The headless simulator ends at
    # 0.4983 / 0.6000 after 20 s; allow 1.5 % for the loop's one-step jitter in the reference.
    state = paper_run['observer'].states[-1]
    assert state['v_hat'] == pytest.approx(PAPER.v_r, rel=0.015)
    assert state['omega_hat'] == pytest.approx(PAPER.omega_r, rel=0.015)


def test_closed_loop_commands_are_finite_and_move_the_robot(paper_run):
    cmds = [c for _, c in paper_run['cmds']]
    assert len(cmds) > 1000
    assert all(math.isfinite(c.v) and math.isfinite(c.omega) for c in cmds)
    # On the circle the robot drives the reference's twist (0.5, 0.6).
    assert cmds[-1].v == pytest.approx(0.5, abs=0.05) and cmds[-1].omega == pytest.approx(0.6, abs=0.05)


# --- stamped commands through a consumer that enforces freshness --------------------------------


def test_stamped_closed_loop_converges_through_a_freshness_checking_consumer(paper_run):
    # The module's loop runs stamped: the plant with stamped_cmd_vel drops any TwistStamped older
    # than command_timeout (0.5 s) on its own clock, as diff_drive_controller does; a controller that
    # stamped wrongly would not move it, and the loop would not converge.
    obs = paper_run['observer']
    assert _max_error(obs.errors, PAPER.settle_s) < PAPER.tolerance
    # Stamped with the node clock, which in lockstep only takes the plant's tick values k * 10 ms:
    # a wall-clock stamp (1.7e9 s) or a zero stamp would fail here.
    stamps = paper_run['cmd_stamps']
    assert len(stamps) > 600  # of about 2000 sent: the watcher may miss some under load
    assert all(s % 10_000_000 == 0 for s in stamps)
    assert 0 < stamps[0] <= stamps[-1] <= obs.t0_ns + int(obs.elapsed_s * 1e9) + 1_000_000_000


# --- stale input: a killed process -----------------------------------------------------------


@pytest.mark.parametrize('victim', ['plant', 'reference'])
def test_killed_input_process_brakes_within_the_timeout_and_restart_resumes(spawn, domain_id, victim):
    timeout_s = 0.5
    # Stamped commands: the brake is timed on the controller's own step stamps (the system clock),
    # not on when the watcher got them; a watcher held or starved for a while receives a burst.
    watcher = Watcher(domain_id, sim=False, stamped=True)
    try:
        obs = watcher.observer
        procs = {
            'plant': spawn('plant', *_plant_args(stamped_cmd_vel=True)),
            'controller': spawn('controller', *_p(input_timeout_s=timeout_s, stamped_cmd_vel=True)),
        }
        alive = lambda: tuple(p for p in procs.values() if p.alive())  # noqa: E731
        assert watcher.spin_until(lambda: bool(watcher.configs), 60.0, alive())
        procs['reference'] = spawn('reference', *_p(min_subscribers=2))
        fresh = lambda: bool(obs.states) and obs.states[-1]['inputs_fresh'] == 1.0  # noqa: E731
        assert watcher.spin_until(fresh, 30.0, alive()), procs['controller'].output()[-2000:]
        # Tracking before the kill: the last 50 commands (half a second) all non-zero.
        moving = lambda: len(watcher.cmds) >= 50 and all(c != Twist2D(0.0, 0.0) for _, c in watcher.cmds[-50:])  # noqa: E731
        assert watcher.spin_until(moving, 10.0, alive()), watcher.cmds[-50:]

        procs[victim].send_signal(signal.SIGKILL)
        killed = time.time()  # the controller's stamps read the system clock
        assert watcher.spin_until(lambda: watcher.cmds[-1][1] == Twist2D(0.0, 0.0), 5.0)
        stamped = [(ns * 1e-9, c) for ns, (_, c) in zip(watcher.cmd_stamps, watcher.cmds, strict=True)]
        first_zero = next(t for t, c in stamped if t > killed and c == Twist2D(0.0, 0.0))
        # Braked at the first control step after the last input aged past input_timeout_s; allow
        # 0.35 s for the two Python processes and DDS on a busy machine, or, if Fast DDS held the
        # controller's thread around the SIGKILL (RELIABILITY.md), at its first command once free.
        acted_in_time([t for t, _ in stamped], killed, first_zero, timeout_s + 0.35, 'braked')
        # And it stays braked: half a second of commands after the first zero, every one zero.
        after = lambda: [
            c for ns, (_, c) in zip(watcher.cmd_stamps, watcher.cmds, strict=True) if ns * 1e-9 > first_zero
        ]  # noqa: E731
        assert watcher.spin_until(lambda: len(after()) >= 50, 5.0), len(after())
        assert all(c == Twist2D(0.0, 0.0) for c in after())
        # Reports stale inputs (the watcher's states may lag: Fast DDS can hold a reader around a SIGKILL).
        assert watcher.spin_until(lambda: obs.states[-1]['inputs_fresh'] == 0.0, 5.0)
        frozen = obs.states[-1]['v_hat']

        procs[victim].stop()
        # Restart so that the loop resumes from a moderate error: the plant near where the reference
        # will be once the plant is up (~1.5 s), the reference where the stopped robot stands.
        if victim == 'plant':
            ref = obs.last_reference
            start = integrate_unicycle(ref.pose, ref.twist, 1.5)
            procs[victim] = spawn('plant', *_plant_args(start, stamped_cmd_vel=True))
        else:
            robot = obs.last_odom.pose
            procs[victim] = spawn(
                'reference', *_p(min_subscribers=2, start__x=robot.x, start__y=robot.y, start__theta=robot.theta)
            )
        assert watcher.spin_until(fresh, 30.0, alive()), procs['controller'].output()[-2000:]
        n_resumed = len(obs.errors)
        assert watcher.spin_until(lambda: watcher.cmds[-1][1] != Twist2D(0.0, 0.0), 2.0)
        # It resumes from the frozen estimates (no reset, no wind-up): its first tracking step after the
        # outage (the latest state seen may be many steps later, once the estimates have moved on).
        k = next(i for i in range(len(obs.states) - 1, -1, -1) if obs.states[i]['inputs_fresh'] == 0.0)
        assert obs.states[k + 1]['v_hat'] == pytest.approx(frozen, abs=0.05)
        # Tracks again: the error of the last second falls under 30 % of its peak since the restart (or
        # under 0.05), and under 0.3. Observed, not timed: how far off a restarted plant starts depends
        # on how long it took to come up (1.5 s guessed above), and the law's slow y_e mode takes longer
        # from further away (once: a peak of 1.55, 0.36 left after 6 s). Diverging never gets there.
        worst = lambda errors: max(max(abs(c) for c in e) for _, e in errors)  # noqa: E731

        def tracking_again() -> bool:
            if len(obs.errors) < n_resumed + 100:
                return False
            peak, last_second = worst(obs.errors[n_resumed:]), worst(obs.errors[-100:])
            return last_second < 0.3 and last_second < max(0.05, 0.3 * peak)

        assert watcher.spin_until(tracking_again, 30.0, alive()), (
            f'peak {worst(obs.errors[n_resumed:]):.3f} since the restart; worst of each second after it: '
            + ', '.join(f'{worst(obs.errors[i : i + 100]):.3f}' for i in range(n_resumed, len(obs.errors), 100))
        )
        assert obs.states[-1]['adapting'] == 1.0
    finally:
        watcher.close()


# --- two robots on one domain --------------------------------------------------------------------


def test_two_namespaced_loops_on_one_domain_do_not_interfere(spawn, domain_id):
    # Real time (only one clock master may run per domain). robot2 follows a different circle from a
    # different start: crossed topics would give either robot the other's reference. Six processes
    # on a busy machine can take seconds to discover each other, so each reference waits for its
    # two subscribers (controller and watcher) before it starts.
    # (reference start, v_r, omega_r, initial error). The headless law reaches max errors of 0.009 and
    # 0.011 in [8, 10] s from these (other pairings are slower, e.g. 0.054 for robot2's error on robot1's circle).
    robots = {
        '/robot1': (PAPER.reference_start, PAPER.v_r, PAPER.omega_r, PAPER.initial_error),
        '/robot2': (Pose2D(3.0, -2.0, 1.0), 0.4, -0.5, TrackingError(0.3, -0.2, 0.3)),
    }
    watcher = Watcher(domain_id, sim=False, namespace='/robot1')
    observers = {'/robot1': watcher.observer, '/robot2': watcher.add_namespace('/robot2')}
    procs = []
    try:
        for ns, (ref_start, _, _, error0) in robots.items():
            ns_args = ['-r', f'__ns:={ns}']
            robot_start = robot_pose_from_error(ref_start, error0)
            procs += [spawn('plant', *_plant_args(robot_start), *ns_args), spawn('controller', '--ros-args', *ns_args)]
        assert watcher.spin_until(lambda: len(watcher.configs) >= 2, 60.0, tuple(procs))
        for ns, (ref_start, v_r, omega_r, _) in robots.items():
            ref = _p(v_r=v_r, omega_r=omega_r, start__x=ref_start.x, start__y=ref_start.y, start__theta=ref_start.theta)
            ref += ['-p', 'min_subscribers:=2']
            procs.append(spawn('reference', *ref, '-r', f'__ns:={ns}'))
        done = lambda: all(o.elapsed_s >= 10.0 for o in observers.values())  # noqa: E731
        assert watcher.spin_until(done, 60.0, tuple(procs))
        node = watcher.nodes[0]
        for ns, obs in observers.items():
            # The wiring itself: each loop topic has one publisher and one controller subscriber, both
            # in this namespace (a crossed remap or a missing namespace shows here, whatever the load).
            for topic, kind in (('odom', 'plant'), ('reference', 'reference'), ('cmd_vel', 'controller')):
                pubs = node.get_publishers_info_by_topic(f'{ns}/{topic}')
                assert [(p.node_namespace, p.node_name) for p in pubs] == [(ns, kind)], (ns, topic)
            subs = {(s.node_namespace, s.node_name) for s in node.get_subscriptions_info_by_topic(f'{ns}/odom')}
            assert (ns, 'controller') in subs and not any(n == 'controller' and s != ns for s, n in subs), subs
            omega_r = robots[ns][2]
            # omega_r is 0.6 for one robot and -0.5 for the other: each estimate found its own.
            assert obs.states[-1]['omega_hat'] == pytest.approx(omega_r, abs=0.1), ns
            # And it tracks its own circle, not the other's. The headless law is at 0.009/0.011 over
            # [8, 10] s; on the wall clock six node processes on two cores miss ticks under load (0.047
            # over [8, 10] s beside the suite and a soak; 0.0996 over [9, 10] s in a fresh-clone run on
            # a slow machine), so the bound is what no load reaches and a crossed reference (metres
            # away, or alternating between two circles whose centres are 4.9 m apart) always exceeds. Tracking accuracy
            # is the lockstep tests' claim (test_closed_loop_errors_stay_below_2cm_from_8s).
            assert _max_error(obs.errors, 9.0) < 0.3, ns
    finally:
        watcher.close()


# --- make demo -------------------------------------------------------------------------------------


def test_demo_summary_reports_an_unconverged_run_honestly_with_exit_1(capsys):
    from unicycle_abc_ros.ros.demo import Summary, print_summary

    # A 9 s run (what the live demo printed for --duration 9): the errors meet the paper's criterion
    # from 8 s on, v_hat (0.487 at 9 s) does not meet the 1 % estimate criterion yet.
    code = print_summary(Summary(TrackingError(0.004, 0.003, 0.006), 0.487, 0.598, 9.0, 9.6, 900))
    out = capsys.readouterr().out
    errors_line = next(line for line in out.splitlines() if line.startswith('max error from 8 s on'))
    estimates_line = next(line for line in out.splitlines() if line.startswith('final estimates'))
    assert errors_line.endswith('[ok]') and estimates_line.endswith('[NOT CONVERGED]') and code == 1
    # Shorter than the settling time: no error window at all, which is not convergence either.
    assert print_summary(Summary(TrackingError(math.nan, math.nan, math.nan), 0.5, 0.6, 5.0, 5.2, 500)) == 1
    assert 'shorter than 8 s [NOT CONVERGED]' in capsys.readouterr().out


def test_demo_bag_is_complete_replays_exactly_and_tracks_like_simulate(domain_id, tmp_path, capsys):
    """The lockstep loop uses inputs of one instant in every step, so it tracks as the simulator does.

    In lockstep the plant publishes odom(t_k) before the /clock tick of t_k, while the reference node
    answers that tick itself: the controller sees the reference of t_k or, in about half the steps,
    of t_(k-1). Without compensation that one-step lag (5 mm at 0.5 m/s) biased the steady state to
    2.7-3.3 mm RMS against simulate's 0.57 mm; carried one step by the estimates it is the simulator's.
    """
    import json

    from unicycle_abc_ros.analysis.replay import replay_bag
    from unicycle_abc_ros.bags import open_run
    from unicycle_abc_ros.ros.demo import main
    from unicycle_abc_ros.sim.scenario import load_scenario
    from unicycle_abc_ros.sim.simulator import simulate, steady_rms_position

    duration = 20.0
    code = main(['--duration', str(duration), '--domain-id', str(domain_id), '--record', str(tmp_path)])
    out = capsys.readouterr().out
    # What make demo prints: progress every 2 s of loop time, then the paper's two criteria, both met
    # by 20 s (the errors from 8 s on, the estimates within 1 %), and exit 0.
    assert 't =   8.0 s' in out and 't =  20.0 s' in out, out
    errors_line = next(line for line in out.splitlines() if line.startswith('max error from 8 s on'))
    estimates_line = next(line for line in out.splitlines() if line.startswith('final estimates'))
    assert errors_line.endswith('[ok]') and estimates_line.endswith('[ok]') and code == 0, out
    (bag,) = [p for p in tmp_path.iterdir() if p.is_dir() and not p.name.endswith('_report')]
    assert f'report:  {bag}_report/report.md' in out and (tmp_path / f'{bag.name}_report' / 'report.md').is_file()
    # Complete: every step's inputs and command are in the bag, and replay reproduces each one exactly.
    r = replay_bag(bag)
    assert r.latency_compensation and r.inputs_missing == 0 and r.commands_unpaired == 0 and r.cut_off == 0
    assert r.max_deviation == 0.0, r.lines(0.0)
    assert 'replay: OK' in out
    # One instant: an input some steps late (the reference, usually one step; odom when /clock
    # overtook it) was carried to the step's instant: ages are whole steps, each late one predicted.
    with open_run(bag, require=('controller_state',)) as run:
        states = [rec.state for _, rec in run.records(['controller_state']) if rec.state.inputs_fresh == 1.0]
    assert len(states) >= duration * 100 - 10  # a few braking steps while the first inputs arrive
    for age in ('odom_age', 'reference_age'):
        late = [s for s in states if getattr(s, age) != 0.0]
        steps = [getattr(s, age) / 0.01 for s in late]
        assert all(abs(k - round(k)) < 1e-6 and 1 <= round(k) <= 10 for k in steps), (age, max(steps, default=0))
    # Carried: a late reference moves along the arc at the step's estimates, |v_hat| x age (to 1e-6:
    # the chord of a 10-20 ms arc); a late odom along the commands sent, at most their speed x age.
    late = [s for s in states if s.reference_age > 0.0]
    assert late  # the case that biased the loop before
    assert all(
        s.reference_prediction == pytest.approx(abs(s.v_hat) * s.reference_age, rel=1e-5, abs=1e-12) for s in late
    )
    assert all(s.odom_prediction <= 1.0 * s.odom_age for s in states if s.odom_age > 0.0)
    # Within 1.5x of simulate's steady state on the same scenario and duration.
    metrics = json.loads((tmp_path / f'{bag.name}_report' / 'metrics.json').read_text())['runs'][0]
    live = metrics['errors']['steady_position_rms_m']
    import dataclasses

    headless = steady_rms_position(simulate(dataclasses.replace(load_scenario('paper'), duration_s=duration)))
    assert live <= 1.5 * headless, f'live {live * 1e3:.3f} mm against simulate {headless * 1e3:.3f} mm'
