"""The demo's processes: where its executables are, their DDS environment, the loop's node arguments
for a scenario and base, a free domain, and stopping them in order (:mod:`unicycle_abc_ros.ros.demo`)."""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from unicycle_abc_ros import processes
from unicycle_abc_ros.dds import DomainLease, acquire_domain_id, ros_env
from unicycle_abc_ros.shutdown import stop_requested

__all__ = [
    'MODULES',
    'PROFILE_VARIABLES',
    'STOP_ORDER',
    'ChildProcess',
    'ProcessSpec',
    'bag_of',
    'child_env',
    'demo_domain',
    'demo_scenario',
    'dds_profile',
    'executable_available',
    'extra_processes',
    'find_executable',
    'find_free_domain_id',
    'loop_processes',
    'recorder_subscribed',
    'stop_in_order',
    'wait_for',
]

MODULES = {
    'plant': 'unicycle_abc_ros.ros.plant_node',
    'reference': 'unicycle_abc_ros.ros.reference_node',
    'controller': 'unicycle_abc_ros.ros.controller_node',
    'recorder': 'unicycle_abc_ros.ros.recorder_node',
    'target_sensor': 'unicycle_abc_ros.ros.target_sensor_node',
}


PROFILE_VARIABLES = ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE')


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
    executable: str = ''  # the executable, where it is not ``name`` (two robots' plants: leader_plant, ...)


class ChildProcess(processes.ChildProcess):
    """The node process of ``spec``, logging to ``<log_dir>/<name>.log``, ended by PID (SIGINT, then SIGKILL)."""

    stop_timeout_s = 5.0

    def __init__(self, spec: ProcessSpec, env: dict[str, str], log_dir: Path) -> None:
        command = [*find_executable(spec.executable or spec.name), *spec.args]
        super().__init__(spec.name, command, env, log_dir / f'{spec.name}.log')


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


def demo_scenario(args: argparse.Namespace):
    """The scenario the demo runs: ``--scenario``, with ``--base`` and ``--law`` applied."""
    import dataclasses

    from unicycle_abc_ros.paths import config_dir
    from unicycle_abc_ros.sim.scenario import load_scenario, on_base

    name = args.scenario
    if name is None:
        own = f'{args.base}_circle' if args.base else ''
        name = own if own and (config_dir() / f'scenario_{own}.yaml').is_file() else 'paper'
    scenario = load_scenario(name)
    if args.base:
        scenario = on_base(scenario, args.base)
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


STOP_ORDER = ('plant', 'controller', 'reference')


def stop_in_order(children: list[ChildProcess]) -> None:
    """Stop the loop, clock master first, then the recorder, then the rest.

    Stopping the clock first freezes simulated time, so the controller takes no further step; it
    is stopped before its stall watchdog fires (input_timeout_s of wall time), so the last step
    recorded is a whole one. The bag is complete without waiting on a guess: each loop process,
    once stopped, waits until every reliable subscriber, the recorder among them, acknowledged what
    it sent (:func:`~unicycle_abc_ros.ros.flush_publications`) before its writers go, and the
    recorder writes what its queues still hold before it closes the bag.
    """
    rank = {name: i for i, name in enumerate(STOP_ORDER)}
    loop = sorted((c for c in children if c.name in rank), key=lambda c: rank[c.name])
    for child in loop:
        child.stop()
    for child in children:
        if child.name not in rank:
            child.stop()


def recorder_subscribed(node, topics: list[str]) -> bool:
    names = [node.resolve_topic_name(t) for t in topics]
    return all(any(i.node_name == 'recorder' for i in node.get_subscriptions_info_by_topic(t)) for t in names)


def bag_of(children: list[ChildProcess]) -> Path | None:
    """The bag the recorder wrote (its log names it), if it closed it."""
    for child in children:
        if child.name == 'recorder':
            text = child.log_path.read_text(errors='replace')
            m = re.search(r'closed (\S+): \d+ messages', text)
            return Path(m.group(1)) if m else None
    return None


def wait_for(
    executor,
    children,
    pred,
    timeout: float,
    what: str,
    error: type[Exception] = RuntimeError,
    stopped=KeyboardInterrupt,
) -> None:
    """Spin ``executor`` until ``pred()``, at most ``timeout`` [s]. Raises ``stopped()`` on SIGINT/SIGTERM (so no
    child is left half started), and ``error`` naming a child of ``children`` that exited, or the timeout."""
    deadline = time.monotonic() + timeout
    while not pred():
        if stop_requested() is not None:
            raise stopped()
        for child in children:
            if not child.alive():
                msg = f'{child.name} exited with {child.proc.returncode}:\n{child.tail()}'
                raise error(msg)
        if time.monotonic() > deadline:
            msg = f'timed out after {timeout:g} s waiting for {what}'
            raise error(msg)
        executor.spin_once(timeout_sec=0.05)


def demo_domain(domain_id: int | None) -> tuple[int, DomainLease | None, dict[str, str]]:
    """The demo's domain (``domain_id``, else a free one, leased) and its children's environment.

    This process is a participant too (the domain probe, the observer): it is made local first.
    """
    import os

    for key, val in child_env(0).items():
        if key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', *PROFILE_VARIABLES):
            os.environ.setdefault(key, val)
    lease = None
    if domain_id is None:
        domain_id, lease = find_free_domain_id()
    return domain_id, lease, child_env(domain_id)
