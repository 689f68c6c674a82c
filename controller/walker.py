r"""The 1 kHz walking controller: walking pattern -> task accelerations -> whole-body QP.

Per tick, :meth:`Walker.step`:

1. updates the rigid-body model at the estimated state (q, v);
2. advances the :class:`~slipwalk.controller.walk_pattern.WalkPattern` (footsteps, Kajita preview
   control of the ZMP, swing trajectories);
3. decides which feet are in contact (``[controller.contact]``): a foot is a stance foot of
   the QP when the plan has it on the ground *and* its ankle sensor is loaded
   (``contact_force``, 50 N: firmer than the predictor's ``estimator.contact_threshold``, 30
   N, which only says when friction is estimated), or when it has been planned on the
   ground for longer than ``touchdown_timeout``; until then a late foot is lowered at
   ``landing_speed`` over its landing point; a foot planned in the air is a swing foot
   (early touch-downs are accepted in the last ``early_touchdown`` share of a swing);
4. turns the references into desired accelerations:

   * horizontal CoM by DCM feedback (the stabilizer): with
     :math:`\omega = \sqrt{g/z_c}`, :math:`\xi = c + \dot c/\omega`, the commanded ZMP is
     :math:`p = p_{ref} + (1 + k_\xi/\omega)(\xi - \xi_{ref})` and
     :math:`\ddot c_{xy} = \omega^2 (c - p)`: the DCM error decays as
     :math:`e^{-k_\xi t}`; the vertical CoM by PD;
   * the swing foot's pose by PD around the trajectory's feed-forward acceleration;
   * the trunk level, facing the mean yaw of the feet;
   * the joint posture towards the standing configuration (a regularization);

5. solves the QP with the friction coefficient given for each foot and returns the torques.

The walker sees only what a real robot has: the estimated base state, joint encoders and
the ankle force/torque sensors.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from slipwalk.controller.config import ControllerConfig
from slipwalk.controller.footsteps import Footstep
from slipwalk.controller.gait_config import GaitConfig
from slipwalk.controller.reactions import FootEstimate, SlipReactions
from slipwalk.controller.robot_model import RobotModel
from slipwalk.controller.task_laws import (
    dcm_com_acceleration,
    feet_mean_yaw,
    posture_acceleration,
    swing_acceleration,
    trunk_acceleration,
)
from slipwalk.controller.walk_pattern import PatternSample, WalkPattern
from slipwalk.controller.wbc import QpResult, QpTasks, WholeBodyQP
from slipwalk.core.feet import FOOT_NAMES

__all__ = ["BaseState", "Walker", "WalkerOutput", "WalkerReading"]

FloatArray = npt.NDArray[np.float64]


class WalkerReading(Protocol):
    """What the walker reads of the sensors (a subset of
    ``slipwalk.sim.readings.SensorReading``)."""

    @property
    def time(self) -> float: ...
    @property
    def joint_positions(self) -> FloatArray: ...
    @property
    def joint_velocities(self) -> FloatArray: ...
    @property
    def ankle_wrench_in_foot(self) -> FloatArray: ...


@dataclass
class BaseState:
    """Pose and twist of the robot's root frame in the world.

    Attributes:
        position_in_world: (m).
        quaternion_xyzw: Orientation (x, y, z, w).
        linear_velocity_in_world: Velocity of the root frame's origin (m/s).
        angular_velocity_in_world: (rad/s).
    """

    position_in_world: FloatArray
    quaternion_xyzw: FloatArray
    linear_velocity_in_world: FloatArray
    angular_velocity_in_world: FloatArray


@dataclass
class WalkerOutput:
    """What one tick produced (arrays owned by the walker, valid until the next tick).

    Attributes:
        torques: Joint torques (N m), joint order of the model.
        qp: The QP's result.
        pattern: The pattern sample of this tick.
        stance: Feet the QP treated as in contact.
        com_acceleration_command: Desired CoM acceleration sent to the QP (m/s^2).
        zmp_command_in_world: The ZMP commanded by the DCM feedback (x, y) (m).
        zmp_measured_in_world: ZMP from the ankle sensors (x, y) (m); NaN when unloaded.
        mu: Friction coefficient used for each foot.
        internal_force: The internal pair asked of the QP: (foot, force in N, couple in
            N m), or None (:mod:`slipwalk.controller.friction_probe`).
    """

    torques: FloatArray
    qp: QpResult
    pattern: PatternSample
    stance: tuple[str, ...]
    com_acceleration_command: FloatArray
    zmp_command_in_world: FloatArray
    zmp_measured_in_world: FloatArray
    mu: dict[str, float]
    internal_force: tuple[str, float, float] | None = None


class Walker:
    """The walking controller of one robot (see the module docstring).

    Args:
        model: The robot's rigid-body model (its joint order is the torques' order).
        gait: The gait.
        config: The controller configuration.
        left_foot, right_foot: Initial sole poses in the world.
        standing_joint_positions: Posture reference (rad), model joint order.
        ankle_height: Height of the ankle F/T sensor above the sole (m), for the ZMP.
        initial_com_in_world: CoM (x, y) at rest at the start, default over the feet.
    """

    def __init__(
        self,
        model: RobotModel,
        gait: GaitConfig,
        config: ControllerConfig,
        left_foot: Footstep,
        right_foot: Footstep,
        standing_joint_positions: npt.ArrayLike,
        *,
        ankle_height: float,
        initial_com_in_world: npt.ArrayLike | None = None,
    ) -> None:
        self.model = model
        self.gait = gait
        self.config = config
        self.qp = WholeBodyQP(model, config)
        self.pattern = WalkPattern(
            gait,
            left_foot,
            right_foot,
            foot_length=model.sole_length,
            foot_width=model.sole_width,
            initial_com_in_world=initial_com_in_world,
        )
        self.q_posture = np.asarray(standing_joint_positions, dtype=np.float64).copy()
        self.ankle_height = ankle_height
        contact = config.contact
        self.contact_force = contact.contact_force  # N
        self.touchdown_timeout = contact.touchdown_timeout  # s
        self.early_touchdown = contact.early_touchdown  # share of the swing
        self.landing_speed = contact.landing_speed  # m/s
        self.omega = math.sqrt(gait.gravity / gait.com_height)
        self._planned_since = {foot: 0.0 for foot in FOOT_NAMES}
        self._was_planned = {foot: True for foot in FOOT_NAMES}
        self._stance: tuple[str, ...] = FOOT_NAMES
        self._com_acc = np.zeros(3)
        self._zmp_cmd = np.zeros(2)
        self._zmp_meas = np.zeros(2)
        self._swing_acc = {foot: np.zeros(6) for foot in FOOT_NAMES}
        self._mu_default = {foot: gait.mu_nominal for foot in FOOT_NAMES}
        self.reactions: SlipReactions | None = None
        #: Wall time (us) of the last tick's stages, for profiling: the model terms, the
        #: walking pattern, the reactions (0 without them).
        self.model_us = self.pattern_us = self.reactions_us = 0.0
        self._landing_velocity = np.array([0.0, 0.0, -self.landing_speed])

    # -- contacts --------------------------------------------------------------------------

    def _contacts(self, sample: PatternSample, loads: FloatArray) -> tuple[str, ...]:
        stance = []
        for i, foot in enumerate(FOOT_NAMES):
            planned = foot in sample.stance_sides
            if planned and not self._was_planned[foot]:
                self._planned_since[foot] = sample.t
            self._was_planned[foot] = planned
            loaded = loads[i] >= self.contact_force
            if planned:
                waited = sample.t - self._planned_since[foot]
                if foot in self._stance or loaded or waited >= self.touchdown_timeout:
                    stance.append(foot)
            elif (
                sample.swing_side == foot
                and sample.phase_progress >= self.early_touchdown
                and loaded
            ):
                stance.append(foot)
        if not stance:  # never leave the QP without a contact: keep the most loaded foot
            stance.append(FOOT_NAMES[int(np.argmax(loads))])
        return tuple(stance)

    def _measured_zmp(self, reading: WalkerReading) -> None:
        num = np.zeros(2)
        total = 0.0
        d = self.ankle_height
        # Python floats (the same arithmetic as on NumPy scalars, without their cost).
        for foot, wrench in zip(FOOT_NAMES, reading.ankle_wrench_in_foot.tolist(), strict=True):
            fx, fy, fz, mx, my, _ = wrench
            if not fz > self.contact_force:
                continue
            # CoP on the sole from the wrench at the ankle, d above the sole (foot frame).
            cop = np.array([(-my - fx * d) / fz, (mx - fy * d) / fz, 0.0])
            terms = self.model.frames[foot]
            p = terms.position_in_world + terms.rotation_to_world @ cop
            num += fz * p[:2]
            total += fz
        if total > 0.0:
            self._zmp_meas[:] = num / total
        else:
            self._zmp_meas[:] = np.nan

    # -- one tick --------------------------------------------------------------------------

    def step(
        self,
        reading: WalkerReading,
        base: BaseState,
        mu: dict[str, float] | None = None,
        estimates: dict[str, FootEstimate] | None = None,
    ) -> WalkerOutput:
        """Compute the torques of this tick.

        Args:
            reading: Sensor readings (joint encoders and ankle sensors).
            base: Estimated base state.
            mu: Friction coefficient per foot for the QP (default: the gait's nominal).
            estimates: The slip predictor's view of each foot; with :attr:`reactions` set,
                the reactions choose the coefficients (``mu`` is then ignored) and may edit
                the plan (:mod:`slipwalk.controller.reactions`).
        """
        m, cfg = self.model, self.config
        t0 = time.perf_counter()
        q, v = m.pack_state(
            base.position_in_world,
            base.quaternion_xyzw,
            base.linear_velocity_in_world,
            base.angular_velocity_in_world,
            reading.joint_positions,
            reading.joint_velocities,
        )
        m.update(q, v)
        t1 = time.perf_counter()
        sample = self.pattern.update(reading.time)
        t2 = time.perf_counter()
        loads = reading.ankle_wrench_in_foot[:, 2]
        # (nan_to_num on every tick would cost more; the test runs on Python floats)
        if not all(map(math.isfinite, loads.tolist())):
            loads = np.nan_to_num(loads, nan=0.0)
        self._stance = stance = self._contacts(sample, loads)
        self._measured_zmp(reading)
        if self.reactions is not None and estimates is not None:
            mu = self.reactions.update(
                sample.t, stance, estimates, m.com, m.com_velocity, loads=loads
            )
            internal_force = self.reactions.internal_force
            sample = self.pattern.sample  # a re-anchoring refreshes the references
        else:
            internal_force = None
        t3 = time.perf_counter()
        self.model_us = (t1 - t0) * 1e6
        self.pattern_us = (t2 - t1) * 1e6
        self.reactions_us = (t3 - t2) * 1e6

        # Horizontal CoM: DCM feedback around the preview reference.
        acc = self._com_acc
        dcm_com_acceleration(
            m.com,
            m.com_velocity,
            sample,
            self.omega,
            cfg.dcm_gain,
            cfg.com,
            self._zmp_cmd,
            acc,
        )

        # Trunk: level, facing the feet's mean yaw.
        yaw = feet_mean_yaw(sample.left_foot.yaw_in_world, sample.right_foot.yaw_in_world)
        trunk_acc = trunk_acceleration(m.frames["trunk"], yaw, cfg.trunk)

        # Swing feet: PD around the trajectory.
        swing_acc: dict[str, FloatArray] = {}
        g_sw = cfg.swing
        for foot in FOOT_NAMES:
            if foot in stance:
                continue
            target = sample.left_foot if foot == "left" else sample.right_foot
            terms = m.frames[foot]
            a = self._swing_acc[foot]
            if target.in_contact:
                # Late touch-down: keep the foot over its landing point, flat, and lower it
                # at landing_speed until its ankle sensor feels the floor.
                swing_acceleration(terms, target, g_sw, a)
                a[:3] = g_sw.kp * (target.position_in_world - terms.position_in_world)
                a[2] = 0.0
                a[:3] += g_sw.kd * (self._landing_velocity - terms.velocity[:3])
            else:
                swing_acceleration(terms, target, g_sw, a)
            swing_acc[foot] = a

        posture = posture_acceleration(
            self.q_posture, reading.joint_positions, reading.joint_velocities, cfg.posture
        )
        mu_used = self._mu_default if mu is None else mu
        result = self.qp.solve(
            QpTasks(
                stance=stance,
                mu=mu_used,
                com_acceleration=acc,
                trunk_angular_acceleration=trunk_acc,
                posture_acceleration=posture,
                swing_acceleration=swing_acc,
                internal_force=internal_force,
            )
        )
        return WalkerOutput(
            torques=result.torques,
            qp=result,
            pattern=sample,
            stance=stance,
            com_acceleration_command=acc,
            zmp_command_in_world=self._zmp_cmd,
            zmp_measured_in_world=self._zmp_meas,
            mu=dict(mu_used),
            internal_force=internal_force,
        )
