"""One closed-loop walk: the simulator, the robot's estimators and the walker, tick by tick.

:class:`ClosedLoop` owns a :class:`~slipwalk.sim.world.World` and everything that runs on the robot:
the base state estimators (IMU attitude and leg odometry, and with ``controller.base_state =
"com_filter"`` or ``controller.log_com_filter`` the paper's CoM filter on them,
:class:`~slipwalk.controller.com_base_estimator.ComBaseEstimator`, logged beside it;
``controller.base_state`` says which the controller gets, or the simulator's truth with
``"ground_truth"``), one slip predictor per foot and the
:class:`~slipwalk.controller.walker.Walker`. :meth:`ClosedLoop.tick` runs one control tick on the
sensor readings, then one physics step, and returns both sides for logging. Ground truth
never reaches the controller, except where the closed loop injects it on purpose: the
``ground_truth`` base option (development) and, in ``oracle`` mode, the truth as the
reactions' estimate source (:class:`~slipwalk.oracle.OracleEstimates`).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pybullet as pb

from slipwalk.controller.com_base_estimator import ComBaseEstimator
from slipwalk.controller.footsteps import Footstep, Side
from slipwalk.controller.reactions import FootEstimate, SlipReactions
from slipwalk.controller.robot_model import FOOT_NAMES, RobotModel
from slipwalk.controller.state_estimator import BaseStateEstimator, HoldLastValid
from slipwalk.controller.walker import BaseState, Walker, WalkerOutput
from slipwalk.core.errors import UserError
from slipwalk.estimation.attitude import AttitudeEstimator
from slipwalk.estimation.contact_force_model import ContactForceModel
from slipwalk.estimation.lipm import com_acceleration_from_imu, imu_acceleration_from_specific_force
from slipwalk.estimation.slip_predictor import FootSlipPredictor
from slipwalk.estimation.torsion import centre_of_pressure, corner_torsion_radius
from slipwalk.oracle import OracleEstimates
from slipwalk.settings import Settings
from slipwalk.sim.readings import GroundTruth, SensorReading
from slipwalk.sim.robot import RobotDescription
from slipwalk.sim.world import World

__all__ = ["ClosedLoop", "ControlInputs", "pack_true_state", "perturb_masses", "robot_model_of"]

logger = logging.getLogger(__name__)
FloatArray = npt.NDArray[np.float64]
_ZERO3 = np.zeros(3)


@dataclass
class ControlInputs:
    """The sensor readings as the controller uses them: dropouts replaced by the last valid
    value (the walker's :class:`~slipwalk.controller.walker.WalkerReading`)."""

    time: float
    joint_positions: FloatArray
    joint_velocities: FloatArray
    ankle_wrench_in_foot: FloatArray


def perturb_masses(world: World, relative_std: float, rng: np.random.Generator) -> FloatArray:
    """Scale the mass and inertia of every simulated link by ``1 + N(0, relative_std)``.

    The controller keeps the nominal model: this is the model error of the acceptance tests.
    Returns the factors applied (base first, then the links in PyBullet order).
    """
    cid, body = world.client, world.body
    n = pb.getNumJoints(body, physicsClientId=cid)
    factors = np.clip(1.0 + relative_std * rng.standard_normal(n + 1), 0.5, 1.5)
    for link in range(-1, n):
        info = pb.getDynamicsInfo(body, link, physicsClientId=cid)
        mass, inertia = info[0], info[2]
        if mass <= 0.0:
            continue
        f = float(factors[link + 1])
        pb.changeDynamics(
            body,
            link,
            mass=mass * f,
            localInertiaDiagonal=[i * f for i in inertia],
            physicsClientId=cid,
        )
    return factors


def robot_model_of(description: RobotDescription) -> RobotModel:
    """The controller's rigid-body model of the simulated robot (its nominal URDF)."""
    d = description
    return RobotModel(
        str(d.urdf_path),
        d.joint_names,
        sole_length=d.sole_size[0],
        sole_width=d.sole_size[1],
        torque_limits=d.torque_limits,
    )


def pack_true_state(model: RobotModel, truth: GroundTruth) -> tuple[FloatArray, FloatArray]:
    """The simulator's true state as pinocchio's (q, v) in ``model``'s buffers (for
    cross-checks against ground truth; the controller never sees it)."""
    return model.pack_state(
        truth.base_position_in_world,
        truth.base_orientation_in_world,
        truth.base_linear_velocity_in_world,
        truth.base_angular_velocity_in_world,
        truth.joint_positions,
        truth.joint_velocities,
    )


class ClosedLoop:
    """A walk in simulation (see the module docstring).

    Args:
        settings: The resolved configuration.
        gui: Open PyBullet's GUI.
        urdf_dir: Where to write the robot's URDF (default: a temporary folder).
    """

    def __init__(self, settings: Settings, *, gui: bool = False, urdf_dir: Path | None = None):
        self.settings = settings
        s = settings
        if abs(s.gait.dt_control - s.sim.dt_physics) > 1e-12:
            raise UserError(
                f"gait.dt_control = {s.gait.dt_control:g} s and sim.dt_physics = "
                f"{s.sim.dt_physics:g} s must be equal (one control tick per physics step)"
            )
        sim_cfg = replace(s.sim, gui=True) if gui else s.sim
        seed = s.run.seed
        self.world = World(s.robot, s.floor, s.sensors, sim_cfg, seed=seed, urdf_dir=urdf_dir)
        d = self.world.description
        self.description = d
        if s.run.mass_perturbation > 0.0:
            rng = np.random.default_rng([seed, 2])
            self.mass_factors = perturb_masses(self.world, s.run.mass_perturbation, rng)
        else:
            self.mass_factors = np.ones(1)
        self.reading, self.truth = self.world.reset()
        self.model = robot_model_of(d)
        self._jq = HoldLastValid(d.n_joints)
        self._jv = HoldLastValid(d.n_joints)
        self._wrench = HoldLastValid((2, 6))
        self.inputs = self._inputs(self.reading)
        x0, y0 = s.sim.initial_base_xy
        self.base_state = s.controller.base_state
        self.slip_aware_odometry = s.controller.slip_aware_odometry
        self.com_filter_on = self.base_state == "com_filter" or s.controller.log_com_filter
        self.estimator = BaseStateEstimator(
            self.model,
            AttitudeEstimator.from_config(s.attitude),
            imu_frame=d.imu_link,
            initial_base_position_in_world=(x0, y0, 0.0),
            initial_yaw=s.sim.initial_yaw,
            dt=s.sim.dt_physics,
            heading_time_constant=s.controller.heading_time_constant,
            track_com=self.com_filter_on,
        )
        self._gravity = s.sim.gravity
        self._dt = s.sim.dt_physics
        self._omega_prev: FloatArray | None = None
        #: The base origin's acceleration in the world from the trunk IMU (m/s^2): Eq. 23
        #: with the lever arm from the base origin to the IMU, the angular acceleration the
        #: difference of the odometry's angular velocity (zero at the first tick). Updated
        #: each tick only while ``track_base_acceleration`` (set when section 4.3 measures
        #: the base acceleration; a caller that reads it sets it too).
        self.base_acceleration_in_world = np.zeros(3)
        self.track_base_acceleration = (
            s.estimator.force_source == "dynamic_model"
            and s.estimator.model_base_acceleration == "imu"
        )
        self.com_estimator = (
            ComBaseEstimator(self.estimator, s.com_estimator, gravity=s.sim.gravity)
            if self.com_filter_on
            else None
        )
        self.stance: tuple[str, ...] = FOOT_NAMES
        self.predictors: list[FootSlipPredictor] = []
        base = self._base()
        q, v = self.model.pack_state(
            base.position_in_world,
            base.quaternion_xyzw,
            base.linear_velocity_in_world,
            base.angular_velocity_in_world,
            self.inputs.joint_positions,
            self.inputs.joint_velocities,
        )
        self.model.update(q, v)
        feet = []
        for foot in FOOT_NAMES:
            terms = self.model.frames[foot]
            p = terms.position_in_world
            yaw = math.atan2(terms.rotation_to_world[1, 0], terms.rotation_to_world[0, 0])
            side: Side = "left" if foot == "left" else "right"
            feet.append(Footstep(side, float(p[0]), float(p[1]), yaw))
        self.walker = Walker(
            self.model,
            s.gait,
            s.controller,
            feet[0],
            feet[1],
            d.standing_joint_positions,
            ankle_height=abs(d.ankle_in_foot[0][2]),
            initial_com_in_world=self.model.com[:2].copy(),
        )
        self.predictors = [
            FootSlipPredictor(
                replace(s.estimator, foot_mass=d.foot_masses[i], sample_period=s.sim.dt_physics)
            )
            for i in range(2)
        ]
        self._sole_detector = self.predictors[0].needs_sole_force
        # The sole's torsion needs the ankle sensor's moments (the model's wrenches have none).
        self._torsion = s.estimator.torsion_radius > 0.0 and s.estimator.force_source == "ankle"
        self._ankle_height = abs(d.ankle_in_foot[0][2])  # m, the F/T sensor above the sole
        # torsion_radius_model = "sole_corners": each sample's radius from its centre of
        # pressure on the sole's corners (relative to the sole centre: the ankle point's
        # offset in the sole frame added).
        self._sole_half_size = (
            (0.5 * d.sole_size[0], 0.5 * d.sole_size[1])
            if s.estimator.torsion_radius_model == "sole_corners"
            else None
        )
        self._ankle_xy_in_sole = [(a[0], a[1]) for a in d.ankle_in_foot]
        # Section 4.3: F_t and F_N from the floating-base model instead of the ankle sensor.
        self._force_model = (
            ContactForceModel(
                self.model.model,
                s.sim.dt_physics,
                s.estimator.model_force_cutoff,
                measured_base_acceleration=s.estimator.model_base_acceleration == "imu",
            )
            if s.estimator.force_source == "dynamic_model"
            else None
        )
        self._contact_threshold = s.estimator.contact_threshold
        #: The (2, 6) ankle wrenches the predictors got this tick (foot frame, the foot's
        #: wrench on the leg): the sensor's, or the model's with force_source = dynamic_model.
        self.predictor_wrenches = np.zeros((2, 6))
        self.mode = s.reactions.mode
        if self.mode != "none":
            reactions = s.reactions
            if self.mode == "oracle":
                # The truth leaves nothing to learn: no probe (it would ask a floor whose
                # coefficient the oracle's cones already have).
                reactions = replace(reactions, probe=replace(reactions.probe, enabled=False))
            self.walker.reactions = SlipReactions(
                reactions, self.walker.pattern, s.gait.mu_nominal, s.sim.dt_physics
            )
        #: In oracle mode, the truth that replaces the predictors' estimates for the
        #: reactions (the predictors still run and are logged).
        self.oracle = (
            OracleEstimates(self.world.floor, s.estimator.coefficient.margin, s.metrics.slip_speed)
            if self.mode == "oracle"
            else None
        )
        self.estimates = {
            foot: FootEstimate(0, False, s.gait.mu_nominal, s.gait.mu_nominal)
            for foot in FOOT_NAMES
        }
        self.control_us = 0.0
        self.physics_us = 0.0
        #: Wall time (us) of the last tick's estimators: the inputs and the base state, and
        #: the slip predictors (with the oracle's truth in oracle mode), for profiling.
        self.base_us = self.predictor_us = 0.0
        self.output: WalkerOutput | None = None

    def _inputs(self, reading: SensorReading) -> ControlInputs:
        return ControlInputs(
            reading.time,
            self._jq(reading.joint_positions),
            self._jv(reading.joint_velocities),
            self._wrench(reading.ankle_wrench_in_foot),
        )

    def _base(self) -> BaseState:
        """The odometry, and the CoM filter when it runs, on this tick's sensors; returns the
        base state ``controller.base_state`` names. With ``controller.slip_aware_odometry``,
        the stance feet whose slip detector fired at the previous tick do not anchor the
        odometry (no predictor has run yet at the first call: nothing is excluded)."""
        r, truth = self.reading, self.truth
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
        if self.base_state == "ground_truth":
            base = BaseState(
                truth.base_position_in_world,
                truth.base_orientation_in_world,
                truth.base_linear_velocity_in_world,
                truth.base_angular_velocity_in_world,
            )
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
        the ``sole_force`` detector (section 4.2) its sole contact-force sensors.

        The ankle sensor reports the foot's wrench on the leg; the predictor takes the
        force applied to the foot (the paper's F_t), so the tangential signs flip. The sole
        sensors report the floor's force on the sole; the paper's friction force
        F_f = F_t - m_f p'' (Eq. 5) is the opposite of their tangential sum.
        """
        r = self.reading
        ankle = r.ankle_wrench_in_foot if self._force_model is None else self._model_wrenches()
        self.predictor_wrenches = ankle
        for i, p in enumerate(self.predictors):
            w = ankle[i]
            a = r.foot_specific_force_in_foot[i]
            torsion, rho = 0.0, math.nan
            if self._torsion:
                px, py = centre_of_pressure(w[0], w[1], w[2], w[3], w[4], self._ankle_height)
                if math.isfinite(px) and math.isfinite(py):
                    torsion = (
                        w[5] - px * w[1] + py * w[0]
                    )  # slipwalk.estimation.torsion.sole_torsion
                    if self._sole_half_size is not None:
                        ox, oy = self._ankle_xy_in_sole[i]
                        rho = corner_torsion_radius(px + ox, py + oy, *self._sole_half_size)
            if self._sole_detector:
                sole = r.sole_forces_in_foot[i]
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
            if self.oracle is None:
                e = self.estimates[FOOT_NAMES[i]]
                e.state = p.state
                e.slip_detected = p.slip_detected
                e.mu_c = min(axis.f_c for axis in p.axes)
                e.mu_suf = min(axis.f_suf for axis in p.axes)
        if self.oracle is not None:
            self.oracle.update(self.truth, self.estimates)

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
        spike to NaN): the encoders' and ankle wrenches' were held at their last finite
        value for the controller, the IMU's for the odometry; ``left.predictor`` and
        ``right.predictor`` count the samples each slip predictor skipped (a non-finite
        input, or a normal force below ``estimator.min_normal_force``, which no loaded or
        hanging foot gives)."""
        counts = {
            "joint_positions": self._jq.invalid_count,
            "joint_velocities": self._jv.invalid_count,
            "ankle_wrench": self._wrench.invalid_count,
            **self.estimator.invalid_counts,
        }
        for foot, p in zip(FOOT_NAMES, self.predictors, strict=False):
            counts[f"{foot}.predictor"] = p.invalid_count
        return counts

    def tick(self) -> tuple[SensorReading, GroundTruth, WalkerOutput]:
        """One control tick on the current readings, then one physics step."""
        t0 = time.perf_counter()
        self.inputs = self._inputs(self.reading)
        base = self._base()
        t_base = time.perf_counter()
        self._predict()
        t_predict = time.perf_counter()
        out = self.walker.step(self.inputs, base, estimates=self.estimates)
        self.stance = out.stance
        t1 = time.perf_counter()
        self.reading, self.truth = self.world.step(out.torques)
        t2 = time.perf_counter()
        self.control_us = (t1 - t0) * 1e6
        self.physics_us = (t2 - t1) * 1e6
        self.base_us = (t_base - t0) * 1e6
        self.predictor_us = (t_predict - t_base) * 1e6
        self.output = out
        return self.reading, self.truth, out

    def close(self) -> None:
        """Release the simulator."""
        self.world.close()
