"""One closed-loop walk: the simulator and the robot's stack, tick by tick.

:class:`ClosedLoop` owns a :class:`~slipwalk.sim.world.World` and a
:class:`~slipwalk.controller.stack.RobotStack` (everything that runs on the robot: the base
state estimators, a slip predictor per foot, the reactions and the walker), and wires one to
the other: :meth:`ClosedLoop.tick` runs one control tick on the sensor readings, then one
physics step, and returns both sides for logging. Ground truth never reaches the stack,
except where the closed loop injects it on purpose, through the stack's two seams: the base
state with ``controller.base_state = "ground_truth"`` (development), and in ``oracle`` mode
the truth as the reactions' estimates (:class:`~slipwalk.oracle.OracleEstimates`, written
over the predictors' between :meth:`~slipwalk.controller.stack.RobotStack.observe` and
:meth:`~slipwalk.controller.stack.RobotStack.act`). The mode (``reactions.mode``) is the
closed loop's: the stack gets reactions or none.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pybullet as pb

from slipwalk.controller.reactions_config import ReactionsConfig
from slipwalk.controller.robot_model import RobotModel
from slipwalk.controller.stack import RobotSpec, RobotStack
from slipwalk.controller.walker import BaseState, WalkerOutput
from slipwalk.core.errors import UserError
from slipwalk.oracle import OracleEstimates
from slipwalk.settings import Settings
from slipwalk.sim.readings import GroundTruth, SensorReading
from slipwalk.sim.robot import RobotDescription
from slipwalk.sim.world import World

__all__ = [
    "ClosedLoop",
    "pack_true_state",
    "perturb_masses",
    "robot_model_of",
    "robot_spec_of",
    "robot_stack_of",
]

logger = logging.getLogger(__name__)
FloatArray = npt.NDArray[np.float64]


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


def robot_spec_of(description: RobotDescription) -> RobotSpec:
    """What the robot stack knows of the simulated robot beyond its model."""
    d = description
    return RobotSpec(
        imu_link=d.imu_link,
        foot_masses=d.foot_masses,
        ankle_in_foot=d.ankle_in_foot,
        standing_joint_positions=d.standing_joint_positions,
    )


def robot_stack_of(
    settings: Settings,
    model: RobotModel,
    description: RobotDescription,
    reading: SensorReading,
    reactions: ReactionsConfig | None,
    *,
    base_override: BaseState | None = None,
    startup_readings: Sequence[SensorReading] = (),
) -> RobotStack:
    """The robot stack of ``settings`` on the simulated robot, from its first ``reading``
    confirmed by ``startup_readings`` (``reactions`` None: a walker without slip
    reactions)."""
    s = settings
    half = (0.5 * model.sole_length, 0.5 * model.sole_width)
    points = tuple((fx * half[0], fy * half[1]) for fx, fy in s.sensors.sole_points)
    return RobotStack(
        model,
        replace(robot_spec_of(description), sole_points_in_foot=points),
        reading,
        estimator=s.estimator,
        attitude=s.attitude,
        com_estimator=s.com_estimator,
        gait=s.gait,
        controller=s.controller,
        reactions=reactions,
        dt=s.sim.dt_physics,
        gravity=s.sim.gravity,
        initial_base_xy=s.sim.initial_base_xy,
        initial_yaw=s.sim.initial_yaw,
        base_override=base_override,
        sensor_checks=s.sensor_checks,
        startup_readings=startup_readings,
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
        self.base_state = s.controller.base_state
        self.mode = s.reactions.mode
        reactions = None
        if self.mode != "none":
            reactions = s.reactions
            if self.mode == "oracle":
                # The truth leaves nothing to learn: no probe (it would ask a floor whose
                # coefficient the oracle's cones already have).
                reactions = replace(reactions, probe=replace(reactions.probe, enabled=False))
        startup = self.world.readings_at_rest(s.sensor_checks.startup_samples, seed)
        self.stack = robot_stack_of(
            s,
            self.model,
            d,
            self.reading,
            reactions,
            base_override=self._true_base(),
            startup_readings=startup,
        )
        #: In oracle mode, the truth that replaces the predictors' estimates for the
        #: reactions (the predictors still run and are logged).
        self.oracle = (
            OracleEstimates(self.world.floor, s.estimator.coefficient.margin, s.metrics.slip_speed)
            if self.mode == "oracle"
            else None
        )
        self.control_us = 0.0
        self.physics_us = 0.0
        self.output: WalkerOutput | None = None

    def _true_base(self) -> BaseState | None:
        """The simulator's base state with ``controller.base_state = "ground_truth"``."""
        if self.base_state != "ground_truth":
            return None
        truth = self.truth
        return BaseState(
            truth.base_position_in_world,
            truth.base_orientation_in_world,
            truth.base_linear_velocity_in_world,
            truth.base_angular_velocity_in_world,
        )

    def tick(self) -> tuple[SensorReading, GroundTruth, WalkerOutput]:
        """One control tick on the current readings, then one physics step."""
        t0 = time.perf_counter()
        stack = self.stack
        stack.observe(self.reading, self._true_base())
        if self.oracle is not None:
            self.oracle.update(self.truth, stack.estimates)
        out = stack.act()
        t1 = time.perf_counter()
        self.reading, self.truth = self.world.step(out.torques)
        t2 = time.perf_counter()
        self.control_us = (t1 - t0) * 1e6
        self.physics_us = (t2 - t1) * 1e6
        self.output = out
        return self.reading, self.truth, out

    def close(self) -> None:
        """Release the simulator."""
        self.world.close()
