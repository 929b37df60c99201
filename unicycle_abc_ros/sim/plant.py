"""The simulated robot: a differential-drive base with the limits, lags and odometry of a real one.

One model, two faces: :class:`~unicycle_abc_ros.sim.batch_plant.BatchPlant` steps N robots at
once with numpy, and :class:`UnicyclePlant` is a batch of one with the interface that the plant
node and the simulator use. Both run the same arithmetic (the scalar plant *is* a one-robot batch),
core's functions on arrays, except that the scalar plant integrates each arc with the float form
of :func:`~unicycle_abc_ros.core.kinematics.integrate_unicycle` (``math``), so that with the ideal
default configuration it reproduces, bit for bit, the ideal unicycle that this module simulated
before it modelled a real base.

One plant step from ``t`` to ``t + dt``, in the order a ROS 2 base runs it
(``diff_drive_controller::DiffDriveController::update``, then the motors, then the encoders):

1. **command**: the newest command whose (delayed) arrival time ``t_cmd + command_delay <= t``;
   zero when it is older than ``command_timeout`` (diff_drive_controller's ``cmd_vel_timeout``);
2. **limits**: :func:`~unicycle_abc_ros.core.kinematics.saturate`, the clip by one common factor
   (curvature kept), to the base's hard limits;
3. **speed limiter**: :func:`~unicycle_abc_ros.core.limiter.limit_speed` on v and on omega
   separately, against the two previous limited commands (changes the curvature, see there);
4. **wheel targets** from the *nominal* ``geometry`` (what the base believes):
   ``w_{l,r} = (v -+ omega b / 2) / r``;
5. **motors**: a first-order lag per wheel, ``dw/dt = (w_target - w) / tau``, solved exactly for the
   target held over the step: ``w(s) = w_t + (w_0 - w_t) e^{-s/tau}``, wheel angle increment
   ``w_t s + (w_0 - w_t) tau (1 - e^{-s/tau})``. ``tau = 0``: the wheels follow at once;
6. **truth**: the body moves with the *true* wheels, ``r_true = r (1 + e_r)``, ``b_true = b (1 + e_b)``
   (``calibration_error``). With a lag the twist varies within the step, so the step is cut into
   ``motor_substeps`` equal sub-steps ``h``, each an exact arc with the sub-step's mean twist
   (exact wheel-angle increments / h). The heading is exact; the position error per sub-step is at
   most ``(|v'| |omega| + |v| |omega'|) h^3 / 12`` (the first term of the difference between the
   arc with the mean twist and the true path), with ``|v'| <= |v_t - v_0| / tau``, decaying with
   ``e^{-t/tau}`` after a change of command. Measured against an RK4 reference (h = 50 us) for 1 s
   of TurtleBot3 extremes (0.22 m/s and 2.84 rad/s, then a turn reversal; tau = 0.2 s, dt = 10 ms):
   3.2e-7 m with the default 4 sub-steps, 5.1e-6 m with 1, 2.0e-8 m with 16 (the error falls
   like h^2); the heading is exact to 1e-10 rad (``test_motor_lag_pose_matches_a_fine_reference_integration``);
7. **encoders**: each wheel's true angle, quantised down to whole ticks (``odometry.ticks_per_rev``;
   0: continuous);
8. **odometry**: the increments of the measured angles, with the *nominal* geometry, integrated
   as ``diff_drive_controller::Odometry::updateFromPosition`` does (``integrateExact``: an exact arc,
   second-order Runge-Kutta below 1e-6 rad per update), every step. It is *published* every step
   (``odometry.rate_hz = 0``) or when its period has elapsed, as diff_drive_controller's
   ``publish_rate``: the first update publishes, then each one at which
   ``previous_publish + period < now``, with ``previous_publish += period`` (times in integer
   nanoseconds, as rclcpp's). The reported twist is the encoder increments over the interval since
   the previous publication divided by its length (diff_drive_controller's rolling mean of
   per-update velocities over as many updates). Gaussian noise (``noise_*_std``, seeded) is added to
   the published pose; the reading is delivered ``odometry.latency`` [s] after its stamp.

With continuous encoders and no calibration error the encoders measure the true wheel motion
exactly, and the odometry reports the true pose and twist (dead reckoning would only add
round-off, and, with a motor lag, the arc-per-update error that the sub-steps avoid).

Noise in a batch: each robot draws from its own ``numpy.random.default_rng(noise_seed)``, three
normals per published reading, exactly as a scalar plant with that seed does; a batch robot is
therefore equal to its scalar plant even with noise on, and a test checks it. (A single batch
stream would be faster, but then equality would hold only in distribution.)
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np

from unicycle_abc_ros.core.kinematics import integrate_unicycle, saturate, wheel_speeds
from unicycle_abc_ros.core.types import Pose2D, Twist2D
from unicycle_abc_ros.sim.batch_plant import BatchPlant
from unicycle_abc_ros.sim.plant_config import (  # the configuration, re-exported
    CalibrationError,
    OdometryConfig,
    PlantConfig,
    ideal_base,
    is_exact_base,
    plant_config_from_mapping,
    stamps_fall_on_ticks,
)

__all__ = [
    'CalibrationError',
    'OdometryConfig',
    'OdometryReading',
    'PlantConfig',
    'UnicyclePlant',
    'is_exact_base',
    'plant_config_from_mapping',
    'stamps_fall_on_ticks',
]


class OdometryReading(NamedTuple):
    """One odometry message as the base reports it."""

    stamp_s: float  # [s], the instant the pose refers to (a plant step boundary)
    publish_s: float  # [s], stamp_s + latency: when it is published / delivered
    pose: Pose2D  # as reported: dead-reckoned from the encoders, with noise
    twist: Twist2D  # the base's estimate from the encoders over the odometry interval


def _scalar_arc(x, y, th, v, w, dt):
    # The batch arc, for one robot, through core.kinematics.integrate_unicycle (math, not numpy).
    p = integrate_unicycle(Pose2D(float(x[0]), float(y[0]), float(th[0])), Twist2D(float(v[0]), float(w[0])), dt)
    return np.array([p.x]), np.array([p.y]), np.array([p.theta])


class UnicyclePlant:
    """One simulated base (see the module docstring); the plant node and the simulator step it.

    ``command(twist, t)`` receives a command at ``t`` [s]; ``step(t, dt)`` advances the truth to
    ``t + dt`` and returns the true pose; ``pose`` / ``twist`` are the ground truth;
    ``take_odometry()`` returns the readings the steps produced since the last call, oldest first.
    With the default (ideal) configuration each step produces exactly one reading, stamped and
    published at ``t + dt``, whose pose and twist are the true ones.
    """

    def __init__(self, config: PlantConfig) -> None:
        self.config = config
        self.pose = config.initial_pose
        self.twist = Twist2D(0.0, 0.0)  # true body twist over the last step
        self._readings: list[OdometryReading] = []
        # An ideal base (what every effect defaults to) runs the same steps on floats: ~30x faster,
        # for the plant node and the simulator. The batch of one is the general path.
        self._ideal = ideal_base(config)
        if self._ideal:
            self._pending: deque[tuple[float, Twist2D]] = deque()
            self._command = Twist2D(0.0, 0.0)
            self._command_time = -math.inf
            noisy = config.noise_position_std > 0.0 or config.noise_heading_std > 0.0
            self._rng = np.random.default_rng(config.noise_seed) if noisy else None
        else:
            self._batch = BatchPlant([config], _arc_fn=_scalar_arc)

    def command(self, twist: Twist2D, t: float) -> None:
        """Receive a command at time ``t`` [s]. Non-finite commands are ignored."""
        if math.isfinite(twist.v) and math.isfinite(twist.omega):
            if self._ideal:
                self._pending.append((t + self.config.command_delay, twist))
            else:
                self._batch.command(twist.v, twist.omega, t)

    def step(self, t: float, dt: float) -> Pose2D:
        """Advance from ``t`` to ``t + dt`` and return the true pose."""
        if self._ideal:
            return self._step_ideal(t, dt)
        b = self._batch
        b.step(t, dt)
        b._in_flight.clear()  # the scalar plant hands readings out by take_odometry(), never by odometry_at()
        self.pose = Pose2D(float(b.x[0]), float(b.y[0]), float(b.theta[0]))
        self.twist = Twist2D(float(b.v[0]), float(b.omega[0]))
        due, stamps, publish, pose, twist = b.last_readings
        if due[0]:
            self._readings.append(
                OdometryReading(
                    float(stamps[0]),
                    float(publish[0]),
                    Pose2D(float(pose[0, 0]), float(pose[0, 1]), float(pose[0, 2])),
                    Twist2D(float(twist[0, 0]), float(twist[0, 1])),
                )
            )
        return self.pose

    def _step_ideal(self, t: float, dt: float) -> Pose2D:
        # BatchPlant.step for an ideal base: timeout, clip, exact arc, the truth as odometry.
        cfg = self.config
        while self._pending and self._pending[0][0] <= t:
            self._command_time, self._command = self._pending.popleft()
        if t - self._command_time > cfg.command_timeout:
            applied = Twist2D(0.0, 0.0)
        else:
            applied = saturate(self._command, cfg.limits, cfg.geometry).twist
        self.twist = applied
        self.pose = pose = integrate_unicycle(self.pose, applied, dt)
        if self._rng is not None:
            n = self._rng.standard_normal(3)
            pose = Pose2D(
                pose.x + cfg.noise_position_std * n[0],
                pose.y + cfg.noise_position_std * n[1],
                pose.theta + cfg.noise_heading_std * n[2],
            )
        stamp = t + dt
        self._readings.append(OdometryReading(stamp, stamp + cfg.odometry.latency, pose, applied))
        return self.pose

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """True (left, right) wheel speeds [rad/s] at the end of the last step."""
        if self._ideal:
            return tuple(wheel_speeds(self.twist, self.config.geometry))
        return float(self._batch.wheel_left[0]), float(self._batch.wheel_right[0])

    def take_odometry(self) -> list[OdometryReading]:
        """The odometry readings produced by the steps so far and not yet taken, oldest first."""
        out, self._readings = self._readings, []
        return out
