"""The pieces of the reliability work that need no DDS: jump detection, message checks, fault routing, throttle.

Also one limitation, shown on the headless law rather than described: a yaw offset that the
robot's motion contradicts (a heading sensor off by pi) cannot be tracked by this law, and the
robot backs away at full speed (RELIABILITY.md, "What the controller cannot handle").
"""

from __future__ import annotations

import dataclasses
import math

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from unicycle_abc_ros.core import (
    ControllerConfig,
    EstimatorConfig,
    Limits,
    Pose2D,
    TrackingController,
    Twist2D,
    integrate_unicycle,
    make_reference,
    motion_residual,
    tracking_error,
    wrap_angle,
)
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.faults import parse_faults
from unicycle_abc_ros.ros import conversions as conv

# --- jump detection (core) ---------------------------------------------------------------------------


def test_motion_residual_is_zero_along_the_reported_twist_and_the_jump_otherwise():
    start, twist, dt = Pose2D(1.0, -2.0, 0.7), Twist2D(0.8, -1.3), 0.02
    moved = integrate_unicycle(start, twist, dt)
    assert motion_residual(start, twist, dt, moved) == pytest.approx((0.0, 0.0), abs=1e-12)
    # A jump of (0.3, -0.4): 0.5 m, whatever the robot did in the step.
    jumped = Pose2D(moved.x + 0.3, moved.y - 0.4, moved.theta)
    assert motion_residual(start, twist, dt, jumped) == pytest.approx((0.5, 0.0), abs=1e-12)
    # A turn by pi is reported as pi, not -pi or 2 pi.
    flipped = Pose2D(moved.x, moved.y, wrap_angle(moved.theta + math.pi))
    assert motion_residual(start, twist, dt, flipped) == pytest.approx((0.0, math.pi), abs=1e-12)


def test_motion_residual_does_not_call_fast_motion_a_jump():
    # 1 m/s for 0.5 s (a gap in the stream) moves 0.5 m: consistent with the twist, no residual.
    start, twist = Pose2D(0.0, 0.0, 0.0), Twist2D(1.0, 0.0)
    assert motion_residual(start, twist, 0.5, Pose2D(0.5, 0.0, 0.0)) == pytest.approx((0.0, 0.0), abs=1e-12)


# --- message checks (conversions) ------------------------------------------------------------------------


def _odom(**changes: float):
    msg = conv.odometry_msg(Pose2D(1.0, 2.0, 0.3), Twist2D(0.5, 0.6), conv.ns_to_time_msg(7), 'odom', 'base_link')
    for path, value in changes.items():
        obj = msg
        *parents, leaf = path.split('__')
        for p in parents:
            obj = getattr(obj, p)
        setattr(obj, leaf, value)
    return msg


@pytest.mark.parametrize(
    ('field', 'family'),
    [
        ('pose__pose__position__x', 'position'),
        ('pose__pose__position__z', 'position'),
        ('pose__pose__orientation__w', 'orientation'),
        ('pose__pose__orientation__x', 'orientation'),
        ('twist__twist__linear__x', 'twist'),
        ('twist__twist__linear__y', 'twist'),
        ('twist__twist__angular__z', 'twist'),
    ],
)
@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_odometry_problem_names_the_field_family_of_a_non_finite_value(field, family, bad):
    fault, detail = conv.odometry_problem(_odom(**{field: bad}), 0.01)
    assert fault == f'non-finite {family}' and family in detail


def test_quaternion_beyond_the_tolerance_is_a_problem_and_within_it_is_not():
    msg = _odom()
    assert conv.odometry_problem(msg, 0.01) is None
    q = msg.pose.pose.orientation
    for scale, expected in ((2.0, 'non-unit quaternion'), (0.0, 'non-unit quaternion'), (1.005, None), (0.995, None)):
        scaled = _odom(**{f'pose__pose__orientation__{c}': scale * getattr(q, c) for c in 'xyzw'})
        problem = conv.odometry_problem(scaled, 0.01)
        assert (problem[0] if problem else None) == expected, scale
        if expected is None:  # used as normalised: the yaw of q / |q|
            assert conv.odometry_sample(scaled).pose.theta == pytest.approx(0.3, abs=1e-12)


def test_odom_record_round_trip_keeps_every_other_field():
    msg = conv.odometry_msg(
        Pose2D(1.0, 2.0, 0.3),
        Twist2D(0.5, 0.6),
        conv.ns_to_time_msg(123),
        'odom',
        'base_link',
        conv.pose_covariance(0.1, 0.2),
        conv.twist_covariance(0.3, 0.4),
    )
    rec = conv.odom_record(msg)
    assert conv.odometry_from_record(rec, msg) == msg
    out = conv.odometry_from_record(dataclasses.replace(rec, x=-5.0, frame_id='map', stamp_ns=99), msg)
    assert (out.pose.pose.position.x, out.header.frame_id, conv.time_msg_to_ns(out.header.stamp)) == (-5.0, 'map', 99)
    assert out.child_frame_id == 'base_link' and list(out.pose.covariance) == list(msg.pose.covariance)
    assert msg.pose.pose.position.x == 1.0  # the template is not modified


# --- fault lists (faults) ----------------------------------------------------------------------------------


def test_faults_are_routed_by_stream_and_default_to_odom():
    faults = parse_faults('[{kind: dropout, duration_s: 1.0}, {kind: nan, field: qw, stream: reference}]')
    assert [f.kind for f in faults['odom']] == ['dropout'] and [f.field for f in faults['reference']] == ['qw']
    assert parse_faults('') == parse_faults('[]') == {'odom': [], 'reference': []}


@pytest.mark.parametrize(
    ('text', 'reason'),
    [
        ('[{kind: gremlin}]', 'dropout'),
        ('[{kind: nan, stream: cmd_vel}]', 'stream must be one of odom, reference'),
        ('[{kind: nan, colour: red}]', 'keys Fault fields'),
        ('{kind: nan}', 'must be a list'),
        ('[{kind: nan', 'not YAML'),
        ('[{kind: delay, delay_s: -1.0}]', 'delay_s >= 0'),
    ],
)
def test_an_invalid_fault_list_is_rejected_with_the_reason(text, reason):
    with pytest.raises(ConfigError, match=reason):
        parse_faults(text)


def test_fault_injector_node_rejects_an_invalid_list_and_keeps_the_faults_in_force(domain_id):
    from unicycle_abc_ros.ros.fault_injector_node import FaultInjectorNode

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = FaultInjectorNode(context=ctx)
        (ok,) = node.set_parameters([Parameter('faults', value='[{kind: dropout, duration_s: 2.0}]')])
        assert ok.successful and [f.kind for f in node.injectors['odom'].faults] == ['dropout']
        (bad,) = node.set_parameters([Parameter('faults', value='[{kind: gremlin}]')])
        assert not bad.successful and 'gremlin' in bad.reason
        assert [f.kind for f in node.injectors['odom'].faults] == ['dropout']
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


# --- per-fault warnings (controller node) ---------------------------------------------------------------------


class _Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str) -> None:
        self.lines.append(text)


def test_each_fault_has_its_own_throttle_and_counts_what_it_held_back(monkeypatch):
    from unicycle_abc_ros.ros import controller_inputs

    now = [100.0]
    monkeypatch.setattr(controller_inputs.time, 'monotonic', lambda: now[0])
    log = _Logger()
    warnings = controller_inputs.FaultWarnings(log, period_s=2.0)
    for _ in range(5):
        warnings.warn('odom: wrong frame', 'rejected odom: wrong frame')
        warnings.warn('odom jumped', 'odom jumped')  # another fault is not hidden by the first
        now[0] += 0.1
    assert log.lines == ['rejected odom: wrong frame', 'odom jumped']
    now[0] += 2.0
    warnings.warn('odom: wrong frame', 'rejected odom: wrong frame')
    # Derivation: 4 more in the first period, plus this one: 5 since the last warning.
    assert log.lines[-1] == 'rejected odom: wrong frame [5 times since the last warning]'


# --- a limitation, shown --------------------------------------------------------------------------------------


def test_a_yaw_offset_that_the_motion_contradicts_is_not_trackable():
    # The odometry's yaw is off by pi but its positions are true (a heading sensor mounted backwards,
    # or a faulty fusion). Seen through it, driving forward moves the robot backwards, against the
    # unicycle model that the law assumes. The faults.py teleport is a rigid frame change instead,
    # which the DDS suite shows the controller recovers from; this is what it does not recover from.
    ref = make_reference('circle')
    limits = Limits(1.0, 2.0, 40.0)
    config = ControllerConfig(estimator=EstimatorConfig(v_hat0=0.5, omega_hat0=0.6), limits=limits)
    controller = TrackingController(config)
    pose, dt = ref.sample(0.0).pose, 0.02
    for k in range(int(20.0 / dt)):
        seen = Pose2D(pose.x, pose.y, wrap_angle(pose.theta + math.pi))
        step = controller.step(tracking_error(seen, ref.sample(k * dt).pose), dt)
        assert max(abs(step.command.v) / limits.max_linear, abs(step.command.omega) / limits.max_angular) <= 1 + 1e-12
        pose = integrate_unicycle(pose, step.command, dt)
    error = tracking_error(pose, ref.sample(20.0).pose)
    # Measured: 5.5 m after 5 s, 19 m after 20 s, growing at about the speed limit. Bounded commands,
    # unbounded error.
    assert math.hypot(error.x_e, error.y_e) > 10.0


# --- the RELIABILITY.md renderer -----------------------------------------------------------------------------


def _renderer():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / 'tools' / 'render_reliability.py'
    spec = importlib.util.spec_from_file_location('render_reliability', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_renderer_replaces_only_the_table_and_names_each_rows_test():
    r = _renderer()
    rows = {
        'odom_dropout_long': {
            'fault': 'dropout',
            'injected': 'no odom',
            'asserted': 'brakes | resumes',
            'test': 'test_x.py::test_y',
            'figures': {'warnings': 1, 'time_to_brake_s': 0.52},
        }
    }
    doc = f'intro\n{r.BEGIN}\nold table\n{r.END}\noutro\n'
    out = r.render(rows, doc)
    assert out.startswith('intro\n') and out.endswith('\noutro\n') and 'old table' not in out
    line = next(x for x in out.splitlines() if x.startswith('| dropout'))
    # The key figure first, bold; a pipe inside a cell is escaped; the row names its test.
    assert '**brake 0.52 s**; warnings 1' in line and 'brakes \\| resumes' in line and '`test_x.py::test_y`' in line
    with pytest.raises(ValueError, match='markers'):
        r.render(rows, 'no markers here')
