r"""Cross-check of the whole-body QP (:mod:`slipwalk.controller.wbc`) against placo's
DynamicsSolver.

:class:`PlacoDynamics` sets up placo 0.10.2's ``DynamicsSolver`` on the same URDF, the same
state (q, v), the same contacts and the same task accelerations as a
:class:`~slipwalk.controller.wbc.WholeBodyQP` solve, and :func:`compare_dynamics_with_placo` solves
both and reports the differences of torques, contact wrenches and accelerations, and the
solve times. It is a helper for ``slipwalk bench``, not a test dependency.

How the tasks are mapped. placo's tasks are acceleration tasks whose desired acceleration is
:math:`k_p e + k_d \dot e + a_{ff}`; with :math:`k_p = k_d = 0` and the feed-forward set to
our desired acceleration, each placo task asks exactly what ours asks:

* CoM: ``CoMTask``, soft, weight ``controller.com.weight``, ``ddtarget_world`` = our CoM
  acceleration;
* trunk: ``OrientationTask`` on the trunk frame, soft, weight ``controller.trunk.weight``,
  ``domega_world`` = our trunk angular acceleration;
* swing foot: ``FrameTask`` on the sole frame, soft, weight ``controller.swing.weight``
  (position and orientation), feed-forward = our 6-D swing acceleration;
* posture: ``JointsTask``, soft, weight ``controller.posture.weight``, per joint feed-forward
  = our posture acceleration;
* stance foot: the same ``FrameTask``, **hard**, :math:`k_p = 0`,
  :math:`k_d` = ``controller.stance_damping``: :math:`J \dot v + \dot J v = -k_d v_{foot}`,
  our stance equality; plus a planar contact (``add_planar_contact``) with ``length`` and
  ``width`` = the sole and ``mu`` = the coefficient our QP was given for that foot;
* torque limits: ``enable_torque_limits`` with ``set_torque_limit`` per joint = ours.

placo weighs a soft task :math:`w\|A x - b\|^2` and so do we (both up to the same factor
1/2), so the weights carry over unchanged. The drifts agree: placo's
:math:`\dot J v` (LOCAL_WORLD_ALIGNED, and the centroidal-map variation for the CoM) equals
our classical drifts to rounding.

Where the formulations differ, so that differences are expected:

* **Contact model.** Ours: 4 corner forces per sole, each in an 8-facet *inner* pyramid
  :math:`\cos\theta_k f_x + \sin\theta_k f_y \le \mu\cos(\pi/8) f_z` and with
  :math:`f_z \ge` ``min_corner_force``. placo: one 6-D wrench per sole (local axes) with
  :math:`f_z \ge 0`, the CoP in the sole rectangle (:math:`|m_y| \le f_z L/2`,
  :math:`|m_x| \le f_z W/2`) and a friction **box** :math:`|f_x| \le \mu f_z`,
  :math:`|f_y| \le \mu f_z` on the *net* force, which lets up to :math:`\sqrt2\,\mu f_z` through
  on a diagonal; and **no bound on the yaw moment** :math:`m_z` (the 4 corners bound it
  implicitly, by friction at a lever arm). When no friction bound is active both admit the
  same wrenches.
* **Regularization.** Ours: :math:`10^{-4}\|\dot v\|^2` on every acceleration
  (``acceleration_weight``) and ``force_weight`` :math:`\|f/s\|^2` on the 12 or 24 corner
  forces, which penalizes the CoP moments too. placo: no acceleration regularization, a
  torque cost (``torque_cost``, set to 0 here because ours has none), and isotropic costs
  on the net force and the moment of each sole, plus its solver's own :math:`10^{-8}` on the
  free variables. With corners at :math:`(\pm a, \pm b)` our cost of a sole's normal forces
  is :math:`(f_z^2/4 + m_x^2/(4b^2) + m_y^2/(4a^2))\,w_f/s^2`; placo gets
  ``weight_forces`` :math:`= w_f/(4s^2)` and ``weight_moments`` = ``weight_forces``
  :math:`/(ab)`, the geometric mean of the two moment costs. In double support the split of
  the load between the feet (the internal force) is decided by these costs alone, so the
  torques differ there by up to a few N m although the accelerations agree (with
  ``weight_moments = 0``, placo's default, it splits the net forces evenly and the
  difference was 13 N m).
* **Solver.** placo rebuilds its problem at every call, eliminates the equalities by a QR
  decomposition and solves the rest with eiquadprog (dense active set, cold); its ``solve``
  also computes the mass matrix and nonlinear effects. Ours is assembled by numpy into fixed
  buffers and solved by ProxQP (warm-started in the loop); our pinocchio terms are computed
  before, in :meth:`RobotModel.update`. The times are reported apart
  (:attr:`DynamicsComparison.ours_update_us`, ``ours_assemble_us``, ``ours_solve_us``,
  ``placo_update_us``, ``placo_solve_us``).

In single support the contact wrench follows from the accelerations (Newton-Euler of the
whole robot), so with equal costs both solvers should agree to their tolerances unless a
friction bound is active (box against octagon) or the yaw moment is at our implicit bound;
the CoP bounds are the same rectangle on both sides.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.controller.config import ControllerConfig
from slipwalk.controller.robot_model import RobotModel
from slipwalk.controller.task_laws import (
    feet_mean_yaw,
    posture_acceleration,
    swing_acceleration,
    trunk_acceleration,
)
from slipwalk.controller.walk_pattern import PatternSample
from slipwalk.controller.wbc import QpResult, QpTasks, WholeBodyQP
from slipwalk.core.errors import InputFileError, SlipwalkError
from slipwalk.core.feet import FOOT_NAMES

__all__ = [
    "DynamicsComparison",
    "PlacoDynamics",
    "PlacoDynamicsError",
    "PlacoDynamicsResult",
    "compare_dynamics_with_placo",
    "reference_tasks",
]

FloatArray = npt.NDArray[np.float64]


class PlacoDynamicsError(SlipwalkError, RuntimeError):
    """placo's DynamicsSolver cannot be set up or did not solve (the message says why)."""


def _import_placo() -> Any:
    try:
        import placo
    except ImportError as exc:  # pragma: no cover - placo is a pinned dependency
        raise ImportError(
            f"the placo cross-check needs placo ({exc}); install it with "
            "`pip install placo==0.10.2 pin==3.8.0` (placo 0.10.2 requires exactly pin 3.8.0)"
        ) from None
    return placo


def reference_tasks(
    model: RobotModel,
    sample: PatternSample,
    stance: Sequence[str],
    com_acceleration: npt.ArrayLike,
    config: ControllerConfig,
    standing_joint_positions: npt.ArrayLike,
    mu: Mapping[str, float],
) -> QpTasks:
    """Task accelerations at the model's current state (after ``model.update``).

    The CoM acceleration is given (the walker's DCM command of that tick); the others follow
    the walker's laws with the gains of ``config``: trunk level and facing the feet's mean
    yaw, swing feet by PD around the pattern's target with its feed-forward, joints by PD
    towards ``standing_joint_positions`` (:mod:`slipwalk.controller.task_laws`, as the walker).

    Args:
        model: The robot model, updated at the state to compare.
        sample: The walking pattern at that tick.
        stance: Feet in contact.
        com_acceleration: Desired CoM acceleration in the world (m/s^2).
        config: Gains of the trunk, swing and posture tasks.
        standing_joint_positions: Posture reference (rad), model joint order.
        mu: Friction coefficient per foot (1).
    """
    left, right = sample.left_foot, sample.right_foot
    yaw = feet_mean_yaw(left.yaw_in_world, right.yaw_in_world)
    trunk_acc = trunk_acceleration(model.frames["trunk"], yaw, config.trunk)
    swing: dict[str, FloatArray] = {}
    for foot in FOOT_NAMES:
        if foot not in stance:
            target = left if foot == "left" else right
            swing[foot] = swing_acceleration(model.frames[foot], target, config.swing, np.zeros(6))
    posture = posture_acceleration(
        standing_joint_positions,
        model.joint_positions(model.q),
        model.joint_velocities(model.v),
        config.posture,
    )
    return QpTasks(
        stance=tuple(f for f in FOOT_NAMES if f in stance),
        mu={f: float(mu[f]) for f in FOOT_NAMES},
        com_acceleration=np.asarray(com_acceleration, dtype=np.float64).copy(),
        trunk_angular_acceleration=np.asarray(trunk_acc, dtype=np.float64),
        posture_acceleration=np.asarray(posture, dtype=np.float64),
        swing_acceleration=swing,
    )


@dataclass(frozen=True, eq=False)
class PlacoDynamicsResult:
    """One solve of placo's DynamicsSolver.

    Attributes:
        success: placo's QP was solved.
        torques: Joint torques, controller joint order (N m).
        accelerations: Generalized accelerations, pinocchio order (pinocchio's ``v`` units).
        force_in_world: Per stance foot, the net contact force on the foot, world axes (N).
        moment_in_world: Per stance foot, the contact moment about the sole frame's origin,
            world axes (N m).
        update_us: ``update_kinematics`` (us).
        solve_us: ``DynamicsSolver.solve`` (us): task updates, mass matrix, problem build,
            QR elimination of the equalities and eiquadprog.
    """

    success: bool
    torques: FloatArray
    accelerations: FloatArray
    force_in_world: dict[str, FloatArray]
    moment_in_world: dict[str, FloatArray]
    update_us: float
    solve_us: float


class PlacoDynamics:
    """placo's DynamicsSolver set up like :class:`~slipwalk.controller.wbc.WholeBodyQP` for one
    robot.

    See the module docstring for the mapping of tasks and contacts and where it differs.

    Args:
        urdf_path: The URDF our :class:`RobotModel` was built from.
        model: Our model (joint names, sole size, torque limits).
        config: Our controller configuration (weights, stance damping, regularization).
        foot_frames: The sole frames (left, right).
        trunk_frame: The trunk frame.

    Raises:
        InputFileError: no URDF at ``urdf_path``.
        PlacoDynamicsError: placo's model does not match ours.
        ImportError: placo is not installed.
    """

    def __init__(
        self,
        urdf_path: str | Path,
        model: RobotModel,
        config: ControllerConfig,
        *,
        foot_frames: tuple[str, str] = ("left_foot", "right_foot"),
        trunk_frame: str = "trunk",
    ) -> None:
        path = Path(urdf_path)
        if not path.is_file():
            raise InputFileError(str(path), "URDF file not found")
        placo = _import_placo()
        self.model = model
        self.config = config
        self.robot = robot = placo.RobotWrapper(str(path), placo.Flags.ignore_collisions)
        if robot.model.nv != model.nv:
            raise PlacoDynamicsError(
                f"placo's model of {path} has nv = {robot.model.nv}, ours {model.nv}: a "
                "different floating base or joint set"
            )
        self._v_offsets = np.array([robot.get_joint_v_offset(j) for j in model.joint_names])
        self._frames = dict(zip(FOOT_NAMES, foot_frames, strict=True))
        self._trunk_frame = trunk_frame
        self.solver = solver = placo.DynamicsSolver(robot)
        solver.torque_cost = 0.0  # ours has no torque cost
        solver.enable_torque_limits(True)
        for name, limit in zip(model.joint_names, model.torque_limits, strict=True):
            solver.set_torque_limit(name, float(limit))
        s = config.qp.force_scale
        self._feet: dict[str, tuple[Any, Any]] = {}
        for foot, frame in self._frames.items():
            task = solver.add_frame_task(frame, np.eye(4))
            contact = solver.add_planar_contact(task)
            contact.length = model.sole_length
            contact.width = model.sole_width
            # Our cost on the 4 corner forces, for a net force spread evenly over them; the
            # moments by the geometric mean of their corner costs (see the module docstring).
            contact.weight_forces = config.force_weight / (4.0 * s * s)
            contact.weight_moments = contact.weight_forces / (
                0.25 * model.sole_length * model.sole_width
            )
            self._feet[foot] = (task, contact)
        self._com = solver.add_com_task(np.zeros(3))
        self._com.configure("com", "soft", config.com.weight)
        self._trunk = solver.add_orientation_task(trunk_frame, np.eye(3))
        self._trunk.configure("trunk", "soft", config.trunk.weight)
        self._posture = solver.add_joints_task()
        self._posture.configure("posture", "soft", config.posture.weight)
        for task in (self._com, self._trunk, self._posture):
            task.kp = 0.0
            task.kd = 0.0

    def solve(self, q: FloatArray, v: FloatArray, tasks: QpTasks) -> PlacoDynamicsResult:
        """Set placo's state to (q, v) (pinocchio's free-flyer convention), configure the
        tasks of ``tasks`` and solve once."""
        robot, cfg, zeros = self.robot, self.config, np.zeros(3)
        robot.state.q = np.asarray(q, dtype=np.float64).copy()
        robot.state.qd = np.asarray(v, dtype=np.float64).copy()
        t0 = time.perf_counter()
        robot.update_kinematics()
        t1 = time.perf_counter()
        for foot, (task, contact) in self._feet.items():
            task.T_world_frame = robot.get_T_world_frame(self._frames[foot])
            position, orientation = task.position(), task.orientation()
            if foot in tasks.stance:
                task.configure(foot, "hard", 1.0, 1.0)
                gains = (0.0, cfg.stance_damping)
                linear, angular = zeros, zeros
                contact.active = True
                contact.mu = float(tasks.mu[foot])
            else:
                acc = tasks.swing_acceleration.get(foot)
                weight = cfg.swing.weight if acc is not None else 0.0
                task.configure(foot, "soft", weight, weight)
                gains = (0.0, 0.0)
                linear = zeros if acc is None else acc[:3]
                angular = zeros if acc is None else acc[3:]
                contact.active = False
            for sub in (position, orientation):
                sub.kp, sub.kd = gains
            position.dtarget_world = zeros
            position.ddtarget_world = np.asarray(linear, dtype=np.float64)
            orientation.omega_world = zeros
            orientation.domega_world = np.asarray(angular, dtype=np.float64)
        self._com.target_world = robot.com_world()
        self._com.dtarget_world = zeros
        self._com.ddtarget_world = np.asarray(tasks.com_acceleration, dtype=np.float64)
        self._trunk.R_world_frame = robot.get_T_world_frame(self._trunk_frame)[:3, :3]
        self._trunk.omega_world = zeros
        self._trunk.domega_world = np.asarray(tasks.trunk_angular_acceleration, dtype=np.float64)
        for i, name in enumerate(self.model.joint_names):
            self._posture.set_joint(
                name,
                float(robot.get_joint(name)),
                float(robot.get_joint_velocity(name)),
                float(tasks.posture_acceleration[i]),
            )
        t2 = time.perf_counter()
        result = self.solver.solve(False)
        t3 = time.perf_counter()  # the task set-up above (t1..t2) is ours, not placo's
        forces: dict[str, FloatArray] = {}
        moments: dict[str, FloatArray] = {}
        if result.success:
            for foot in tasks.stance:
                rot = np.asarray(robot.get_T_world_frame(self._frames[foot]))[:3, :3]
                wrench = np.asarray(self._feet[foot][1].wrench, dtype=np.float64).reshape(6)
                forces[foot] = rot @ wrench[:3]
                moments[foot] = rot @ wrench[3:]
        tau = np.asarray(result.tau, dtype=np.float64).reshape(-1)
        return PlacoDynamicsResult(
            success=bool(result.success),
            torques=tau[self._v_offsets].copy(),
            accelerations=np.asarray(result.qdd, dtype=np.float64).reshape(-1).copy(),
            force_in_world=forces,
            moment_in_world=moments,
            update_us=(t1 - t0) * 1e6,
            solve_us=(t3 - t2) * 1e6,
        )


@dataclass(frozen=True, eq=False)
class DynamicsComparison:
    """Our QP and placo's DynamicsSolver on one state and one set of tasks.

    Forces and moments are the net contact wrench on each stance sole, world axes, moments
    about the sole frame's origin. Times are medians over the repeats (us).

    Attributes:
        stance: Feet in contact.
        ours_ok, placo_success: Each solver solved.
        torques_ours, torques_placo: Joint torques, controller order (N m).
        torque_max_abs_difference: max |tau_ours - tau_placo| (N m).
        torque_rms_difference: RMS of the torque difference over the joints (N m).
        force_ours_in_world, force_placo_in_world: Per stance foot (N).
        moment_ours_in_world, moment_placo_in_world: Per stance foot (N m).
        force_max_abs_difference: Over feet and axes (N).
        moment_max_abs_difference: Over feet and axes (N m).
        acceleration_max_abs_difference: Of the generalized accelerations (m/s^2, rad/s^2).
        com_acceleration_error_ours, com_acceleration_error_placo: |achieved - desired| CoM
            acceleration (m/s^2).
        trunk_acceleration_error_ours, trunk_acceleration_error_placo: Same for the trunk's
            angular acceleration (rad/s^2).
        ours_update_us: :meth:`RobotModel.update` (pinocchio terms).
        ours_assemble_us, ours_solve_us: Our QP, cold (a new ProxQP object per solve, the
            cold path of :class:`WholeBodyQP`).
        placo_update_us: placo's ``update_kinematics``.
        placo_solve_us: placo's ``solve`` (see :class:`PlacoDynamicsResult`).
        repeats: Solves timed per solver.
    """

    stance: tuple[str, ...]
    ours_ok: bool
    placo_success: bool
    torques_ours: FloatArray
    torques_placo: FloatArray
    torque_max_abs_difference: float
    torque_rms_difference: float
    force_ours_in_world: dict[str, FloatArray]
    force_placo_in_world: dict[str, FloatArray]
    moment_ours_in_world: dict[str, FloatArray]
    moment_placo_in_world: dict[str, FloatArray]
    force_max_abs_difference: float
    moment_max_abs_difference: float
    acceleration_max_abs_difference: float
    com_acceleration_error_ours: float
    com_acceleration_error_placo: float
    trunk_acceleration_error_ours: float
    trunk_acceleration_error_placo: float
    ours_update_us: float
    ours_assemble_us: float
    ours_solve_us: float
    placo_update_us: float
    placo_solve_us: float
    repeats: int


def _our_wrenches(
    model: RobotModel, result: QpResult
) -> tuple[dict[str, FloatArray], dict[str, FloatArray]]:
    forces: dict[str, FloatArray] = {}
    moments: dict[str, FloatArray] = {}
    for foot, corner_forces in result.forces.items():
        corners, _ = model.corner_jacobians(foot)
        arms = corners - model.frames[foot].position_in_world
        forces[foot] = corner_forces.sum(axis=0)
        moments[foot] = np.cross(arms, corner_forces).sum(axis=0)
    return forces, moments


def _task_errors(model: RobotModel, tasks: QpTasks, vdot: FloatArray) -> tuple[float, float]:
    com = model.com_jacobian @ vdot + model.com_drift
    trunk = model.frames["trunk"]
    omega_dot = trunk.jacobian[3:] @ vdot + trunk.drift[3:]
    return (
        float(np.linalg.norm(com - tasks.com_acceleration)),
        float(np.linalg.norm(omega_dot - tasks.trunk_angular_acceleration)),
    )


def _max_abs(a: Mapping[str, FloatArray], b: Mapping[str, FloatArray]) -> float:
    feet = set(a) | set(b)
    if not feet or set(a) != set(b):
        return math.nan
    return max(float(np.max(np.abs(a[f] - b[f]))) for f in feet)


def compare_dynamics_with_placo(
    model: RobotModel,
    config: ControllerConfig,
    q: FloatArray,
    v: FloatArray,
    tasks: QpTasks,
    placo_dynamics: PlacoDynamics,
    *,
    repeats: int = 50,
) -> DynamicsComparison:
    """Solve ``tasks`` at (q, v) with our QP (cold) and with placo, and compare.

    Args:
        model: Our model; it is updated at (q, v) (the caller's other users of it beware).
        config: Our controller configuration; solved cold (``qp.warm_start = False``) so that
            every repeat does the same work.
        q, v: The state (pinocchio's free-flyer convention).
        tasks: The task accelerations, given to both solvers.
        placo_dynamics: placo's solver on the same URDF (:class:`PlacoDynamics`).
        repeats: Timed solves per solver (>= 1).

    Raises:
        ValueError: ``repeats < 1``.
        PlacoDynamicsError: placo failed on every repeat.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    update_us = []
    for _ in range(min(repeats, 20)):
        t0 = time.perf_counter()
        model.update(q, v)
        update_us.append((time.perf_counter() - t0) * 1e6)
    cold = replace(config, qp=replace(config.qp, warm_start=False))
    qp = WholeBodyQP(model, cold)
    ours = qp.solve(tasks)  # allocates the buffers of this contact set: not timed
    assemble, solve = [], []
    for _ in range(repeats):
        ours = qp.solve(tasks)
        assemble.append(ours.assemble_us)
        solve.append(ours.solve_us)
    theirs = placo_dynamics.solve(q, v, tasks)
    p_update, p_solve = [], []
    for _ in range(repeats):
        theirs = placo_dynamics.solve(q, v, tasks)
        p_update.append(theirs.update_us)
        p_solve.append(theirs.solve_us)
    if not theirs.success:
        raise PlacoDynamicsError(
            f"placo's DynamicsSolver found no solution (stance {', '.join(tasks.stance)})"
        )
    f_ours, m_ours = _our_wrenches(model, ours)
    d_tau = ours.torques - theirs.torques
    com_ours, trunk_ours = _task_errors(model, tasks, ours.accelerations)
    com_placo, trunk_placo = _task_errors(model, tasks, theirs.accelerations)
    return DynamicsComparison(
        stance=tuple(tasks.stance),
        ours_ok=ours.ok,
        placo_success=theirs.success,
        torques_ours=ours.torques.copy(),
        torques_placo=theirs.torques,
        torque_max_abs_difference=float(np.max(np.abs(d_tau))),
        torque_rms_difference=float(np.sqrt(np.mean(d_tau**2))),
        force_ours_in_world=f_ours,
        force_placo_in_world=theirs.force_in_world,
        moment_ours_in_world=m_ours,
        moment_placo_in_world=theirs.moment_in_world,
        force_max_abs_difference=_max_abs(f_ours, theirs.force_in_world),
        moment_max_abs_difference=_max_abs(m_ours, theirs.moment_in_world),
        acceleration_max_abs_difference=float(
            np.max(np.abs(ours.accelerations - theirs.accelerations))
        ),
        com_acceleration_error_ours=com_ours,
        com_acceleration_error_placo=com_placo,
        trunk_acceleration_error_ours=trunk_ours,
        trunk_acceleration_error_placo=trunk_placo,
        ours_update_us=statistics.median(update_us),
        ours_assemble_us=statistics.median(assemble),
        ours_solve_us=statistics.median(solve),
        placo_update_us=statistics.median(p_update),
        placo_solve_us=statistics.median(p_solve),
        repeats=repeats,
    )
