"""``demo --scenario follow``: two robots over DDS on one domain, the follower seeing the leader through a sensor.

Six node processes, as ``ros2 run`` starts them (namespaces ``/leader`` and ``/follower``):

- ``leader_driver``: ``reference`` playing the scenario's leader profile (maneuvers), its twist sent
  to the leader base on ``/leader/cmd_vel`` (``drive_topic``): the leader is driven open loop, as
  ``simulate``'s leader is;
- ``leader_plant``: ``plant``, the leader base, on the scenario's plant model;
- ``sensor``: ``target_sensor``, ``/leader/ground_truth`` -> ``/follower/reference`` as
  ``geometry_msgs/PoseStamped`` at the scenario's perception rate, latency and noise;
- ``follower_controller``: ``controller`` with ``reference_type: pose`` and ``follow.enabled``;
- ``follower_plant``: ``plant``, the follower base, clock master in lockstep simulated time;
- with ``--record DIR``: ``recorder``, both robots' topics in one bag.

An in-process observer keeps both ground truths and the follower's ``controller_state``; at the
end the follow figures (:mod:`unicycle_abc_ros.analysis.follow`) are printed for the live run and
for the same scenario headless (``simulate``), and the demo exits 1 if the live path error is more
than 1.5x the headless one (or the bag is incomplete).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from unicycle_abc_ros.ros.demo_processes import (
    ChildProcess,
    ProcessSpec,
    _changed,
    _ros_value,
    bag_of,
    demo_domain,
    recorder_subscribed,
    wait_for,
)

__all__ = ['FOLLOW_RECORD_TOPICS', 'LIVE_RATIO', 'follow_processes', 'run_follow']

#: What the bag holds: both robots' truth and odometry, the leader's drive, the follower's loop.
FOLLOW_RECORD_TOPICS = (
    '/leader/ground_truth', '/leader/odom', '/leader/cmd_vel', '/leader/reference',
    '/follower/ground_truth', '/follower/odom', '/follower/reference', '/follower/cmd_vel',
    '/follower/wheel_speeds', '/follower/controller_state', '/follower/controller_config',
)  # fmt: skip
LIVE_RATIO = 1.5  # the live path error may be this many times the headless one
STOP_ORDER = ('follower_plant', 'leader_driver', 'leader_plant', 'sensor', 'follower_controller')


def follow_processes(scenario, sim: bool, record: Path | None, readers: int) -> list[ProcessSpec]:
    """The processes of the follow demo, in start order (the clock master, follower_plant, last)."""
    from unicycle_abc_ros.core.controller import ControllerConfig
    from unicycle_abc_ros.sim.plant import PlantConfig

    rate = ['-p', f'rate_hz:={_ros_value(float(scenario.rate_hz))}']
    clock = ['-p', f'use_sim_time:={str(sim).lower()}']
    ns = {'leader': ['-r', '__ns:=/leader'], 'follower': ['-r', '__ns:=/follower']}
    profile = dict(scenario.reference.get('profile', {'kind': 'maneuvers'}))
    leader_start = scenario.make_reference().sample(0.0).pose
    driver = ['--ros-args', *ns['leader'], *clock, *rate, '-p', f'kind:={profile.pop("kind", "maneuvers")}']
    for key, val in profile.items():
        driver += [
            '-p',
            f'{key.replace("start_", "start.") if key.startswith("start_") else key}:={_ros_value(float(val))}',
        ]
    driver += ['-p', 'drive_topic:=cmd_vel', '-p', f'min_subscribers:={int(record is not None)}']
    leader_plant = dataclasses.replace(scenario.plant, initial_pose=leader_start)
    follower_plant = dataclasses.replace(scenario.plant, initial_pose=scenario.robot_start())
    p = scenario.perception
    sensor = ['--ros-args', *ns['follower'], *clock, '-r', 'truth:=/leader/ground_truth', '-r', 'target:=reference']
    for name, val in (
        ('rate_hz', p.rate_hz or scenario.rate_hz),
        ('latency_s', scenario.timing.reference_delay_s),
        ('position_noise', p.position_noise),
        ('heading_noise', p.heading_noise),
        ('dropout', p.dropout),
    ):
        sensor += ['-p', f'{name}:={_ros_value(float(val))}']
    sensor += ['-p', f'seed:={p.seed}']
    controller = ['--ros-args', *ns['follower'], *clock, *rate, '-p', 'reference_type:=pose']
    controller += _changed(scenario.controller, ControllerConfig())
    master = ['--ros-args', *ns['follower'], *rate, *_changed(follower_plant, PlantConfig())]
    if sim:
        master += ['-p', 'publish_clock:=true', '-p', f'lockstep_min_subscribers:={readers}']
    else:
        master += clock
    specs = []
    if record is not None:
        topics = ['--output-root', str(record), '--compression', 'zstd', *FOLLOW_RECORD_TOPICS]
        specs.append(ProcessSpec('recorder', [*topics, '--ros-args', '-p', 'use_sim_time:=false']))
    specs += [
        ProcessSpec('follower_controller', controller, executable='controller'),
        ProcessSpec('sensor', sensor, executable='target_sensor'),
        ProcessSpec('leader_plant', ['--ros-args', *ns['leader'], *clock, *rate, *_changed(leader_plant, PlantConfig())], executable='plant'),
        ProcessSpec('leader_driver', driver, executable='reference'),
        ProcessSpec('follower_plant', master, executable='plant'),
    ]  # fmt: skip
    return specs


class _Observer:
    """Both robots' ground truth and the follower's controller_state, kept in memory."""

    def __init__(self, node) -> None:
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState

        from unicycle_abc_ros.ros.conversions import controller_state_from_msg, odometry_sample

        self.leader: list[tuple] = []
        self.follower: list[tuple] = []
        self.states: list[tuple] = []

        def truth(store):
            def on(msg) -> None:
                s = odometry_sample(msg)
                if s is not None:
                    store.append((s.stamp_ns, *s.pose, *s.twist))

            return on

        def state(msg) -> None:
            st = controller_state_from_msg(msg)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            if st['inputs_fresh'] == 1.0:
                self.states.append((stamp, st['v_hat'], st['omega_hat']))

        node.create_subscription(Odometry, '/leader/ground_truth', truth(self.leader), 200)
        node.create_subscription(Odometry, '/follower/ground_truth', truth(self.follower), 200)
        node.create_subscription(JointState, '/follower/controller_state', state, 200)

    def elapsed_s(self) -> float:
        return 0.0 if len(self.follower) < 2 else (self.follower[-1][0] - self.follower[0][0]) * 1e-9

    def tracks(self):
        from unicycle_abc_ros.analysis.follow import FollowTracks

        t0 = self.follower[0][0]
        lead = np.array(sorted(self.leader), dtype=float).reshape(-1, 6)
        fol = np.array(self.follower, dtype=float).reshape(-1, 6)
        est = np.array(self.states, dtype=float).reshape(-1, 3)
        for a in (lead, fol, est):
            a[:, 0] = (a[:, 0] - t0) * 1e-9
        return FollowTracks(lead, fol[:, :3], est)


def run_follow(args: argparse.Namespace, scenario) -> int:
    """The follow demo; ``args`` as :func:`unicycle_abc_ros.ros.demo.parser` gives them."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from unicycle_abc_ros.analysis.follow import follow_metrics, follow_tracks_from_sim
    from unicycle_abc_ros.sim.simulator import simulate

    domain_id, lease, env = demo_domain(args.domain_id)
    log_dir = Path(tempfile.mkdtemp(prefix='unicycle_follow_'))
    sim = not args.real_time
    duration = float(args.duration if args.duration is not None else scenario.duration_s)
    print(
        f'scenario {scenario.name}: two robots, /leader and /follower, law={scenario.controller.law}, '
        f'{"lockstep simulated" if sim else "real"} time, {duration:g} s, ROS_DOMAIN_ID={domain_id}; '
        f'node logs in {log_dir}',
        flush=True,
    )
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    children: list[ChildProcess] = []
    live = None
    interrupted = False
    try:
        node = Node('follow_observer', context=ctx, parameter_overrides=[Parameter('use_sim_time', value=sim)])
        observer = _Observer(node)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)

        def spin_until(pred, timeout: float, what: str) -> None:
            wait_for(executor, children, pred, timeout, what)

        readers = 1 + (args.record is not None)  # /follower/odom: its controller, and the recorder
        specs = follow_processes(scenario, sim, args.record, readers)
        for spec in specs[:-1]:
            children.append(ChildProcess(spec, env, log_dir))
        if args.record is not None:
            wanted = [t for t in FOLLOW_RECORD_TOPICS if not t.startswith('/follower/') or 'controller' in t]
            wanted = [t for t in wanted if t not in ('/leader/cmd_vel', '/leader/reference')]
            spin_until(lambda: recorder_subscribed(node, wanted), 60.0, 'the recorder to subscribe')
        children.append(ChildProcess(specs[-1], env, log_dir))
        limit = args.timeout if args.timeout is not None else 120.0 + 3.0 * duration
        deadline = time.monotonic() + limit
        next_report = 0.0
        while observer.elapsed_s() < duration:
            spin_until(
                lambda until=min(next_report, duration): observer.elapsed_s() >= until,
                max(deadline - time.monotonic(), 0.0),
                f'{duration:g} s of follow',
            )
            if next_report <= duration and observer.leader and observer.follower:
                (_, lx, ly, *_), (_, fx, fy, *_) = observer.leader[-1], observer.follower[-1]
                print(
                    f't = {observer.elapsed_s():5.1f} s   gap to the leader {np.hypot(lx - fx, ly - fy):.3f} m',
                    flush=True,
                )
            next_report += 5.0
        live = follow_metrics(observer.tracks())
    except RuntimeError as err:
        print(f'error: {err}', file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr, flush=True)
        interrupted = True
    finally:
        rank = {name: i for i, name in enumerate(STOP_ORDER)}
        for child in sorted((c for c in children if c.name in rank), key=lambda c: rank[c.name]):
            child.stop()
        for child in children:
            if child.name not in rank:
                child.stop()
        rclpy.try_shutdown(context=ctx)
        if lease is not None:
            lease.release()
    if interrupted:
        return 0
    if live is None:
        return 1
    print('\nheadless (simulate) ...', flush=True)
    headless = follow_metrics(follow_tracks_from_sim(simulate(dataclasses.replace(scenario, duration_s=duration))))
    print('live, over DDS:')
    print('\n'.join(live.lines()))
    print('headless:')
    print('\n'.join(headless.lines()))
    ratio = live.path_error_mean_m / headless.path_error_mean_m
    ok = ratio <= LIVE_RATIO
    print(f'live / headless path error: {ratio:.2f} ({"OK" if ok else "FAILED"}: at most {LIVE_RATIO})', flush=True)
    code = 0 if ok else 1
    if args.record is not None:
        code = max(code, _analyse_follow_bag(bag_of(children), live))
    return code


def _analyse_follow_bag(bag: Path | None, live) -> int:
    """``analyze`` the bag, as a user would, and check that it says what the observer saw."""
    import contextlib
    import io
    import json

    from unicycle_abc_ros.cli.analyze import main as analyze_main

    if bag is None:
        print('error: the recorder did not close its bag', file=sys.stderr, flush=True)
        return 1
    out = bag.parent / f'{bag.name}_report'
    table = io.StringIO()
    with contextlib.redirect_stdout(table):
        code = analyze_main([str(bag), '--out', str(out), '--quiet'])
    if code != 0:
        print(table.getvalue(), end='', flush=True)
        return 1
    recorded = json.loads((out / 'follow.json').read_text())
    # The recorder may start a few messages late; the means over 50 s agree to a few percent.
    same = abs(recorded['path_error_mean_m'] - live.path_error_mean_m) <= 0.1 * live.path_error_mean_m + 2e-4
    print(
        f'bag:     {bag}\nreport:  {out / "follow.md"}\nfigure:  {out / "fig_follow.png"}\n'
        f"bag path error {recorded['path_error_mean_m'] * 1e3:.3f} mm against the observer's "
        f'{live.path_error_mean_m * 1e3:.3f} mm ({"OK" if same else "DIFFERENT"})',
        flush=True,
    )
    return 0 if same else 1
