"""The robot's software as one object: a sensor reading in, joint torques out.

:class:`RobotStack` is everything that runs on the robot, in the order of a control tick:

1. :meth:`RobotStack.observe`: the inputs' validity holds (a dropout is replaced by the last
   finite value), the base state (IMU attitude and leg odometry,
   :class:`~slipwalk.controller.state_estimator.BaseStateEstimator`; with
   ``controller.base_state = "com_filter"`` or ``controller.log_com_filter`` the paper's CoM
   filter on them, :class:`~slipwalk.controller.com_base_estimator.ComBaseEstimator`), then one
   slip predictor per foot (Hashlamon et al. 2015, sections 4-5) on the ankle force/torque
   sensor, the foot accelerometer and (``sole_force`` detector) the sole sensors, or on
   section 4.3's forces from the dynamic model. The predictors' view of each foot is in
   :attr:`RobotStack.estimates`.
2. :meth:`RobotStack.act`: the :class:`~slipwalk.controller.walker.Walker` (with its slip
   reactions) on the inputs, the base state and the estimates: the torques.

:meth:`RobotStack.step` does both. The stack knows nothing of a simulator or of the truth:
a caller may replace the base state (``observe(reading, base_override=...)``) or edit
:attr:`~RobotStack.estimates` between the two halves, which is how the simulation injects
its ground truth for development and the oracle. It reads the sensors through
:class:`RobotReading`, the seam through which a real robot, or another simulator, drives it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np
import numpy.typing as npt

from slipwalk.controller.com_base_estimator import ComBaseEstimator
from slipwalk.controller.config import ControllerConfig
from slipwalk.controller.footsteps import Footstep
from slipwalk.controller.gait_config import GaitConfig
from slipwalk.controller.reactions import FootEstimate, SlipReactions
from slipwalk.controller.reactions_config import ReactionsConfig
from slipwalk.controller.robot_model import RobotModel
from slipwalk.controller.sensor_checks_config import SensorChecksConfig
from slipwalk.controller.sensor_guard import SensorGuard
from slipwalk.controller.sole_wrench import ankle_wrench_from_soles, sole_lever_arms
from slipwalk.controller.state_estimator import BaseStateEstimator
from slipwalk.controller.walker import BaseState, Walker, WalkerOutput
from slipwalk.core.feet import FOOT_NAMES, Side
from slipwalk.estimation.attitude import AttitudeEstimator
from slipwalk.estimation.config import EstimatorConfig
from slipwalk.estimation.contact_force_model import ContactForceModel
from slipwalk.estimation.lipm import com_acceleration_from_imu, imu_acceleration_from_specific_force
from slipwalk.estimation.slip_predictor import FootSlipPredictor
from slipwalk.estimation.state_config import AttitudeConfig, ComEstimatorConfig
from slipwalk.estimation.torsion import centre_of_pressure, corner_torsion_radius

__all__ = ["ControlInputs", "RobotReading", "RobotSpec", "RobotStack"]

FloatArray = npt.NDArray[np.float64]
_ZERO3 = np.zeros(3)
_TENDS_TO_SLIP = 1  # FootEstimate.state


class RobotReading(Protocol):
    """What the stack reads of the robot's sensors each tick (the fields of
    ``slipwalk.sim.readings.SensorReading``; a real robot's driver provides the same)."""

    @property
    def time(self) -> float: ...  # s
    @property
    def joint_positions(self) -> FloatArray: ...  # rad, the model's joint order
    @property
    def joint_velocities(self) -> FloatArray: ...  # rad/s
    @property
    def ankle_wrench_in_foot(self) -> FloatArray: ...  # (2, 6): the foot's wrench on the leg
    @property
    def foot_specific_force_in_foot(self) -> FloatArray: ...  # (2, 3) m/s^2, sole frames
    @property
    def sole_forces_in_foot(self) -> FloatArray: ...  # (2, n, 3) N, the floor's on the sole
    @property
    def imu_angular_velocity_in_imu(self) -> FloatArray: ...  # rad/s
    @property
    def imu_specific_force_in_imu(self) -> FloatArray: ...  # m/s^2


@dataclass(frozen=True)
class RobotSpec:
    """What the stack knows of the robot beyond its rigid-body model.

    Attributes:
        imu_link: The trunk IMU's frame in the model.
        foot_masses: Mass below each ankle F/T sensor, (left, right) (kg): m_f of Eq. 4.
        ankle_in_foot: The ankle F/T sensor's point in each sole frame (m).
        standing_joint_positions: The posture reference (rad), the model's joint order.
        sole_points_in_foot: The sole force sensors' points (x, y) in the sole frame (m), in
            the order of the reading's ``sole_forces_in_foot``; empty: the stack does not
            know them, and an ankle sensor that fails has no stand-in.
    """

    imu_link: str
    foot_masses: tuple[float, float]
    ankle_in_foot: tuple[tuple[float, float, float], tuple[float, float, float]]
    standing_joint_positions: tuple[float, ...]
    sole_points_in_foot: tuple[tuple[float, float], ...] = ()


@dataclass
class ControlInputs:
    """The sensor readings as the controller uses them: dropouts replaced by the last valid
    value (the walker's :class:`~slipwalk.controller.walker.WalkerReading`)."""

    time: float
    joint_positions: FloatArray
    joint_velocities: FloatArray
    ankle_wrench_in_foot: FloatArray


class RobotStack:
    """Base state estimation, slip prediction, reactions and the walker (module docstring).

    Args:
        model: The robot's rigid-body model (its joint order is every joint vector's).
        robot: What the stack knows of the robot beyond the model.
        reading: The first reading (the walk starts from it: the feet where the model puts
            them, the CoM's initial position).
        estimator: ``[estimator]``, the slip predictor.
        attitude: ``[attitude]``, the IMU attitude filter.
        com_estimator: ``[com_estimator]``, the CoM filter (when it runs).
        gait: ``[gait]``.
        controller: ``[controller]``.
        reactions: ``[reactions]``, or None for a walker without slip reactions.
        dt: The control period (s).
        gravity: (m/s^2).
        initial_base_xy: The base's initial horizontal position (m) for the odometry.
        initial_yaw: Its initial heading (rad).
        base_override: The base state of the first tick instead of the estimate's.
        sensor_checks: ``[sensor_checks]``, the guards of every sensor channel.
        startup_readings: More readings of the robot at rest, in the state of ``reading``:
            they confirm its encoders and joint velocities (:meth:`SensorGuard.start`), so
            that a spike in the first sample does not plan the walk from a wrong stance.
    """

    def __init__(
        self,
        model: RobotModel,
        robot: RobotSpec,
        reading: RobotReading,
        *,
        estimator: EstimatorConfig,
        attitude: AttitudeConfig,
        com_estimator: ComEstimatorConfig,
        gait: GaitConfig,
        controller: ControllerConfig,
        reactions: ReactionsConfig | None,
        dt: float,
        gravity: float,
        initial_base_xy: tuple[float, float] = (0.0, 0.0),
        initial_yaw: float = 0.0,
        base_override: BaseState | None = None,
        sensor_checks: SensorChecksConfig | None = None,
        startup_readings: Sequence[RobotReading] = (),
    ) -> None:
        self.model = model
        n_joints = len(robot.standing_joint_positions)
        checks = sensor_checks or SensorChecksConfig()
        self._jq = SensorGuard.from_checks(n_joints, checks, dt, checks.gate_joint_position)
        self._jv = SensorGuard.from_checks(
            n_joints,
            checks,
            dt,
            checks.gate_joint_velocity,
            prediction_gate=checks.gate_joint_velocity_vs_encoders,
        )
        force, moment = checks.gate_ankle_force, checks.gate_ankle_moment
        self._wrench = SensorGuard.from_checks(
            (2, 6), checks, dt, (force, force, force, moment, moment, moment)
        )
        self._foot_accel = SensorGuard.from_checks(
            (2, 3), checks, dt, checks.gate_foot_accelerometer
        )
        n_points = np.shape(reading.sole_forces_in_foot)[1]
        self._sole = SensorGuard.from_checks((2, 3 * n_points), checks, dt, checks.gate_sole_force)
        self._dt = dt
        self._q_bridge: FloatArray | None = None
        self._q_prev: list[float] | None = None
        self._q_fresh = False
        self._inv_dt = 1.0 / dt
        #: Ticks at which the encoders were invalid and their velocities carried them.
        self.joints_bridged_by_velocity = 0
        #: Ticks at which the joint velocities were invalid and the encoders' difference
        #: stood in.
        self.velocities_from_encoders = 0
        #: Ticks at which a foot's ankle sensor was invalid and its sole sensors stood in.
        self.ankle_from_soles = 0
        #: Per foot: no valid sensor gives its force this tick (the predictor skips it).
        self.force_unknown = np.zeros(2, dtype=bool)
        self._any_unknown = False
        points = robot.sole_points_in_foot
        if points and len(points) != n_points:
            raise ValueError(
                f"robot.sole_points_in_foot has {len(points)} points, the reading {n_points}"
            )
        # Lever arms from the ankle point to each sole sensor, per foot (sole frame, m).
        self._sole_arms = (
            [sole_lever_arms(points, a) for a in robot.ankle_in_foot] if points else None
        )
        self.reading = reading
        if startup_readings:
            self._jq.start(reading.joint_positions, [r.joint_positions for r in startup_readings])
            self._jv.start(reading.joint_velocities, [r.joint_velocities for r in startup_readings])
        self.inputs = self._inputs(reading)
        x0, y0 = initial_base_xy
        self.base_state = controller.base_state
        self.slip_aware_odometry = controller.slip_aware_odometry
        self.com_filter_on = self.base_state == "com_filter" or controller.log_com_filter
        self.estimator = BaseStateEstimator(
            model,
            AttitudeEstimator.from_config(attitude),
            imu_frame=robot.imu_link,
            initial_base_position_in_world=(x0, y0, 0.0),
            initial_yaw=initial_yaw,
            dt=dt,
            heading_time_constant=controller.heading_time_constant,
            track_com=self.com_filter_on,
            sensor_checks=checks,
        )
        self._gravity = gravity
        self._dt = dt
        self._omega_prev: FloatArray | None = None
        #: The base origin's acceleration in the world from the trunk IMU (m/s^2): Eq. 23
        #: with the lever arm from the base origin to the IMU, the angular acceleration the
        #: difference of the odometry's angular velocity (zero at the first tick). Updated
        #: each tick only while ``track_base_acceleration`` (set when section 4.3 measures
        #: the base acceleration; a caller that reads it sets it too).
        self.base_acceleration_in_world = np.zeros(3)
        self.track_base_acceleration = (
            estimator.force_source == "dynamic_model" and estimator.model_base_acceleration == "imu"
        )
        self.com_estimator = (
            ComBaseEstimator(self.estimator, com_estimator, gravity=gravity)
            if self.com_filter_on
            else None
        )
        self.stance: tuple[str, ...] = FOOT_NAMES
        self.predictors: list[FootSlipPredictor] = []
        base = self._base(base_override)
        q, v = model.pack_state(
            base.position_in_world,
            base.quaternion_xyzw,
            base.linear_velocity_in_world,
            base.angular_velocity_in_world,
            self.inputs.joint_positions,
            self.inputs.joint_velocities,
        )
        model.update(q, v)
        feet = []
        for foot in FOOT_NAMES:
            terms = model.frames[foot]
            p = terms.position_in_world
            yaw = math.atan2(terms.rotation_to_world[1, 0], terms.rotation_to_world[0, 0])
            side: Side = "left" if foot == "left" else "right"
            feet.append(Footstep(side, float(p[0]), float(p[1]), yaw))
        ankle_height = abs(robot.ankle_in_foot[0][2])  # m, the F/T sensor above the sole
        self.walker = Walker(
            model,
            gait,
            controller,
            feet[0],
            feet[1],
            robot.standing_joint_positions,
            ankle_height=ankle_height,
            initial_com_in_world=model.com[:2].copy(),
        )
        self.predictors = [
            FootSlipPredictor(replace(estimator, foot_mass=robot.foot_masses[i], sample_period=dt))
            for i in range(2)
        ]
        self._sole_detector = self.predictors[0].needs_sole_force
        # The sole's torsion needs the ankle sensor's moments (the model's wrenches have none).
        self._torsion = estimator.torsion_radius > 0.0 and estimator.force_source == "ankle"
        self._ankle_height = ankle_height
        # torsion_radius_model = "sole_corners": each sample's radius from its centre of
        # pressure on the sole's corners (relative to the sole centre: the ankle point's
        # offset in the sole frame added).
        self._sole_half_size = (
            (0.5 * model.sole_length, 0.5 * model.sole_width)
            if estimator.torsion_radius_model == "sole_corners"
            else None
        )
        self._ankle_xy_in_sole = [(a[0], a[1]) for a in robot.ankle_in_foot]
        # Section 4.3: F_t and F_N from the floating-base model instead of the ankle sensor.
        self._force_model = (
            ContactForceModel(
                model.model,
                dt,
                estimator.model_force_cutoff,
                measured_base_acceleration=estimator.model_base_acceleration == "imu",
            )
            if estimator.force_source == "dynamic_model"
            else None
        )
        self._contact_threshold = estimator.contact_threshold
        #: The (2, 6) ankle wrenches the predictors got this tick (foot frame, the foot's
        #: wrench on the leg): the sensor's, or the model's with force_source = dynamic_model.
        self.predictor_wrenches = np.zeros((2, 6))
        if reactions is not None:
            self.walker.reactions = SlipReactions(
                reactions, self.walker.pattern, gait.mu_nominal, dt
            )
        #: The predictors' view of each foot, what the reactions act on; written by
        #: :meth:`observe`, and a caller may overwrite it before :meth:`act`.
        self.estimates = {
            foot: FootEstimate(0, False, gait.mu_nominal, gait.mu_nominal) for foot in FOOT_NAMES
        }
        #: Wall time (us) of the last tick: the inputs and the base state, the slip
        #: predictors, and the whole of :meth:`observe` and :meth:`act`, for profiling.
        self.base_us = self.predictor_us = self.control_us = 0.0
        self._t_observe = 0.0
        self.output: WalkerOutput | None = None

    # -- the tick ------------------------------------------------------------------------

    def observe(self, reading: RobotReading, base_override: BaseState | None = None) -> None:
        """The first half of a tick: inputs, base state and slip predictors on ``reading``.

        Args:
            reading: This tick's sensors.
            base_override: A base state for the walker instead of the estimate's (the
                estimators still run).
        """
        t0 = time.perf_counter()
        self.reading = reading
        self.inputs = self._inputs(reading)
        self._base(base_override)
        t_base = time.perf_counter()
        self._predict()
        t1 = time.perf_counter()
        self.base_us = (t_base - t0) * 1e6
        self.predictor_us = (t1 - t_base) * 1e6
        self._t_observe = t1 - t0

    def act(self) -> WalkerOutput:
        """The second half of a tick: the walker on this tick's inputs, base and estimates."""
        t0 = time.perf_counter()
        out = self.walker.step(self.inputs, self.base, estimates=self.estimates)
        self.stance = out.stance
        self.output = out
        self.control_us = (self._t_observe + time.perf_counter() - t0) * 1e6
        return out

    def step(self, reading: RobotReading) -> WalkerOutput:
        """One control tick: :meth:`observe`, then :meth:`act`."""
        self.observe(reading)
        return self.act()

    # -- inside the tick -----------------------------------------------------------------

    def _inputs(self, reading: RobotReading) -> ControlInputs:
        """Every sensor channel through its guard; an invalid encoder group carried by the
        velocities, invalid velocities by the encoders' difference, an invalid ankle sensor
        replaced by its sole sensors' wrench (or zeros: unknown)."""
        jq = self._jq(reading.joint_positions)
        # The velocities are gated against the encoders' difference while the encoders are
        # valid (a joint's velocity is that difference over the tick, give or take the noise).
        # Only from two new encoder samples one tick apart: an encoder slower than the tick
        # holds its sample, and a held or bridged value says nothing of the velocity.
        q_now = jq.tolist()
        q_prev, self._q_prev = self._q_prev, q_now
        fresh = self._jq.all_valid and self._jq.flags == 0 and q_now != q_prev
        predicted = None
        if fresh and self._q_fresh and q_prev is not None:
            rate = self._inv_dt
            predicted = [(a - b) * rate for a, b in zip(q_now, q_prev, strict=True)]
        self._q_fresh = fresh
        jv = self._jv(reading.joint_velocities, predicted)
        if not self._jv.all_valid and predicted is not None:
            # The velocities are stuck or lost beyond bridge_time: the encoders' difference.
            jv = np.asarray(predicted, dtype=np.float64)
            self.velocities_from_encoders += 1
        if not self._jq.all_valid:
            jq = self._bridge_joints(jq, jv)
        elif self._q_bridge is not None:
            self._q_bridge = None
        wrench = self._wrench(reading.ankle_wrench_in_foot)
        self.foot_accel = self._foot_accel(reading.foot_specific_force_in_foot)
        self.sole_forces = self._sole(np.reshape(reading.sole_forces_in_foot, (2, -1)))
        if self._any_unknown:
            self.force_unknown[:] = False
        if not self._wrench.all_valid:
            wrench = self._ankle_stand_in(wrench)
        self._any_unknown = bool(self.force_unknown.any())
        return ControlInputs(reading.time, jq, jv, wrench)

    def _bridge_joints(self, held: FloatArray, velocities: FloatArray) -> FloatArray:
        """The encoders are stuck or lost beyond ``bridge_time``: their positions integrated
        from the velocities, from the last value they gave (the joints' own odometry)."""
        if self._q_bridge is None:
            self._q_bridge = held.copy()
        if self._jv.all_valid:
            self._q_bridge += velocities * self._dt
        self.joints_bridged_by_velocity += 1
        return self._q_bridge

    def _ankle_stand_in(self, held: FloatArray) -> FloatArray:
        """The ankle wrenches with each invalid sensor's row replaced by what its foot's sole
        sensors measure, taken to the ankle point (a massless foot: the floor's force on the
        sole is the foot's force on the leg, its moment about the ankle the sum of the lever
        arms' moments), or by zeros where those are invalid too: no load known, the walker
        takes the contact from the plan's timing, and the foot is unknown to the slip
        predictor (:attr:`force_unknown`)."""
        out = held.copy()
        for i in range(2):
            if self._wrench.row_valid[i]:
                continue
            if self._sole_arms is not None and self._sole.row_valid[i]:
                out[i] = ankle_wrench_from_soles(self.sole_forces[i], self._sole_arms[i])
                self.ankle_from_soles += 1
            else:
                out[i] = 0.0
                self.force_unknown[i] = True
        return out

    def _base(self, base_override: BaseState | None) -> BaseState:
        """The odometry, and the CoM filter when it runs, on this tick's sensors; sets and
        returns the base state ``controller.base_state`` names (or ``base_override``). With
        ``controller.slip_aware_odometry``, the stance feet whose slip detector fired at the
        previous tick do not anchor the odometry (no predictor has run yet at the first call:
        nothing is excluded)."""
        r = self.reading
        slipping = (
            tuple(
                foot
                for foot, p in zip(FOOT_NAMES, self.predictors, strict=False)
                if p.slip_detected
            )
            if self.slip_aware_odometry
            else ()
        )
        sensors = (
            r.imu_angular_velocity_in_imu,
            r.imu_specific_force_in_imu,
            self.inputs.joint_positions,
            self.inputs.joint_velocities,
            self.stance,
            self.inputs.ankle_wrench_in_foot[:, 2],
            slipping,
        )
        if self.com_estimator is not None:
            com_filter, odometry = self.com_estimator.update(*sensors)
        else:
            odometry = self.estimator.update(*sensors)
            com_filter = odometry
        if base_override is not None:
            base = base_override
        elif self.base_state == "com_filter":
            base = com_filter
        else:
            base = odometry
        self.base = base
        if self.track_base_acceleration:
            self._base_acceleration(odometry)
        return base

    def _base_acceleration(self, odometry: BaseState) -> None:
        odo = self.estimator
        omega = odometry.angular_velocity_in_world
        omega_dot = _ZERO3 if self._omega_prev is None else (omega - self._omega_prev) / self._dt
        self._omega_prev = np.array(omega, dtype=float)
        acc_imu = imu_acceleration_from_specific_force(
            odo.last_accel, odo.rotation @ odo.imu_rotation_in_base, self._gravity
        )
        com_acceleration_from_imu(
            acc_imu,
            omega,
            omega_dot,
            odo.rotation,
            odo.imu_in_base,
            _ZERO3,
            out=self.base_acceleration_in_world,
        )

    def _predict(self) -> None:
        """The paper's slip predictor on each foot's ankle F/T and accelerometer, and with
        the ``sole_force`` detector (section 4.2) its sole contact-force sensors; the
        estimates from them.

        The ankle sensor reports the foot's wrench on the leg; the predictor takes the
        force applied to the foot (the paper's F_t), so the tangential signs flip. The sole
        sensors report the floor's force on the sole; the paper's friction force
        F_f = F_t - m_f p'' (Eq. 5) is the opposite of their tangential sum.
        """
        ankle = self.inputs.ankle_wrench_in_foot
        if self._force_model is not None:
            ankle = self._model_wrenches()
        elif self._any_unknown:
            ankle = ankle.copy()
            ankle[self.force_unknown] = np.nan
        self.predictor_wrenches = ankle
        # Python floats (the same arithmetic as on NumPy scalars, without their cost).
        wrenches = ankle.tolist()
        accels = self.foot_accel.tolist()
        for i, p in enumerate(self.predictors):
            w = wrenches[i]
            a = accels[i]
            torsion, rho = 0.0, math.nan
            if self._torsion:
                px, py = centre_of_pressure(w[0], w[1], w[2], w[3], w[4], self._ankle_height)
                if math.isfinite(px) and math.isfinite(py):
                    # slipwalk.estimation.torsion.sole_torsion, written out
                    torsion = w[5] - px * w[1] + py * w[0]
                    if self._sole_half_size is not None:
                        ox, oy = self._ankle_xy_in_sole[i]
                        rho = corner_torsion_radius(px + ox, py + oy, *self._sole_half_size)
            if self._sole_detector:
                sole = self.sole_forces[i].reshape(-1, 3)
                p.update(
                    -w[0],
                    -w[1],
                    w[2],
                    a[0],
                    a[1],
                    -float(sole[:, 0].sum()),
                    -float(sole[:, 1].sum()),
                    torsion,
                    rho,
                )
            else:
                p.update(-w[0], -w[1], w[2], a[0], a[1], mz=torsion, rho=rho)
            e = self.estimates[FOOT_NAMES[i]]
            # A foot whose force no sensor gives (its ankle sensor and its sole sensors
            # invalid) is unknown, not sticking: tends to slip, for the reactions.
            e.state = p.state if math.isfinite(w[2]) else max(p.state, _TENDS_TO_SLIP)
            e.slip_detected = p.slip_detected
            e.mu_c = min(axis.f_c for axis in p.axes)
            e.mu_suf = min(axis.f_suf for axis in p.axes)

    def _model_wrenches(self) -> FloatArray:
        """Section 4.3's stand-in for the ankle sensors: the net contact force of the
        floating-base model (Eqs. 10-13 through Eq. 50), shared equally by the feet whose sole
        sensors carry more than the contact threshold (the paper's J-dagger), in each foot's
        frame and in the ankle sensor's sign convention (the foot's force on the leg).

        It uses the controller's model as the last tick left it (the estimated state and its
        M, h), one tick old, a delay small against the filter's 1 / lambda.
        """
        force_model = self._force_model
        if force_model is None:
            raise RuntimeError("estimator.force_source is not dynamic_model")
        m = self.model
        net = force_model.update_from_terms(
            m.q, m.M[:3], m.h[:3], m.v, self.base_acceleration_in_world
        )
        sole_load = self.reading.sole_forces_in_foot[:, :, 2].sum(axis=1)
        if not np.isfinite(sole_load).all():  # a dropout: count the points that report
            sole_load = np.nan_to_num(self.reading.sole_forces_in_foot[:, :, 2]).sum(axis=1)
        loaded = sole_load >= self._contact_threshold
        out = np.zeros((2, 6))
        n = int(np.count_nonzero(loaded))
        for i, foot in enumerate(FOOT_NAMES):
            if n and loaded[i]:
                force_in_foot = m.frames[foot].rotation_to_world.T @ (net / n)
                # The floor's force on the foot = the foot's force on the leg (massless foot).
                out[i, :3] = force_in_foot
        return out

    def invalid_samples(self) -> dict[str, int]:
        """Per sensor channel, the ticks whose sample had a non-finite element (a dropout or a
        spike to NaN), held at the last accepted value (:meth:`sensor_faults` has every
        counter); ``left.predictor`` and ``right.predictor`` count the samples each slip
        predictor skipped (a non-finite input, or a normal force below
        ``estimator.min_normal_force``, which no loaded or hanging foot gives)."""
        counts = {
            "joint_positions": self._jq.invalid_count,
            "joint_velocities": self._jv.invalid_count,
            "ankle_wrench": self._wrench.invalid_count,
            **self.estimator.invalid_counts,
        }
        for foot, p in zip(FOOT_NAMES, self.predictors, strict=False):
            counts[f"{foot}.predictor"] = p.invalid_count
        return counts

    #: The channels of :meth:`sensor_flags`, in order.
    SENSOR_CHANNELS = (
        "joint_position",
        "joint_velocity",
        "ankle_ft",
        "foot_accelerometer",
        "sole_force",
        "imu_gyro",
        "imu_accelerometer",
    )

    def sensor_flags(self) -> list[int]:
        """This tick's faults per channel (:attr:`SENSOR_CHANNELS`), as the bits of
        :attr:`SensorGuard.flags <slipwalk.controller.sensor_guard.SensorGuard.flags>`."""
        est = self.estimator
        return [
            self._jq.flags,
            self._jv.flags,
            self._wrench.flags,
            self._foot_accel.flags,
            self._sole.flags,
            est.gyro_guard.flags,
            est.accel_guard.flags,
        ]

    def sensor_faults(self) -> dict[str, dict[str, int]]:
        """Per sensor channel, the ticks counted by its
        :class:`~slipwalk.controller.sensor_guard.SensorGuard` (``invalid``, ``gated``,
        ``bridged``, ``stuck``), and under ``stand_ins`` the ticks at which another sensor
        carried an invalid one (the encoders by their velocities and the velocities by the
        encoders' difference, the gyro by the stance kinematics, an ankle F/T sensor by its
        sole sensors)."""
        est = self.estimator
        return {
            "joint_position": self._jq.counts,
            "joint_velocity": self._jv.counts,
            "ankle_ft": self._wrench.counts,
            "foot_accelerometer": self._foot_accel.counts,
            "sole_force": self._sole.counts,
            "imu_gyro": est.gyro_guard.counts,
            "imu_accelerometer": est.accel_guard.counts,
            "stand_ins": {
                "joint_position_from_velocity": self.joints_bridged_by_velocity,
                "joint_velocity_from_encoders": self.velocities_from_encoders,
                "imu_gyro_from_kinematics": est.gyro_bridged_by_kinematics,
                "ankle_ft_from_soles": self.ankle_from_soles,
            },
        }
