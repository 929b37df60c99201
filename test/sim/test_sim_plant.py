"""The simulated base: each effect of a real differential-drive base, and the batched twin."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from unicycle_abc_ros.core.geometry import wrap_angle
from unicycle_abc_ros.core.kinematics import integrate_unicycle
from unicycle_abc_ros.core.limiter import SpeedLimits
from unicycle_abc_ros.core.types import Limits, Pose2D, Twist2D, WheelGeometry
from unicycle_abc_ros.errors import ConfigError
from unicycle_abc_ros.sim.batch_plant import BatchPlant
from unicycle_abc_ros.sim.plant import (
    CalibrationError,
    OdometryConfig,
    PlantConfig,
    UnicyclePlant,
    plant_config_from_mapping,
)

DT = 0.01
R, B = 0.033, 0.160  # the default (TurtleBot3 Burger) geometry


def _drive(plant: UnicyclePlant, cmd: Twist2D, seconds: float, t0: float = 0.0) -> float:
    t = t0
    for _ in range(int(round(seconds / DT))):
        plant.command(cmd, t)
        plant.step(t, DT)
        t += DT
    return t


# --- the ideal default ------------------------------------------------------------------------------


def test_ideal_plant_is_the_exact_unicycle_bit_for_bit():
    rng = np.random.default_rng(5)
    plant = UnicyclePlant(PlantConfig(initial_pose=Pose2D(0.3, -0.2, 2.9)))
    pose = Pose2D(0.3, -0.2, 2.9)
    for k in range(3000):
        t = k * DT
        cmd = Twist2D(*rng.uniform(-1.5, 1.5, 2))
        plant.command(cmd, t)
        assert plant.step(t, DT) == (pose := integrate_unicycle(pose, cmd, DT))
        assert plant.twist == cmd
        (reading,) = plant.take_odometry()  # exactly one reading per step, the truth, no latency
        assert reading.stamp_s == reading.publish_s == t + DT
        assert reading.pose == pose and reading.twist == cmd


def test_command_timeout_stops_the_base_and_a_delay_shifts_the_command():
    plant = UnicyclePlant(PlantConfig(command_timeout=0.2, command_delay=0.05))
    plant.command(Twist2D(0.5, 0.0), 0.0)
    twists = []
    for k in range(40):
        plant.step(k * DT, DT)
        twists.append(plant.twist.v)
    # Due at 0.05 s: applied from the step that starts at 0.05; older than 0.2 s after 0.25 s.
    assert twists[:5] == [0.0] * 5 and twists[5:26] == [0.5] * 21 and twists[26:] == [0.0] * 14


def test_limits_clip_keeps_the_curvature():
    plant = UnicyclePlant(PlantConfig(limits=Limits(max_linear=0.22, max_angular=2.84)))
    _drive(plant, Twist2D(0.5, 0.6), DT)
    # one factor 0.22 / 0.5 = 0.44 for both (2.84 does not bind): omega = 0.264, curvature 1.2 kept
    assert plant.twist == pytest.approx(Twist2D(0.22, 0.264), abs=1e-15)


# --- the speed limiter ----------------------------------------------------------------------------------


def test_speed_limiter_limits_v_and_omega_separately_which_bends_the_path():
    cfg = PlantConfig(angular_limiter=SpeedLimits(max_acceleration=1.0, min_acceleration=-1.0))
    plant = UnicyclePlant(cfg)
    _drive(plant, Twist2D(0.2, 1.0), 0.1)
    # v is not limited: 0.2 at once. omega ramps by 1 rad/s^2 * 0.01 s per step: 0.1 after 10 steps.
    # The commanded curvature 1.0 / 0.2 = 5 1/m becomes 0.1 / 0.2 = 0.5 1/m: a much wider arc.
    assert plant.twist.v == 0.2
    assert plant.twist.omega == pytest.approx(0.1, abs=1e-12)


# --- motor lag ------------------------------------------------------------------------------------


def test_motor_lag_gives_the_step_response_of_a_first_order_lag():
    tau = 0.2
    plant = UnicyclePlant(PlantConfig(motor_time_constant=tau))
    target = 0.2 / R  # both wheels, a straight 0.2 m/s
    for k in range(1, 61):
        _drive(plant, Twist2D(0.2, 0.0), DT, t0=(k - 1) * DT)
        t = k * DT
        # w(t) = w_t (1 - e^{-t/tau}): 63.2 % at tau, 86.5 % at 2 tau, 95.0 % at 3 tau
        assert plant.wheel_speeds[0] == pytest.approx(target * (1 - math.exp(-t / tau)), rel=1e-12)
        # the twist over the step is its mean: v_t (1 - tau/dt (e^{-(t-dt)/tau} - e^{-t/tau}))
        mean = 0.2 * (1 - tau / DT * (math.exp(-(t - DT) / tau) - math.exp(-t / tau)))
        assert plant.twist.v == pytest.approx(mean, rel=1e-12)
        if k in (20, 40, 60):
            assert plant.wheel_speeds[1] / target == pytest.approx({20: 0.632, 40: 0.865, 60: 0.950}[k], abs=5e-4)


def _reference_lag(commands, tau: float, substeps: int = 200):
    # RK4 on (x, y, theta, w_l, w_r) with dw/dt = (w_target - w) / tau, h = dt / 200: a fine reference.
    def f(s, tl, tr):
        x, y, th, wl, wr = s
        v, w = R * (wl + wr) / 2, R * (wr - wl) / B
        return np.array([v * math.cos(th), v * math.sin(th), w, (tl - wl) / tau, (tr - wr) / tau])

    s = np.zeros(5)
    h = DT / substeps
    for cmd in commands:
        tl, tr = (cmd.v - cmd.omega * B / 2) / R, (cmd.v + cmd.omega * B / 2) / R
        for _ in range(substeps):
            k1 = f(s, tl, tr)
            k2 = f(s + h / 2 * k1, tl, tr)
            k3 = f(s + h / 2 * k2, tl, tr)
            k4 = f(s + h * k3, tl, tr)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return s


def test_motor_lag_pose_matches_a_fine_reference_integration():
    # TurtleBot3 extremes: full speed and turn rate, then a reversal of the turn, tau = 0.2 s.
    commands = [Twist2D(0.22, 2.84)] * 50 + [Twist2D(0.1, -2.0)] * 50
    ref = _reference_lag(commands, 0.2)
    errors = {}
    for m in (1, 4):
        plant = UnicyclePlant(PlantConfig(motor_time_constant=0.2, motor_substeps=m))
        for k, cmd in enumerate(commands):
            plant.command(cmd, k * DT)
            plant.step(k * DT, DT)
        errors[m] = math.hypot(plant.pose.x - ref[0], plant.pose.y - ref[1])
        assert abs(wrap_angle(plant.pose.theta - ref[2])) < 1e-10  # the heading is exact
    # Bound per sub-step (|v'| |w| + |v| |w'|) h^3 / 12 with |v'| <= 0.32 / 0.2, |w'| <= 4.84 / 0.2:
    # about (1.6 * 2.84 + 0.22 * 24.2) (0.0025)^3 / 12 = 1.3e-8 m at the start of a response,
    # decaying with e^{-t/tau}; measured: 4 sub-steps stay far below 1e-6 m over 1 s.
    assert errors[4] < 1e-6
    assert errors[4] < errors[1] / 10  # the error falls like h^2


# --- encoders and odometry ---------------------------------------------------------------------


def test_encoder_quantisation_bounds_straight_line_odometry_error_by_one_tick():
    ticks = 4096
    plant = UnicyclePlant(PlantConfig(odometry=OdometryConfig(ticks_per_rev=ticks)))
    tick_m = R * 2 * math.pi / ticks  # one tick of wheel travel: 5.062e-5 m
    worst = 0.0
    for k in range(500):
        _drive(plant, Twist2D(0.2, 0.0), DT, t0=k * DT)
        (reading,) = plant.take_odometry()
        # Both wheels turn alike, so odometry is a line; its x is r * (whole ticks) <= the truth.
        err = plant.pose.x - reading.pose.x
        assert -1e-12 <= err < tick_m and reading.pose.y == 0.0 and reading.pose.theta == 0.0
        worst = max(worst, err)
    assert worst > 0.9 * tick_m  # the bound is reached


def test_encoder_quantisation_bounds_odometry_heading_error_on_a_circle():
    # Heading = r (phi_r - phi_l) / b for truth and odometry alike; each measured angle lies in
    # (phi - 2 pi / ticks, phi], so |heading error| < r (2 pi / ticks) / b = 3.16e-4 rad.
    ticks = 4096
    plant = UnicyclePlant(PlantConfig(odometry=OdometryConfig(ticks_per_rev=ticks)))
    bound = R * 2 * math.pi / ticks / B
    for k in range(500):
        _drive(plant, Twist2D(0.15, 0.5), DT, t0=k * DT)
        (reading,) = plant.take_odometry()
        assert abs(wrap_angle(reading.pose.theta - plant.pose.theta)) < bound


def test_wheel_radius_error_makes_odometry_drift_at_the_computed_rate():
    # True wheels 1 % larger: commanded 0.2 m/s drives 0.202 m/s; odometry, with the nominal radius,
    # reports 0.2 m/s. Drift rate 0.002 m/s: 0.02 m after 10 s, along x.
    plant = UnicyclePlant(PlantConfig(calibration_error=CalibrationError(0.01, 0.01, 0.0)))
    _drive(plant, Twist2D(0.2, 0.0), 10.0)
    reading = plant.take_odometry()[-1]
    assert plant.pose.x == pytest.approx(2.02, abs=1e-9)
    assert reading.pose.x == pytest.approx(2.0, abs=1e-9)
    assert plant.twist.v == pytest.approx(0.202, abs=1e-12) and reading.twist.v == pytest.approx(0.2, abs=1e-12)


def test_wheel_separation_error_makes_odometry_heading_drift():
    # True separation 5 % wider: a commanded 0.5 rad/s turns 0.5 / 1.05 rad/s; odometry says 0.5.
    plant = UnicyclePlant(PlantConfig(calibration_error=CalibrationError(separation=0.05)))
    _drive(plant, Twist2D(0.0, 0.5), 2.0)
    reading = plant.take_odometry()[-1]
    assert plant.pose.theta == pytest.approx(1.0 / 1.05, abs=1e-9)
    assert reading.pose.theta == pytest.approx(1.0, abs=1e-9)


def test_odometry_is_published_at_its_rate_as_diff_drive_controller_does():
    # publish_rate 30 Hz in a 100 Hz loop: the first update publishes (t = 10 ms) and sets prev; then
    # each update with prev + 33.333333 ms < now publishes and adds the period to prev. Publication n
    # comes at the first 10 ms multiple > 10 + n * 33.333333 ms: 50, 80, 110 (109.999999 < 110), 150, ...
    plant = UnicyclePlant(PlantConfig(odometry=OdometryConfig(rate_hz=30.0)))
    _drive(plant, Twist2D(0.1, 0.0), 3.0)
    stamps = [round(r.stamp_s * 1000) for r in plant.take_odometry()]
    assert stamps[:8] == [10, 50, 80, 110, 150, 180, 210, 250]
    assert len(stamps) == 90  # n = 0 .. 89: 10 + 89 * 33.33 = 2976.7 < 3000 ms


def test_odometry_twist_is_the_encoder_mean_over_the_publication_interval():
    # With a motor lag (and a calibration error, so that dead reckoning runs), the published v is
    # nominal r * (wheel-angle increment since the last publication) / interval.
    cfg = PlantConfig(
        motor_time_constant=0.1,
        odometry=OdometryConfig(rate_hz=25.0),
        calibration_error=CalibrationError(separation=0.01),
    )
    plant = UnicyclePlant(cfg)
    _drive(plant, Twist2D(0.2, 0.0), 0.5)
    readings = plant.take_odometry()
    for prev, cur in zip(readings, readings[1:]):
        # straight: the path length is the x increment; true radius = nominal (only b is off)
        assert cur.twist.v == pytest.approx((cur.pose.x - prev.pose.x) / (cur.stamp_s - prev.stamp_s), rel=1e-9)


def test_odometry_latency_delays_the_publication_not_the_stamp():
    plant = UnicyclePlant(PlantConfig(odometry=OdometryConfig(latency=0.035)))
    _drive(plant, Twist2D(0.1, 0.0), 0.1)
    for k, r in enumerate(plant.take_odometry(), start=1):
        assert r.stamp_s == pytest.approx(k * DT, abs=1e-12) and r.publish_s == r.stamp_s + 0.035


def test_odometry_noise_is_seeded_and_leaves_the_truth_alone():
    cfg = PlantConfig(noise_position_std=0.01, noise_heading_std=0.02, noise_seed=4)
    a, b = UnicyclePlant(cfg), UnicyclePlant(cfg)
    _drive(a, Twist2D(0.2, 0.3), 1.0)
    _drive(b, Twist2D(0.2, 0.3), 1.0)
    ra, rb = a.take_odometry(), b.take_odometry()
    assert [r.pose for r in ra] == [r.pose for r in rb]
    dx = np.array([r.pose.x for r in ra]) - np.array(
        [integrate_unicycle(Pose2D(0, 0, 0), Twist2D(0.2, 0.3), r.stamp_s).x for r in ra]
    )
    assert 0.005 < dx.std() < 0.02
    quiet = UnicyclePlant(dataclasses.replace(cfg, noise_position_std=0.0, noise_heading_std=0.0))
    _drive(quiet, Twist2D(0.2, 0.3), 1.0)
    assert a.pose == quiet.pose  # the truth is integrated without noise


# --- batch == scalar ------------------------------------------------------------------------------


def _every_effect(i: int) -> PlantConfig:
    # Every deterministic effect on, with a different magnitude per robot.
    return PlantConfig(
        command_timeout=0.3 + 0.05 * i,
        command_delay=0.01 * i,
        limits=Limits(max_linear=0.4, max_angular=2.0 + 0.2 * i, max_wheel=15.0),
        geometry=WheelGeometry(0.033 + 0.002 * i, 0.16 + 0.01 * i),
        linear_limiter=SpeedLimits(0.3 + 0.02 * i, -0.2, 1.0 + i, -2.0, 30.0, -30.0),
        angular_limiter=SpeedLimits(2.5, -2.5, 5.0 + i, -5.0 - i, 80.0, -80.0),
        motor_time_constant=0.05 * i,  # robot 0: no lag
        calibration_error=CalibrationError(0.01 * i, -0.005 * i, 0.02 - 0.01 * i),
        odometry=OdometryConfig(
            ticks_per_rev=(0, 1024, 4096, 2048, 4096)[i], rate_hz=(0.0, 30.0, 50.0, 20.0, 100.0)[i], latency=0.015 * i
        ),
    )


def test_each_robot_of_a_batch_plant_equals_its_scalar_plant():
    n = 5
    configs = [_every_effect(i) for i in range(n)]
    poses0 = np.array([[0.1 * i, -0.2, 0.5 * i - 1.0] for i in range(n)])
    batch = BatchPlant(configs, initial_poses=poses0)
    scalars = [UnicyclePlant(dataclasses.replace(c, initial_pose=Pose2D(*p))) for c, p in zip(configs, poses0)]
    rng = np.random.default_rng(9)
    for k in range(400):
        t = k * DT
        v, w = rng.uniform(-0.6, 0.6, n), rng.uniform(-3.0, 3.0, n)
        if not 100 <= k < 180:  # a gap longer than every timeout
            batch.command(v, w, t)
            for i, s in enumerate(scalars):
                s.command(Twist2D(v[i], w[i]), t)
        batch.step(t, DT)
        due, stamps, publish, opose, otwist = batch.last_readings
        for i, s in enumerate(scalars):
            s.step(t, DT)
            assert abs(batch.x[i] - s.pose.x) < 1e-12 and abs(batch.y[i] - s.pose.y) < 1e-12
            assert abs(wrap_angle(batch.theta[i] - s.pose.theta)) < 1e-12
            assert batch.v[i] == pytest.approx(s.twist.v, abs=1e-12)
            assert batch.omega[i] == pytest.approx(s.twist.omega, abs=1e-12)
            readings = s.take_odometry()
            assert len(readings) == int(due[i])
            for r in readings:
                assert (r.stamp_s, r.publish_s) == (stamps[i], publish[i])
                assert np.allclose(opose[i], r.pose, atol=1e-12, rtol=0) and np.allclose(
                    otwist[i], r.twist, atol=1e-12, rtol=0
                )


def test_batch_robot_with_noise_draws_the_scalar_plants_stream():
    configs = [PlantConfig(noise_position_std=0.01 * (i + 1), noise_seed=i) for i in range(3)]
    batch = BatchPlant(configs)
    scalar = UnicyclePlant(configs[2])
    for k in range(50):
        batch.command(0.1, 0.2, k * DT)
        scalar.command(Twist2D(0.1, 0.2), k * DT)
        batch.step(k * DT, DT)
        scalar.step(k * DT, DT)
        (r,) = scalar.take_odometry()
        assert np.allclose(batch.last_readings[3][2], r.pose, atol=1e-12, rtol=0)


def test_batch_delivers_the_newest_reading_published_by_a_time():
    batch = BatchPlant([PlantConfig(), PlantConfig(odometry=OdometryConfig(latency=0.02))])
    seen = []
    for k in range(5):
        batch.odometry_at(k * DT)
        seen.append(batch.seen_stamp.copy())
        batch.command(0.1, 0.0, k * DT)
        batch.step(k * DT, DT)
    # robot 0 sees the step that just ended; robot 1 the one that ended 20 ms earlier (start pose at 0)
    assert np.allclose(np.array(seen), [[0, 0], [0.01, 0], [0.02, 0], [0.03, 0.01], [0.04, 0.02]])


# --- configuration ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ('kwargs', 'message'),
    [
        ({'motor_time_constant': -0.1}, 'motor_time_constant must be a finite number >= 0'),
        ({'motor_substeps': 0}, r'motor_substeps must be an integer in \[1, 1000\]'),
        ({'odometry': {'ticks_per_rev': -1}}, r'ticks_per_rev must be an integer'),
        ({'odometry': {'latency': math.inf}}, 'odometry.latency must be a finite number'),
        ({'calibration_error': {'separation': 0.9}}, r'calibration_error.separation must be .* <= 0.5'),
        ({'linear_limiter': {'max_acceleration': 0.0}}, 'min_acceleration < 0 < max_acceleration'),
        ({'wheels': 2}, r"unknown keys \['wheels'\]"),
    ],
)
def test_invalid_plant_configuration_is_rejected_with_the_reason(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        plant_config_from_mapping(kwargs)


def test_a_mapping_overrides_only_the_fields_it_names():
    base = PlantConfig(motor_time_constant=0.1)
    cfg = plant_config_from_mapping({'odometry': {'rate_hz': 30}, 'geometry': {'wheel_radius': 0.05}}, base)
    assert cfg.odometry == OdometryConfig(rate_hz=30.0) and cfg.geometry == WheelGeometry(0.05, 0.160)
    assert cfg.motor_time_constant == 0.1


def test_ideal_fast_path_equals_the_batch_with_limits_delay_noise_and_latency():
    cfg = PlantConfig(
        limits=Limits(max_linear=0.3, max_angular=1.5, max_wheel=8.0),
        command_delay=0.02,
        command_timeout=0.2,
        noise_position_std=0.01,
        noise_heading_std=0.01,
        noise_seed=3,
        odometry=OdometryConfig(latency=0.01),
    )
    scalar, batch = UnicyclePlant(cfg), BatchPlant([cfg])
    rng = np.random.default_rng(1)
    for k in range(300):
        v, w = rng.uniform(-0.6, 0.6), rng.uniform(-3, 3)
        if not 100 <= k < 150:
            scalar.command(Twist2D(v, w), k * DT)
            batch.command(v, w, k * DT)
        scalar.step(k * DT, DT)
        batch.step(k * DT, DT)
        (r,) = scalar.take_odometry()
        assert np.allclose(batch.last_readings[3][0], r.pose, atol=1e-12, rtol=0)
        assert r.publish_s == batch.last_readings[2][0]
        assert abs(batch.x[0] - scalar.pose.x) < 1e-12 and abs(wrap_angle(batch.theta[0] - scalar.pose.theta)) < 1e-12


def test_base_profiles_and_scenarios_build_the_plant():
    from unicycle_abc_ros.sim.scenario import load_base, load_scenario

    assert load_base('ideal') == PlantConfig() == load_scenario('paper').plant
    burger = load_base('turtlebot3_burger')
    assert (burger.geometry, burger.odometry.ticks_per_rev) == (WheelGeometry(0.033, 0.160), 4096)
    assert (burger.linear_limiter.max_velocity, burger.angular_limiter.max_velocity) == (0.22, 2.84)
    sc = load_scenario('turtlebot3_burger_circle')
    assert sc.base == 'turtlebot3_burger' and sc.plant == burger
    assert load_base('jackal').linear_limiter.max_acceleration == 20.0
    with pytest.raises(ConfigError, match='no base profile'):
        load_base('roomba')
