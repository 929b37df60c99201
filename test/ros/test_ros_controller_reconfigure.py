"""Fast tests of the running controller's parameters and reset service, in one process and one executor: a set
rejected whole with its reason, a range enforced by its descriptor, a limit applied and republished.

Each test has its own ROS domain and its own rclpy context (the ``probe`` fixture), and every wait is bounded.
"""

from __future__ import annotations

import math

import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_msgs.msg import String
from std_srvs.srv import Trigger

from unicycle_abc_ros.ros.controller_node import ControllerNode

pytestmark = pytest.mark.ros


def _param_msgs(**values) -> list[ParameterMsg]:
    return [Parameter(name.replace('__', '.'), value=v).to_parameter_msg() for name, v in values.items()]


def test_invalid_parameter_set_is_rejected_with_its_reason_and_old_gains_stay(probe):
    controller = probe.add(ControllerNode)
    client = probe.node.create_client(SetParametersAtomically, '/controller/set_parameters_atomically')
    # k1 is valid on its own, but the set is not: v_hat0 = 0 would lie outside [-inf, -1].
    result = probe.call(
        client,
        SetParametersAtomically.Request(parameters=_param_msgs(gains__k1=2.0, estimator__v_hat_max=-1.0)),
    ).result
    assert not result.successful
    assert 'v_hat0=0.0 must lie in [v_hat_min, v_hat_max]' in result.reason
    assert controller.get_parameter('gains.k1').value == 1.25
    assert controller.config.gains.k1 == 1.25
    assert math.isinf(controller.config.estimator.v_hat_max)


def test_out_of_range_parameter_is_rejected_by_its_descriptor(probe):
    controller = probe.add(ControllerNode)
    client = probe.node.create_client(SetParameters, '/controller/set_parameters')
    (result,) = probe.call(client, SetParameters.Request(parameters=_param_msgs(gains__k2=-3.0))).results
    assert not result.successful and controller.config.gains.k2 == 3.5


def test_valid_limit_update_takes_effect_and_is_republished(probe):
    probe.add(ControllerNode)
    probe.watch_controller()
    configs: list[str] = []
    probe.node.create_subscription(
        String,
        'controller_config',
        lambda m: configs.append(m.data),
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL),
    )
    probe.feed()
    # Unlimited, the paper's initial error asks for u1 around 0.9 m/s (see config/controller.yaml).
    assert probe.spin_until(lambda: probe.cmds and abs(probe.cmds[-1].v) > 0.2, 15.0)
    assert probe.spin_until(lambda: bool(configs), 5.0)
    client = probe.node.create_client(SetParameters, '/controller/set_parameters')
    (result,) = probe.call(client, SetParameters.Request(parameters=_param_msgs(limits__max_linear=0.05))).results
    assert result.successful, result.reason
    n = len(probe.cmds)
    assert probe.spin_until(lambda: len(probe.cmds) > n + 20, 5.0)
    assert all(abs(c.v) <= 0.05 + 1e-12 for c in probe.cmds[n + 1 :])
    assert probe.spin_until(lambda: '"max_linear": 0.05' in configs[-1], 5.0)


def test_reset_service_restores_the_initial_estimates(probe):
    probe.add(ControllerNode)
    probe.watch_controller()
    probe.feed()
    assert probe.spin_until(lambda: probe.states and abs(probe.states[-1]['v_hat']) > 0.05, 15.0)
    client = probe.node.create_client(Trigger, '/controller/reset')
    response = probe.call(client, Trigger.Request())
    assert response.success
    n = len(probe.states)
    assert probe.spin_until(lambda: len(probe.states) > n + 5, 5.0)
    # The first step after the reset used v_hat0 = omega_hat0 = 0 (then adaptation goes on).
    assert any(s['v_hat'] == 0.0 and s['omega_hat'] == 0.0 for s in probe.states[n:])
