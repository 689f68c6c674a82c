"""The simulated world: one robot on a mixed-friction floor, stepped in torque control.

:class:`World` is built from the ``[robot]``, ``[floor]``, ``[sensors]`` and ``[sim]``
sections and a seed. :meth:`World.reset` stands the robot on the floor (its lowest point
touching it, found with ``getClosestPoints``, zero velocities); :meth:`World.step` applies one
vector of joint torques (clipped at the limits) for one ``dt_physics`` and returns the
:class:`~slipwalk.sim.readings.SensorReading` (for the controller and estimators) and, separately,
the :class:`~slipwalk.sim.readings.GroundTruth` (for metrics only).

Physics set-up, each point checked against PyBullet's behaviour:

* torque control: PyBullet's default velocity motors are switched off on every movable joint
  (``VELOCITY_CONTROL`` with zero force); joints outside ``joint_names`` are passive;
* friction: every robot link's ``lateralFriction`` is 1.0 (set in its own call, read back),
  so the floor box's value is the true coefficient; with the static-friction emulation the
  feet carry the multiplier mu(v)/mu_c instead (:mod:`slipwalk.sim.friction_emulation`);
* link damping is set to 0 (PyBullet's default 0.04 would act as air drag on the robot);
* inertias are those of the URDF (``URDF_USE_INERTIA_FROM_FILE``); self-collision is off;
* link states are read with ``computeForwardKinematics=1``: without it, the cached link poses
  after ``stepSimulation`` are those from before the step's integration while the base pose is
  current (measured: 8e-5 m of CoM error on a swaying robot);
* contact forces are read from the unfiltered ``getContactPoints()``, whose body order is the
  engine's: the force on body A is N n + f1 d1 + f2 d2 (with a body filter PyBullet swaps A
  and B and the normal, not the friction directions, which flips the friction's sign).

The same seed gives the same run bit for bit (sensor noise and faults are the only random
parts; a patchwork floor has its own seed in ``[floor.generator]``).
"""

from __future__ import annotations

import contextlib
import logging
import math
import struct
import weakref
from collections.abc import Sequence
from pathlib import Path
from time import perf_counter
from typing import Any

import numpy as np
import numpy.typing as npt
import pybullet as pb

from slipwalk.sim import vec3 as v3
from slipwalk.sim.config import FloorConfig, RobotConfig, SensorsConfig, SimConfig
from slipwalk.sim.errors import (
    SimulationError,
    TorqueInputError,
    UnknownLinkError,
    WorldClosedError,
)
from slipwalk.sim.floor import Floor, build_floor, set_lateral_friction
from slipwalk.sim.friction_emulation import StaticFrictionEmulation
from slipwalk.sim.readings import GroundTruth, SensorReading, new_foot_truth, new_ground_truth
from slipwalk.sim.robot import RobotDescription, describe_robot
from slipwalk.sim.sensors import SensorSuite

__all__ = ["World"]

logger = logging.getLogger(__name__)

Array = npt.NDArray[np.float64]

_MOVABLE = (pb.JOINT_REVOLUTE, pb.JOINT_PRISMATIC)


def _rot(quaternion: Sequence[float]) -> Array:
    return np.array(pb.getMatrixFromQuaternion(quaternion)).reshape(3, 3)


def _disconnect(client: int) -> None:
    with contextlib.suppress(pb.error):
        pb.disconnect(physicsClientId=client)


class World:
    """A PyBullet world with one robot (see the module docstring).

    Args:
        robot: ``[robot]``.
        floor: ``[floor]``.
        sensors: ``[sensors]``.
        sim: ``[sim]``.
        seed: Seed of the sensors' noise and faults.
        urdf_dir: Folder for the generated URDF (default: ``$TMPDIR/slipwalk-urdf``).
        reuse_buffers: Return the same arrays in every reading and ground truth, overwritten
            in place by the next :meth:`step` (or :meth:`reset`), instead of new ones: fewer
            allocations per tick, but a reading or truth must be used or copied before the
            next step. Default False: what a step returns stays valid.

    Attributes:
        description: The robot (:class:`~slipwalk.sim.robot.RobotDescription`).
        floor: The floor (:class:`~slipwalk.sim.floor.Floor`), with ``mu_at(x, y)``.
        client: PyBullet client id.
        body: PyBullet body id of the robot.
        emulation: The static-friction emulation.
        sensors: The sensor suite.
        sim_config: ``[sim]``.
        reuse_buffers: The option above.
        last_physics_seconds: Wall time of the last ``stepSimulation`` call (s), for profiling.
        last_read_seconds: Wall time of the last sensor and ground-truth read (s), for
            profiling.
    """

    def __init__(
        self,
        robot: RobotConfig,
        floor: FloorConfig,
        sensors: SensorsConfig,
        sim: SimConfig,
        seed: int = 0,
        urdf_dir: str | Path | None = None,
        reuse_buffers: bool = False,
    ) -> None:
        self.description: RobotDescription = describe_robot(robot, urdf_dir)
        self.sim_config = sim
        self.reuse_buffers = reuse_buffers
        self._dt = sim.dt_physics
        self._g = sim.gravity
        self.client: int = pb.connect(pb.GUI if sim.gui else pb.DIRECT)
        if self.client < 0:
            raise SimulationError("could not connect to PyBullet (a GUI may already be open)")
        self._finalizer = weakref.finalize(self, _disconnect, self.client)
        cid = self.client
        pb.resetSimulation(physicsClientId=cid)
        pb.setGravity(0.0, 0.0, -sim.gravity, physicsClientId=cid)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=sim.dt_physics,
            numSolverIterations=sim.solver_iterations,
            numSubSteps=0,
            deterministicOverlappingPairs=1,
            physicsClientId=cid,
        )
        self.floor: Floor = build_floor(cid, floor)
        self.emulation = StaticFrictionEmulation(floor.static_friction)
        d = self.description
        self.body: int = pb.loadURDF(
            str(d.urdf_path),
            basePosition=[0.0, 0.0, 2.0],
            flags=pb.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=cid,
        )
        self._index_robot()
        self._configure_robot()
        self.sensors = SensorSuite(
            sensors,
            d.n_joints,
            d.sole_size,
            sim.dt_physics,
            np.random.default_rng(seed),
            reuse_buffers,
        )
        self._zero_sole = [0.0] * (3 * self.sensors.sole_points_in_foot.shape[0])
        # The ground truth's arrays are slices of one flat array, new every tick (with
        # reuse_buffers, always the same one): per foot force, moment, CoP, sole position and
        # velocity (2 x 5 x 3); base position (3), orientation (4), linear and angular
        # velocity (3 + 3); CoM position and velocity (3 + 3); joint positions, velocities.
        n = d.n_joints
        sizes = [3] * 10 + [3, 4, 3, 3, 3, 3, n, n]
        ends = np.cumsum(sizes).tolist()
        self._truth_slices = tuple(slice(e - k, e) for e, k in zip(ends, sizes, strict=True))
        self._truth_packer = struct.Struct(f"{ends[-1]}d")
        self._truth_buffer: tuple[memoryview, list[Array]] | None = None
        if reuse_buffers:
            tb = np.empty(ends[-1])
            self._truth_buffer = (tb.data, [tb[s] for s in self._truth_slices])
        self._pending_forces: list[tuple[int, list[float], list[float]]] = []
        self.last_physics_seconds = 0.0
        self.last_read_seconds = 0.0
        self.reset()

    # ----------------------------------------------------------------------------------------
    # Set-up
    # ----------------------------------------------------------------------------------------

    def _index_robot(self) -> None:
        cid, body, d = self.client, self.body, self.description
        n = pb.getNumJoints(body, physicsClientId=cid)
        joints: dict[str, int] = {}
        links: dict[str, int] = {d.root_link: -1}
        movable = []
        for i in range(n):
            info = pb.getJointInfo(body, i, physicsClientId=cid)
            joints[info[1].decode()] = i
            links[info[12].decode()] = i
            if info[2] in _MOVABLE:
                movable.append(i)
        self._joint_index = joints
        self._link_index = links
        self._movable = movable
        missing = [j for j in (*d.joint_names, *d.ankle_joints) if j not in joints]
        missing += [
            lk
            for lk in (*d.foot_links, *d.foot_frames, d.trunk_link, d.imu_link)
            if lk not in links
        ]
        if missing:
            raise SimulationError(f"{d.urdf_path}: PyBullet did not find {missing}")
        self._act = [joints[j] for j in d.joint_names]
        self._n = len(self._act)
        ankle = [joints[j] for j in d.ankle_joints]
        extra = [j for j in ankle if j not in self._act]
        self._joint_query = self._act + extra
        self._ankle_pos = [self._joint_query.index(j) for j in ankle]
        self._torque_limits = np.asarray(d.torque_limits, dtype=float)
        self._torque_limit_list: list[float] = self._torque_limits.tolist()
        # Masses, for the centre of mass.
        masses = {-1: pb.getDynamicsInfo(body, -1, physicsClientId=cid)[0]}
        for i in range(n):
            masses[i] = pb.getDynamicsInfo(body, i, physicsClientId=cid)[0]
        self._mass_total = float(sum(masses.values()))
        self._mass_base = masses[-1]
        info = pb.getDynamicsInfo(body, -1, physicsClientId=cid)
        self._base_local_pos = np.asarray(info[3], dtype=float)
        self._base_local_rot = _rot(info[4])
        self._base_local_pos_t: v3.Vec3 = (info[3][0], info[3][1], info[3][2])
        self._base_local_rot_t: v3.Mat3 = v3.mat_t(pb.getMatrixFromQuaternion(info[4]))
        # One getLinkStates query: feet, sole frames, IMU, trunk, then every massive link.
        foot = [links[lk] for lk in d.foot_links]
        sole = [links[lk] for lk in d.foot_frames]
        imu = links[d.imu_link]
        trunk = links[d.trunk_link]
        query: list[int] = []
        for i in (*foot, *sole, imu, trunk):
            if i >= 0 and i not in query:
                query.append(i)
        massive = [i for i in range(n) if masses[i] > 0.0]
        for i in massive:
            if i not in query:
                query.append(i)
        self._link_query = query
        pos = {i: k for k, i in enumerate(query)}
        self._q_foot = [pos[i] for i in foot]
        self._q_sole = [pos[i] for i in sole]
        self._q_imu = pos[imu] if imu >= 0 else -1
        self._q_trunk = pos[trunk] if trunk >= 0 else -1
        self._massive = [(pos[i], masses[i]) for i in massive]
        self._foot_links = foot
        self._foot_set = {foot[0]: 0, foot[1]: 1}
        if abs(self._mass_total - d.total_mass) > 1e-6 * max(1.0, d.total_mass):
            raise SimulationError(
                f"PyBullet mass {self._mass_total} kg differs from the URDF's {d.total_mass} kg "
                "(a link without an inertial block gets 1 kg)"
            )

    def _configure_robot(self) -> None:
        cid, body = self.client, self.body
        n = pb.getNumJoints(body, physicsClientId=cid)
        for link in range(-1, n):
            pb.changeDynamics(body, link, linearDamping=0.0, physicsClientId=cid)
            pb.changeDynamics(body, link, angularDamping=0.0, physicsClientId=cid)
            if link >= 0:
                pb.changeDynamics(body, link, jointDamping=0.0, physicsClientId=cid)
            set_lateral_friction(cid, body, link, 1.0)
        pb.setJointMotorControlArray(
            body,
            self._movable,
            pb.VELOCITY_CONTROL,
            targetVelocities=[0.0] * len(self._movable),
            forces=[0.0] * len(self._movable),
            physicsClientId=cid,
        )
        for name in self.description.ankle_joints:
            pb.enableJointForceTorqueSensor(
                body, self._joint_index[name], enableSensor=True, physicsClientId=cid
            )

    # ----------------------------------------------------------------------------------------
    # Public API
    # ----------------------------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulation time since the reset (s)."""
        return self._step * self._dt

    @property
    def step_count(self) -> int:
        """Physics steps since the reset."""
        return self._step

    @property
    def dt_physics(self) -> float:
        """Physics step (s)."""
        return self._dt

    def link_index(self, name: str) -> int:
        """PyBullet link index of link ``name`` (-1 for the root link).

        Raises:
            UnknownLinkError: no such link.
        """
        if name not in self._link_index:
            raise UnknownLinkError(name, sorted(self._link_index))
        return self._link_index[name]

    def close(self) -> None:
        """Disconnect from PyBullet (the world cannot be used afterwards)."""
        self._finalizer()

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _require_open(self) -> None:
        if not self._finalizer.alive:
            raise WorldClosedError("the world is closed")

    def reset(
        self,
        joint_positions: Sequence[float] | Array | None = None,
        base_xy: tuple[float, float] | None = None,
        yaw: float | None = None,
    ) -> tuple[SensorReading, GroundTruth]:
        """Stand the robot on the floor, at rest, and return the readings at t = 0.

        The robot's lowest point is put on the floor (``getClosestPoints``), velocities are
        zero. No physics step has run yet: in the t = 0 reading and truth, contact forces,
        sole forces and ankle F/T are zero; they appear from the first :meth:`step`.

        Args:
            joint_positions: Joint positions (rad, order of ``description.joint_names``);
                default the standing configuration.
            base_xy: Position (x, y) of the root frame (m); default ``[sim] initial_base_xy``.
            yaw: Heading (rad); default ``[sim] initial_yaw``.
        """
        self._require_open()
        d = self.description
        q = np.asarray(
            d.standing_joint_positions if joint_positions is None else joint_positions,
            dtype=float,
        )
        if q.shape != (self._n,) or not np.all(np.isfinite(q)):
            raise TorqueInputError(self._n, q.shape, "(reset joint positions, rad)")
        xy = self.sim_config.initial_base_xy if base_xy is None else base_xy
        psi = self.sim_config.initial_yaw if yaw is None else yaw
        cid, body = self.client, self.body
        for j in self._movable:
            pb.resetJointState(body, j, 0.0, 0.0, physicsClientId=cid)
        for j, qj in zip(self._act, q, strict=True):
            pb.resetJointState(body, j, float(qj), 0.0, physicsClientId=cid)
        orn = pb.getQuaternionFromEuler([0.0, 0.0, psi])
        z = 2.0
        self._set_root_pose([xy[0], xy[1], z], orn)
        gap = self._floor_gap()
        self._set_root_pose([xy[0], xy[1], z - gap], orn)
        pb.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=cid)
        self._pending_forces.clear()
        self._step = 0
        self._prev_sole_velocity: list[v3.Vec3] = [(0.0, 0.0, 0.0), (0.0, 0.0, 0.0)]
        self._prev_imu_velocity: v3.Vec3 = (0.0, 0.0, 0.0)
        self._sliding_speed = [0.0, 0.0]
        self._multiplier = [self.emulation.multiplier(0.0)] * 2
        self.sensors.reset()
        zeros = np.zeros(self._n)
        none = np.zeros(self._n, dtype=bool)
        zeros.flags.writeable = False
        none.flags.writeable = False
        return self._read(zeros, none)

    def readings_at_rest(self, count: int, seed: int) -> list[SensorReading]:
        """``count`` more readings of the state of the last :meth:`reset`, with noise and
        faults drawn from their own stream (``seed``): a robot at rest read again before its
        controller starts, to confirm a first reading that a fault may have spoiled. The
        world's own readings from the next :meth:`step` on are the same with or without them.

        Raises:
            RuntimeError: A physics step has run since the reset.
        """
        self._require_open()
        if self._step != 0:
            raise RuntimeError("readings_at_rest needs the state of a reset, before any step")
        rng = np.random.default_rng([seed, 3])
        zeros = np.zeros(self._n)
        none = np.zeros(self._n, dtype=bool)
        return [self.sensors.read_apart(0, 0.0, zeros, none, rng) for _ in range(count)]

    def apply_force(
        self,
        force_in_world: Sequence[float],
        link: str | None = None,
        position_in_world: Sequence[float] | None = None,
    ) -> None:
        """Apply an external force (N) during the next step only (a push, a disturbance).

        Args:
            force_in_world: The force (N).
            link: The link it acts on; default the trunk.
            position_in_world: Where (m); default the link's centre of mass.
        """
        self._require_open()
        name = self.description.trunk_link if link is None else link
        if name not in self._link_index:
            raise UnknownLinkError(name, sorted(self._link_index))
        index = self._link_index[name]
        if position_in_world is None:
            if index < 0:
                pos = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)[0]
            else:
                pos = pb.getLinkState(self.body, index, physicsClientId=self.client)[0]
            position_in_world = pos
        self._pending_forces.append(
            (index, [float(f) for f in force_in_world], [float(p) for p in position_in_world])
        )

    def step(self, joint_torques: Sequence[float] | Array) -> tuple[SensorReading, GroundTruth]:
        """Apply ``joint_torques`` (N m, order of ``joint_names``) for one ``dt_physics``.

        Torques beyond ``torque_limits`` are clipped; the reading reports the applied torques
        and which were clipped.

        Raises:
            TorqueInputError: wrong length, or a NaN / infinite torque.
        """
        self._require_open()
        tau = np.array(joint_torques, dtype=float)  # a copy: it is frozen into the reading
        if tau.shape != (self._n,):
            raise TorqueInputError(self._n, tau.shape)
        forces = tau.tolist()
        # A NaN or an infinity makes the sum NaN or infinite: a finite sum clears them all
        # (a non-finite one may also be an overflow, hence the exact check).
        if not math.isfinite(sum(forces)) and not np.isfinite(tau).all():
            raise TorqueInputError(self._n, tau.shape, "a torque is NaN or infinite")
        # Which torques exceed their limits, on Python floats (|tau| > limit, as NumPy's).
        over = [abs(f) > limit for f, limit in zip(forces, self._torque_limit_list, strict=True)]
        clipped = np.array(over, dtype=bool)
        if any(over):
            lim = self._torque_limits
            tau = np.clip(tau, -lim, lim)
            forces = tau.tolist()
        cid, body = self.client, self.body
        pb.setJointMotorControlArray(
            body, self._act, pb.TORQUE_CONTROL, forces=forces, physicsClientId=cid
        )
        if self.emulation.enabled:
            for i in (0, 1):
                self._multiplier[i] = self.emulation.apply(
                    cid, body, self._foot_links[i], self._sliding_speed[i]
                )
        for index, force, pos in self._pending_forces:
            pb.applyExternalForce(body, index, force, pos, pb.WORLD_FRAME, physicsClientId=cid)
        self._pending_forces.clear()
        t0 = perf_counter()
        pb.stepSimulation(physicsClientId=cid)
        t1 = perf_counter()
        self.last_physics_seconds = t1 - t0
        self._step += 1
        tau.flags.writeable = False
        clipped.flags.writeable = False
        result = self._read(tau, clipped)
        self.last_read_seconds = perf_counter() - t1
        return result

    # ----------------------------------------------------------------------------------------
    # Internals
    # ----------------------------------------------------------------------------------------

    def _set_root_pose(self, position: Sequence[float], orientation: Sequence[float]) -> None:
        """Place the root link's URDF frame (PyBullet's base pose is its inertial frame)."""
        r_root = _rot(orientation)
        com = np.asarray(position) + r_root @ self._base_local_pos
        r_com = r_root @ self._base_local_rot
        quat = _quat_from_matrix(r_com)
        pb.resetBasePositionAndOrientation(
            self.body, com.tolist(), quat, physicsClientId=self.client
        )

    def _floor_gap(self) -> float:
        """Smallest distance between the robot and the floor (m), negative if penetrating."""
        gap = math.inf
        for fb in self.floor.body_ids:
            for p in pb.getClosestPoints(self.body, fb, 5.0, physicsClientId=self.client):
                gap = min(gap, p[8])
        if not math.isfinite(gap):
            raise SimulationError("the robot is more than 5 m away from the floor")
        return gap

    def _read(
        self, tau: Array, clipped: npt.NDArray[np.bool_]
    ) -> tuple[SensorReading, GroundTruth]:
        """Read the engine's state once and build the reading and the ground truth.

        This runs every tick, so it is written for CPython's speed: five PyBullet queries,
        small vectors as float locals and tuples (the formulas of :mod:`slipwalk.sim.vec3`,
        written out in the same order of operations, so the results are the same to the bit),
        each foot's contact points summed in one pass (ground truth and sole sensors together),
        and the sensor values handed to the sensor bank as one flat list. The stages: the base
        and the CoM (:meth:`_read_base`), the trunk and the IMU (:meth:`_read_imu`), the
        contact points by foot (:meth:`_contacts_by_foot`), each foot (:meth:`_read_foot`),
        then the reading and the truth (:meth:`_ground_truth`).
        """
        cid, body = self.client, self.body
        js = pb.getJointStates(body, self._joint_query, physicsClientId=cid)
        ls = pb.getLinkStates(
            body,
            self._link_query,
            computeLinkVelocity=1,
            computeForwardKinematics=1,
            physicsClientId=cid,
        )
        base_pos, base_orn = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
        base_v, base_w = pb.getBaseVelocity(body, physicsClientId=cid)
        contacts = pb.getContactPoints(physicsClientId=cid)
        n = self._n
        q_list = [s[0] for s in js[:n]]
        dq_list = [s[1] for s in js[:n]]

        p_root, r_root, v_root, com = self._read_base(ls, base_pos, base_orn, base_v, base_w)
        p_trunk, r_trunk, imu = self._read_imu(ls, p_root, r_root, v_root, base_w)
        foot_contacts, other_contact = self._contacts_by_foot(contacts)
        sensors = self.sensors
        sole_due = sensors.sole_forces_due(self._step)
        wrench: list[float] = []
        foot_acc: list[float] = []
        sole_forces: list[float] = []
        truth_values: list[float] = []  # the ground truth's arrays, flat
        foot_scalars: list[tuple[float, int, float, float, float]] = []
        for i in (0, 1):
            w, acc, sole, values, scalars = self._read_foot(i, js, ls, foot_contacts[i], sole_due)
            wrench += w
            foot_acc += acc
            sole_forces += sole
            truth_values += values
            foot_scalars.append(scalars)

        # Sensor reading (the values flat, in the bank's channel order), then ground truth.
        time = self._step * self._dt
        reading = sensors.read_values(
            self._step,
            time,
            [*wrench, *foot_acc, *imu, *q_list, *dq_list, *sole_forces],
            tau,
            clipped,
        )
        truth = self._ground_truth(
            time,
            truth_values,
            foot_scalars,
            (p_root, r_root, v_root, base_w),
            com,
            (q_list, dq_list),
            other_contact,
            (p_trunk, r_trunk),
        )
        return reading, truth

    def _read_base(
        self,
        ls: Sequence[Any],
        base_pos: v3.Vec3,
        base_orn: Sequence[float],
        base_v: v3.Vec3,
        base_w: v3.Vec3,
    ) -> tuple[v3.Vec3, Sequence[float], v3.Vec3, tuple[float, ...]]:
        """The root frame's position, rotation (row-major 9-tuple) and velocity, and the CoM's
        position and velocity (six floats), from the link states."""
        # Base (the root link's URDF frame; PyBullet's base pose is its inertial frame):
        # R_root = R_com R_local^T, p_root = p_com - R_root p_local, v_root = v + w x r.
        r_root = v3.mat_mul(pb.getMatrixFromQuaternion(base_orn), self._base_local_rot_t)
        p_root = v3.sub(base_pos, v3.m_v(r_root, self._base_local_pos_t))
        bx, by, bz = base_pos
        v_root = v3.point_velocity(base_v, base_w, p_root, base_pos)
        # Centre of mass: the masses times the links' CoM positions and velocities, summed in
        # link order.
        mb = self._mass_base
        cx, cy, cz = mb * bx, mb * by, mb * bz
        vx, vy, vz = mb * base_v[0], mb * base_v[1], mb * base_v[2]
        for k, m in self._massive:
            p, _, _, _, _, _, v, _ = ls[k]
            cx += m * p[0]
            cy += m * p[1]
            cz += m * p[2]
            vx += m * v[0]
            vy += m * v[1]
            vz += m * v[2]
        inv_m = 1.0 / self._mass_total
        return (
            p_root,
            r_root,
            v_root,
            (cx * inv_m, cy * inv_m, cz * inv_m, vx * inv_m, vy * inv_m, vz * inv_m),
        )

    def _read_imu(
        self,
        ls: Sequence[Any],
        p_root: v3.Vec3,
        r_root: Sequence[float],
        v_root: v3.Vec3,
        base_w: Sequence[float],
    ) -> tuple[Sequence[float], Sequence[float], tuple[float, ...]]:
        """The trunk's position and rotation, and the IMU's specific force and angular
        velocity in its own frame (the acceleration differenced over the step)."""
        dt, g = self._dt, self._g
        # Trunk and IMU.
        if self._q_trunk >= 0:
            st = ls[self._q_trunk]
            p_trunk, r_trunk = st[4], pb.getMatrixFromQuaternion(st[5])
        else:
            p_trunk, r_trunk = p_root, r_root
        if self._q_imu >= 0:
            p_c, _, _, _, p_i, orn_i, v_c, w_imu = ls[self._q_imu]
            r = pb.getMatrixFromQuaternion(orn_i)
            v_imu = v3.point_velocity(v_c, w_imu, p_i, p_c)
        else:
            r, w_imu, v_imu = r_root, base_w, v_root
        pv = self._prev_imu_velocity
        ax, ay, az = (v_imu[0] - pv[0]) / dt, (v_imu[1] - pv[1]) / dt, (v_imu[2] - pv[2]) / dt + g
        self._prev_imu_velocity = v_imu
        wx, wy, wz = w_imu
        imu = (  # R^T a and R^T w
            r[0] * ax + r[3] * ay + r[6] * az,
            r[1] * ax + r[4] * ay + r[7] * az,
            r[2] * ax + r[5] * ay + r[8] * az,
            r[0] * wx + r[3] * wy + r[6] * wz,
            r[1] * wx + r[4] * wy + r[7] * wz,
            r[2] * wx + r[5] * wy + r[8] * wz,
        )

        return p_trunk, r_trunk, imu

    def _contacts_by_foot(
        self, contacts: Sequence[Any]
    ) -> tuple[tuple[list[Any], list[Any]], bool]:
        """The contact points of each foot (engine order kept within a foot), and whether
        another link of the robot touches something with a positive normal force."""
        body = self.body
        # Contact points, split by foot (engine order is kept within a foot).
        foot_set = self._foot_set
        foot_contacts: tuple[list[Any], list[Any]] = ([], [])  # PyBullet contact tuples
        other_contact = False
        for cp in contacts:
            if cp[1] == body:
                foot = foot_set.get(cp[3])
            elif cp[2] == body:
                foot = foot_set.get(cp[4])
            else:
                continue
            if foot is None:
                if cp[9] > 0.0:
                    other_contact = True
                continue
            foot_contacts[foot].append(cp)
        return foot_contacts, other_contact

    def _read_foot(
        self,
        i: int,
        js: Sequence[Any],
        ls: Sequence[Any],
        contacts: Sequence[Any],
        sole_due: bool,
    ) -> tuple[
        tuple[float, ...],
        tuple[float, ...],
        list[float],
        list[float],
        tuple[float, int, float, float, float],
    ]:
        """Foot ``i``: the ankle F/T (foot on leg, sole frame, about the ankle), the sole's
        accelerometer, then one pass over its contact points for the ground truth and the
        sole sensors. Returns the wrench, the specific force, the sole forces (flat), the
        truth's arrays (flat) and its scalars (F_N, contact count, |F_t|, speed, mu)."""
        body, dt, g = self.body, self._dt, self._g
        sensors = self.sensors
        rect = sensors.sole_rectangle
        x0, x1, y0, y1 = rect if rect is not None else (0.0, 1.0, 0.0, 1.0)
        len_x, len_y = x1 - x0, y1 - y0
        mu_by_body = self.floor.mu_by_body
        nan = math.nan
        p_com, orn_in, _, _, p_ankle, _, v_com, w_foot = ls[self._q_foot[i]]
        p_sole, orn_sole = ls[self._q_sole[i]][4:6]
        ri = pb.getMatrixFromQuaternion(orn_in)
        r = pb.getMatrixFromQuaternion(orn_sole)
        re = js[self._ankle_pos[i]][2]
        # PyBullet's reaction is the leg's wrench on the foot, in the principal-inertia
        # frame, about the foot's CoM: f = R_in (-F), m = R_in (-M) + (p_com - p_ankle) x f.
        f0, f1, f2, m0, m1, m2 = -re[0], -re[1], -re[2], -re[3], -re[4], -re[5]
        fx = ri[0] * f0 + ri[1] * f1 + ri[2] * f2
        fy = ri[3] * f0 + ri[4] * f1 + ri[5] * f2
        fz = ri[6] * f0 + ri[7] * f1 + ri[8] * f2
        dx, dy, dz = p_com[0] - p_ankle[0], p_com[1] - p_ankle[1], p_com[2] - p_ankle[2]
        mx = (ri[0] * m0 + ri[1] * m1 + ri[2] * m2) + (dy * fz - dz * fy)
        my = (ri[3] * m0 + ri[4] * m1 + ri[5] * m2) + (dz * fx - dx * fz)
        mz = (ri[6] * m0 + ri[7] * m1 + ri[8] * m2) + (dx * fy - dy * fx)
        wrench = (
            r[0] * fx + r[3] * fy + r[6] * fz,
            r[1] * fx + r[4] * fy + r[7] * fz,
            r[2] * fx + r[5] * fy + r[8] * fz,
            r[0] * mx + r[3] * my + r[6] * mz,
            r[1] * mx + r[4] * my + r[7] * mz,
            r[2] * mx + r[5] * my + r[8] * mz,
        )
        # Sole centre: v + w x (p_sole - p_com); its acceleration over the step.
        v_sole = v3.point_velocity(v_com, w_foot, p_sole, p_com)
        pv = self._prev_sole_velocity[i]
        ax = (v_sole[0] - pv[0]) / dt
        ay = (v_sole[1] - pv[1]) / dt
        az = (v_sole[2] - pv[2]) / dt + g
        self._prev_sole_velocity[i] = v_sole
        foot_acc = (
            r[0] * ax + r[3] * ay + r[6] * az,
            r[1] * ax + r[4] * ay + r[7] * az,
            r[2] * ax + r[5] * ay + r[8] * az,
        )

        # Contacts (the force on body A is N n + f1 d1 + f2 d2): total force and moment
        # about the sole centre, sum of N, N mu and N p; in the sole frame, the position
        # (x, y) and force of each point for the sole sensors.
        sx, sy, sz = p_sole
        tf0 = tf1 = tf2 = tm0 = tm1 = tm2 = fn_sum = fn_mu = np0 = np1 = np2 = 0.0
        s0 = s1 = s2 = su0 = su1 = su2 = sv0 = sv1 = sv2 = sw0 = sw1 = sw2 = 0.0
        points: list[tuple[float, float, float, float, float]] = []
        bilinear = sole_due and rect is not None
        for cp in contacts:
            _, body_a, body_b, _, _, pos_a, pos_b, nrm, _, fn, l1, d1, l2, d2 = cp
            if body_a == body:
                pos, other = pos_a, body_b
                f0 = fn * nrm[0] + l1 * d1[0] + l2 * d2[0]
                f1 = fn * nrm[1] + l1 * d1[1] + l2 * d2[1]
                f2 = fn * nrm[2] + l1 * d1[2] + l2 * d2[2]
            else:  # the robot is body B: minus the force on A
                pos, other = pos_b, body_a
                f0 = -(fn * nrm[0] + l1 * d1[0] + l2 * d2[0])
                f1 = -(fn * nrm[1] + l1 * d1[1] + l2 * d2[1])
                f2 = -(fn * nrm[2] + l1 * d1[2] + l2 * d2[2])
            px, py, pz = pos
            rx, ry, rz = px - sx, py - sy, pz - sz
            tf0 += f0
            tf1 += f1
            tf2 += f2
            tm0 += ry * f2 - rz * f1  # moment (p - p_sole) x f
            tm1 += rz * f0 - rx * f2
            tm2 += rx * f1 - ry * f0
            fn_sum += fn
            fn_mu += fn * mu_by_body.get(other, nan)
            np0 += fn * px
            np1 += fn * py
            np2 += fn * pz
            if not sole_due:
                continue
            # Position (x, y) and force in the sole frame: R^T (.) with r row-major.
            xs = r[0] * rx + r[3] * ry + r[6] * rz
            ys = r[1] * rx + r[4] * ry + r[7] * rz
            gx = r[0] * f0 + r[3] * f1 + r[6] * f2
            gy = r[1] * f0 + r[4] * f1 + r[7] * f2
            gz = r[2] * f0 + r[5] * f1 + r[8] * f2
            if not bilinear:
                points.append((xs, ys, gx, gy, gz))
                continue
            # Bilinear shares (SensorSuite.sole_forces_from_contacts, summed here).
            u = (xs - x0) / len_x
            u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
            v = (ys - y0) / len_y
            v = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)
            uv = u * v
            s0 += gx
            s1 += gy
            s2 += gz
            su0 += u * gx
            su1 += u * gy
            su2 += u * gz
            sv0 += v * gx
            sv1 += v * gy
            sv2 += v * gz
            sw0 += uv * gx
            sw1 += uv * gy
            sw2 += uv * gz
        count = len(contacts)
        if not sole_due or count == 0:
            sole_forces = self._zero_sole
        elif bilinear:
            sole_forces = sensors.sole_forces_from_sums(
                (s0, s1, s2, su0, su1, su2, sv0, sv1, sv2, sw0, sw1, sw2)
            )
        else:
            sole_forces = sensors.sole_forces_from_contacts(points)

        speed = math.hypot(v_sole[0], v_sole[1])
        self._sliding_speed[i] = speed
        if fn_sum > 0.0:
            inv = 1.0 / fn_sum
            cop = (np0 * inv, np1 * inv, np2 * inv)
            mu = fn_mu * inv
        else:
            cop = (nan, nan, nan)
            mu = nan
        truth_values = [tf0, tf1, tf2, tm0, tm1, tm2, *cop, *p_sole, *v_sole]
        return (
            wrench,
            foot_acc,
            sole_forces,
            truth_values,
            (fn_sum, count, math.hypot(tf0, tf1), speed, mu),
        )

    def _ground_truth(
        self,
        time: float,
        truth_values: list[float],
        foot_scalars: list[tuple[float, int, float, float, float]],
        base: tuple[v3.Vec3, Sequence[float], v3.Vec3, Sequence[float]],
        com: tuple[float, ...],
        joints: tuple[list[float], list[float]],
        other_contact: bool,
        trunk: tuple[Sequence[float], Sequence[float]],
    ) -> GroundTruth:
        """The ground truth of the step from the values read (its arrays are slices of one
        flat array, see ``__init__``)."""
        p_root, r_root, v_root, base_w = base
        q_list, dq_list = joints
        p_trunk, r_trunk = trunk
        emulation = self.emulation
        truth_values += (
            *p_root,
            *_quat_from_rows(r_root),
            *v_root,
            *base_w,
            *com,
            *q_list,
            *dq_list,
        )
        if self._truth_buffer is None:
            tb = np.empty(self._truth_packer.size // 8)
            self._truth_packer.pack_into(tb.data, 0, *truth_values)
            arrays = [tb[s] for s in self._truth_slices]
        else:
            view, arrays = self._truth_buffer
            self._truth_packer.pack_into(view, 0, *truth_values)
        feet = []
        for i, (fn_sum, count, tangential, speed, mu) in enumerate(foot_scalars):
            force, moment, cop_array, position, velocity = arrays[5 * i : 5 * i + 5]
            feet.append(
                new_foot_truth(
                    in_contact=fn_sum > 0.0,
                    n_contact_points=count,
                    force_in_world=force,
                    moment_in_world=moment,
                    cop_in_world=cop_array,
                    normal_force=fn_sum,
                    tangential_force=tangential,
                    sole_position_in_world=position,
                    sole_velocity_in_world=velocity,
                    sliding_speed=speed,
                    mu=mu,
                    mu_static=emulation.static_coefficient(mu),
                    mu_applied=mu * self._multiplier[i],
                    friction_limit=mu * fn_sum,
                )
            )
        tilt = math.acos(max(-1.0, min(1.0, r_trunk[8])))
        height = p_trunk[2]
        cfg = self.sim_config
        return new_ground_truth(
            time=time,
            feet=(feet[0], feet[1]),
            other_contact=other_contact,
            base_position_in_world=arrays[10],
            base_orientation_in_world=arrays[11],
            base_linear_velocity_in_world=arrays[12],
            base_angular_velocity_in_world=arrays[13],
            com_position_in_world=arrays[14],
            com_velocity_in_world=arrays[15],
            joint_positions=arrays[16],
            joint_velocities=arrays[17],
            trunk_height=height,
            trunk_tilt=tilt,
            fallen=height < cfg.fall_min_trunk_height or tilt > cfg.fall_max_tilt,
        )


def _quat_from_rows(r: Sequence[float]) -> list[float]:
    """Quaternion (x, y, z, w) of a row-major 9-tuple rotation matrix (Shepperd's method).

    :func:`_quat_from_matrix` on Python floats (the same operations, without NumPy).
    """
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = (float(v) for v in r)
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w = 0.25 * s
        x = (r21 - r12) / s
        y = (r02 - r20) / s
        z = (r10 - r01) / s
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        w = (r21 - r12) / s
        x = 0.25 * s
        y = (r01 + r10) / s
        z = (r02 + r20) / s
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        w = (r02 - r20) / s
        x = (r01 + r10) / s
        y = 0.25 * s
        z = (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        w = (r10 - r01) / s
        x = (r02 + r20) / s
        y = (r12 + r21) / s
        z = 0.25 * s
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    return [x, y, z, w]


def _quat_from_matrix(r: Array) -> list[float]:
    """Quaternion (x, y, z, w) of rotation matrix ``r`` (Shepperd's method)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w = 0.25 * s
        x = (r[2, 1] - r[1, 2]) / s
        y = (r[0, 2] - r[2, 0]) / s
        z = (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        w = (r[2, 1] - r[1, 2]) / s
        x = 0.25 * s
        y = (r[0, 1] + r[1, 0]) / s
        z = (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        w = (r[0, 2] - r[2, 0]) / s
        x = (r[0, 1] + r[1, 0]) / s
        y = 0.25 * s
        z = (r[1, 2] + r[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        w = (r[1, 0] - r[0, 1]) / s
        x = (r[0, 2] + r[2, 0]) / s
        y = (r[1, 2] + r[2, 1]) / s
        z = 0.25 * s
    if w < 0.0:
        x, y, z, w = -x, -y, -z, -w
    return [float(x), float(y), float(z), float(w)]
