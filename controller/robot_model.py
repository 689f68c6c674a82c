"""The robot's rigid-body model for control: pinocchio, free-flyer base, sole corners.

:class:`RobotModel` loads a URDF with a free-flyer root joint and, once per tick,
:meth:`RobotModel.update` computes into preallocated arrays everything the whole-body QP
needs: the joint-space inertia ``M`` (symmetric), the nonlinear effects ``h = C v + g``, the
CoM, its Jacobian and its drift ``Jdot v``, and for each foot and the trunk the 6-D Jacobian
(LOCAL_WORLD_ALIGNED: at the frame's origin, axes of the world) and its classical drift.

Conventions: ``q = [p_base_in_world, quat_base_in_world (x, y, z, w), joint positions]`` and
``v = [v_base_in_base, omega_base_in_base, joint velocities]`` (pinocchio's free-flyer);
joints are ordered as the controller's joint list (the simulator's actuated joints), mapped
onto pinocchio's order once.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from slipwalk.core.errors import InputFileError, UserError
from slipwalk.core.feet import FOOT_NAMES

__all__ = ["FrameTerms", "RobotModel", "sole_corners"]

FloatArray = npt.NDArray[np.float64]


def sole_corners(length: float, width: float) -> FloatArray:
    """The 4 corners of a rectangular sole in the foot frame (x forward, z up), shape (4, 3)."""
    hx, hy = 0.5 * length, 0.5 * width
    return np.array([[hx, hy, 0.0], [hx, -hy, 0.0], [-hx, -hy, 0.0], [-hx, hy, 0.0]])


@dataclass
class FrameTerms:
    """Per-tick terms of one frame (arrays are reused across ticks).

    Attributes:
        position_in_world: Origin of the frame (m), shape (3,).
        rotation_to_world: Rotation of the frame in the world, shape (3, 3).
        jacobian: 6 x nv Jacobian, LOCAL_WORLD_ALIGNED, rows [linear; angular].
        drift: Classical acceleration at zero joint acceleration (``Jdot v``), shape (6,).
        velocity: Spatial velocity, LOCAL_WORLD_ALIGNED [linear; angular], shape (6,).
    """

    position_in_world: FloatArray
    rotation_to_world: FloatArray
    jacobian: FloatArray
    drift: FloatArray
    velocity: FloatArray


class RobotModel:
    """A floating-base model and the per-tick terms of its dynamics.

    Args:
        urdf_path: URDF file.
        joint_names: The actuated joints, in the order the controller uses.
        foot_frames: Names of the left and right sole frames.
        trunk_frame: Name of the trunk frame.
        sole_length, sole_width: Size of the soles (m); contacts are at their 4 corners.
        torque_limits: Per joint, in ``joint_names`` order (N m).
    """

    def __init__(
        self,
        urdf_path: str,
        joint_names: Sequence[str],
        *,
        foot_frames: tuple[str, str] = ("left_foot", "right_foot"),
        trunk_frame: str = "trunk",
        sole_length: float,
        sole_width: float,
        torque_limits: Sequence[float],
        mass_scale: Sequence[float] | None = None,
    ) -> None:
        try:
            self.model = pin.buildModelFromUrdf(urdf_path, pin.JointModelFreeFlyer())
        except (OSError, ValueError, RuntimeError) as exc:
            raise InputFileError(urdf_path, f"cannot load the URDF: {exc}") from None
        if mass_scale is not None:
            for i, scale in enumerate(mass_scale):
                inertia = self.model.inertias[i]
                self.model.inertias[i] = pin.Inertia(
                    inertia.mass * scale, inertia.lever, inertia.inertia * scale
                )
        self.data = self.model.createData()
        self.nq, self.nv = self.model.nq, self.model.nv
        self.joint_names = tuple(joint_names)
        self.n_joints = len(self.joint_names)
        if self.nv - 6 != self.n_joints:
            raise UserError(
                f"{urdf_path}: the model has {self.nv - 6} joints, the controller was given "
                f"{self.n_joints} ({', '.join(self.joint_names)})"
            )
        idx_q, idx_v = [], []
        for name in self.joint_names:
            if not self.model.existJointName(name):
                raise UserError(f"{urdf_path}: no joint named {name!r}")
            jid = self.model.getJointId(name)
            idx_q.append(self.model.joints[jid].idx_q)
            idx_v.append(self.model.joints[jid].idx_v)
        self._idx_q = np.array(idx_q)
        self._idx_v = np.array(idx_v)
        # Joint i of the controller is velocity index _idx_v[i]; the QP works in pinocchio's
        # order and maps torques back with this permutation.
        self.joint_v_index = self._idx_v
        self.joint_q_index = self._idx_q
        # The same selections as slices when the joints are contiguous and in order (the usual
        # case): numpy then returns views instead of copies.
        contiguous = bool(np.all(np.diff(self._idx_v) == 1))
        self.joint_v_select: slice | npt.NDArray[np.intp] = (
            slice(int(self._idx_v[0]), int(self._idx_v[-1]) + 1) if contiguous else self._idx_v
        )
        contiguous_q = bool(np.all(np.diff(self._idx_q) == 1))
        self.joint_q_select: slice | npt.NDArray[np.intp] = (
            slice(int(self._idx_q[0]), int(self._idx_q[-1]) + 1) if contiguous_q else self._idx_q
        )
        frames = {}
        for key, name in (
            ("left", foot_frames[0]),
            ("right", foot_frames[1]),
            ("trunk", trunk_frame),
        ):
            if not self.model.existFrame(name):
                raise UserError(f"{urdf_path}: no frame named {name!r}")
            frames[key] = self.model.getFrameId(name)
        self.frame_ids = frames
        self.mass = float(pin.computeTotalMass(self.model))
        self.corners_in_foot = sole_corners(sole_length, sole_width)
        self.sole_length, self.sole_width = sole_length, sole_width
        limits = np.asarray(torque_limits, dtype=np.float64)
        if limits.shape != (self.n_joints,) or np.any(limits <= 0):
            raise UserError("torque_limits must be one positive value per joint")
        self.torque_limits = limits  # controller joint order
        self.gravity = float(-self.model.gravity.linear[2])

        nv = self.nv
        self.M = np.zeros((nv, nv))
        self.h = np.zeros(nv)
        self.com = np.zeros(3)
        self.com_velocity = np.zeros(3)
        self.com_jacobian = np.zeros((3, nv))
        self.com_drift = np.zeros(3)
        self.frames = {
            key: FrameTerms(np.zeros(3), np.eye(3), np.zeros((6, nv)), np.zeros(6), np.zeros(6))
            for key in frames
        }
        self._zero_v = np.zeros(nv)
        # Skew matrices [r_i]x of the 4 corners in the foot frame, stacked (12, 3): for the
        # world offsets R r_i, [R r_i]x = R [r_i]x R^T.
        c = self.corners_in_foot
        self._corner_skew = np.zeros((12, 3))
        self._corner_skew[0::3, 1] = -c[:, 2]
        self._corner_skew[0::3, 2] = c[:, 1]
        self._corner_skew[1::3, 0] = c[:, 2]
        self._corner_skew[1::3, 2] = -c[:, 0]
        self._corner_skew[2::3, 0] = -c[:, 1]
        self._corner_skew[2::3, 1] = c[:, 0]
        self._jw_local = np.zeros((3, nv))
        self._skew_jw = np.zeros((12, nv))
        self._corner_jac = {key: np.zeros((12, nv)) for key in FOOT_NAMES}
        self._lower = np.tril_indices(nv, -1)
        self._lower_mask = np.tri(nv, k=-1, dtype=bool)
        self._frame_terms = [(self.frames[key], fid) for key, fid in frames.items()]
        self.q = pin.neutral(self.model)
        self.v = np.zeros(nv)

    # -- state packing -------------------------------------------------------------------

    def pack_state(
        self,
        base_position_in_world: FloatArray,
        base_quaternion_xyzw: FloatArray,
        base_linear_velocity_in_world: FloatArray,
        base_angular_velocity_in_world: FloatArray,
        joint_positions: FloatArray,
        joint_velocities: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Build pinocchio's (q, v) from a base state in the world and joint readings.

        The base pose is that of the URDF root frame (not PyBullet's base CoM frame).
        """
        q, v = self.q, self.v
        q[0:3] = base_position_in_world
        q[3:7] = base_quaternion_xyzw
        q[self.joint_q_select] = joint_positions
        x, y, z, w = q[3:7].tolist()
        rot_t = pin.Quaternion(w, x, y, z).toRotationMatrix().T
        v[0:3] = rot_t @ base_linear_velocity_in_world
        v[3:6] = rot_t @ base_angular_velocity_in_world
        v[self.joint_v_select] = joint_velocities
        return q, v

    def joint_positions(self, q: FloatArray) -> FloatArray:
        """Joint positions of ``q`` in the controller's order."""
        return q[self._idx_q]

    def joint_velocities(self, v: FloatArray) -> FloatArray:
        """Joint velocities of ``v`` in the controller's order."""
        return v[self._idx_v]

    # -- per tick --------------------------------------------------------------------------

    def update(self, q: FloatArray, v: FloatArray) -> None:
        """Compute every per-tick term at (q, v) into the preallocated arrays.

        Each pinocchio result crosses into NumPy once (a frame's pose as one homogeneous
        matrix, its drift as one 6-vector), and ``M``'s lower triangle is mirrored with one
        masked copy: the same floats as :meth:`update_reference`, with fewer wrapper calls.
        """
        model, data = self.model, self.data
        if q is not self.q:
            self.q[:] = q
        if v is not self.v:
            self.v[:] = v
        pin.computeAllTerms(model, data, q, v)
        # computeAllTerms fills the upper triangle of M only: mirror it.
        self.M[:] = data.M
        np.copyto(self.M, self.M.T, where=self._lower_mask)
        self.h[:] = data.nle
        self.com[:] = data.com[0]
        self.com_velocity[:] = data.vcom[0]
        self.com_jacobian[:] = data.Jcom
        pin.updateFramePlacements(model, data)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        placements = data.oMf
        for terms, fid in self._frame_terms:
            pose = placements[fid].homogeneous
            terms.position_in_world[:] = pose[:3, 3]
            terms.rotation_to_world[:] = pose[:3, :3]
            terms.jacobian[:] = pin.getFrameJacobian(model, data, fid, lwa)
            np.matmul(terms.jacobian, v, out=terms.velocity)
        # Drifts: second-order kinematics at zero acceleration.
        pin.centerOfMass(model, data, q, v, self._zero_v)
        self.com_drift[:] = data.acom[0]
        for terms, fid in self._frame_terms:
            terms.drift[:] = pin.getFrameClassicalAcceleration(model, data, fid, lwa).vector

    def update_reference(self, q: FloatArray, v: FloatArray) -> None:
        """:meth:`update` written plainly, one term at a time (the reference its tests
        compare it with)."""
        model, data = self.model, self.data
        if q is not self.q:
            self.q[:] = q
        if v is not self.v:
            self.v[:] = v
        pin.computeAllTerms(model, data, q, v)
        self.M[:] = data.M
        self.M[self._lower] = self.M.T[self._lower]
        self.h[:] = data.nle
        self.com[:] = data.com[0]
        self.com_velocity[:] = data.vcom[0]
        self.com_jacobian[:] = data.Jcom
        pin.updateFramePlacements(model, data)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for key, fid in self.frame_ids.items():
            terms = self.frames[key]
            placement = data.oMf[fid]
            terms.position_in_world[:] = placement.translation
            terms.rotation_to_world[:] = placement.rotation
            terms.jacobian[:] = pin.getFrameJacobian(model, data, fid, lwa)
            terms.velocity[:] = terms.jacobian @ v
        pin.centerOfMass(model, data, q, v, self._zero_v)
        self.com_drift[:] = data.acom[0]
        for key, fid in self.frame_ids.items():
            acc = pin.getFrameClassicalAcceleration(model, data, fid, lwa)
            self.frames[key].drift[:3] = acc.linear
            self.frames[key].drift[3:] = acc.angular

    def corner_jacobians(self, foot: str) -> tuple[FloatArray, FloatArray]:
        """Corner positions in the world (4, 3) and their linear Jacobians (12, nv).

        ``J_corner = J_v - [r]x J_w`` with ``r`` the corner's offset from the sole origin in
        world axes. The Jacobians are a buffer of the model, overwritten by the next call for
        the same foot.
        """
        terms = self.frames[foot]
        offsets = self.corners_in_foot @ terms.rotation_to_world.T  # (4, 3) in world axes
        out = self.corner_jacobian_into(foot, self._corner_jac[foot])
        return terms.position_in_world + offsets, out

    def corner_jacobian_into(self, foot: str, out: FloatArray) -> FloatArray:
        """The corners' linear Jacobians (12, nv) of :meth:`corner_jacobians`, into ``out``.

        With the foot's rotation R and its corners r_i in the foot frame,
        ``[R r_i]x J_w = R [r_i]x (R^T J_w)``: three products for the four corners.
        """
        terms = self.frames[foot]
        rot = terms.rotation_to_world
        jac = terms.jacobian
        np.matmul(rot.T, jac[3:], out=self._jw_local)
        np.matmul(self._corner_skew, self._jw_local, out=self._skew_jw)
        out3 = out.reshape(4, 3, self.nv)
        np.matmul(rot, self._skew_jw.reshape(4, 3, self.nv), out=out3)
        np.subtract(jac[:3], out3, out=out3)
        return out

    def gravity_torques(self) -> FloatArray:
        """Generalized gravity at the last updated q, joint rows, controller joint order."""
        g = pin.computeGeneralizedGravity(self.model, self.data, self.q)
        return np.asarray(g[self._idx_v], dtype=np.float64)
