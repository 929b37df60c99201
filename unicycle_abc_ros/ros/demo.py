"""``make demo``: the paper's scenario as a live closed loop of three node processes over DDS.

plant, reference and controller run as separate processes, exactly as ``ros2 run`` starts them,
on a free ``ROS_DOMAIN_ID`` with localhost-only discovery and the project's loopback Fast DDS
profile. By default the plant is the clock master and the loop runs in lockstep simulated time
(every node has ``use_sim_time``), faster than real time; ``--real-time`` runs on the wall clock.

A small in-process node observes ``odom``, ``reference`` and ``controller_state``, computes the
tracking error itself from odom and reference (it does not trust the controller's diagnostics),
prints progress, and at the end the paper's convergence figures: max ``|x_e|, |y_e|, |theta_e|``
from 8 s on, and the final estimates against ``v_r = 0.5`` and ``omega_r = 0.6``.

With ``--record`` the bag is complete: simulated time starts only once the recorder subscribes to
every topic of the loop, and the loop is stopped (clock master first, then the controller) before
the recorder, which then writes everything its publishers sent. Then ``analyze`` writes its report
and figures next to the bag, and ``replay`` checks that the controller computed exactly what the law says.

Paper scenario (Simulation Studies): reference circle ``v_r = 0.5``, ``omega_r = 0.6`` from pose
``(0, 0, 0)``; robot start pose such that ``(x_e, y_e, theta_e)(0) = (0.5, 0.4, 0.5)``;
``k1 = 1.25``, ``k2 = 3.5``, ``v_hat(0) = omega_hat(0) = 0``.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from unicycle_abc_ros import processes
from unicycle_abc_ros.core.geometry import tracking_error
from unicycle_abc_ros.core.kinematics import integrate_unicycle
from unicycle_abc_ros.core.types import Pose2D, TrackingError
from unicycle_abc_ros.dds import DomainLease, acquire_domain_id, ros_env
from unicycle_abc_ros.errors import UnicycleAbcError
from unicycle_abc_ros.shutdown import quiet_signals, stop_requested

__all__ = [
    'PAPER',
    'ChildProcess',
    'ProcessSpec',
    'Summary',
    'TrackingObserver',
    'child_env',
    'extra_processes',
    'find_executable',
    'find_free_domain_id',
    'main',
    'parser',
    'run',
]

#: Executables of this package and the modules behind them (the ``python -m`` fallback).
MODULES = {
    'plant': 'unicycle_abc_ros.ros.plant_node',
    'reference': 'unicycle_abc_ros.ros.reference_node',
    'controller': 'unicycle_abc_ros.ros.controller_node',
    'recorder': 'unicycle_abc_ros.ros.recorder_node',
}


_PROFILE_VARIABLES = ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE')


class _Paper(NamedTuple):
    v_r: float = 0.5  # [m/s]
    omega_r: float = 0.6  # [rad/s]
    reference_start: Pose2D = Pose2D(0.0, 0.0, 0.0)
    initial_error: TrackingError = TrackingError(0.5, 0.4, 0.5)
    k1: float = 1.25
    k2: float = 3.5
    settle_s: float = 8.0  # errors below `tolerance` from here on (paper, Fig. 2)
    tolerance: float = 0.02
    estimate_tolerance: float = 0.01  # relative, on v_hat and omega_hat at the end


PAPER = _Paper()


# --- environment and processes -------------------------------------------------------------------


def dds_profile() -> Path | None:
    """The loopback-only Fast DDS profile (checkout, colcon install or ament index), if it is there."""
    from unicycle_abc_ros.dds import profile_path

    path = profile_path()
    return path if path.is_file() else None


def child_env(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for node processes (:func:`unicycle_abc_ros.dds.ros_env`): this domain,
    localhost discovery, the loopback profile, each unless the user has chosen their own."""
    return ros_env(domain_id, base, keep_user_choices=True)


def find_executable(name: str) -> list[str]:
    """The command that starts executable ``name``: the console script next to this Python, else ``-m``."""
    script = Path(sys.executable).parent / name
    module = MODULES[name]
    try:
        if script.is_file() and module.encode() in script.read_bytes()[:2000]:
            return [str(script)]
    except OSError:
        pass
    return [sys.executable, '-m', module]


def executable_available(name: str) -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec(MODULES[name]) is not None
    except (ImportError, ValueError):
        return False


@dataclass
class ProcessSpec:
    """One node process to start: executable name, its arguments, and whether it reads odom and reference.

    ``loop_readers`` counts toward the subscribers that the plant (lockstep) and the reference wait
    for before time starts, so that a recorder started with the loop misses nothing.
    """

    name: str
    args: list[str] = field(default_factory=list)
    loop_readers: int = 0


class ChildProcess(processes.ChildProcess):
    """The node process of ``spec``, logging to ``<log_dir>/<name>.log``, ended by PID (SIGINT, then SIGKILL)."""

    stop_timeout_s = 5.0

    def __init__(self, spec: ProcessSpec, env: dict[str, str], log_dir: Path) -> None:
        super().__init__(spec.name, [*find_executable(spec.name), *spec.args], env, log_dir / f'{spec.name}.log')


def extra_processes(args: argparse.Namespace) -> list[ProcessSpec]:
    """Processes that run beside the loop, started before the clock starts.

    This is the hook for the recorder (issue 4): with ``--record DIR`` it starts the ``recorder``
    executable, which writes a new ``run_<time>`` bag under DIR. Each process that reads ``odom``
    and ``reference`` sets ``loop_readers=1`` so that the loop's time waits for it to subscribe.
    """
    specs: list[ProcessSpec] = []
    if args.record is not None:
        if executable_available('recorder'):
            # The recorder keeps the wall clock (as `ros2 bag record` does by default): its graph poll
            # runs on the node clock, and in lockstep that clock is held at 0 until the recorder has
            # subscribed. Header stamps in the bag are simulated time either way.
            specs.append(
                ProcessSpec(
                    'recorder',
                    [
                        '--output-root',
                        str(args.record),
                        '--compression',
                        'zstd',
                        '--ros-args',
                        '-p',
                        'use_sim_time:=false',
                    ],
                    loop_readers=1,
                )
            )
        else:
            print('note: the recorder is not installed yet; --record is ignored', flush=True)
    return specs


def find_free_domain_id(attempts: int = 6, listen_s: float = 0.4) -> tuple[int, DomainLease | None]:
    """A ROS domain id in 1..100 that no process of ours holds and on which no participant is heard.

    The id is held (a flock, see :mod:`unicycle_abc_ros.dds`) until the returned lease is released,
    so a test suite or benchmark started meanwhile picks another one.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    tried: set[int] = set()
    lease = None
    for _ in range(attempts):
        lease = acquire_domain_id(skip=tried)
        tried.add(lease.domain_id)
        ctx = Context()
        rclpy.init(context=ctx, domain_id=lease.domain_id)
        try:
            node = Node('_domain_probe', context=ctx, start_parameter_services=False)
            deadline = time.monotonic() + listen_s
            busy = False
            while time.monotonic() < deadline and not busy:
                time.sleep(0.05)
                busy = len(node.get_node_names()) > 1
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
        if not busy:
            return lease.domain_id, lease
        lease.release()
    return lease.domain_id, None


# --- observer ------------------------------------------------------------------------------------


class Summary(NamedTuple):
    max_error_after_settle: TrackingError  # max |.| of each component from settle_s on
    v_hat: float  # last estimate from controller_state
    omega_hat: float
    reference_elapsed_s: float  # reference time covered [s]
    wall_elapsed_s: float  # wall time for it [s]
    pairs: int  # reference samples with an odom to compare against


_PENDING = 200  # reference samples kept waiting for odometry (2 s at 100 Hz); older ones are not compared


class TrackingObserver:
    """Observes odom, reference and controller_state; computes the tracking error on its own.

    Each reference sample is compared with the odom pose carried to the reference's stamp by the
    exact unicycle arc of the odom's twist (zero length in lockstep, where the stamps coincide).
    Times are reference time: seconds since the reference started to move, that is since its last
    resting sample (zero twist, while a ``start_time`` runs), or since the first sample seen if it
    was moving already (the reference node's ``min_subscribers`` makes that its t = 0).
    """

    def __init__(self, node, rate_hz: float = 100.0) -> None:
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile
        from sensor_msgs.msg import JointState

        from unicycle_abc_ros.contract import TOPIC_CONTROLLER_STATE, TOPIC_ODOM, TOPIC_REFERENCE

        self.node = node
        self._max_gap_ns = int(2e9 / rate_hz)
        self._odom = []  # OdometrySample, in arrival order
        self._pending = []  # reference samples waiting for the odometry of their instant
        self.errors: list[tuple[float, TrackingError]] = []
        self.states: list[dict[str, float]] = []
        self.reference_count = 0
        self.t0_ns: int | None = None  # the reference's start of motion, or the first sample seen
        self.moving = False
        self.last_reference = None  # the newest reference sample (an OdometrySample)
        self.t0_wall: float | None = None
        self.last_ns: int | None = None
        qos = QoSProfile(depth=200)
        node.create_subscription(Odometry, TOPIC_ODOM, self._on_odom, qos)
        node.create_subscription(Odometry, TOPIC_REFERENCE, self._on_reference, qos)
        node.create_subscription(JointState, TOPIC_CONTROLLER_STATE, self._on_state, qos)

    def _on_odom(self, msg) -> None:
        from unicycle_abc_ros.ros.conversions import odometry_sample

        sample = odometry_sample(msg)
        if sample is not None:
            self._odom.append(sample)
            del self._odom[:-200]
            self._compare()

    @property
    def last_odom(self):
        """The newest odometry sample (an OdometrySample), or None."""
        return self._odom[-1] if self._odom else None

    def _on_reference(self, msg) -> None:
        from unicycle_abc_ros.ros.conversions import odometry_sample

        ref = odometry_sample(msg)
        if ref is None:
            return
        self.reference_count += 1
        self.last_reference = ref
        resting = ref.twist.v == 0.0 and ref.twist.omega == 0.0
        if self.t0_ns is None or (resting and not self.moving):
            self.t0_ns, self.t0_wall = ref.stamp_ns, time.monotonic()
            self.errors.clear()
            self._pending.clear()
        self.moving = self.moving or not resting
        self.last_ns = ref.stamp_ns
        self._pending.append(ref)
        del self._pending[:-_PENDING]
        self._compare()

    def _compare(self) -> None:
        """Compare each waiting reference sample once the odometry of its instant is known.

        That is once an odom stamped at or after it has arrived (odom comes in stamp order): the two
        topics' callbacks run in no fixed order, so a reference can be processed before the odom of
        its instant, and comparing it at once would skip it (a loaded run compared none after 8 s).
        """
        newest = self._odom[-1].stamp_ns if self._odom else None
        while self._pending and newest is not None and newest >= self._pending[0].stamp_ns:
            ref = self._pending.pop(0)
            odom = self._odom_at(ref.stamp_ns)
            if odom is not None:
                pose = integrate_unicycle(odom.pose, odom.twist, (ref.stamp_ns - odom.stamp_ns) * 1e-9)
                self.errors.append(((ref.stamp_ns - self.t0_ns) * 1e-9, tracking_error(pose, ref.pose)))

    def _odom_at(self, stamp_ns: int):
        for sample in reversed(self._odom):  # the newest odom not after the reference sample
            if sample.stamp_ns <= stamp_ns:
                return sample if stamp_ns - sample.stamp_ns <= self._max_gap_ns else None
        return None

    def _on_state(self, msg) -> None:
        from unicycle_abc_ros.ros.conversions import controller_state_from_msg

        self.states.append(controller_state_from_msg(msg))
        del self.states[:-1000]

    @property
    def elapsed_s(self) -> float:
        """Reference time covered so far [s]."""
        return 0.0 if self.t0_ns is None else (self.last_ns - self.t0_ns) * 1e-9

    def summary(self, settle_s: float = PAPER.settle_s) -> Summary:
        late = [e for t, e in self.errors if t >= settle_s]
        worst = TrackingError(*(max((abs(e[i]) for e in late), default=math.nan) for i in range(3)))
        state = self.states[-1] if self.states else {}
        wall = math.nan if self.t0_wall is None else time.monotonic() - self.t0_wall
        return Summary(
            worst,
            state.get('v_hat', math.nan),
            state.get('omega_hat', math.nan),
            self.elapsed_s,
            wall,
            len(self.errors),
        )


# --- the demo ------------------------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='demo',
        description="Run a scenario (default: the paper's) as a live closed loop: plant, reference and "
        'controller as separate node processes over DDS, then print the converged errors and estimates.',
    )
    p.add_argument(
        '--scenario',
        help="scenario name or YAML path (default: paper; with --base B: B's scenario_<B>_circle if there is one)",
    )
    p.add_argument(
        '--base', help='base profile of the simulated plant (config/base_<name>.yaml), e.g. turtlebot3_burger'
    )
    p.add_argument('--duration', type=float, help="reference time to run [s] (default: the scenario's)")
    p.add_argument('--real-time', action='store_true', help='run on the wall clock instead of lockstep sim time')
    p.add_argument('--law', help="controller law (default: the scenario's, adaptive)")
    p.add_argument('--record', metavar='DIR', type=Path, help='also record the run under DIR (needs the recorder)')
    p.add_argument('--domain-id', type=int, help='ROS_DOMAIN_ID to use (default: a free one)')
    p.add_argument('--timeout', type=float, default=None, help='wall-clock limit [s] (default: generous)')
    return p


def demo_scenario(args: argparse.Namespace):
    """The scenario the demo runs: ``--scenario``, with ``--base`` and ``--law`` applied."""
    import dataclasses

    from unicycle_abc_ros.paths import config_dir
    from unicycle_abc_ros.sim.scenario import load_base, load_scenario

    name = args.scenario
    if name is None:
        own = f'{args.base}_circle' if args.base else ''
        name = own if own and (config_dir() / f'scenario_{own}.yaml').is_file() else 'paper'
    scenario = load_scenario(name)
    if args.base:
        scenario = dataclasses.replace(scenario, plant=load_base(args.base), base=args.base)
    if args.law:
        scenario = dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller, law=args.law))
    return scenario


def _ros_value(val: object) -> str:
    """A value as ``-p name:=value`` writes it (YAML): floats keep every digit, infinities are ``.inf``."""
    if isinstance(val, bool):
        return str(val).lower()
    if isinstance(val, float):
        return ('.inf' if val > 0 else '-.inf') if math.isinf(val) else repr(val)
    return str(val)


def _changed(obj: object, default: object, prefix: str = '') -> list[str]:
    """``-p`` arguments for every leaf field of dataclass ``obj`` that differs from ``default``'s."""
    import dataclasses

    out = []
    for f in dataclasses.fields(obj):
        val, ref = getattr(obj, f.name), getattr(default, f.name)
        name = prefix + f.name
        if dataclasses.is_dataclass(val):
            out += _changed(val, ref, name + '.')
        elif isinstance(val, tuple) and hasattr(val, '_fields'):
            out += [
                a
                for sub, v, r in zip(val._fields, val, ref, strict=True)
                if v != r
                for a in ('-p', f'{name}.{sub}:={_ros_value(v)}')
            ]
        elif val != ref:
            out += ['-p', f'{name}:={_ros_value(val)}']
    return out


def loop_processes(
    args: argparse.Namespace, readers: int, scenario=None
) -> tuple[ProcessSpec, ProcessSpec, ProcessSpec]:
    """plant, reference and controller of ``scenario`` (default: the paper's), for lockstep or real time.

    ``readers``: subscribers of odom and of reference (the controller, the observer, recorders)
    that must be matched before the loop's time starts.
    """
    import dataclasses

    from unicycle_abc_ros.core.controller import ControllerConfig
    from unicycle_abc_ros.sim.plant import PlantConfig

    if scenario is None:
        scenario = demo_scenario(args)
    sim = not args.real_time
    use_sim_time = ['-p', f'use_sim_time:={str(sim).lower()}']
    plant_config = dataclasses.replace(scenario.plant, initial_pose=scenario.robot_start())
    plant = ['--ros-args', *_changed(plant_config, PlantConfig())]
    plant += ['-p', f'rate_hz:={_ros_value(float(scenario.rate_hz))}']
    if sim:
        plant += ['-p', 'publish_clock:=true', '-p', 'lockstep_wait_for_reference:=true']
        plant += ['-p', f'lockstep_min_subscribers:={readers}']
    ref = dict(scenario.reference)
    reference = ['--ros-args', *use_sim_time, '-p', f'kind:={ref.pop("kind", "circle")}']
    for key, val in ref.items():
        name = key.replace('start_', 'start.') if key.startswith('start_') else key
        reference += ['-p', f'{name}:={_ros_value(float(val))}']
    # In lockstep the plant reads the reference too (lockstep_wait_for_reference).
    reference += ['-p', f'rate_hz:={_ros_value(float(scenario.rate_hz))}', '-p', f'min_subscribers:={readers + sim}']
    controller = ['--ros-args', *use_sim_time, *_changed(scenario.controller, ControllerConfig())]
    controller += ['-p', f'rate_hz:={_ros_value(float(scenario.rate_hz))}']
    return ProcessSpec('plant', plant), ProcessSpec('reference', reference), ProcessSpec('controller', controller)


class DemoError(RuntimeError):
    """The loop did not come up or died; the message says which process."""


def run(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    from unicycle_abc_ros.contract import (
        DEFAULT_RECORD_TOPICS,
        TOPIC_CONTROLLER_CONFIG,
        TOPIC_GROUND_TRUTH,
        TOPIC_ODOM,
        TOPIC_REFERENCE,
    )

    # This process is a participant too (the domain probe, the observer): local before anything starts.
    for key, val in child_env(0).items():
        if key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', *_PROFILE_VARIABLES):
            os.environ.setdefault(key, val)
    lease = None
    if args.domain_id is not None:
        domain_id = args.domain_id
    else:
        domain_id, lease = find_free_domain_id()
    env = child_env(domain_id)
    log_dir = Path(tempfile.mkdtemp(prefix='unicycle_demo_'))
    sim = not args.real_time
    try:
        scenario = demo_scenario(args)
    except UnicycleAbcError as err:
        print(f'demo: error: {err}', file=sys.stderr, flush=True)
        return 1
    if args.duration is None:
        args.duration = scenario.duration_s
    base = f', base {scenario.base}' if scenario.base else ''
    print(
        f'scenario {scenario.name}{base}, law={scenario.controller.law}, {"lockstep simulated" if sim else "real"} '
        f'time, {args.duration:g} s, ROS_DOMAIN_ID={domain_id}; node logs in {log_dir}',
        flush=True,
    )

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    children: list[ChildProcess] = []
    code = 1
    return_quietly = False
    try:
        node = Node('demo_observer', context=ctx, parameter_overrides=[Parameter('use_sim_time', value=sim)])
        observer = TrackingObserver(node)
        configs: list[str] = []
        node.create_subscription(
            String,
            TOPIC_CONTROLLER_CONFIG,
            lambda m: configs.append(m.data),
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL),
        )
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)

        def spin_until(pred, timeout: float, what: str) -> None:
            deadline = time.monotonic() + timeout
            while not pred():
                if stop_requested() is not None:
                    raise KeyboardInterrupt  # SIGINT/SIGTERM: checked here, so no child is left half started
                for child in children:
                    if not child.alive():
                        msg = f'{child.name} exited with {child.proc.returncode}:\n{child.tail()}'
                        raise DemoError(msg)
                if time.monotonic() > deadline:
                    msg = f'timed out after {timeout:g} s waiting for {what}'
                    raise DemoError(msg)
                executor.spin_once(timeout_sec=0.05)

        extras = extra_processes(args)
        plant, reference, controller = loop_processes(args, 2 + sum(s.loop_readers for s in extras), scenario)
        # Lockstep: everything that waits for the clock first, the clock master last, so that
        # time starts with everybody listening. Real time: the reference last, so that it does
        # not run ahead while the others start.
        first = [controller, *extras] + ([reference] if sim else [plant])
        for spec in first:
            children.append(ChildProcess(spec, env, log_dir))
        spin_until(lambda: bool(configs), 60.0, 'the controller to come up')
        if sim:
            spin_until(lambda: node.count_publishers(TOPIC_REFERENCE) > 0, 60.0, 'the reference node')
        if any(c.name == 'recorder' for c in children):
            # Every topic whose publisher is up before time starts. The plant's are not: it holds time
            # at 0 until odom has the recorder among its subscribers (ground_truth comes with it).
            later = {TOPIC_ODOM, TOPIC_GROUND_TRUTH} | (set() if sim else {TOPIC_REFERENCE})
            topics = [t for t in DEFAULT_RECORD_TOPICS if t not in later]
            spin_until(lambda: _recorder_subscribed(node, topics), 60.0, 'the recorder to subscribe')
        children.append(ChildProcess(plant if sim else reference, env, log_dir))
        spin_until(lambda: observer.t0_ns is not None, 60.0, 'the first reference sample')

        limit = args.timeout if args.timeout is not None else 60.0 + (1.0 if sim else 1.5) * args.duration
        deadline = time.monotonic() + limit
        reports = [2.0 * k for k in range(int(args.duration // 2.0) + 1)]
        for target in [*reports, args.duration] if reports[-1] < args.duration else reports:
            spin_until(
                lambda target=target: observer.elapsed_s >= target,
                max(deadline - time.monotonic(), 0.0),
                f'{args.duration:g} s of loop time',
            )
            _report(observer)
        summary = observer.summary()
        twist = scenario.make_reference().sample(scenario.duration_s).twist
        code = _print_summary(summary, twist.v, twist.omega)
    except DemoError as err:
        print(f'error: {err}', file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr, flush=True)
        return_quietly = True
    finally:
        _stop_in_order(children)
        rclpy.try_shutdown(context=ctx)
        if lease is not None:
            lease.release()
    if return_quietly:  # a stop request: no report on a bag cut short
        return 0
    bag = _bag_of(children)
    if bag is not None:
        code = max(code, _analyse_bag(bag))
    return code


_STOP_ORDER = ('plant', 'controller', 'reference')


def _stop_in_order(children: list[ChildProcess]) -> None:
    """Stop the loop, clock master first, then the recorder, then the rest.

    Stopping the clock first freezes simulated time, so the controller takes no further step; it
    is stopped before its stall watchdog fires (input_timeout_s of wall time), so the last step
    recorded is a whole one. The bag is complete without waiting on a guess: each loop process,
    once stopped, waits until every reliable subscriber, the recorder among them, acknowledged what
    it sent (:func:`~unicycle_abc_ros.ros.flush_publications`) before its writers go, and the
    recorder writes what its queues still hold before it closes the bag.
    """
    rank = {name: i for i, name in enumerate(_STOP_ORDER)}
    loop = sorted((c for c in children if c.name in rank), key=lambda c: rank[c.name])
    for child in loop:
        child.stop()
    for child in children:
        if child.name not in rank:
            child.stop()


def _recorder_subscribed(node, topics: list[str]) -> bool:
    names = [node.resolve_topic_name(t) for t in topics]
    return all(any(i.node_name == 'recorder' for i in node.get_subscriptions_info_by_topic(t)) for t in names)


def _bag_of(children: list[ChildProcess]) -> Path | None:
    """The bag the recorder wrote (its log names it), if it closed it."""
    for child in children:
        if child.name == 'recorder':
            text = child.log_path.read_text(errors='replace')
            m = re.search(r'closed (\S+): \d+ messages', text)
            return Path(m.group(1)) if m else None
    return None


def _analyse_bag(bag: Path) -> int:
    """``analyze`` the bag into ``<bag>_report/`` and ``replay`` it; print where everything is."""
    import contextlib
    import io

    from unicycle_abc_ros.analysis.metrics import read_metrics
    from unicycle_abc_ros.analysis.replay import replay_bag
    from unicycle_abc_ros.cli.analyze import main as analyze_main

    out = bag.parent / f'{bag.name}_report'
    print(f'\nanalysing {bag} ...', flush=True)
    table = io.StringIO()
    with contextlib.redirect_stdout(table):
        code = analyze_main([str(bag), '--out', str(out), '--quiet'])
    if code != 0:
        print(table.getvalue(), end='', flush=True)
        return 1
    steady = read_metrics(out / 'metrics.json').runs[0].errors.steady_position_rms_m
    try:
        result = replay_bag(bag)
    except UnicycleAbcError as err:
        print(f'replay: error: {err}', file=sys.stderr, flush=True)
        return 1
    print(
        f'steady-state position error (last 10 s, recomputed from odom and reference): {1e3 * steady:.3f} mm RMS\n'
        f'replay: {result.lines(1e-9)[-1]}\n'
        f'bag:     {bag}\nreport:  {out / "report.md"}\nfigures: {out}/fig*.png',
        flush=True,
    )
    return 0 if result.ok(1e-9) else 1


def _report(observer: TrackingObserver) -> None:
    if not observer.errors:
        return
    t, e = observer.errors[-1]
    state = observer.states[-1] if observer.states else {}
    est = (
        f'v_hat = {state["v_hat"]:.4f}   omega_hat = {state["omega_hat"]:.4f}'
        if 'v_hat' in state
        else 'estimates: waiting for controller_state'
    )
    print(
        f't = {t:5.1f} s   x_e = {e.x_e:+.4f} m   y_e = {e.y_e:+.4f} m   theta_e = {e.theta_e:+.4f} rad   {est}',
        flush=True,
    )


def _print_summary(s: Summary, v_r: float = PAPER.v_r, omega_r: float = PAPER.omega_r) -> int:
    e = s.max_error_after_settle
    v_err = abs(s.v_hat - v_r) / v_r
    w_err = abs(s.omega_hat - omega_r) / omega_r
    errors_ok = all(x < PAPER.tolerance for x in e)
    estimates_ok = v_err < PAPER.estimate_tolerance and w_err < PAPER.estimate_tolerance
    if math.isnan(e.x_e):
        errors = f'none: the run is shorter than {PAPER.settle_s:g} s [NOT CONVERGED]'
    else:
        errors = (
            f'|x_e| = {e.x_e:.4f} m, |y_e| = {e.y_e:.4f} m, |theta_e| = {e.theta_e:.4f} rad '
            f'[{"ok" if errors_ok else "NOT CONVERGED"}]'
        )
    print(
        f'\nmax error from {PAPER.settle_s:g} s on (paper: each < {PAPER.tolerance}): {errors}\n'
        f'final estimates: v_hat = {s.v_hat:.4f} (v_r = {v_r}, {100 * v_err:.2f} % off), '
        f'omega_hat = {s.omega_hat:.4f} (omega_r = {omega_r}, {100 * w_err:.2f} % off) '
        f'[{"ok" if estimates_ok else "NOT CONVERGED"}]\n'
        f'{s.reference_elapsed_s:.1f} s of loop time in {s.wall_elapsed_s:.1f} s wall '
        f'({s.reference_elapsed_s / s.wall_elapsed_s:.1f}x real time), {s.pairs} samples compared',
        flush=True,
    )
    return 0 if errors_ok and estimates_ok else 1


def main(argv: list[str] | None = None) -> int:
    with quiet_signals():  # SIGINT/SIGTERM only set a flag that run() checks; its finally stops the children
        return run(parser().parse_args(argv))


if __name__ == '__main__':
    raise SystemExit(main())
