r"""Whole-body inverse-dynamics QP, formulated with pinocchio and solved with ProxQP.

Decision variables :math:`x = [\dot v;\ \tilde f]`: the generalized accelerations and the
contact forces at the 4 sole corners of each stance foot, in world axes, solved for in units
of ``force_scale`` (:math:`f = s \tilde f`, for conditioning). Torques are eliminated:
:math:`\tau = M_a \dot v + h_a - J_a^T f`.

Hard constraints:

* floating-base dynamics, the 6 unactuated rows: :math:`M_u \dot v + h_u = J_u^T f`;
* stance feet: :math:`J_{foot} \dot v + \dot J_{foot} v = -k_d\, v_{foot}` (zero acceleration
  of a foot at rest; the damping removes the drift of a foot that moves);
* unilateral normal force at each corner: :math:`f_z \ge f_{min}`;
* a linearized friction cone at each corner, an inner approximation of the circular cone
  :math:`\|f_t\| \le \mu f_z`: N facets
  :math:`\cos\theta_k f_x + \sin\theta_k f_y \le \mu \cos(\pi/N) f_z`, whose inscribed
  circle is the cone of :math:`\mu\cos(\pi/N)` and whose polygon lies inside the cone of
  :math:`\mu`; the coefficient is a per-foot input at every solve;
* torque limits: :math:`\tau_{min} \le M_a \dot v + h_a - J_a^T f \le \tau_{max}`.

Tasks are weighted least-squares terms :math:`w\,\|A \dot v - b\|^2` (CoM, swing foot,
trunk orientation, posture), plus small regularizations of the forces and accelerations.
Constraints are hard and tasks soft: when a cone cannot carry what a task asks, the cone
holds and the task gives way.

**Equality first** (``qp.equality_first``, on by default). Most ticks of a walk on a good
floor have no active inequality, and the optimum is then that of the equality-constrained
QP. The forces enter the cost only through :math:`w_f \|\tilde f\|^2` and the
constraints only through the 6 floating-base rows, so they are eliminated in closed form:
with :math:`A_f = -s J_{c,u}^T` the force columns of those rows and
:math:`S = A_f A_f^T = s^2 J_{c,u}^T J_{c,u}` (6 x 6, positive definite with three
non-collinear corners),

.. math::
    \begin{bmatrix} H_v + w_f M_u^T S^{-1} M_u & J_s^T \\ J_s & 0 \end{bmatrix}
    \begin{bmatrix} \dot v \\ y_s \end{bmatrix} =
    \begin{bmatrix} -g_v + w_f M_u^T S^{-1} b_u \\ b_s \end{bmatrix},
    \qquad \tilde f = s J_{c,u} S^{-1} (M_u \dot v - b_u),

a system of :math:`n_v + 6 n_{feet}` unknowns instead of the full KKT system's
:math:`n_v + 12 n_{feet} + 6 + 6 n_{feet}`. The inequalities are then checked in physical
form (each corner's facets and unilateral bound on its force, the torque limits on
:math:`\tau`): if all hold within ``eps_abs``, that solution is the QP's optimum (a convex
QP whose inequalities are inactive) and ProxQP is not called; otherwise the rows only
ProxQP reads (the force columns of the base rows, the inequality matrix) are assembled and
ProxQP solves the full problem, warm-started from its last solution.
:attr:`WholeBodyQP.equality_solves` counts the ticks the first path served.

A failed solve never stops the loop: a warm-started solve that fails is retried cold; if that
fails too, :class:`WholeBodyQP` returns the last good torques for up to
``fallback_hold_ticks`` ticks, then gravity compensation with joint damping. Every failure
is counted (:attr:`WholeBodyQP.failures`) and logged (rate-limited).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt
import proxsuite
from scipy.linalg import lapack

from slipwalk.controller.config import ControllerConfig
from slipwalk.controller.robot_model import FrameTerms, RobotModel
from slipwalk.core.feet import FOOT_NAMES

__all__ = [
    "QpFallback",
    "QpPath",
    "QpResult",
    "QpTasks",
    "WholeBodyQP",
    "friction_cone_rows",
    "internal_force_pair",
]

logger = logging.getLogger(__name__)
FloatArray = npt.NDArray[np.float64]


def friction_cone_rows(mu: float, facets: int) -> FloatArray:
    r"""Rows ``G`` of the inner linearized cone, ``G @ f <= 0`` for ``f = (fx, fy, fz)``.

    Facet k has outward normal :math:`(\cos\theta_k, \sin\theta_k)` with
    :math:`\theta_k = 2\pi k / N` and offset :math:`\mu\cos(\pi/N) f_z`: the polygon's vertices
    lie on the circle of radius :math:`\mu f_z`, so every force it admits satisfies
    :math:`\|f_t\| \le \mu f_z`.
    """
    theta = 2.0 * np.pi * np.arange(facets) / facets
    rows = np.empty((facets, 3))
    rows[:, 0] = np.cos(theta)
    rows[:, 1] = np.sin(theta)
    rows[:, 2] = -mu * math.cos(math.pi / facets)
    return rows


def internal_force_pair(
    model: RobotModel, foot: str, magnitude: float, couple: float = 0.0
) -> tuple[FloatArray, FloatArray]:
    r"""An internal wrench pair between the two feet: the corner forces (4, 3) of ``foot`` and
    of the other foot, in world axes (N), forces of the floor on the robot.

    The floor pushes ``foot`` with ``magnitude`` (N) towards the other foot and the other
    foot back, each force shared equally by the foot's four corners, along the line joining
    the centroids :math:`c_a, c_b` of the two feet's corners (at the model's state):
    :math:`f_a = m\,(c_b - c_a)/\|c_b - c_a\|`, :math:`f_b = -f_a`. With ``couple``
    (N m) the normal forces of ``foot``'s corners are moreover redistributed,
    :math:`\Delta f_{z,i} = \kappa\, r_i \cdot u` with :math:`r_i` the corner offsets from
    the centroid and :math:`u` the foot's forward axis pointed away from the other foot, so
    that its centre of pressure moves by ``couple / f_z`` along :math:`u` (towards the part
    of the sole farthest from known ground: the toe when walking forward), and the other
    foot's corners take the opposite couple (the least-norm normal forces with zero sum and
    the opposite moment).

    Both net force and net moment are zero (:math:`(c_a - c_b) \times f_a = 0`, and two
    opposite couples), so the pair lies in the null space of the floating-base rows
    :math:`J_u^T f`: added to any solution of the QP it leaves the accelerations, and so the
    CoM, unchanged, and only the joint torques :math:`-J_a^T f` carry it. It raises
    ``foot``'s tangential ratio by :math:`m / f_z` while the other foot holds it (the
    friction probe).
    """
    other = "right" if foot == "left" else "left"
    centroid = model.corners_in_foot.mean(axis=0)
    ta, tb = model.frames[foot], model.frames[other]
    ra = (model.corners_in_foot - centroid) @ ta.rotation_to_world.T  # offsets, world axes
    rb = (model.corners_in_foot - centroid) @ tb.rotation_to_world.T
    ca = ta.position_in_world + ta.rotation_to_world @ centroid
    cb = tb.position_in_world + tb.rotation_to_world @ centroid
    line = cb - ca
    length = float(np.linalg.norm(line))
    fa = np.zeros((4, 3))
    if not length > 1e-9:
        return fa, fa.copy()
    fa[:] = (magnitude / (4.0 * length)) * line
    fb = -fa
    if couple != 0.0:
        forward = ta.rotation_to_world[:, 0]
        u = forward if float(forward @ line) <= 0.0 else -forward
        reach = ra @ u
        dz_a = (couple / float(reach @ reach)) * reach
        # Its moment (vertical forces: r x (0, 0, f) = (r_y f, -r_x f, 0)), and the other
        # foot's least-norm normal forces with zero sum and the opposite moment.
        moment = np.array([ra[:, 1] @ dz_a, -(ra[:, 0] @ dz_a)])
        rows = np.vstack([np.ones(4), rb[:, 1], -rb[:, 0]])
        dz_b = np.linalg.lstsq(rows, np.array([0.0, -moment[0], -moment[1]]), rcond=None)[0]
        fa[:, 2] += dz_a
        fb[:, 2] += dz_b
    return fa, fb


def _scaled_difference(a: FloatArray, b: FloatArray, scale: float) -> list[float]:
    """``(a - b) * scale`` of two short vectors, element by element on Python floats."""
    return [(x - y) * scale for x, y in zip(a.tolist(), b.tolist(), strict=True)]


def _damped_rest(terms: FrameTerms, damping: float) -> list[float]:
    """``-damping * v - Jdot v`` of a stance sole (its acceleration target, m/s^2 and
    rad/s^2), element by element on Python floats."""
    minus_damping = -damping
    return [
        minus_damping * v - d
        for v, d in zip(terms.velocity.tolist(), terms.drift.tolist(), strict=True)
    ]


@dataclass
class QpTasks:
    """The desired accelerations of the tasks for one solve.

    Attributes:
        stance: Feet in contact, a subset of ``("left", "right")``, at least one.
        mu: Friction coefficient the QP may use at each foot (1), ``{"left": .., "right": ..}``.
        com_acceleration: Desired CoM acceleration in the world (m/s^2), shape (3,).
        trunk_angular_acceleration: Desired trunk angular acceleration, world axes (rad/s^2).
        posture_acceleration: Desired joint accelerations, controller order (rad/s^2).
        swing_acceleration: Per swing foot, desired 6-D acceleration of its sole frame,
            LOCAL_WORLD_ALIGNED [linear; angular] (m/s^2, rad/s^2).
        internal_force: ``(foot, magnitude, couple)``: in double support, an internal pair of
            ``magnitude`` (N) that the floor applies to ``foot`` towards the other foot, and
            to the other foot back, with ``foot``'s centre of pressure moved forward by a
            ``couple`` (N m) (:func:`internal_force_pair`); None or in single support: none.
    """

    stance: tuple[str, ...]
    mu: dict[str, float]
    com_acceleration: FloatArray
    trunk_angular_acceleration: FloatArray
    posture_acceleration: FloatArray
    swing_acceleration: dict[str, FloatArray] = field(default_factory=dict)
    internal_force: tuple[str, float, float] | None = None


#: How a tick's torques were found: the equality-first optimum, ProxQP, or "" on a fallback.
QpPath = Literal["", "equality", "proxqp"]
#: The fallback command of a failed solve: "" when solved, the last good torques held, or
#: gravity compensation with joint damping.
QpFallback = Literal["", "hold", "gravity"]


@dataclass
class QpResult:
    """Outcome of one solve.

    Attributes:
        torques: Joint torques to apply, controller order (N m).
        accelerations: Generalized accelerations (pinocchio order), or zeros on fallback.
        forces: Per stance foot, the 4 corner forces in world axes (N), shape (4, 3).
        ok: The QP was solved (warm or cold); False means a fallback command.
        fallback: "" when solved, else "hold" or "gravity".
        iterations: ProxQP iterations of the accepted solve (0 on the equality path).
        solve_us: Time solving: the equality path, and ProxQP when it was called (us).
        assemble_us: Time assembling the QP (us).
        path: ``"equality"`` (the equality-first solution was the optimum), ``"proxqp"``, or
            ``""`` on a fallback.
    """

    torques: FloatArray
    accelerations: FloatArray
    forces: dict[str, FloatArray]
    ok: bool
    fallback: QpFallback
    iterations: int
    solve_us: float
    assemble_us: float
    path: QpPath = ""


class _Structure:
    """Buffers and a ProxQP object for one contact set (its dimensions are fixed).

    The constant parts of the constraint matrix (cone facet normals, unilateral rows) are
    written once; each solve overwrites only what changes.
    """

    def __init__(self, stance: tuple[str, ...], nv: int, n_joints: int, facets: int, s: float):
        self.stance = stance
        nc = 4 * len(stance)
        self.nc = nc
        self.n = n = nv + 3 * nc
        self.n_eq = n_eq = 6 + 6 * len(stance)
        self.n_cone = nc * (facets + 1)
        self.n_in = n_in = self.n_cone + n_joints
        self.qp: proxsuite.proxqp.dense.QP | None = None
        self.solved_once = False
        self.H = np.zeros((n, n))
        self.g = np.zeros(n)
        self.A = np.zeros((n_eq, n))
        self.b = np.zeros(n_eq)
        self.C = np.zeros((n_in, n))
        self.lo = np.full(n_in, -np.inf)
        self.hi = np.zeros(n_in)
        self.jc = np.zeros((3 * nc, nv))
        # The reduced KKT system of the equality path (module docstring).
        n_red = nv + 6 * len(stance)
        self.kkt = np.zeros((n_red, n_red))
        self.kkt_rhs = np.zeros(n_red)
        self.base_rhs = np.zeros((6, nv + 1))  # [M_u, b_u], then S^-1 [M_u, b_u]
        self.x_equality = np.zeros(n)
        self.base_coupling = np.zeros((nv, nv + 1))
        self.mu = np.zeros(len(stance))  # per foot, this solve's friction coefficient
        self.corner_cone_offset = np.zeros(nc)  # mu cos(pi/N) of each corner's foot
        theta = 2.0 * np.pi * np.arange(facets) / facets
        self.facet_normals = np.vstack([np.cos(theta), np.sin(theta)])  # (2, N)
        self.full_problem = False  # the ProxQP-only rows hold this solve's values
        # The stacked tasks of the cost: CoM (3), trunk (3), up to two swing feet (6 each).
        self.task_jacobian = np.zeros((18, nv))
        self.task_target = np.zeros(18)
        self.solution = np.zeros(n)  # the last accepted solution (either path)
        self.force_reference = np.zeros(3 * nc)  # an internal force pair's corner forces (N)
        self.has_reference = False  # g's force part holds a pair's reference
        self.has_solution = False
        self.posture_diag = np.zeros(0, dtype=np.intp)
        self.accel_diag = np.zeros(0, dtype=np.intp)
        # Cone rows: for corner i, `facets` facet rows then one unilateral row.
        theta = 2.0 * np.pi * np.arange(facets) / facets
        self.mu_rows: list[npt.NDArray[np.intp]] = []  # facet rows of each foot
        self.mu_col: list[npt.NDArray[np.intp]] = []  # the fz column of those rows
        row = 0
        for k in range(len(stance)):
            rows: list[int] = []
            cols: list[int] = []
            for i in range(4):
                col = nv + 3 * (4 * k + i)
                self.C[row : row + facets, col] = s * np.cos(theta)
                self.C[row : row + facets, col + 1] = s * np.sin(theta)
                rows.extend(range(row, row + facets))
                cols.extend([col + 2] * facets)
                row += facets
                self.C[row, col + 2] = s
                self.lo[row] = 0.0  # set per solve (min corner force)
                self.hi[row] = np.inf
                row += 1
            self.mu_rows.append(np.array(rows))
            self.mu_col.append(np.array(cols))
        self.unilateral_rows = np.array(
            [r for r in range(self.n_cone) if (r + 1) % (facets + 1) == 0]
        )


class WholeBodyQP:
    """The inverse-dynamics QP of :mod:`slipwalk.controller.wbc` for one robot."""

    def __init__(self, model: RobotModel, config: ControllerConfig) -> None:
        self.model = model
        self.config = config
        self.failures = 0
        self.fallback_ticks = 0
        self.solves = 0
        self.equality_solves = 0
        self._structures: dict[tuple[str, ...], _Structure] = {}
        self._last_torques: FloatArray | None = None
        self._ticks_since_good = 0
        self._last_warning = -math.inf
        self._cone_factor = math.cos(math.pi / config.cone_facets)
        self._sqrt_weights = np.sqrt(
            [config.com.weight, config.trunk.weight, config.swing.weight]
        ).tolist()

    def _structure(self, stance: tuple[str, ...]) -> _Structure:
        st = self._structures.get(stance)
        if st is None:
            m, cfg = self.model, self.config
            st = _Structure(stance, m.nv, m.n_joints, cfg.cone_facets, cfg.qp.force_scale)
            st.lo[st.unilateral_rows] = cfg.min_corner_force
            # Flat indices of the diagonal entries of H for the joints and for all of v-dot.
            joints = m.joint_v_index
            st.H.reshape(-1)[m.nv * (st.n + 1) :: st.n + 1] = cfg.force_weight
            st.posture_diag = joints * (st.n + 1)
            st.accel_diag = np.arange(m.nv) * (st.n + 1)
            self._structures[stance] = st
        return st

    def solve(self, tasks: QpTasks) -> QpResult:
        """Assemble and solve the QP for the current model state (after ``model.update``)."""
        t0 = time.perf_counter()
        m, cfg = self.model, self.config
        stance = tasks.stance  # in FOOT_NAMES order, as the structures' keys are
        if stance not in self._structures:
            stance = tuple(f for f in FOOT_NAMES if f in tasks.stance)
        if not stance:
            raise ValueError("the QP needs at least one stance foot")
        st = self._structure(stance)
        for k, foot in enumerate(stance):
            mu = float(tasks.mu[foot])
            if not math.isfinite(mu) or mu < 0.0:
                raise ValueError(f"friction coefficient of the {foot} foot must be >= 0, got {mu}")
            st.mu[k] = mu
            st.corner_cone_offset[4 * k : 4 * k + 4] = mu * self._cone_factor
        nv = m.nv
        jv = m.joint_v_select  # controller joints -> velocity indices (a slice if contiguous)
        jc = st.jc
        for k, foot in enumerate(stance):
            m.corner_jacobian_into(foot, jc[12 * k : 12 * (k + 1)])

        # --- cost ---------------------------------------------------------------------------
        # Sum of w |J a - (acc - drift)|^2 over the tasks: one stacked, sqrt-weighted Jacobian
        # (CoM, trunk orientation, swing feet), H = Jw^T Jw, g = -Jw^T rw.
        H, g = st.H, st.g
        Hv = H[:nv, :nv]
        gv = g[:nv]
        jw, rw = st.task_jacobian, st.task_target
        trunk = m.frames["trunk"]
        sw = self._sqrt_weights
        # The targets (acc - drift) sqrt(w) of 3- and 6-vectors on Python floats: the same
        # arithmetic, element by element, without NumPy's cost per call.
        np.multiply(m.com_jacobian, sw[0], out=jw[0:3])
        rw[0:3] = _scaled_difference(tasks.com_acceleration, m.com_drift, sw[0])
        np.multiply(trunk.jacobian[3:], sw[1], out=jw[3:6])
        rw[3:6] = _scaled_difference(tasks.trunk_angular_acceleration, trunk.drift[3:], sw[1])
        rows = 6
        for foot, acc in tasks.swing_acceleration.items():
            if foot not in stance:
                terms = m.frames[foot]
                np.multiply(terms.jacobian, sw[2], out=jw[rows : rows + 6])
                rw[rows : rows + 6] = _scaled_difference(acc, terms.drift, sw[2])
                rows += 6
        np.matmul(jw[:rows].T, jw[:rows], out=Hv)
        np.matmul(jw[:rows].T, rw[:rows], out=gv)
        np.negative(gv, out=gv)
        # Posture: joint accelerations; a small regularization of every acceleration. (The
        # force regularization, H's lower-right diagonal, is constant: set with the
        # structure.) H is C-contiguous, so its flat view writes through; Hv is not.
        w = cfg.posture.weight
        H.reshape(-1)[st.posture_diag] += w
        H.reshape(-1)[st.accel_diag] += cfg.acceleration_weight
        gv[jv] -= w * tasks.posture_acceleration
        # An internal force pair (double support only): the forces' regularization is taken
        # about it, w_f |f~ - f~_ref|^2, so g's force part is -w_f f~_ref. The pair is in the
        # null space of the base rows, so the optimum is the one without it, shifted by it.
        f_ref = self._internal_force(st, tasks)
        if f_ref is None:
            if st.has_reference:
                g[nv:] = 0.0
                st.has_reference = False
        else:
            np.multiply(f_ref, -cfg.force_weight / cfg.qp.force_scale, out=g[nv:])
            st.has_reference = True

        # --- equalities: floating-base dynamics (acceleration columns), stance feet at rest --
        A, b = st.A, st.b
        A[:6, :nv] = m.M[:6]
        np.negative(m.h[:6], out=b[:6])
        for k, foot in enumerate(stance):
            terms = m.frames[foot]
            A[6 + 6 * k : 12 + 6 * k, :nv] = terms.jacobian
            b[6 + 6 * k : 12 + 6 * k] = _damped_rest(terms, cfg.stance_damping)
        st.full_problem = False
        t1 = time.perf_counter()

        equality = self._equality_optimum(st, f_ref) if cfg.qp.equality_first else None
        t2 = time.perf_counter()
        path: QpPath
        if equality is not None:
            x, torques = equality
            path, iterations, ok = "equality", 0, True
            self.equality_solves += 1
            t3 = t2
        else:
            path = "proxqp"
            self._assemble_proxqp_rows(st)
            t3 = time.perf_counter()
            x, iterations, ok = self._solve(st)
        t4 = time.perf_counter()
        self.solves += 1
        solve_us = ((t2 - t1) + (t4 - t3)) * 1e6
        assemble_us = ((t1 - t0) + (t3 - t2)) * 1e6
        if not ok:
            return self._fallback(solve_us, assemble_us)
        st.solution[:] = x
        st.has_solution = True
        vdot = x[:nv]
        f = cfg.qp.force_scale * x[nv:]
        if equality is None:
            torques = self._torques(st, vdot, f)
            np.clip(torques, -m.torque_limits, m.torque_limits, out=torques)
        self._last_torques = torques
        self._ticks_since_good = 0
        forces = {foot: f[12 * k : 12 * (k + 1)].reshape(4, 3) for k, foot in enumerate(stance)}
        return QpResult(
            torques, vdot.copy(), forces, True, "", iterations, solve_us, assemble_us, path
        )

    def _torques(self, st: _Structure, vdot: FloatArray, f: FloatArray) -> FloatArray:
        """tau = M_a vdot + h_a - J_a^T f (controller joint order, N m), a new array."""
        m = self.model
        jv = m.joint_v_select
        torques: FloatArray = m.M[jv] @ vdot
        torques += m.h[jv]
        torques -= st.jc[:, jv].T @ f
        return torques

    def _assemble_proxqp_rows(self, st: _Structure) -> None:
        """The parts of the QP only ProxQP reads: the force columns of the base rows, and
        the inequality rows (cones with this solve's mu, torque limits)."""
        m, cfg = self.model, self.config
        nv = m.nv
        s = cfg.qp.force_scale
        jv = m.joint_v_select
        jc = st.jc
        np.multiply(jc[:, :6].T, -s, out=st.A[:6, nv:])
        C, lo, hi = st.C, st.lo, st.hi
        for k in range(len(st.stance)):
            C[st.mu_rows[k], st.mu_col[k]] = -st.mu[k] * self._cone_factor * s
        r = st.n_cone
        C[r:, :nv] = m.M[jv]
        np.multiply(jc[:, jv].T, -s, out=C[r:, nv:])
        h_a = m.h[jv]
        np.subtract(-m.torque_limits, h_a, out=lo[r:])
        np.subtract(m.torque_limits, h_a, out=hi[r:])
        st.full_problem = True

    def complete_problem(self, stance: tuple[str, ...]) -> None:
        """Write every row of the last solve's QP for ``stance`` (the equality path leaves
        ProxQP's rows unwritten), for a benchmark to export; the model must not have moved."""
        st = self._structures.get(stance)
        if st is None:
            raise ValueError(f"no QP was assembled for stance {stance}")
        if not st.full_problem:
            self._assemble_proxqp_rows(st)

    def _internal_force(self, st: _Structure, tasks: QpTasks) -> FloatArray | None:
        """The internal force pair of ``tasks`` as the stance corners' forces (N), flat in
        the QP's order, or None (single support, no pair, or a zero magnitude)."""
        pair = tasks.internal_force
        if pair is None or len(st.stance) != 2 or not pair[1] > 0.0:
            return None
        foot, magnitude, couple = pair
        if foot not in st.stance:
            return None
        fa, fb = internal_force_pair(self.model, foot, float(magnitude), float(couple))
        f_ref = st.force_reference
        k = st.stance.index(foot)
        f_ref[12 * k : 12 * k + 12] = fa.reshape(-1)
        f_ref[12 * (1 - k) : 12 * (1 - k) + 12] = fb.reshape(-1)
        return f_ref

    def _equality_optimum(
        self, st: _Structure, f_ref: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray] | None:
        """The optimum without the inequalities and its torques, if it satisfies every
        inequality (checked in physical form), else None. ``f_ref``: the internal force pair
        the forces are regularized about (N), which shifts the forces and nothing else."""
        cfg = self.config
        wf = cfg.force_weight
        if wf <= 0.0:
            return None
        m = self.model
        nv = m.nv
        s = cfg.qp.force_scale
        jc_u = st.jc[:, :6]
        m_u = st.A[:6, :nv]
        base = st.base_rhs
        base[:, :nv] = m_u
        base[:, nv] = st.b[:6]
        # T = (J_u^T J_u)^-1 [M_u, b_u] by Cholesky (J_u^T J_u = S / s^2 is positive
        # definite), so S^-1 [M_u, b_u] = T / s^2.
        _, t, info = lapack.dposv(jc_u.T @ jc_u, base)
        if info != 0:
            return None
        kkt, rhs = st.kkt, st.kkt_rhs
        coupling = st.base_coupling
        np.matmul(m_u.T, t, out=coupling)  # w_f M_u^T S^-1 [M_u, b_u] after the scaling
        coupling *= wf / (s * s)
        np.add(st.H[:nv, :nv], coupling[:, :nv], out=kkt[:nv, :nv])
        js = st.A[6:, :nv]
        kkt[:nv, nv:] = js.T
        kkt[nv:, :nv] = js
        np.subtract(coupling[:, nv], st.g[:nv], out=rhs[:nv])
        rhs[nv:] = st.b[6:]
        _, _, z, info = lapack.dgesv(kkt, rhs)
        if info != 0:
            return None
        vdot = z[:nv]
        # The corner forces (N): f = s f~ = s^2 J_u S^-1 (M_u vdot - b_u) = J_u T [vdot; -1].
        f = jc_u @ (t[:, :nv] @ vdot - t[:, nv])
        if f_ref is not None:
            f += f_ref
        x = st.x_equality
        x[:nv] = vdot
        np.divide(f, s, out=x[nv:])
        # The inequalities, as the forces and torques they bound (the same rows ProxQP would
        # get, in N and N m): each corner's facets and unilateral bound, the torque limits.
        tol = cfg.qp.eps_abs
        forces = f.reshape(-1, 3)
        torques = self._torques(st, vdot, f)
        facets = forces[:, :2] @ st.facet_normals
        facets -= st.corner_cone_offset[:, None] * forces[:, 2:3]
        # (A NaN makes max / min NaN and each test False, as np.all(x <= tol) would be.)
        if not (
            facets.max() <= tol
            and forces[:, 2].min() >= cfg.min_corner_force - tol
            and (np.abs(torques) <= m.torque_limits + tol).all()
        ):
            return None  # an inequality is active (or x is not finite): ProxQP's turn
        return x, torques

    def _solve(self, st: _Structure) -> tuple[FloatArray, int, bool]:
        qp_cfg = self.config.qp
        H, g, A, b, C, lo, hi = st.H, st.g, st.A, st.b, st.C, st.lo, st.hi
        solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        if st.qp is not None and st.solved_once and qp_cfg.warm_start:
            st.qp.update(H, g, A, b, C, lo, hi, update_preconditioner=False)
            st.qp.solve()
            if st.qp.results.info.status == solved and np.all(np.isfinite(st.qp.results.x)):
                return st.qp.results.x, int(st.qp.results.info.iter), True
            logger.debug("warm-started QP failed (%s); retrying cold", st.qp.results.info.status)
        # Cold start: a fresh solver object (proxsuite 0.8.0 must not be told to warm start
        # before its first solve).
        backend = (
            proxsuite.proxqp.dense.DenseBackend.PrimalLDLT
            if qp_cfg.backend == "primal_ldlt"
            else proxsuite.proxqp.dense.DenseBackend.PrimalDualLDLT
        )
        qp = proxsuite.proxqp.dense.QP(
            st.n, st.n_eq, st.n_in, False, proxsuite.proxqp.dense.HessianType.Dense, backend
        )
        qp.settings.eps_abs = qp_cfg.eps_abs
        qp.settings.eps_rel = qp_cfg.eps_rel
        qp.settings.max_iter = qp_cfg.max_iter
        qp.settings.max_iter_in = qp_cfg.max_iter_in
        qp.settings.verbose = False
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        qp.init(H, g, A, b, C, lo, hi, compute_preconditioner=qp_cfg.preconditioner)
        qp.solve()
        st.qp = qp
        if qp.results.info.status == solved and np.all(np.isfinite(qp.results.x)):
            if not st.solved_once:
                st.solved_once = True
            qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            return qp.results.x, int(qp.results.info.iter), True
        st.solved_once = False
        return qp.results.x, int(qp.results.info.iter), False

    def _fallback(self, solve_us: float, assemble_us: float) -> QpResult:
        m = self.model
        self.failures += 1
        self._ticks_since_good += 1
        now = time.monotonic()
        if now - self._last_warning > 1.0:
            logger.warning(
                "whole-body QP failed (%d failures so far); using the fallback command",
                self.failures,
            )
            self._last_warning = now
        kind: QpFallback
        if self._last_torques is not None and self._ticks_since_good <= (
            self.config.qp.fallback_hold_ticks
        ):
            torques = self._last_torques
            kind = "hold"
        else:
            torques = m.gravity_torques() - self.config.posture.kd * m.joint_velocities(m.v)
            np.clip(torques, -m.torque_limits, m.torque_limits, out=torques)
            kind = "gravity"
        self.fallback_ticks += 1
        return QpResult(torques, np.zeros(m.nv), {}, False, kind, 0, solve_us, assemble_us, "")
