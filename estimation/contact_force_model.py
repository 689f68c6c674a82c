r"""Contact forces of a floating-base robot from its dynamic model (paper, section 4.3).

The first three rows of the floating-base dynamics (Eq. 9 with :math:`f_b = u_{F_1} = 0`)
give the net effect of the contact forces on the base (Eq. 10),

.. math::
    u_{E_1} = H_F \dot v + b_1 ,

and the forces at the contact points follow through the Jacobian (Eqs. 11-13),
:math:`\bar F_E = J^\dagger u_{E_1}`, :math:`J^\dagger = J (J^T J)^{-1}`. For point forces
in world axes acting on the base through rigid legs, :math:`J^T = [A_b^T \cdots A_b^T]`
(one block per contact point in contact, :math:`A_b` the base attitude), so
:math:`J^\dagger` gives every point the same share :math:`A_b u_{E_1} / n`: a foot with
:math:`l` of the :math:`n` points carries :math:`l/n` of the net force, all of it in single
support.

:class:`ContactForceModel` evaluates Eq. 13 through the filtered dynamic model of section
4.3.3 (:mod:`slipwalk.estimation.filtered_dynamics`), so no acceleration is differentiated. It takes
**all** generalized velocities by parts (the paper takes the joint velocities and measures
the base accelerations): :math:`\xi = A_b H_F`, :math:`w = v`, and the measured term is
:math:`A_b b_1`. This needs the base velocity, which Eq. 13 needs anyway through
:math:`b_1` (the paper estimates it, section 4.3.2), and spares the differentiation of the
rate gyro and the conversion of the IMU's classical acceleration into pinocchio's spatial
one. The net force is filtered, then shared among the feet: equal to filtering each
point's share while the contact set holds, and free of the spurious step that a jump of
:math:`J^\dagger` would put through :math:`\dot\xi` at a touchdown or lift-off.

With ``measured_base_acceleration`` the base's linear acceleration is measured instead, as
the paper measures the base's accelerations with the IMU: the base's angular velocity and the
joint velocities are taken by parts (:math:`\xi = A_b H_F[:, 3:]`, :math:`w = v_{3:}`) and
the measured term is :math:`A_b (H_F[:, :3]\, \dot v_{b} + b_1)`, with :math:`\dot v_b`
pinocchio's (spatial) linear acceleration of the base in its own frame,
:math:`A_b^T \ddot p_b - \omega_b \times v_b`, from the classical acceleration
:math:`\ddot p_b` of the base origin in the world that the caller gets from its
accelerometer (Eq. 23 with the lever arm to the base origin). By parts, the base's linear
term is :math:`m` times the derivative of the estimated base velocity; measured, it is the
accelerometer's, which a foot sliding under a leg odometry does not hide. The angular
velocity stays by parts: its derivative would be the rate gyro's, differentiated.

Conventions: pinocchio's free flyer, ``q = [p_b (world), quat_b (x, y, z, w), joints]``,
``v = [v_b, w_b (base frame), joint velocities]``. The output is the force of the floor on
the robot, world axes (N), low-pass filtered by :math:`Z(s)` (Eq. 41).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from slipwalk.estimation.filtered_dynamics import FilteredDynamicsForce

__all__ = ["ContactForceModel"]

FloatArray = npt.NDArray[np.float64]


class ContactForceModel:
    """Filtered net and per-foot contact forces from (q, v) (see the module docstring).

    Args:
        model: The robot's pinocchio model with a free-flyer root.
        dt: Sample period (s).
        cutoff: Filter cut-off :math:`\\lambda` (rad/s).
        gain: Filter gain :math:`K_F`; ``None`` for :math:`K_F = \\lambda`.
        measured_base_acceleration: The base's linear acceleration is an input of every
            update (the IMU's) instead of being taken by parts (module docstring).
    """

    def __init__(
        self,
        model: pin.Model,
        dt: float,
        cutoff: float,
        gain: float | None = None,
        measured_base_acceleration: bool = False,
    ) -> None:
        if model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ValueError("the model's root joint must be a free flyer")
        self.model = model
        self.data = model.createData()
        self.measured_base_acceleration = measured_base_acceleration
        self._first = 3 if measured_base_acceleration else 0  # first velocity taken by parts
        n_parts = model.nv - self._first
        self.filter = FilteredDynamicsForce(3, n_parts, dt, cutoff, gain)
        self.net_force_in_world = self.filter.force
        self._xi = np.zeros((3, n_parts))
        self._measured = np.zeros(3)
        self._base_acceleration = np.zeros(3)

    def reset(self) -> None:
        """Restart the filter (the next sample is t = 0)."""
        self.filter.reset()

    def update_from_terms(
        self,
        q: FloatArray,
        inertia_base_rows: FloatArray,
        bias_base_rows: FloatArray,
        v: FloatArray,
        base_acceleration_in_world: FloatArray | None = None,
    ) -> FloatArray:
        """One sample from dynamics terms already computed at (q, v), for example by the
        controller.

        Args:
            q: Configuration (its base quaternion gives :math:`A_b`).
            inertia_base_rows: :math:`H_F`, the first 3 rows of the full (symmetric) mass
                matrix, (3, nv).
            bias_base_rows: :math:`b_1`, the first 3 entries of the nonlinear effects (N).
            v: Generalized velocity (nv,).
            base_acceleration_in_world: :math:`\\ddot p_b`, the base origin's classical
                acceleration in the world (m/s^2), (3,); required with
                ``measured_base_acceleration``, ignored without.

        Returns:
            The filtered net contact force in the world (N), a buffer.

        Raises:
            ValueError: ``base_acceleration_in_world`` missing or not finite when measured.
        """
        rot = pin.Quaternion(float(q[6]), float(q[3]), float(q[4]), float(q[5])).matrix()
        k = self._first
        np.matmul(rot, inertia_base_rows[:, k:], out=self._xi)
        if k:
            if base_acceleration_in_world is None or not np.all(
                np.isfinite(base_acceleration_in_world)
            ):
                raise ValueError(
                    "base_acceleration_in_world: a finite (3,) acceleration is required with "
                    f"measured_base_acceleration, got {base_acceleration_in_world!r}"
                )
            # pinocchio's v-dot of the free flyer: R^T p_b'' - omega x v (base frame).
            a = self._base_acceleration
            np.matmul(rot.T, base_acceleration_in_world, out=a)
            a -= np.cross(v[3:6], v[0:3])
            self._measured[:] = rot @ (inertia_base_rows[:, :3] @ a + bias_base_rows)
        else:
            np.matmul(rot, bias_base_rows, out=self._measured)
        return self.filter.update(self._xi, v[k:], self._measured)

    def update(
        self, q: FloatArray, v: FloatArray, base_acceleration_in_world: FloatArray | None = None
    ) -> FloatArray:
        """One sample at the state (q, v) (and, with ``measured_base_acceleration``, the base
        origin's acceleration in the world, m/s^2); returns the filtered net contact force (N)."""
        m, d = self.model, self.data
        pin.crba(m, d, q)  # upper triangle of M
        inertia = np.triu(d.M)[:3]
        inertia[:, :3] = np.triu(d.M[:3, :3]) + np.triu(d.M[:3, :3], 1).T
        bias = pin.nonLinearEffects(m, d, q, v)[:3]
        return self.update_from_terms(q, inertia, bias, v, base_acceleration_in_world)

    def foot_forces(self, stance: Sequence[str]) -> dict[str, FloatArray]:
        """The paper's :math:`J^\\dagger` share of the net force per stance foot (N, world).

        Every foot in ``stance`` has the same number of contact points, so each carries
        ``1 / len(stance)`` of the net force. An empty stance gives an empty mapping.
        """
        if not stance:
            return {}
        share = 1.0 / len(stance)
        return {foot: share * self.net_force_in_world for foot in stance}
