"""Configuration of the base state estimators (sections ``[com_estimator]`` and ``[attitude]``).

Paper section 4.3 (Hashlamon et al. 2015): the CoM estimator of section 4.3.2 (LIPM and
adaptive Kalman filter, Eqs. 15-38) and the two-stage attitude estimator of section 4.3.1
(gravity Kalman filter, then quaternion EKF; Eq. 14 for the base attitude).

Noise densities follow the continuous-time convention: a white noise of density ``N`` sampled
every ``dt`` has the per-sample standard deviation ``N / sqrt(dt)``.
"""

from __future__ import annotations

import math
from typing import Literal

from slipwalk.core.config import config_section, setting
from slipwalk.core.errors import FieldError

__all__ = ["AttitudeConfig", "ComEstimatorConfig"]

InputMatrix = Literal["paper", "zoh"]


@config_section
class ComEstimatorConfig:
    """CoM state estimator: LIPM (Eqs. 15-21) and adaptive Kalman filter (Eqs. 24-38).

    The state per axis (x, y) is position, velocity and acceleration of the CoM; Q and R are
    diagonal, their initial values given per kind of state.
    """

    dt: float = setting(
        0.001,
        unit="s",
        doc="sampling period T of Eq. 20; in a walk, sim.dt_physics",
        gt=0.0,
        le=0.1,
    )
    com_height: float = setting(
        0.78,
        unit="m",
        doc="constant CoM height z_c of the LIPM (Eq. 15); in a walk, gait.com_height",
        gt=0.0,
    )
    gravity: float = setting(9.81, unit="m/s^2", doc="gravity acceleration g", gt=0.0)
    n_q: float = setting(
        200.0, unit="samples", doc="N_Q, window of the Q update (Eqs. 34-38); paper: >= 50", ge=2
    )
    n_r: float = setting(
        200.0, unit="samples", doc="N_R, window of the R update (Eqs. 29-32); paper: >= 50", ge=2
    )
    adaptive: bool = setting(
        True, unit="-", doc="update Q and R (AKF); false holds them (plain Kalman filter)"
    )
    input_matrix: InputMatrix = setting(
        "paper",
        unit="-",
        doc='"paper": B = [0, 0, T] (Eq. 20); "zoh": exact B = [T^3/6, T^2/2, T]',
    )
    q0_position: float = setting(1e-10, unit="m^2", doc="initial Q, CoM position entries", ge=0.0)
    q0_velocity: float = setting(
        1e-8, unit="m^2/s^2", doc="initial Q, CoM velocity entries", ge=0.0
    )
    q0_acceleration: float = setting(
        1e-3, unit="m^2/s^4", doc="initial Q, CoM acceleration entries", ge=0.0
    )
    r0_zmp: float = setting(
        1e-4,
        unit="m^2",
        doc="initial R, ZMP measurement variance per axis (the ZMP filter of log replays)",
        gt=0.0,
    )
    r0_com: float = setting(
        1e-6,
        unit="m^2",
        doc="initial R, kinematic CoM measurement variance per axis (the filter in a walk)",
        gt=0.0,
    )
    p0_position: float = setting(
        1e-4, unit="m^2", doc="initial P, CoM position (after the first sample)", ge=0.0
    )
    p0_velocity: float = setting(
        1e-2, unit="m^2/s^2", doc="initial P, CoM velocity (starts at 0)", ge=0.0
    )
    p0_acceleration: float = setting(1.0, unit="m^2/s^4", doc="initial P, CoM acceleration", ge=0.0)

    def _check(self) -> None:
        # The discrete model (Eq. 20) must resolve the LIPM time constant sqrt(z_c / g).
        t_c = math.sqrt(self.com_height / self.gravity)
        if self.dt > 0.1 * t_c:
            raise FieldError(
                "dt",
                self.dt,
                f"a number <= {0.1 * t_c:.4g} s, a tenth of the LIPM time constant "
                f"sqrt(com_height / gravity) = {t_c:.4g} s",
            )


@config_section
class AttitudeConfig:
    """Two-stage attitude estimator (section 4.3.1) and the IMU mounting of Eq. 14.

    Stage 1 is a linear Kalman filter on the gravity vector in the IMU frame, propagated by
    the rate gyro and measured by the accelerometer; stage 2 is a quaternion EKF with gyro
    bias states, propagated by the rate gyro and measured by the stage-1 gravity estimate.
    """

    dt: float = setting(0.001, unit="s", doc="IMU sampling period", gt=0.0, le=0.1)
    gravity: float = setting(9.81, unit="m/s^2", doc="gravity acceleration g", gt=0.0)
    gyro_noise_density: float = setting(
        5e-4, unit="rad/s/sqrt(Hz)", doc="rate gyro white noise density", gt=0.0
    )
    gyro_bias_random_walk: float = setting(
        1e-4, unit="rad/s^2/sqrt(Hz)", doc="gyro bias random walk density (stage 2)", ge=0.0
    )
    gyro_bias_initial_std: float = setting(
        0.03, unit="rad/s", doc="initial gyro bias standard deviation (stage 2)", ge=0.0
    )
    tilt_rate_noise_density: float = setting(
        3e-3,
        unit="rad/s/sqrt(Hz)",
        doc="stage 1: extra rate noise for unmodeled gyro errors (bias, scale factor)",
        ge=0.0,
    )
    accel_noise_density: float = setting(
        3e-3, unit="m/s^2/sqrt(Hz)", doc="accelerometer white noise density", gt=0.0
    )
    linear_accel_density: float = setting(
        0.03,
        unit="m/s^2/sqrt(Hz)",
        doc="stage 1: body linear acceleration, treated as white accelerometer noise",
        ge=0.0,
    )
    accel_inflation_gain: float = setting(
        3.0,
        unit="1",
        doc="stage-1 accel std is raised by gain * | |accel| - g | (dynamic motion)",
        ge=0.0,
    )
    accel_gate: float = setting(
        4.0,
        unit="m/s^2",
        doc="| |accel| - g | above which stage 1 skips the accelerometer correction",
        gt=0.0,
    )
    gravity_measurement_std: float = setting(
        0.3,
        unit="m/s^2",
        doc="stage 2: std added to the stage-1 covariance (its errors are correlated)",
        gt=0.0,
    )
    initial_accel_tolerance: float = setting(
        0.5,
        unit="m/s^2",
        doc="| |accel| - g | above which a sample does not initialize the attitude (at rest)",
        gt=0.0,
    )
    initial_tilt_std: float = setting(
        0.05, unit="rad", doc="initial roll/pitch std after the first sample", gt=0.0
    )
    initial_yaw_std: float = setting(
        0.01, unit="rad", doc="initial yaw std (yaw starts at 0; unobservable)", gt=0.0
    )
    tilt_only_correction: bool = setting(
        True,
        unit="-",
        doc="stage 2 corrects only roll, pitch and the horizontal bias (yaw: gyro only)",
    )
    imu_quaternion_in_base: tuple[float, float, float, float] = setting(
        (1.0, 0.0, 0.0, 0.0),
        unit="1",
        doc="IMU attitude A_I^b in the base frame as a unit quaternion (w, x, y, z), Eq. 14",
        ge=-1.0,
        le=1.0,
    )

    def _check(self) -> None:
        norm = math.sqrt(sum(v * v for v in self.imu_quaternion_in_base))
        if abs(norm - 1.0) > 1e-6:
            raise FieldError(
                "imu_quaternion_in_base",
                list(self.imu_quaternion_in_base),
                f"a unit quaternion (w, x, y, z): its norm is {norm:.9g}, not 1 +- 1e-6",
            )
        if self.accel_gate >= self.gravity:
            raise FieldError(
                "accel_gate",
                self.accel_gate,
                f"a number < gravity = {self.gravity:g} m/s^2 (a reading of norm 0, free "
                "fall, must not correct the gravity estimate)",
            )
