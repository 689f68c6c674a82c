"""The simulated world: one robot on a mixed-friction floor, stepped in torque control.

:class:`World` is built from the ``[robot]``, ``[floor]``, ``[sensors]`` and ``[sim]``
sections and a seed. :meth:`World.reset` stands the robot on the floor (its lowest point
touching it, found with ``getClosestPoints``, zero velocities); :meth:`World.step` applies one
vector of joint torques (clipped at the limits) for one ``dt_physics`` and returns the
:class:`~sim.readings.SensorReading` (for the controller and estimators) and, separately,
the :class:`~sim.readings.GroundTruth` (for metrics only).

Physics set-up, each point checked against PyBullet's behaviour:

* torque control: PyBullet's default velocity motors are switched off on every movable joint
  (``VELOCITY_CONTROL`` with zero force); joints outside ``joint_names`` are passive;
* friction: every robot link's ``lateralFriction`` is 1.0 (set in its own call, read back),
  so the floor box's value is the true coefficient; with the static-friction emulation the
  feet carry the multiplier mu(v)/mu_c instead (:mod:`sim.friction_emulation`);
* link damping is set to 0 (PyBullet's default 0.04 would act as air drag on the robot);
* inertias are those of the URDF (``URDF_USE_INERTIA_FROM_FILE``); self-collision is off;
* link states are read with ``computeForwardKinematics=1``: without it, the cached link poses
  after ``stepSimulation`` are those from before the step's integration while the base pose is
  current (measured: 8e-5 m of CoM error on a swaying robot, 3 us saved);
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
import weakref
from collections.abc import Sequence
from pathlib import Path
from time import perf_counter

import numpy as np
import numpy.typing as npt
import pybullet as pb

from sim import vec3 as v3
from sim.config import FloorConfig, RobotConfig, SensorsConfig, SimConfig
from sim.errors import SimulationError, TorqueInputError, UnknownLinkError, WorldClosedError
from sim.floor import Floor, build_floor, set_lateral_friction
from sim.friction_emulation import StaticFrictionEmulation
from sim.readings import FootTruth, GroundTruth, SensorReading
from sim.robot import RobotDescription, describe_robot
from sim.sensors import SensorSuite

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

    Attributes:
        description: The robot (:class:`~sim.robot.RobotDescription`).
        floor: The floor (:class:`~sim.floor.Floor`), with ``mu_at(x, y)``.
        client: PyBullet client id.
        body: PyBullet body id of the robot.
        emulation: The static-friction emulation.
        sensors: The sensor suite.
        sim_config: ``[sim]``.
        last_physics_seconds: Wall time of the last ``stepSimulation`` call (s), for profiling.
    """

    def __init__(
        self,
        robot: RobotConfig,
        floor: FloorConfig,
        sensors: SensorsConfig,
        sim: SimConfig,
        seed: int = 0,
        urdf_dir: str | Path | None = None,
    ) -> None:
        self.description: RobotDescription = describe_robot(robot, urdf_dir)
        self.sim_config = sim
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
            sensors, d.n_joints, d.sole_size, sim.dt_physics, np.random.default_rng(seed)
        )
        self._pending_forces: list[tuple[int, list[float], list[float]]] = []
        self.last_physics_seconds = 0.0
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
        if not np.all(np.isfinite(tau)):
            raise TorqueInputError(self._n, tau.shape, "a torque is NaN or infinite")
        lim = self._torque_limits
        clipped = np.abs(tau) > lim
        if clipped.any():
            tau = np.clip(tau, -lim, lim)
        cid, body = self.client, self.body
        pb.setJointMotorControlArray(
            body, self._act, pb.TORQUE_CONTROL, forces=tau.tolist(), physicsClientId=cid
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
        self.last_physics_seconds = perf_counter() - t0
        self._step += 1
        tau.flags.writeable = False
        clipped.flags.writeable = False
        return self._read(tau, clipped)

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

        Small vectors are handled as tuples (:mod:`sim.vec3`): this runs every tick.
        """
        cid, body, dt, g = self.client, self.body, self._dt, self._g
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
        q = np.array([s[0] for s in js[:n]])
        dq = np.array([s[1] for s in js[:n]])

        # Base (the root link's URDF frame; PyBullet's base pose is its inertial frame).
        r_base_com = pb.getMatrixFromQuaternion(base_orn)
        r_root = v3.mat_mul(r_base_com, self._base_local_rot_t)
        p_root = v3.sub(base_pos, v3.m_v(r_root, self._base_local_pos_t))
        v_root = v3.add(base_v, v3.cross(base_w, v3.sub(p_root, base_pos)))
        # Centre of mass.
        mb = self._mass_base
        cx, cy, cz = mb * base_pos[0], mb * base_pos[1], mb * base_pos[2]
        vx, vy, vz = mb * base_v[0], mb * base_v[1], mb * base_v[2]
        for k, m in self._massive:
            st = ls[k]
            p, v = st[0], st[6]
            cx += m * p[0]
            cy += m * p[1]
            cz += m * p[2]
            vx += m * v[0]
            vy += m * v[1]
            vz += m * v[2]
        inv_m = 1.0 / self._mass_total

        # Trunk and IMU.
        if self._q_trunk >= 0:
            st = ls[self._q_trunk]
            p_trunk, r_trunk = st[4], pb.getMatrixFromQuaternion(st[5])
        else:
            p_trunk, r_trunk = p_root, r_root
        if self._q_imu >= 0:
            st = ls[self._q_imu]
            r_imu = pb.getMatrixFromQuaternion(st[5])
            w_imu = st[7]
            v_imu = v3.add(st[6], v3.cross(w_imu, v3.sub(st[4], st[0])))
        else:
            r_imu, w_imu, v_imu = r_root, base_w, v_root
        pv = self._prev_imu_velocity
        acc_imu = ((v_imu[0] - pv[0]) / dt, (v_imu[1] - pv[1]) / dt, (v_imu[2] - pv[2]) / dt + g)
        self._prev_imu_velocity = v_imu
        imu_f = v3.mt_v(r_imu, acc_imu)
        imu_w = v3.mt_v(r_imu, w_imu)

        # Feet: ankle F/T (foot on leg, sole frame, about the ankle), sole velocity, accel.
        wrench: list[tuple[float, ...]] = []
        foot_acc: list[v3.Vec3] = []
        soles: list[tuple[v3.Vec3, v3.Mat3, v3.Vec3]] = []
        for i in (0, 1):
            fs = ls[self._q_foot[i]]
            ss = ls[self._q_sole[i]]
            p_com, p_ankle, v_com, w_foot = fs[0], fs[4], fs[6], fs[7]
            r_in = pb.getMatrixFromQuaternion(fs[1])
            p_sole = ss[4]
            r_sole = pb.getMatrixFromQuaternion(ss[5])
            react = js[self._ankle_pos[i]][2]
            f_w = v3.m_v(r_in, (-react[0], -react[1], -react[2]))
            m_w = v3.m_v(r_in, (-react[3], -react[4], -react[5]))
            m_w = v3.add(m_w, v3.cross(v3.sub(p_com, p_ankle), f_w))
            wrench.append((*v3.mt_v(r_sole, f_w), *v3.mt_v(r_sole, m_w)))
            v_sole = v3.add(v_com, v3.cross(w_foot, v3.sub(p_sole, p_com)))
            pv = self._prev_sole_velocity[i]
            acc = ((v_sole[0] - pv[0]) / dt, (v_sole[1] - pv[1]) / dt, (v_sole[2] - pv[2]) / dt + g)
            self._prev_sole_velocity[i] = v_sole
            foot_acc.append(v3.mt_v(r_sole, acc))
            soles.append((p_sole, r_sole, v_sole))

        # Contacts, split by foot (engine order: the force on body A is N n + f1 d1 + f2 d2).
        acc_f = [[0.0] * 9, [0.0] * 9]  # F (3), M about the sole (3), N, N mu, count
        acc_p = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]  # sum of N p
        sole_pts: list[list[tuple[float, float, float, float, float]]] = [[], []]
        other_contact = False
        mu_by_body = self.floor.mu_by_body
        foot_set = self._foot_set
        for cp in contacts:
            if cp[1] == body:
                link, pos, sign, other = cp[3], cp[5], 1.0, cp[2]
            elif cp[2] == body:
                link, pos, sign, other = cp[4], cp[6], -1.0, cp[1]
            else:
                continue
            fn = cp[9]
            foot = foot_set.get(link)
            if foot is None:
                if fn > 0.0:
                    other_contact = True
                continue
            nrm, l1, d1, l2, d2 = cp[7], cp[10], cp[11], cp[12], cp[13]
            f = (
                sign * (fn * nrm[0] + l1 * d1[0] + l2 * d2[0]),
                sign * (fn * nrm[1] + l1 * d1[1] + l2 * d2[1]),
                sign * (fn * nrm[2] + l1 * d1[2] + l2 * d2[2]),
            )
            p_sole, r, _ = soles[foot]
            rx, ry, rz = pos[0] - p_sole[0], pos[1] - p_sole[1], pos[2] - p_sole[2]
            a = acc_f[foot]
            a[0] += f[0]
            a[1] += f[1]
            a[2] += f[2]
            a[3] += ry * f[2] - rz * f[1]  # moment (p - p_sole) x f
            a[4] += rz * f[0] - rx * f[2]
            a[5] += rx * f[1] - ry * f[0]
            a[6] += fn
            a[7] += fn * mu_by_body.get(other, math.nan)
            a[8] += 1.0
            ap = acc_p[foot]
            ap[0] += fn * pos[0]
            ap[1] += fn * pos[1]
            ap[2] += fn * pos[2]
            # Position (x, y) and force in the sole frame: R^T (.) with r row-major.
            sole_pts[foot].append(
                (
                    r[0] * rx + r[3] * ry + r[6] * rz,
                    r[1] * rx + r[4] * ry + r[7] * rz,
                    r[0] * f[0] + r[3] * f[1] + r[6] * f[2],
                    r[1] * f[0] + r[4] * f[1] + r[7] * f[2],
                    r[2] * f[0] + r[5] * f[1] + r[8] * f[2],
                )
            )

        # Per-foot ground truth and sole-point forces.
        feet: list[FootTruth] = []
        sole_forces: list[list[float]] = []
        for i in (0, 1):
            a = acc_f[i]
            p_sole, _, v_sole = soles[i]
            fn_sum = a[6]
            speed = math.hypot(v_sole[0], v_sole[1])
            self._sliding_speed[i] = speed
            if fn_sum > 0.0:
                inv = 1.0 / fn_sum
                cop = np.array(acc_p[i]) * inv
                mu = a[7] * inv
            else:
                cop = np.full(3, math.nan)
                mu = math.nan
            sole_forces.append(self.sensors.sole_forces_from_contacts(sole_pts[i]))
            feet.append(
                FootTruth(
                    in_contact=fn_sum > 0.0,
                    n_contact_points=int(a[8]),
                    force_in_world=np.array(a[0:3]),
                    moment_in_world=np.array(a[3:6]),
                    cop_in_world=cop,
                    normal_force=fn_sum,
                    tangential_force=math.hypot(a[0], a[1]),
                    sole_position_in_world=np.array(p_sole),
                    sole_velocity_in_world=np.array(v_sole),
                    sliding_speed=speed,
                    mu=mu,
                    mu_static=self.emulation.static_coefficient(mu),
                    mu_applied=mu * self._multiplier[i],
                    friction_limit=mu * fn_sum,
                )
            )

        # Sensor reading, then ground truth.
        time = self._step * dt
        reading = self.sensors.read(
            self._step,
            time,
            q,
            dq,
            np.array(imu_f),
            np.array(imu_w),
            np.array(wrench),
            np.array(foot_acc),
            np.array(sole_forces),
            tau,
            clipped,
        )
        # Ground truth.
        tilt = math.acos(max(-1.0, min(1.0, r_trunk[8])))
        height = p_trunk[2]
        cfg = self.sim_config
        truth = GroundTruth(
            time=time,
            feet=(feet[0], feet[1]),
            other_contact=other_contact,
            base_position_in_world=np.array(p_root),
            base_orientation_in_world=np.array(_quat_from_rows(r_root)),
            base_linear_velocity_in_world=np.array(v_root),
            base_angular_velocity_in_world=np.array(base_w),
            com_position_in_world=np.array((cx * inv_m, cy * inv_m, cz * inv_m)),
            com_velocity_in_world=np.array((vx * inv_m, vy * inv_m, vz * inv_m)),
            joint_positions=q,
            joint_velocities=dq,
            trunk_height=height,
            trunk_tilt=tilt,
            fallen=height < cfg.fall_min_trunk_height or tilt > cfg.fall_max_tilt,
        )
        return reading, truth


def _quat_from_rows(r: Sequence[float]) -> list[float]:
    """Quaternion (x, y, z, w) of a row-major 9-tuple rotation matrix."""
    return _quat_from_matrix(np.asarray(r, dtype=float).reshape(3, 3))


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
