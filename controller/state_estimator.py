r"""Base state from the robot's own sensors: IMU attitude and leg odometry.

Per tick, :meth:`BaseStateEstimator.update`:

1. **Attitude** (paper, section 4.3.1): the trunk IMU's rate gyro and accelerometer feed
   :class:`~slipwalk.estimation.attitude.AttitudeEstimator` (a Kalman filter for the gravity
   direction, then an EKF on the quaternion); the base attitude follows from the IMU's fixed
   mounting (Eq. 14). Roll and pitch are observed through gravity; yaw is the integrated gyro,
   offset by the known initial heading.
2. **Angular velocity**: the gyro minus the EKF's bias estimate, rotated into the world.
3. **Position** by leg odometry: a stance foot is assumed not to move; when a foot becomes a
   stance foot its sole position is anchored (on the floor, z = 0), and the base is placed so
   that the kinematics (joint encoders and the estimated attitude) put the stance soles on
   their anchors, averaged over the stance feet with their ankle loads as weights.
4. **Linear velocity**: the velocity that keeps the stance soles at rest,
   :math:`v_b = -(\omega \times r_{foot} + J_q \dot q)`, load-weighted and low-pass filtered
   (``velocity_time_constant``).

A sliding stance foot breaks the odometry's assumption: the estimate then drifts by the
slip, as a real robot's would, unless the caller names the stance feet that are slipping
(``slipping``, from the slip predictor): those stop anchoring the odometry, and a foot is
anchored anew where the estimate puts it once it is no longer named (the foot has come to
rest). Invalid readings (dropouts, NaN) are replaced by the last valid value of the same
element.

**Heading from the stance soles.** Nothing in the IMU observes yaw, so the gyro's bias
integrates into the heading (1 mrad/s: 3.4 deg a minute). A sole that sticks does not turn
either: when a foot is anchored, its yaw in the world (the estimated base rotation times the
kinematic sole rotation) is anchored with it, and while it stays anchored the difference
:math:`e = \psi_{anchor} - \psi_{sole}` (load-weighted over the anchored feet) is how far the
heading estimate has turned since. A yaw offset :math:`\delta` applied before the attitude
integrates :math:`\dot\delta = e / \tau` (``heading_time_constant``): a first-order loop,
so a constant gyro bias b leaves a heading error of :math:`b \tau` instead of
:math:`b t`. The heading is carried from stance to stance by the kinematics, like the
position: in double support it is handed from the old sole to the new one (the turn that the
standing sole measures is added to the new sole's estimated yaw), so the gyro's drift is not
frozen into each new anchor. The sole chain drifts by itself (0.23 deg a minute on the default
walk, where an unbiased gyro stays within 0.04 deg), so the correction is off by default. A
sole that turns while it is anchored (a torsional slide that nobody names as slipping) turns
the estimate with it.

With ``track_com``, the same kinematics also give the CoM relative to the base
(:attr:`BaseStateEstimator.com_from_base_in_world` and its velocity), which the paper's CoM
filter needs for Eqs. 23 and 39-40 (:mod:`slipwalk.controller.com_base_estimator`).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from slipwalk.controller.robot_model import RobotModel
from slipwalk.controller.sensor_checks_config import SensorChecksConfig
from slipwalk.controller.sensor_guard import SensorGuard
from slipwalk.controller.walker import BaseState
from slipwalk.core.feet import FOOT_NAMES
from slipwalk.estimation.attitude import AttitudeEstimator

__all__ = ["BaseStateEstimator"]

FloatArray = npt.NDArray[np.float64]


def _rot_z(yaw: float) -> FloatArray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class BaseStateEstimator:
    """Sensor-only base state (see the module docstring).

    Args:
        model: The controller's robot model (its pinocchio model is reused, with its own
            data).
        attitude: The IMU attitude estimator.
        imu_frame: Name of the IMU frame in the URDF.
        initial_base_position_in_world: Where the robot starts (m): the known start pose
            that defines the world frame, not a measurement in the loop.
        initial_yaw: Its heading (rad).
        dt: Tick period (s).
        velocity_time_constant: Low-pass time constant of the linear velocity (s).
        track_com: Also compute the CoM relative to the base every tick.
        sensor_checks: The IMU's spike gates, bridging and stuck check (``[sensor_checks]``;
            the robot stack passes its own); None: a lost sample is held, nothing else (a
            synthetic signal that repeats exactly is not a stuck sensor).

    Attributes:
        com_from_base_in_world: With ``track_com``, the CoM minus the base origin, world
            axes (m), at this tick's joints and attitude (the paper's ``-c_offset``).
        com_from_base_velocity_in_world: Its time derivative (m/s): the base's rotation and
            the joints' motion, the base's translation excluded.
    """

    def __init__(
        self,
        model: RobotModel,
        attitude: AttitudeEstimator,
        *,
        imu_frame: str = "imu",
        initial_base_position_in_world: Sequence[float],
        initial_yaw: float = 0.0,
        dt: float = 0.001,
        velocity_time_constant: float = 0.01,
        heading_time_constant: float = 0.0,
        track_com: bool = False,
        sensor_checks: SensorChecksConfig | None = None,
    ) -> None:
        self.model = model
        self.attitude = attitude
        self._pm = model.model
        self._data = self._pm.createData()
        if not self._pm.existFrame(imu_frame):
            raise ValueError(f"no frame named {imu_frame!r} in the robot model")
        q0 = pin.neutral(self._pm)
        pin.framesForwardKinematics(self._pm, self._data, q0)
        # IMU mounting in the base frame (fixed): A_I^b.
        self._rot_imu_in_base = self._data.oMf[self._pm.getFrameId(imu_frame)].rotation.copy()
        self._rot_yaw0 = _rot_z(initial_yaw)
        self._q = q0.copy()
        self._v = np.zeros(self._pm.nv)
        self._foot_ids = [model.frame_ids[f] for f in FOOT_NAMES]
        self.position = np.asarray(initial_base_position_in_world, dtype=np.float64).copy()
        self.velocity = np.zeros(3)
        self.rotation = self._rot_yaw0.copy()
        self.angular_velocity = np.zeros(3)
        self._anchors: dict[str, FloatArray] = {}
        self._anchor_yaws: dict[str, float] = {}
        #: Yaw offset (rad) applied before the attitude filter's rotation: the heading
        #: correction from the stance soles (0 with ``heading_time_constant`` = 0).
        self.heading_offset = 0.0
        self._heading_gain = dt / heading_time_constant if heading_time_constant > 0.0 else 0.0
        self._dt = dt
        self._alpha = 1.0 - math.exp(-dt / velocity_time_constant)
        self._initialized = False
        #: The trunk IMU's samples as the filters use them (held, and with ``sensor_checks``
        #: gated and checked).
        if sensor_checks is None:
            self.gyro_guard, self.accel_guard = SensorGuard(3), SensorGuard(3)
        else:
            c = sensor_checks
            self.gyro_guard = SensorGuard.from_checks(3, c, dt, c.gate_imu_gyro)
            self.accel_guard = SensorGuard.from_checks(3, c, dt, c.gate_imu_accelerometer)
        #: Ticks at which the gyro was invalid and the stance kinematics gave the rate.
        self.gyro_bridged_by_kinematics = 0
        self._quat = np.zeros(4)
        self.track_com = track_com
        self.com_from_base_in_world = np.zeros(3)
        self.com_from_base_velocity_in_world = np.zeros(3)
        #: Stance feet that anchored the position at the last update (0: dead reckoning).
        self.anchored_feet = 0
        #: IMU position in the base frame (m), fixed.
        self.imu_in_base = self._data.oMf[self._pm.getFrameId(imu_frame)].translation.copy()

    def follow(self, position_in_world: FloatArray, velocity_in_world: FloatArray) -> None:
        """Take the horizontal base position and velocity of another estimate (m, m/s):
        while no foot anchors the odometry, the next anchor is placed where it says."""
        self.position[:2] = position_in_world[:2]
        self.velocity[:2] = velocity_in_world[:2]

    @property
    def imu_rotation_in_base(self) -> FloatArray:
        """The IMU's fixed mounting, A_I^b (base <- IMU)."""
        return self._rot_imu_in_base

    @property
    def invalid_counts(self) -> dict[str, int]:
        """Ticks whose gyro or accelerometer sample had a non-finite element (held over)."""
        return {
            "imu_gyro": self.gyro_guard.invalid_count,
            "imu_accel": self.accel_guard.invalid_count,
        }

    @property
    def last_accel(self) -> FloatArray:
        """The accelerometer reading of the last update, IMU frame (m/s^2), NaN-free."""
        return self.accel_guard.value

    @property
    def anchors(self) -> dict[str, FloatArray]:
        """Where the odometry holds each anchored stance sole (world, m; z = 0): read only."""
        return self._anchors

    def update(
        self,
        gyro_in_imu: npt.ArrayLike,
        accel_in_imu: npt.ArrayLike,
        joint_positions: FloatArray,
        joint_velocities: FloatArray,
        stance: Sequence[str],
        loads: npt.ArrayLike,
        slipping: Collection[str] = (),
    ) -> BaseState:
        """Estimate the base state of this tick.

        Args:
            gyro_in_imu, accel_in_imu: Trunk IMU (rad/s, m/s^2), IMU frame.
            joint_positions, joint_velocities: Encoders (rad, rad/s), model joint order,
                already free of NaN.
            stance: Feet in contact (as the controller decided at the previous tick).
            loads: Normal load of each foot's ankle sensor (N), for the weights.
            slipping: Stance feet that must not anchor the odometry (they are sliding).
        """
        load = np.asarray(loads, dtype=np.float64).tolist()
        gyro = self.gyro_guard(gyro_in_imu)
        accel = self.accel_guard(accel_in_imu)
        if not self.gyro_guard.row_valid[0]:
            gyro = self._kinematic_gyro(joint_positions, joint_velocities, stance, slipping, gyro)
        self.attitude.update(gyro, accel)
        rot_yaw = (
            self._rot_yaw0
            if not self.heading_offset
            else _rot_z(self.heading_offset) @ self._rot_yaw0
        )
        rot_imu = rot_yaw @ self.attitude.rotation_matrix
        rot = rot_imu @ self._rot_imu_in_base.T
        self.rotation = rot
        omega_world = rot_imu @ (gyro - self.attitude.ekf.gyro_bias_view)
        self.angular_velocity = omega_world
        omega_base = rot.T @ omega_world

        # Kinematics relative to the base (base at the origin, identity orientation).
        q, v = self._q, self._v
        q[self.model.joint_q_select] = joint_positions
        v[3:6] = omega_base  # (v[:3], the base's linear velocity, stays 0)
        v[self.model.joint_v_select] = joint_velocities
        pm, data = self._pm, self._data
        pin.forwardKinematics(pm, data, q, v)
        if self.track_com:
            pin.centerOfMass(pm, data, pin.KinematicLevel.VELOCITY, False)
            np.matmul(rot, data.com[0], out=self.com_from_base_in_world)
            np.matmul(rot, data.vcom[0], out=self.com_from_base_velocity_in_world)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        weights, positions, velocities = [], [], []
        soles: dict[str, tuple[float, FloatArray]] = {}  # the heading's inputs
        for i, foot in enumerate(FOOT_NAMES):
            if foot not in stance or foot in slipping:
                self._anchors.pop(foot, None)
                self._anchor_yaws.pop(foot, None)
                continue
            fid = self._foot_ids[i]
            placement = pin.updateFramePlacement(pm, data, fid)
            p_rel = rot @ placement.translation
            # Velocity of the sole with the base's linear velocity at zero, world axes.
            v_rel = rot @ pin.getFrameVelocity(pm, data, fid, lwa).linear
            if foot not in self._anchors:
                # A new stance sole is anchored where the estimate puts it, on the floor.
                anchor = self.position + p_rel
                anchor[2] = 0.0
                self._anchors[foot] = anchor
            weights.append(max(load[i], 1.0))
            positions.append(self._anchors[foot] - p_rel)
            velocities.append(-v_rel)
            if self._heading_gain:
                soles[foot] = (weights[-1], rot @ placement.rotation)
        if soles:
            self._correct_heading(soles)
        self.anchored_feet = len(weights)
        if weights:
            w = np.asarray(weights) / sum(weights)
            if not self._initialized:
                # The start pose fixes x, y and heading; the height comes from the soles.
                self.position[2] = float(w @ np.asarray(positions)[:, 2])
                self._initialized = True
            else:
                self.position = w @ np.asarray(positions)
            # v += alpha (v_feet - v), element by element on Python floats
            alpha = self._alpha
            self.velocity[:] = [
                v0 + alpha * (v1 - v0)
                for v0, v1 in zip(
                    self.velocity.tolist(), (w @ np.asarray(velocities)).tolist(), strict=True
                )
            ]
        else:
            self.position = self.position + self.velocity * self._dt
        quat = pin.Quaternion(rot)
        self._quat[:] = (quat.x, quat.y, quat.z, quat.w)
        return BaseState(
            self.position.copy(), self._quat.copy(), self.velocity.copy(), omega_world.copy()
        )

    def _kinematic_gyro(
        self,
        joint_positions: FloatArray,
        joint_velocities: FloatArray,
        stance: Sequence[str],
        slipping: Collection[str],
        held: FloatArray,
    ) -> FloatArray:
        """The rate gyro's stand-in while it is invalid (stuck, or lost beyond
        ``bridge_time``): the trunk's angular velocity that keeps the anchored stance soles
        from turning, in the IMU frame, plus the EKF's bias estimate (which the filter
        subtracts again). Without an anchored sole, the held sample."""
        feet = [f for f in FOOT_NAMES if f in stance and f not in slipping and f in self._anchors]
        if not feet:
            return held
        q, v = self._q, self._v
        q[self.model.joint_q_select] = joint_positions
        v[:6] = 0.0
        v[self.model.joint_v_select] = joint_velocities
        pm, data = self._pm, self._data
        pin.forwardKinematics(pm, data, q, v)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        # A sole that does not turn: omega_base + omega_sole_relative = 0 (base axes).
        omega_rel = np.mean(
            [
                pin.getFrameVelocity(pm, data, self._foot_ids[FOOT_NAMES.index(f)], lwa).angular
                for f in feet
            ],
            axis=0,
        )
        self.gyro_bridged_by_kinematics += 1
        bias = self.attitude.ekf.gyro_bias_view
        return np.asarray(self._rot_imu_in_base.T @ (-omega_rel) + bias, dtype=np.float64)

    def _correct_heading(self, soles: dict[str, tuple[float, FloatArray]]) -> None:
        """One step of the heading loop (module docstring) from the anchored stance soles:
        ``soles`` maps each to its load weight and its rotation in the world as estimated.

        A newly anchored sole takes the heading the soles already anchored carry (their
        turn, added to its estimated yaw), not the estimate's: in double support the
        kinematics hand the heading from the old sole to the new one, so the gyro's drift is
        not frozen into each new anchor.
        """
        turns: dict[str, float] = {}
        for foot, (_, r_sole) in soles.items():
            if foot in self._anchor_yaws:
                turn = self._anchor_yaws[foot] - math.atan2(r_sole[1, 0], r_sole[0, 0])
                turns[foot] = math.atan2(math.sin(turn), math.cos(turn))
        carried = _weighted_mean(turns, soles) if turns else 0.0
        for foot, (_, r_sole) in soles.items():
            if foot not in turns:
                self._anchor_yaws[foot] = math.atan2(r_sole[1, 0], r_sole[0, 0]) + carried
                turns[foot] = carried
        self.heading_offset += self._heading_gain * _weighted_mean(turns, soles)


def _weighted_mean(values: dict[str, float], soles: dict[str, tuple[float, FloatArray]]) -> float:
    total = sum(soles[foot][0] for foot in values)
    return sum(soles[foot][0] * value for foot, value in values.items()) / total
