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
import sys
import tempfile
import time
from pathlib import Path

from unicycle_abc_ros.errors import UnicycleAbcError

# The processes and the observer live in their own modules; these names are the demo's API.
from unicycle_abc_ros.ros.demo_observer import PAPER, Summary, TrackingObserver, print_summary, report_tracking
from unicycle_abc_ros.ros.demo_processes import (
    ChildProcess,
    ProcessSpec,
    bag_of,
    child_env,
    demo_domain,
    demo_scenario,
    extra_processes,
    find_executable,
    find_free_domain_id,
    loop_processes,
    recorder_subscribed,
    stop_in_order,
    wait_for,
)
from unicycle_abc_ros.shutdown import quiet_signals

__all__ = [
    'PAPER',
    'ChildProcess',
    'ProcessSpec',
    'Summary',
    'TrackingObserver',
    'child_env',
    'demo_scenario',
    'extra_processes',
    'find_executable',
    'find_free_domain_id',
    'loop_processes',
    'main',
    'parser',
    'print_summary',
    'recorder_subscribed',
    'run',
]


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

    domain_id, lease, env = demo_domain(args.domain_id)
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
            wait_for(executor, children, pred, timeout, what, DemoError)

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
            spin_until(lambda: recorder_subscribed(node, topics), 60.0, 'the recorder to subscribe')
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
            report_tracking(observer)
        summary = observer.summary()
        twist = scenario.make_reference().sample(scenario.duration_s).twist
        code = print_summary(summary, twist.v, twist.omega)
    except DemoError as err:
        print(f'error: {err}', file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr, flush=True)
        return_quietly = True
    finally:
        stop_in_order(children)
        rclpy.try_shutdown(context=ctx)
        if lease is not None:
            lease.release()
    if return_quietly:  # a stop request: no report on a bag cut short
        return 0
    bag = bag_of(children)
    if bag is not None:
        code = max(code, _analyse_bag(bag))
    return code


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


def main(argv: list[str] | None = None) -> int:
    with quiet_signals():  # SIGINT/SIGTERM only set a flag that run() checks; its finally stops the children
        args = parser().parse_args(argv)
        try:
            scenario = demo_scenario(args)
        except UnicycleAbcError as err:
            print(f'demo: error: {err}', file=sys.stderr, flush=True)
            return 1
        if scenario.controller.follow.enabled:  # two robots: the leader, and the follower seeing it
            from unicycle_abc_ros.ros.follow_demo import run_follow

            return run_follow(args, scenario)
        return run(args)


if __name__ == '__main__':
    raise SystemExit(main())
