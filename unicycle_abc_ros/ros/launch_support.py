"""What the launch files start, computed from the same configuration as ``demo``; no ``launch`` import.

``launch/sim.launch.py`` and ``launch/controller.launch.py`` only turn these specs into
``launch_ros`` actions. The node parameters come from :func:`unicycle_abc_ros.ros.demo.loop_processes`
(the scenario, base profile and law that ``demo`` runs), and the base profile's limits and geometry
from :func:`unicycle_abc_ros.sim.tune.effort_limits_of_base` (what ``tune --base`` uses), so there is
one copy of each. ``launch`` is not on PyPI; keeping this module free of it lets the plain ``.venv``
test everything but the launch files' few lines of wiring.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any, NamedTuple

import yaml

from unicycle_abc_ros.errors import ConfigError

__all__ = ['LaunchNode', 'base_controller_parameters', 'controller_nodes', 'launch_node', 'sim_nodes', 'truthy']

PACKAGE = 'unicycle_abc_ros'


class LaunchNode(NamedTuple):
    """One node for a launch file: executable (also its name), parameters, and its own arguments."""

    executable: str
    parameters: dict[str, Any]  # flat dotted names, as ``-p name:=value`` would set them
    arguments: list[str]  # the executable's arguments before ``--ros-args`` (the recorder's CLI)


def truthy(text: str) -> bool:
    """A launch argument as a bool: launch passes strings (``record:=true``)."""
    value = yaml.safe_load(text) if text else False
    if not isinstance(value, bool):
        msg = f'expected true or false, got {text!r}'
        raise ConfigError(msg)
    return value


def launch_node(name: str, args: list[str]) -> LaunchNode:
    """A :class:`LaunchNode` from demo's command line: ``[cli args] --ros-args -p a:=1 -p b:=x``.

    The values are YAML, as rcl reads ``-p``; anything else after ``--ros-args`` is an error, so that
    nothing demo passes is lost on the way into a launch file.
    """
    if '--ros-args' in args:
        i = args.index('--ros-args')
        own, ros = args[:i], args[i + 1 :]
    else:
        own, ros = args, []
    parameters: dict[str, Any] = {}
    if len(ros) % 2 or any(flag != '-p' for flag in ros[::2]):
        msg = f'{name}: only -p name:=value can become launch parameters, got {ros!r}'
        raise ConfigError(msg)
    for rule in ros[1::2]:
        key, sep, value = rule.partition(':=')
        if not sep:
            msg = f'{name}: {rule!r} is not name:=value'
            raise ConfigError(msg)
        parameters[key] = yaml.safe_load(value)
    return LaunchNode(name, parameters, own)


def _demo_args(scenario: str, base: str, law: str, use_sim_time: bool, record_dir: str | None) -> argparse.Namespace:
    return argparse.Namespace(
        scenario=scenario or None,
        base=base or None,
        law=law or None,
        real_time=not use_sim_time,
        record=Path(record_dir) if record_dir is not None else None,
    )


def sim_nodes(
    scenario: str = '',
    base: str = '',
    law: str = '',
    use_sim_time: bool = True,
    record_dir: str | None = None,
) -> list[LaunchNode]:
    """plant, reference, controller (and the recorder, with ``record_dir``) of a scenario, as demo runs them.

    ``use_sim_time``: lockstep simulated time with the plant as the clock master (demo's default);
    false: the wall clock. Time starts once the controller (and the recorder) have subscribed.
    """
    from unicycle_abc_ros.ros import demo

    args = _demo_args(scenario, base, law, use_sim_time, record_dir)
    extras = demo.extra_processes(args)
    # demo counts its own observer among the readers; a launch has only the controller (+ recorder).
    specs = demo.loop_processes(args, 1 + sum(s.loop_readers for s in extras), demo.demo_scenario(args))
    return [launch_node(s.name, s.args) for s in (*specs, *extras)]


def base_controller_parameters(base: str) -> dict[str, float]:
    """The controller's ``limits.*``, ``geometry.*`` and speed limiter for base profile ``base`` (``config/base_<name>.yaml``).

    Limits are what ``tune --base`` uses: the base's hard limits and speed limiter, so that the
    controller scales its command with one factor (keeping the curvature) before the base clips v
    and omega separately.
    """
    from unicycle_abc_ros.core.limiter import SpeedLimits
    from unicycle_abc_ros.sim.scenario import load_base
    from unicycle_abc_ros.sim.tune import effort_limits_of_base

    plant = load_base(base)
    limits = effort_limits_of_base(plant)
    # The speed limiter under the profile's own names: the controller shapes its command with it.
    limiter = {
        f'{axis}.{f}': float(getattr(getattr(plant, axis), f))
        for axis in ('linear_limiter', 'angular_limiter')
        for f in SpeedLimits.__dataclass_fields__
        if math.isfinite(getattr(getattr(plant, axis), f))
    }
    return {
        'geometry.wheel_radius': float(plant.geometry.wheel_radius),
        'geometry.wheel_separation': float(plant.geometry.wheel_separation),
        'limits.max_linear': float(limits.max_linear),
        'limits.max_angular': float(limits.max_angular),
        'limits.max_wheel': float(limits.max_wheel),
        **limiter,
    }


def controller_nodes(
    base: str = '', scenario: str = '', with_reference: bool = True, stamped: bool = True, use_sim_time: bool = False
) -> tuple[dict[str, Any], LaunchNode | None]:
    """For a real base: the parameters the launch sets on the controller, and the reference node (or None).

    The reference is the scenario's (default: the base's own ``scenario_<base>_circle`` if there is
    one, as in demo), on the wall clock, and waits for the controller to subscribe before it starts.
    """
    controller: dict[str, Any] = {'stamped_cmd_vel': stamped, 'use_sim_time': use_sim_time}
    if base:
        controller.update(base_controller_parameters(base))
    if not with_reference:
        return controller, None
    from unicycle_abc_ros.ros import demo

    args = _demo_args(scenario, base, '', False, None)
    _, reference, _ = demo.loop_processes(args, 1, demo.demo_scenario(args))
    node = launch_node(reference.name, reference.args)
    node.parameters['use_sim_time'] = use_sim_time
    return controller, node
