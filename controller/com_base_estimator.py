r"""Base state from the paper's CoM filter in the loop: the LIPM adaptive Kalman filter on
the IMU, measured by the kinematic CoM while a stance foot can be trusted.

Hashlamon et al. 2015, section 4.3.2. Per tick, :meth:`ComBaseEstimator.update`:

1. runs the odometry (:class:`~slipwalk.controller.state_estimator.BaseStateEstimator`): the
   attitude (section 4.3.1), the kinematics relative to the base, the stance soles' anchors
   (the feet the caller names as slipping excluded) and the base height;
2. takes the CoM acceleration from the trunk IMU and the joints: the base origin's
   acceleration by Eq. 23 (:func:`~slipwalk.estimation.lipm.com_acceleration_from_imu` with the
   lever arm from the base origin to the IMU; the angular acceleration is the finite difference of
   the estimated angular velocity), plus the finite difference of the CoM's velocity
   relative to the base from the kinematics. Eq. 23 alone treats the robot as rigid: on the
   default walk it misses the legs' share, and its x error is then as large as the signal
   (0.28 against 0.30 m/s^2 RMS over 20 ms means; 0.055 with the legs' share);
3. runs the adaptive Kalman filter (:class:`~slipwalk.estimation.akf.AdaptiveKalmanFilter`, Eqs.
   24-38) on the LIPM state model of Eq. 20 per axis (x, y: position, velocity,
   acceleration), its input the jerk of Eq. 21 from that acceleration. Its measurement is
   the kinematic CoM (the odometry's base plus the CoM relative to it, Eq. 39 read the other
   way) on every tick at which a non-slipping stance foot anchors the odometry; on the other
   ticks (the only stance foot slides, or nothing carries a load) it predicts on the IMU
   alone, and the odometry's horizontal base follows the filter, so that a foot is anchored
   again where the filter puts it. It starts ``settle_time`` after the first tick (the
   attitude filter's and the first landing's transients) at the kinematic CoM;
4. places the base by Eqs. 39-40: :math:`p_b = \hat c + c_{offset}` and
   :math:`v_b = \dot{\hat c} + \dot c_{offset}` in x and y, with :math:`c_{offset} = p_b - c`
   from the kinematics and its derivative including the joints' motion (the paper's Eq. 40
   keeps only :math:`\omega \times c_{offset}`, exact for a rigid robot); the height and the
   vertical velocity stay the odometry's (the LIPM holds the CoM height constant).

Why the kinematic CoM and not the paper's ZMP (Eqs. 16-19) as the measurement: on this robot
the LIPM's ZMP is 2.0 / 0.8 cm RMS (x / y) away from the one the ankle sensors measure on the
default walk (the legs' angular momentum, which the LIPM has not), and a filter held to it
misses the CoM velocity by 0.12-0.20 m/s RMS, with the true acceleration as its input too;
held to the kinematic CoM it is within 0.006 m/s, under the odometry's 0.008, and unlike the
odometry it rides through a slide on the IMU. The ZMP filter of the paper stays in
:class:`~slipwalk.estimation.lipm.ComStateEstimator` for log replays.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence

import numpy as np
import numpy.typing as npt

from slipwalk.controller.state_estimator import BaseStateEstimator
from slipwalk.controller.walker import BaseState
from slipwalk.estimation.akf import AdaptiveKalmanFilter
from slipwalk.estimation.lipm import (
    com_acceleration_from_imu,
    imu_acceleration_from_specific_force,
    lipm_matrices,
)
from slipwalk.estimation.state_config import ComEstimatorConfig

__all__ = ["ComBaseEstimator"]

FloatArray = npt.NDArray[np.float64]
_ZERO3 = np.zeros(3)


class ComBaseEstimator:
    """The base state with x, y from the CoM filter (see the module docstring).

    Args:
        odometry: The odometry, built with ``track_com=True``.
        config: The filter's ``[com_estimator]`` section (its ``r0_com`` is the measurement
            variance; ``dt`` and ``com_height`` those of the walk).
        gravity: g (m/s^2), to remove from the accelerometer.
        settle_time: Time (s) after the first update at which the filter starts.

    Attributes:
        filter: The adaptive Kalman filter, state ``[c_x, c_y, v_x, v_y, a_x, a_y]``.
        com_position: The filter's CoM (x, y), world (m), after the last update (NaN before
            it starts).
        com_velocity: Its velocity (m/s).
        base_velocity_in_world: The filter's base velocity (Eq. 40) (m/s).
        predicted_ticks: Ticks on the IMU alone (no trusted stance foot).
    """

    def __init__(
        self,
        odometry: BaseStateEstimator,
        config: ComEstimatorConfig,
        *,
        gravity: float,
        settle_time: float = 0.2,
    ) -> None:
        if not odometry.track_com:
            raise ValueError("the odometry must be built with track_com=True")
        self.odometry = odometry
        self.gravity = gravity
        dt = config.dt
        model = lipm_matrices(dt, config.com_height, config.gravity, 2, config.input_matrix)
        measure = np.zeros((2, 6))
        measure[0, 0] = measure[1, 1] = 1.0  # the CoM position of each axis
        per_axis = (config.q0_position, config.q0_velocity, config.q0_acceleration)
        self._p0 = np.diag(
            np.repeat([config.p0_position, config.p0_velocity, config.p0_acceleration], 2)
        )
        self.filter = AdaptiveKalmanFilter(
            model.A,
            model.B,
            measure,
            np.zeros(6),
            self._p0,
            np.diag(np.repeat(per_axis, 2)),
            np.eye(2) * config.r0_com,
            config.n_q,
            config.n_r,
            adaptive=config.adaptive,
        )
        self._dt = dt
        self._settle_ticks = round(settle_time / dt)
        self._ticks = 0
        self.started = False
        self._omega_prev: FloatArray | None = None
        self._com_rel_velocity_prev: FloatArray | None = None
        self._acc_prev = np.zeros(2)
        self._acc_imu = np.zeros(3)
        self._acc_com = np.zeros(3)
        self._jerk = np.zeros(2)
        self.com_position = np.full(2, math.nan)
        self.com_velocity = np.full(2, math.nan)
        self.base_velocity_in_world = np.full(3, math.nan)
        self.predicted_ticks = 0

    def update(
        self,
        gyro_in_imu: npt.ArrayLike,
        accel_in_imu: npt.ArrayLike,
        joint_positions: FloatArray,
        joint_velocities: FloatArray,
        stance: Sequence[str],
        loads: npt.ArrayLike,
        slipping: Collection[str] = (),
    ) -> tuple[BaseState, BaseState]:
        """Estimate the base state of this tick: ``(the filter's, the odometry's)`` (the
        odometry's twice until the filter starts).

        Args:
            gyro_in_imu, accel_in_imu: Trunk IMU (rad/s, m/s^2), IMU frame.
            joint_positions, joint_velocities: Encoders (rad, rad/s), model joint order,
                free of NaN.
            stance: Feet in contact (as the controller decided at the previous tick).
            loads: Normal load of each foot's ankle sensor (N), the odometry's weights.
            slipping: Stance feet that are sliding: they anchor nothing.
        """
        odo = self.odometry
        odometry = odo.update(
            gyro_in_imu, accel_in_imu, joint_positions, joint_velocities, stance, loads, slipping
        )
        rot = odo.rotation
        omega = odometry.angular_velocity_in_world
        omega_dot = _ZERO3 if self._omega_prev is None else (omega - self._omega_prev) / self._dt
        self._omega_prev = omega
        # Eq. 23 for the base origin (the lever arm from it to the IMU), then the CoM's
        # motion relative to the base.
        imu_acceleration_from_specific_force(
            odo.last_accel, rot @ odo.imu_rotation_in_base, self.gravity, out=self._acc_imu
        )
        com_acceleration_from_imu(
            self._acc_imu, omega, omega_dot, rot, odo.imu_in_base, _ZERO3, out=self._acc_com
        )
        com_rel = odo.com_from_base_in_world
        com_rel_velocity = odo.com_from_base_velocity_in_world.copy()
        if self._com_rel_velocity_prev is not None:
            self._acc_com += (com_rel_velocity - self._com_rel_velocity_prev) / self._dt
        self._com_rel_velocity_prev = com_rel_velocity
        acc = self._acc_com[:2]
        kf = self.filter
        self._ticks += 1
        if not self.started:
            if self._ticks <= self._settle_ticks:
                return odometry, odometry
            c = odometry.position_in_world + com_rel
            c_dot = odometry.linear_velocity_in_world + com_rel_velocity
            kf.set_state(np.concatenate((c[:2], c_dot[:2], acc)), self._p0)
            self.started = True
        else:
            np.subtract(acc, self._acc_prev, out=self._jerk)
            self._jerk /= self._dt  # Eq. 21
            if odo.anchored_feet:
                kf.update(self._jerk, (odometry.position_in_world + com_rel)[:2])
            else:
                kf.predict(self._jerk)
                self.predicted_ticks += 1
        self._acc_prev[:] = acc
        x = kf.x_view
        self.com_position[:] = x[0:2]
        self.com_velocity[:] = x[2:4]
        # Eqs. 39-40 in x and y; the height from the odometry.
        position = odometry.position_in_world.copy()
        velocity = odometry.linear_velocity_in_world.copy()
        position[:2] = x[0:2] - com_rel[:2]
        velocity[:2] = x[2:4] - com_rel_velocity[:2]
        self.base_velocity_in_world[:] = velocity
        if not odo.anchored_feet:  # the IMU carries the base; a foot anchors where it says
            odo.follow(position, velocity)
        return BaseState(position, odometry.quaternion_xyzw, velocity, omega), odometry
