r"""A re-plannable CoM: constrained linear MPC on the cart-table model, whose
unconstrained optimum is the preview controller's.

P.-B. Wieber, "Trajectory free linear model predictive control for stable walking in the
presence of strong perturbations", Humanoids 2006 [Wieber2006]_: the preview controller of
[Kajita2003]_ (:mod:`slipwalk.controller.preview`) is the unconstrained, infinite-horizon
solution of a quadratic programme on the cart-table model; keeping the model and the cost but
solving over a finite horizon with linear inequality constraints lets the CoM react within the
step. Here the constraints are the friction bound and, optionally, the ZMP in the support
polygon; the solver is ProxQP [Bambade2022]_ (dense, warm-started).

Model (per axis, period :math:`T` = ``dt_mpc``,
:func:`~slipwalk.controller.preview.cart_table_matrices`): :math:`x_{i+1} = A x_i + b u_i`,
:math:`x = [c, \dot c, \ddot c]^T`, ZMP :math:`p_i = c^T x_i`.

Decision variables: the planned CoM accelerations :math:`a_i = \ddot c_i`, :math:`i = 1..N`,
for both axes (2N numbers in m/s^2, well scaled, and the friction bound acts on them
directly). The jerk is :math:`u_i = (a_{i+1} - a_i) / T` (:math:`a_0` is the current state's),
so positions, velocities, ZMPs and the increments :math:`\Delta u_i = u_i - u_{i-1}`
(:math:`u_{-1}` the jerk that led to the current state, ``ComState.jerk_in_world``) are affine
in :math:`a`.

Cost (the preview's, [Kajita2003]_ Sec. IV, on the augmented state
:math:`\tilde x_i = [e_i, \Delta x_i^T]^T`, :math:`e_i = p_i - p^{ref}_i`):

.. math::
    J(a) = \sum_{i=1}^{N-1} \left( Q_e e_i^2 + \Delta x_i^T Q_x \Delta x_i \right)
         + \sum_{i=0}^{N-1} R \, \Delta u_i^2
         + \tilde x_N^T \tilde P \tilde x_N + 2 s_N^T \tilde x_N ,

with :math:`\tilde P` the preview's Riccati solution (``PreviewGains.riccati``) and

.. math::
    s_N = -\sum_{m=1}^{N_L - N} (\tilde A_c^T)^m \tilde P \tilde I \,
          (p^{ref}_{N+m} - p^{ref}_{N+m-1}), \qquad \tilde A_c = \tilde A - \tilde b [G_i, G_x].

Why the unconstrained optimum is the preview's: the preview law is the exact optimal policy of
the infinite-horizon cost :math:`\sum_{i \ge 0} \tilde x_i^T \tilde Q \tilde x_i + R \Delta
u_i^2` when the reference is known over the window :math:`p^{ref}_0 .. p^{ref}_{N_L}` and held
beyond it (:math:`\Delta p^{ref} = 0`, the very assumption of its truncated preview). The
value function of that problem from tick :math:`N` on is :math:`V_N(\tilde x) = \tilde x^T
\tilde P \tilde x + 2 s_N^T \tilde x + \text{const}`: by dynamic programming on
:math:`\tilde x_{i+1} = \tilde A \tilde x_i + \tilde b \Delta u_i + w_{i+1}`,
:math:`w_{i+1} = -\tilde I \Delta p^{ref}_{i+1}`, the quadratic part stays :math:`\tilde P`
(the DARE) and the linear part obeys :math:`s_i = \tilde A_c^T (\tilde P w_{i+1} +
s_{i+1})`, :math:`s_{N_L} = 0`, whose sum is the formula above. So :math:`J` is the
infinite-horizon cost up to a constant, its minimizer is the optimal open-loop trajectory,
and by the principle of optimality that is what the preview controller produces when stepped
forward on the same information (each of its windows, the reference held beyond the MPC's
window, sees the whole of it). With :math:`N = N_L` the linear term vanishes. The start is the
same as :meth:`PreviewController._start_integral`'s: the incremental law from
:math:`u_{-1}` (0 at rest) is what the summed law with its initial integral equals.

Constraints, at ticks :math:`i = 1..N` (the current state is given; between two ticks
:math:`\ddot c` is linear in time, so a convex bound that holds at both ends holds between):

* friction, :math:`\|\ddot c_{xy}\| \le \mu_i g`, as the polygon of ``n_friction_facets``
  facets inscribed in that circle: :math:`\cos\phi_j a_x + \sin\phi_j a_y \le \mu_i g
  \cos(\pi / F)`. Every planned acceleration is inside the circle (never optimistic); the
  polygon gives up at most a share :math:`1 - \cos(\pi/F)` of the radius: 7.6 % with 8
  facets, 1.9 % with 16, 0.5 % with 32.
* ZMP (optional), :math:`n_k^T p_i \le d_k` for given half-planes per tick (a support polygon:
  :func:`half_planes_of_polygon`).

The jerk is not bounded: a new friction limit is met from the next MPC tick on, whatever the
current acceleration (the whole-body controller then has to realize the jump).

Cost of a solve: the Hessian depends on the gains and N only and is built once; per solve the
gradient is a (N, N_L + 1) x (N_L + 1, 2) product, the ZMP rows (if any) are rebuilt, and
ProxQP is warm-started from the previous plan shifted by one tick.

.. [Wieber2006] P.-B. Wieber, Humanoids 2006, pp. 137-142.
.. [Kajita2003] S. Kajita et al., ICRA 2003, pp. 1620-1626.
.. [Bambade2022] A. Bambade et al., "PROX-QP: Yet another Quadratic Programming Solver for
   Robotics and beyond", RSS 2022.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import proxsuite

from slipwalk.controller.preview import ComState, PreviewGains
from slipwalk.core.errors import SlipwalkError

__all__ = [
    "ComMpc",
    "ComMpcError",
    "ComMpcInfeasibleError",
    "ComMpcPlan",
    "ComMpcProblem",
    "ComMpcSettings",
    "HalfPlanes",
    "half_planes_of_polygon",
    "preview_gains_at_period",
]

logger = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
#: ``(normals (K, 2), offsets (K,))``: the region ``normals @ p <= offsets`` (m).
HalfPlanes = tuple[FloatArray, FloatArray]


class ComMpcError(SlipwalkError, ValueError):
    """Bad settings or input for the CoM MPC (the message names the value and what is allowed)."""


class ComMpcInfeasibleError(ComMpcError):
    """No CoM plan meets the constraints from this state.

    Attributes:
        status: ProxQP's status.
        mu_limit_range: (min, max) of the friction limits given, or None.
        n_support_ticks: Number of horizon ticks with a ZMP region.
    """

    def __init__(
        self, status: str, mu_limit_range: tuple[float, float] | None, n_support_ticks: int
    ) -> None:
        self.status = status
        self.mu_limit_range = mu_limit_range
        self.n_support_ticks = n_support_ticks
        friction = (
            "no friction bound"
            if mu_limit_range is None
            else f"|c''_xy| <= mu_limit g with mu_limit in [{mu_limit_range[0]:g}, "
            f"{mu_limit_range[1]:g}]"
        )
        super().__init__(
            f"no CoM plan meets {friction} and the ZMP regions of {n_support_ticks} horizon "
            f"ticks from this state (ProxQP: {status}); allowed: constraints some jerk sequence "
            "can meet (a larger mu_limit, wider support polygons, or none)"
        )


def _check_positive_int(name: str, value: int, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ComMpcError(f"{name} = {value!r}: must be an integer >= {minimum}")
    return value


@dataclass(frozen=True)
class ComMpcSettings:
    """Settings of :class:`ComMpc` (the period comes with its gains: ``gains.dt``).

    Attributes:
        n_horizon: N, ticks of the MPC period in the horizon, 1 <= N <= N_L of the gains
            (beyond N the terminal cost carries the rest of the preview window exactly).
        n_friction_facets: F >= 3, facets of the polygon inscribed in the friction circle.
        eps_abs: ProxQP's absolute tolerance (> 0) on the scaled problem: the cost is
            divided by its Hessian's largest diagonal entry, constraints are in m/s^2 and m.
        max_iter: ProxQP's iteration limit (>= 1).
        warm_start: Start each solve from the previous plan shifted by one tick.
    """

    n_horizon: int = 40
    n_friction_facets: int = 16
    eps_abs: float = 1e-9
    max_iter: int = 1000
    warm_start: bool = True

    def __post_init__(self) -> None:
        _check_positive_int("n_horizon", self.n_horizon, 1)
        _check_positive_int("n_friction_facets", self.n_friction_facets, 3)
        _check_positive_int("max_iter", self.max_iter, 1)
        if not (isinstance(self.eps_abs, float) and math.isfinite(self.eps_abs)) or (
            self.eps_abs <= 0.0
        ):
            raise ComMpcError(f"eps_abs = {self.eps_abs!r}: must be a float > 0")

    @property
    def friction_conservatism(self) -> float:
        """Share of the friction circle's radius the inscribed polygon may give up,
        :math:`1 - \\cos(\\pi / F)` (1)."""
        return 1.0 - math.cos(math.pi / self.n_friction_facets)


def preview_gains_at_period(gains: PreviewGains, dt_mpc: float) -> PreviewGains:
    """The preview gains of the same cost at the period ``dt_mpc`` (s).

    The cost is a sum over ticks, so the weights are rescaled to keep :math:`R T^2` and
    :math:`Q_x T^2` relative to :math:`Q_e` (see :mod:`slipwalk.controller.preview`): the same
    continuous-time trade-off, sampled coarser. The horizon stays.
    """
    scale = (gains.dt / dt_mpc) ** 2
    q_x = tuple(float(v) * scale for v in gains.weight_state)
    return PreviewGains.compute(
        dt_mpc,
        gains.com_height,
        gains.gravity,
        gains.horizon,
        gains.weight_error,
        gains.weight_input * scale,
        (q_x[0], q_x[1], q_x[2]),
    )


def half_planes_of_polygon(vertices_in_world: npt.ArrayLike, margin: float = 0.0) -> HalfPlanes:
    """The half-planes of a convex, counter-clockwise polygon (M, 2) (m), moved inwards by
    ``margin`` (m): ``normals @ p <= offsets`` inside (outward unit normals)."""
    v = np.asarray(vertices_in_world, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3 or not np.all(np.isfinite(v)):
        raise ComMpcError(
            f"polygon of shape {v.shape}: must be (M >= 3, 2) finite vertices, counter-clockwise"
        )
    edges = np.roll(v, -1, axis=0) - v
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    if np.any(lengths <= 0.0):
        raise ComMpcError("polygon has a repeated vertex: vertices must be distinct")
    normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / lengths[:, None]
    offsets = np.einsum("ij,ij->i", normals, v) - float(margin)
    return normals, offsets


@dataclass(frozen=True, eq=False)
class ComMpcProblem:
    r"""One QP of :class:`ComMpc`, as given to ProxQP (after the cost scaling):
    :math:`\min \tfrac12 z^T H z + g^T z` s.t. :math:`C z \le u`, :math:`z = [a_x; a_y]`
    (m/s^2, ticks 1..N).

    Rows of ``C``: first the friction facets, ``friction_facets`` per tick for ticks 1..N
    (none without a friction bound), then the ZMP half-planes, ``support_rows_per_tick``
    per tick. ``mu_limit``: the friction bound per tick (or None)."""

    H: FloatArray
    g: FloatArray
    C: FloatArray
    u: FloatArray
    friction_facets: int
    support_rows_per_tick: tuple[int, ...]
    mu_limit: FloatArray | None

    @property
    def n_support_ticks(self) -> int:
        """Horizon ticks with a ZMP region."""
        return sum(1 for r in self.support_rows_per_tick if r)


@dataclass(frozen=True, eq=False)
class ComMpcPlan:
    """The planned CoM over the horizon, both axes, world frame; row i at tick i (period
    ``dt_mpc``), row 0 the given state.

    Attributes:
        dt_mpc: MPC period (s).
        gravity: g (m/s^2) of the model.
        com_position_in_world, com_velocity_in_world, com_acceleration_in_world: (N + 1, 2)
            (m, m/s, m/s^2).
        com_jerk_in_world: (N, 2) (m/s^3), row i held over [i, i + 1).
        zmp_in_world: Cart-table ZMP (N + 1, 2) (m).
        zmp_ref_in_world: The reference at the same ticks (N + 1, 2) (m).
        iterations: ProxQP iterations.
        solve_time: Wall time of :meth:`ComMpc.solve` (s), assembly included.
        status: ProxQP's status.
    """

    dt_mpc: float
    gravity: float
    com_position_in_world: FloatArray
    com_velocity_in_world: FloatArray
    com_acceleration_in_world: FloatArray
    com_jerk_in_world: FloatArray
    zmp_in_world: FloatArray
    zmp_ref_in_world: FloatArray
    iterations: int
    solve_time: float
    status: str

    @property
    def tangential_ratio(self) -> FloatArray:
        """:math:`\\|\\ddot c_{xy}\\| / g` per tick (N + 1,): the friction the plan demands."""
        a = self.com_acceleration_in_world
        return np.asarray(np.hypot(a[:, 0], a[:, 1]) / self.gravity)

    def state_at(self, i: int) -> ComState:
        """The planned state at tick ``i`` in 1..N, with the jerk that led to it."""
        if not 1 <= i < self.com_position_in_world.shape[0]:
            raise ComMpcError(f"i = {i!r}: must be in 1..{self.com_position_in_world.shape[0] - 1}")
        p = self.com_position_in_world[i]
        return ComState(
            p.copy(),
            self.com_velocity_in_world[i].copy(),
            self.com_acceleration_in_world[i].copy(),
            self.com_jerk_in_world[i - 1].copy(),
            self.zmp_in_world[i].copy(),
        )


class ComMpc:
    """The constrained CoM MPC of the module docstring, on both axes.

    Args:
        gains: Preview gains at the MPC period (``gains.dt`` is ``dt_mpc``; see
            :func:`preview_gains_at_period`): model, weights, :math:`\\tilde P`, N_L.
        settings: Horizon, friction polygon, solver.

    Raises:
        ComMpcError: ``n_horizon`` > N_L.
    """

    def __init__(self, gains: PreviewGains, settings: ComMpcSettings | None = None) -> None:
        self._gains = gains
        self._settings = settings = ComMpcSettings() if settings is None else settings
        n = settings.n_horizon
        if n > gains.n_preview:
            raise ComMpcError(
                f"n_horizon = {n}: must be <= N_L = {gains.n_preview} of the gains (the preview "
                f"window, {gains.horizon:g} s at dt = {gains.dt:g} s)"
            )
        self._n = n
        self._build_maps()
        facets = settings.n_friction_facets
        phi = 2.0 * math.pi * np.arange(facets) / facets
        self._friction_normals = np.column_stack([np.cos(phi), np.sin(phi)])
        self._friction_shrink = math.cos(math.pi / facets)
        friction_rows = np.zeros((n, facets, 2 * n))  # tick-major: facet j of a_{i+1}
        friction_rows[np.arange(n), :, np.arange(n)] = self._friction_normals[:, 0]
        friction_rows[np.arange(n), :, n + np.arange(n)] = self._friction_normals[:, 1]
        self._friction_rows = friction_rows.reshape(n * facets, 2 * n)
        # one ProxQP object per row layout: (rows, ZMP rows present); friction-only rows are fixed
        self._qps: dict[tuple[int, bool], proxsuite.proxqp.dense.QP] = {}
        self._previous: tuple[FloatArray, FloatArray, ComMpcProblem] | None = None

    @property
    def gains(self) -> PreviewGains:
        """The preview gains (model, weights and period of the MPC)."""
        return self._gains

    @property
    def settings(self) -> ComMpcSettings:
        """The settings."""
        return self._settings

    @property
    def dt_mpc(self) -> float:
        """The MPC period (s)."""
        return self._gains.dt

    @property
    def n_horizon(self) -> int:
        """N: the plan covers ticks 1..N."""
        return self._n

    @property
    def n_window(self) -> int:
        """Rows of the ZMP reference window :meth:`solve` takes: N_L + 1."""
        return self._gains.n_preview + 1

    def _build_maps(self) -> None:
        """Affine maps of the horizon on ``w = [a_1..a_N, c_0, c'_0, c''_0, u_{-1}]`` per axis,
        and the constant Hessian and gradient maps of the cost (module docstring)."""
        gains, n = self._gains, self._n
        T, n_l = gains.dt, gains.n_preview
        A, b, c = gains.state_matrix, gains.input_matrix, gains.output_matrix
        width = n + 4
        acc = np.zeros((n + 1, width))
        acc[0, n + 2] = 1.0
        acc[1:, :n] = np.eye(n)
        jerk = (acc[1:] - acc[:-1]) / T  # u_0 .. u_{N-1}
        states = np.zeros((n + 1, 3, width))
        states[0, :, n : n + 3] = np.eye(3)
        for i in range(n):
            states[i + 1] = A @ states[i] + np.outer(b, jerk[i])
        previous_jerk = np.vstack([np.eye(1, width, n + 3), jerk[:-1]])
        d_jerk = jerk - previous_jerk
        zmp = np.einsum("j,ijw->iw", c, states)  # p_i = c^T x_i, rows 0..N
        d_state = states[1:] - states[:-1]  # Delta x_1 .. Delta x_N
        q_e, r = gains.weight_error, gains.weight_input
        q_x = np.asarray(gains.weight_state)
        # stage residuals r = F w - E p (p the window p_0..p_{N_L}): sqrt(Q_e) e_i, i = 1..N-1;
        # sqrt(Q_x) Delta x_i, i = 1..N-1; sqrt(R) Delta u_i, i = 0..N-1
        F = np.vstack(
            [
                math.sqrt(q_e) * zmp[1:n],
                (np.sqrt(q_x)[None, :, None] * d_state[: n - 1]).reshape(-1, width),
                math.sqrt(r) * d_jerk,
            ]
        )
        E = np.zeros((F.shape[0], n_l + 1))
        E[np.arange(n - 1), np.arange(1, n)] = math.sqrt(q_e)
        # terminal x~_N = Z w - e_1 p_N, cost x~^T P x~ + 2 s_N^T x~ with s_N = S p
        Z = np.vstack([zmp[n], d_state[n - 1]])
        P = np.asarray(gains.riccati)
        S = self._terminal_linear_map(n, n_l)
        Fa, Fw = F[:, :n], F[:, n:]
        Za, Zw = Z[:, :n], Z[:, n:]
        E_terminal = np.zeros((4, n_l + 1))
        E_terminal[0, n] = 1.0
        hessian = 2.0 * (Fa.T @ Fa + Za.T @ P @ Za)
        self._scale = 1.0 / float(np.max(np.diag(hessian)))
        hessian *= self._scale
        self._H = np.ascontiguousarray(np.kron(np.eye(2), hessian))
        self._g_state = self._scale * 2.0 * (Fa.T @ Fw + Za.T @ P @ Zw)  # (N, 4)
        self._g_ref = self._scale * 2.0 * (-Fa.T @ E - Za.T @ P @ E_terminal + Za.T @ S)
        self._states = states
        self._jerk = jerk
        self._zmp = zmp

    def _terminal_linear_map(self, n: int, n_l: int) -> FloatArray:
        """S (4, N_L + 1) with :math:`s_N = S p`, from the recursion in the module docstring."""
        gains = self._gains
        A, b, c = gains.state_matrix, gains.input_matrix, gains.output_matrix
        A_aug = np.zeros((4, 4))
        A_aug[0, 0] = 1.0
        A_aug[0, 1:] = c @ A
        A_aug[1:, 1:] = A
        b_aug = np.concatenate([[c @ b], b])
        K = np.concatenate([[gains.gain_integral], gains.gain_state])
        A_closed_T = (A_aug - np.outer(b_aug, K)).T
        S = np.zeros((4, n_l + 1))
        psi = np.asarray(gains.riccati)[:, 0].copy()  # P I~
        for m in range(1, n_l - n + 1):
            psi = A_closed_T @ psi  # (A_c^T)^m P I~
            S[:, n + m] -= psi
            S[:, n + m - 1] += psi
        return S

    def problem(
        self,
        com_state: ComState,
        zmp_ref_window: FloatArray,
        *,
        mu_limit: float | npt.ArrayLike | None = None,
        support_half_planes: Sequence[HalfPlanes | None] | None = None,
    ) -> ComMpcProblem:
        """The QP that :meth:`solve` gives ProxQP for these inputs (see :meth:`solve`)."""
        n = self._n
        window = np.asarray(zmp_ref_window, dtype=np.float64)
        if window.shape != (self.n_window, 2) or not np.all(np.isfinite(window)):
            raise ComMpcError(
                f"zmp_ref_window has shape {window.shape}: expected ({self.n_window}, 2) finite "
                f"(N_L + 1 samples of the ZMP reference x, y every {self.dt_mpc:g} s from now)"
            )
        theta = self._theta(com_state)
        g = (self._g_state @ theta + self._g_ref @ window).T.reshape(-1)
        mu = self._mu_per_tick(mu_limit)
        regions = self._regions(support_half_planes)
        rows: list[FloatArray] = []
        bounds: list[FloatArray] = []
        facets = 0
        if mu is not None:
            facets = len(self._friction_normals)
            rows.append(self._friction_rows)
            bounds.append(np.repeat(mu * (self._gains.gravity * self._friction_shrink), facets))
        support_rows = tuple(0 if r is None else len(r[1]) for r in regions)
        if any(support_rows):
            ticks = np.repeat(np.arange(1, n + 1), support_rows)
            normals = np.vstack([r[0] for r in regions if r is not None])
            offsets = np.concatenate([r[1] for r in regions if r is not None])
            zmp_rows = self._zmp[ticks]  # p_i = zmp_rows @ [a; theta]
            rows.append(
                np.hstack([normals[:, :1] * zmp_rows[:, :n], normals[:, 1:] * zmp_rows[:, :n]])
            )
            zmp_free = zmp_rows[:, n:] @ theta  # (rows, 2): the part of p set by the state
            bounds.append(offsets - np.einsum("ij,ij->i", normals, zmp_free))
        C = np.vstack(rows) if len(rows) > 1 else rows[0] if rows else np.zeros((0, 2 * n))
        u = np.concatenate(bounds) if bounds else np.zeros(0)
        return ComMpcProblem(self._H, g, C, u, facets, support_rows, mu)

    def _theta(self, com_state: ComState) -> FloatArray:
        """(4, 2): c_0, c'_0, c''_0, u_{-1} per axis."""
        theta = np.array(
            [
                com_state.position_in_world,
                com_state.velocity_in_world,
                com_state.acceleration_in_world,
                com_state.jerk_in_world,
            ],
            dtype=np.float64,
        )
        if theta.shape != (4, 2) or not np.all(np.isfinite(theta)):
            raise ComMpcError(
                "com_state: position, velocity, acceleration and jerk must be 2 finite numbers "
                "(x, y) each"
            )
        return theta

    def _mu_per_tick(self, mu_limit: float | npt.ArrayLike | None) -> FloatArray | None:
        if mu_limit is None:
            return None
        mu = np.asarray(mu_limit, dtype=np.float64)
        mu = np.full(self._n, float(mu)) if mu.ndim == 0 else mu
        if mu.shape != (self._n,):
            raise ComMpcError(
                f"mu_limit has shape {mu.shape}: must be a number or one per horizon tick "
                f"({self._n},)"
            )
        bad = np.flatnonzero(~(np.isfinite(mu) & (mu > 0.0)))
        if bad.size:
            raise ComMpcError(
                f"mu_limit = {float(mu[bad[0]])!r} at horizon tick {bad[0] + 1}: must be a finite "
                "friction coefficient > 0"
            )
        return mu

    def _regions(self, half_planes: Sequence[HalfPlanes | None] | None) -> list[HalfPlanes | None]:
        if half_planes is None:
            return [None] * self._n
        if len(half_planes) != self._n:
            raise ComMpcError(
                f"support_half_planes has {len(half_planes)} entries: must have one per horizon "
                f"tick 1..N ({self._n}), None where the ZMP is free"
            )
        out: list[HalfPlanes | None] = []
        for i, region in enumerate(half_planes):
            if region is None:
                out.append(None)
                continue
            normals = np.asarray(region[0], dtype=np.float64)
            offsets = np.asarray(region[1], dtype=np.float64).reshape(-1)
            if (
                normals.ndim != 2
                or normals.shape != (offsets.shape[0], 2)
                or not (np.all(np.isfinite(normals)) and np.all(np.isfinite(offsets)))
            ):
                raise ComMpcError(
                    f"support_half_planes[{i}] has normals {normals.shape} and offsets "
                    f"{offsets.shape}: must be (K, 2) and (K,) finite (normals @ p <= offsets)"
                )
            out.append((normals, offsets))
        return out

    def solve(
        self,
        com_state: ComState,
        zmp_ref_window: FloatArray,
        *,
        mu_limit: float | npt.ArrayLike | None = None,
        support_half_planes: Sequence[HalfPlanes | None] | None = None,
    ) -> ComMpcPlan:
        """Plan the CoM over ticks 1..N from ``com_state``.

        Args:
            com_state: The CoM now (tick 0): position, velocity, acceleration, and the jerk
                over the period that led to it (0 at rest, as the preview controller starts).
            zmp_ref_window: (N_L + 1, 2) ZMP reference (m, world) at ticks 0..N_L of the MPC
                period, held beyond (as :meth:`PreviewController.step` takes it).
            mu_limit: Friction bound per horizon tick 1..N (N,), or one number; None: none.
            support_half_planes: Per horizon tick 1..N, the ZMP region ``(normals, offsets)``
                or None; None: no ZMP constraint.

        Raises:
            ComMpcError: a wrong shape, a non-finite value, a friction limit <= 0.
            ComMpcInfeasibleError: no plan meets the constraints (or ProxQP stops without one).
        """
        started = time.perf_counter()
        problem = self.problem(
            com_state, zmp_ref_window, mu_limit=mu_limit, support_half_planes=support_half_planes
        )
        z, iterations, status = self._solve_qp(problem)
        window = np.asarray(zmp_ref_window, dtype=np.float64)
        theta = self._theta(com_state)
        n = self._n
        w = np.vstack([z.reshape(2, n).T, theta])  # (N + 4, 2)
        states = self._states @ w  # (N + 1, 3, 2)
        return ComMpcPlan(
            dt_mpc=self.dt_mpc,
            gravity=self._gains.gravity,
            com_position_in_world=states[:, 0],
            com_velocity_in_world=states[:, 1],
            com_acceleration_in_world=states[:, 2],
            com_jerk_in_world=self._jerk @ w,
            zmp_in_world=self._zmp @ w,
            zmp_ref_in_world=window[: n + 1].copy(),
            iterations=iterations,
            solve_time=time.perf_counter() - started,
            status=status,
        )

    def reset(self) -> None:
        """Forget the previous plan (the next solve starts cold)."""
        self._previous = None
        self._qps.clear()

    def _solve_qp(self, problem: ComMpcProblem) -> tuple[FloatArray, int, str]:
        n_in = problem.C.shape[0]
        settings = self._settings
        key = (n_in, problem.n_support_ticks > 0)
        qp = self._qps.get(key)
        guess = self._warm_start(problem) if qp is not None and settings.warm_start else None
        if qp is None:
            qp = proxsuite.proxqp.dense.QP(
                2 * self._n,
                0,
                n_in,
                False,
                proxsuite.proxqp.dense.HessianType.Dense,
                proxsuite.proxqp.dense.DenseBackend.PrimalDualLDLT,
            )
            qp.settings.eps_abs = settings.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = settings.max_iter
            qp.settings.verbose = False
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
            lower = np.full(n_in, -1e20)
            qp.init(problem.H, problem.g, None, None, problem.C, lower, problem.u)
            self._qps[key] = qp
            qp.solve()
        else:
            # the friction rows never change; ZMP rows do (they depend on the polygons)
            C = problem.C if problem.n_support_ticks else None
            qp.update(g=problem.g, C=C, u=problem.u, update_preconditioner=False)
            if guess is not None:
                qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START
                qp.solve(guess[0], None, guess[1])
            else:
                qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
                qp.solve()
        info = qp.results.info
        status = str(info.status).rsplit(".", 1)[-1]
        x = np.array(qp.results.x)
        if info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED or not np.all(
            np.isfinite(x)
        ):
            logger.debug("CoM MPC: ProxQP stopped with %s after %d iterations", status, info.iter)
            self.reset()
            mu = problem.mu_limit
            mu_range = None if mu is None else (float(mu.min()), float(mu.max()))
            raise ComMpcInfeasibleError(status, mu_range, problem.n_support_ticks)
        self._previous = (x, np.array(qp.results.z), problem)
        return x, int(info.iter), status

    def _warm_start(self, problem: ComMpcProblem) -> tuple[FloatArray, FloatArray] | None:
        """The previous plan shifted by one tick (the last tick repeated), and its duals
        shifted where the rows of each tick are laid out as before (zeros elsewhere)."""
        if self._previous is None:
            return None
        x_prev, z_prev, previous = self._previous
        n = self._n
        a = x_prev.reshape(2, n)
        x0 = np.hstack([a[:, 1:], a[:, -1:]]).reshape(-1)
        z0 = np.zeros(problem.C.shape[0])
        facets, support = problem.friction_facets, problem.support_rows_per_tick
        facets_prev, support_prev = previous.friction_facets, previous.support_rows_per_tick
        if facets and facets == facets_prev:
            z0[: (n - 1) * facets] = z_prev[facets : n * facets]
        if any(support) and support_prev[1:] == support[:-1]:
            start = n * facets_prev + support_prev[0]
            shifted = z_prev[start:]
            z0[n * facets : n * facets + shifted.shape[0]] = shifted
        return x0, z0
