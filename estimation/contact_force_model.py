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
4.3.3 (:mod:`estimation.filtered_dynamics`), so no acceleration is differentiated. It takes
**all** generalized velocities by parts (the paper takes the joint velocities and measures
the base accelerations): :math:`\xi = A_b H_F`, :math:`w = v`, and the measured term is
:math:`A_b b_1`. This needs the base velocity, which Eq. 13 needs anyway through
:math:`b_1` (the paper estimates it, section 4.3.2), and spares the differentiation of the
rate gyro and the conversion of the IMU's classical acceleration into pinocchio's spatial
one. The net force is filtered, then shared among the feet: equal to filtering each
point's share while the contact set holds, and free of the spurious step that a jump of
:math:`J^\dagger` would put through :math:`\dot\xi` at a touchdown or lift-off.

Conventions: pinocchio's free flyer, ``q = [p_b (world), quat_b (x, y, z, w), joints]``,
``v = [v_b, w_b (base frame), joint velocities]``. The output is the force of the floor on
the robot, world axes (N), low-pass filtered by :math:`Z(s)` (Eq. 41).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from estimation.filtered_dynamics import FilteredDynamicsForce

__all__ = ["ContactForceModel"]

FloatArray = npt.NDArray[np.float64]


class ContactForceModel:
    """Filtered net and per-foot contact forces from (q, v) (see the module docstring).

    Args:
        model: The robot's pinocchio model with a free-flyer root.
        dt: Sample period (s).
        cutoff: Filter cut-off :math:`\\lambda` (rad/s).
        gain: Filter gain :math:`K_F`; ``None`` for :math:`K_F = \\lambda`.
    """

    def __init__(
        self, model: pin.Model, dt: float, cutoff: float, gain: float | None = None
    ) -> None:
        if model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ValueError("the model's root joint must be a free flyer")
        self.model = model
        self.data = model.createData()
        self.filter = FilteredDynamicsForce(3, model.nv, dt, cutoff, gain)
        self.net_force_in_world = self.filter.force
        self._xi = np.zeros((3, model.nv))
        self._measured = np.zeros(3)

    def reset(self) -> None:
        """Restart the filter (the next sample is t = 0)."""
        self.filter.reset()

    def update_from_terms(
        self,
        q: FloatArray,
        inertia_base_rows: FloatArray,
        bias_base_rows: FloatArray,
        v: FloatArray,
    ) -> FloatArray:
        """One sample from dynamics terms already computed at (q, v), for example by the
        controller.

        Args:
            q: Configuration (its base quaternion gives :math:`A_b`).
            inertia_base_rows: :math:`H_F`, the first 3 rows of the full (symmetric) mass
                matrix, (3, nv).
            bias_base_rows: :math:`b_1`, the first 3 entries of the nonlinear effects (N).
            v: Generalized velocity (nv,).

        Returns:
            The filtered net contact force in the world (N), a buffer.
        """
        rot = pin.Quaternion(float(q[6]), float(q[3]), float(q[4]), float(q[5])).matrix()
        np.matmul(rot, inertia_base_rows, out=self._xi)
        np.matmul(rot, bias_base_rows, out=self._measured)
        return self.filter.update(self._xi, v, self._measured)

    def update(self, q: FloatArray, v: FloatArray) -> FloatArray:
        """One sample at the state (q, v); returns the filtered net contact force (N)."""
        m, d = self.model, self.data
        pin.crba(m, d, q)  # upper triangle of M
        inertia = np.triu(d.M)[:3]
        inertia[:, :3] = np.triu(d.M[:3, :3]) + np.triu(d.M[:3, :3], 1).T
        bias = pin.nonLinearEffects(m, d, q, v)[:3]
        return self.update_from_terms(q, inertia, bias, v)

    def foot_forces(self, stance: Sequence[str]) -> dict[str, FloatArray]:
        """The paper's :math:`J^\\dagger` share of the net force per stance foot (N, world).

        Every foot in ``stance`` has the same number of contact points, so each carries
        ``1 / len(stance)`` of the net force. An empty stance gives an empty mapping.
        """
        if not stance:
            return {}
        share = 1.0 / len(stance)
        return {foot: share * self.net_force_in_world for foot in stance}
