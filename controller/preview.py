r"""Preview control of the ZMP on the cart-table model (Kajita et al. 2003).

S. Kajita, F. Kanehiro, K. Kaneko, K. Fujiwara, K. Harada, K. Yokoi, H. Hirukawa, "Biped
walking pattern generation by using preview control of zero-moment point", ICRA 2003
[Kajita2003]_; the servo (integral-action) preview controller is that of T. Katayama et
al., "Design of an optimal controller for a discrete-time system subject to previewable
demand", Int. J. Control 41(3), 1985 [Katayama1985]_, which [Kajita2003]_ uses.

Cart-table model ([Kajita2003]_, Sec. III): per horizontal axis (x and y are independent),
the CoM :math:`c` at the constant height :math:`z_c` has the ZMP

.. math::
    p = c - \frac{z_c}{g} \ddot c .

With the CoM jerk :math:`u = \dddot c` as input, the state :math:`x = [c, \dot c, \ddot c]^T`
(m, m/s, m/s^2), held constant over one period :math:`T` (zero-order hold on the jerk):

.. math::
    x_{k+1} = A x_k + b u_k, \quad p_k = c^T x_k, \qquad
    A = \begin{bmatrix} 1 & T & T^2/2 \\ 0 & 1 & T \\ 0 & 0 & 1 \end{bmatrix}, \quad
    b = \begin{bmatrix} T^3/6 \\ T^2/2 \\ T \end{bmatrix}, \quad
    c^T = \begin{bmatrix} 1 & 0 & -z_c/g \end{bmatrix}.

Performance index ([Kajita2003]_, Sec. IV, after [Katayama1985]_), with the tracking error
:math:`e_k = p_k - p^{ref}_k` and increments :math:`\Delta x_k = x_k - x_{k-1}`,
:math:`\Delta u_k = u_k - u_{k-1}`:

.. math::
    J = \sum_{i=k}^{\infty} Q_e e_i^2 + \Delta x_i^T Q_x \Delta x_i + R \Delta u_i^2 .

Augmented (error) system on :math:`\tilde x_k = [e_k, \Delta x_k^T]^T`:

.. math::
    \tilde x_{k+1} = \tilde A \tilde x_k + \tilde b \Delta u_k - \tilde I \Delta p^{ref}_{k+1},
    \quad
    \tilde A = \begin{bmatrix} 1 & c^T A \\ 0 & A \end{bmatrix}, \quad
    \tilde b = \begin{bmatrix} c^T b \\ b \end{bmatrix}, \quad
    \tilde I = \begin{bmatrix} 1 \\ 0 \end{bmatrix},

:math:`\tilde P` the solution of the discrete algebraic Riccati equation of
:math:`(\tilde A, \tilde b, \tilde Q = \mathrm{diag}(Q_e, Q_x), R)`, and the gains

.. math::
    [G_i, G_x] = (R + \tilde b^T \tilde P \tilde b)^{-1} \tilde b^T \tilde P \tilde A, \quad
    \tilde A_c = \tilde A - \tilde b [G_i, G_x],

.. math::
    G_d(1) = -G_i, \quad
    G_d(j) = (R + \tilde b^T \tilde P \tilde b)^{-1} \tilde b^T X_{j-1}, \quad
    X_1 = -\tilde A_c^T \tilde P \tilde I, \quad X_j = \tilde A_c^T X_{j-1} .

Control law, summed back from the increments ([Kajita2003]_, Sec. IV):

.. math::
    u_k = -G_i \sum_{i=0}^{k} e_i - G_x x_k - \sum_{j=1}^{N_L} G_d(j) \, p^{ref}_{k+j} .

The integral term removes the steady-state error for a constant reference, and
:math:`|G_d(j)|` decays like the slowest closed-loop mode (time constant 0.28 s for
z_c = 0.78 m), so a horizon of ~1.6 s (Kajita's choice) captures the future that matters:
truncating it means assuming :math:`\Delta p^{ref} = 0` beyond the horizon.

Start: summing the incremental law from the first tick adds a constant that depends on the
state and the window at that tick; :meth:`PreviewController.step` folds it into the initial
error integral (:meth:`PreviewController._start_integral`). Without it, a walk whose first
window already holds a ZMP shift, or which starts away from the origin, begins with a jerk
spike (the truncated gains are not translation invariant: :math:`G_{x,0} + \sum_j G_d(j)
\ne 0`). With it the closed loop equals the brute-force minimizer of the cost to 1e-8 m
(``tests/test_preview.py``).

Note on units: the cost is a sum over ticks, so the same (Q_e, R) is more aggressive at a
shorter period; R T^2 is the invariant (Kajita's R = 1e-6 at T = 5 ms corresponds to
R = 2.5e-5 at 1 ms). The defaults keep Kajita's numbers at 1 ms: tighter ZMP tracking,
peak jerks about twice as large.

Per tick the controller costs one (N_L,) x (N_L, 2) product for both axes plus a few
scalar operations; :class:`ComState` is preallocated and overwritten in place.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.linalg

from slipwalk.core.errors import SlipwalkError

__all__ = ["ComState", "PreviewController", "PreviewError", "PreviewGains", "cart_table_matrices"]

FloatArray = npt.NDArray[np.float64]


class PreviewError(SlipwalkError, ValueError):
    """Bad parameters or input for the preview controller (the message says which)."""


def cart_table_matrices(
    dt: float, com_height: float, gravity: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Discrete cart-table model of [Kajita2003]_: ``A`` (3, 3), ``b`` (3,), ``c`` (3,).

    ``x_{k+1} = A x_k + b u_k`` with the jerk ``u`` held over ``dt``; ``p_k = c @ x_k``.
    """
    T = dt
    A = np.array([[1.0, T, 0.5 * T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    b = np.array([T**3 / 6.0, 0.5 * T * T, T])
    c = np.array([1.0, 0.0, -com_height / gravity])
    return A, b, c


def _positive(name: str, value: float, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise PreviewError(f"{name} = {value!r}: must be a finite number, in {unit}")
    if value <= 0.0:
        raise PreviewError(f"{name} = {value!r}: must be > 0, in {unit}")
    return float(value)


def _readonly(array: FloatArray) -> FloatArray:
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class PreviewGains:
    """Gains of the servo preview controller (see the module docstring); read-only arrays.

    Build with :meth:`compute` (a Riccati solve and N_L preview gains) and reuse: they depend on
    ``(dt, com_height, gravity, horizon, weights)`` only, not on the walk.

    Attributes:
        dt: Control period T (s).
        com_height: z_c (m).
        gravity: g (m/s^2).
        n_preview: N_L = round(horizon / dt).
        weight_error: Q_e (1/m^2).
        weight_input: R (s^6/m^2).
        weight_state: Q_x, the diagonal weight of the state increments (3,).
        state_matrix: A (3, 3).
        input_matrix: b (3,).
        output_matrix: c (3,), the ZMP row.
        gain_integral: G_i (1/(m s^3) per m of summed error).
        gain_state: G_x (3,).
        gain_preview: G_d(j), j = 1..N_L, shape (N_L,).
        riccati: The DARE solution P~ (4, 4).
        compute_time: Wall time (s) spent in :meth:`compute`.
    """

    dt: float
    com_height: float
    gravity: float
    n_preview: int
    weight_error: float
    weight_input: float
    weight_state: FloatArray
    state_matrix: FloatArray
    input_matrix: FloatArray
    output_matrix: FloatArray
    gain_integral: float
    gain_state: FloatArray
    gain_preview: FloatArray
    riccati: FloatArray
    compute_time: float

    @property
    def horizon(self) -> float:
        """Preview horizon N_L * dt (s)."""
        return self.n_preview * self.dt

    @classmethod
    def compute(
        cls,
        dt: float,
        com_height: float,
        gravity: float,
        horizon: float,
        weight_error: float = 1.0,
        weight_input: float = 1e-6,
        weight_state: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> PreviewGains:
        """Solve the DARE of the augmented system and build G_i, G_x and G_d(1..N_L).

        Args:
            dt: Control period (s).
            com_height: z_c (m).
            gravity: g (m/s^2).
            horizon: Preview horizon (s); N_L = round(horizon / dt) >= 1.
            weight_error: Q_e (Kajita 2003: 1).
            weight_input: R (Kajita 2003: 1e-6).
            weight_state: Diagonal of Q_x (Kajita 2003: 0).

        Raises:
            PreviewError: a parameter out of range, or the DARE has no stabilizing solution.
        """
        started = time.perf_counter()
        dt = _positive("dt", dt, "s")
        com_height = _positive("com_height", com_height, "m")
        gravity = _positive("gravity", gravity, "m/s^2")
        horizon = _positive("horizon", horizon, "s")
        weight_error = _positive("weight_error", weight_error, "1/m^2")
        weight_input = _positive("weight_input", weight_input, "s^6/m^2")
        q_x = np.array([float(v) for v in weight_state])
        if q_x.shape != (3,) or not np.all(np.isfinite(q_x)) or np.any(q_x < 0.0):
            raise PreviewError(f"weight_state = {weight_state!r}: must be 3 finite numbers >= 0")
        n_preview = round(horizon / dt)
        if n_preview < 1:
            raise PreviewError(f"horizon = {horizon!r} s: shorter than one period dt = {dt} s")
        A, b, c = cart_table_matrices(dt, com_height, gravity)
        A_aug = np.zeros((4, 4))
        A_aug[0, 0] = 1.0
        A_aug[0, 1:] = c @ A
        A_aug[1:, 1:] = A
        b_aug = np.concatenate([[c @ b], b]).reshape(4, 1)
        Q_aug = np.diag(np.concatenate([[weight_error], q_x]))
        R = np.array([[weight_input]])
        try:
            P = scipy.linalg.solve_discrete_are(A_aug, b_aug, Q_aug, R)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise PreviewError(f"the preview DARE has no stabilizing solution: {exc}") from None
        denominator = float(weight_input + (b_aug.T @ P @ b_aug)[0, 0])
        K = (b_aug.T @ P @ A_aug)[0] / denominator
        A_closed = A_aug - b_aug @ K.reshape(1, 4)
        radius = float(np.max(np.abs(np.linalg.eigvals(A_closed))))
        if not radius < 1.0:
            raise PreviewError(
                f"closed-loop spectral radius {radius:.6f} >= 1: the weights give no "
                "stabilizing preview controller"
            )
        gain_preview = np.empty(n_preview)
        gain_preview[0] = -K[0]
        A_closed_T = A_closed.T.copy()
        b_row = b_aug[:, 0] / denominator
        X = -A_closed_T @ P[:, 0]
        for j in range(1, n_preview):
            gain_preview[j] = b_row @ X
            X = A_closed_T @ X
        return cls(
            dt=dt,
            com_height=com_height,
            gravity=gravity,
            n_preview=n_preview,
            weight_error=weight_error,
            weight_input=weight_input,
            weight_state=_readonly(q_x),
            state_matrix=_readonly(A),
            input_matrix=_readonly(b),
            output_matrix=_readonly(c),
            gain_integral=float(K[0]),
            gain_state=_readonly(K[1:].copy()),
            gain_preview=_readonly(gain_preview),
            riccati=_readonly(P),
            compute_time=time.perf_counter() - started,
        )

    def matches(
        self,
        dt: float,
        com_height: float,
        gravity: float,
        horizon: float,
        weight_error: float | None = None,
        weight_input: float | None = None,
    ) -> bool:
        """True if these gains were computed for this period, height, gravity, horizon and
        (when given) weights."""
        same = (
            math.isclose(self.dt, dt, rel_tol=1e-12)
            and math.isclose(self.com_height, com_height, rel_tol=1e-12)
            and math.isclose(self.gravity, gravity, rel_tol=1e-12)
            and self.n_preview == round(horizon / dt)
        )
        if weight_error is not None:
            same = same and math.isclose(self.weight_error, weight_error, rel_tol=1e-12)
        if weight_input is not None:
            same = same and math.isclose(self.weight_input, weight_input, rel_tol=1e-12)
        return same

    @property
    def closed_loop_spectral_radius(self) -> float:
        """Largest |eigenvalue| of the closed-loop augmented system (< 1: stable)."""
        A_aug = np.zeros((4, 4))
        A_aug[0, 0] = 1.0
        A_aug[0, 1:] = self.output_matrix @ self.state_matrix
        A_aug[1:, 1:] = self.state_matrix
        b_aug = np.concatenate([[self.output_matrix @ self.input_matrix], self.input_matrix])
        K = np.concatenate([[self.gain_integral], self.gain_state])
        return float(np.max(np.abs(np.linalg.eigvals(A_aug - np.outer(b_aug, K)))))


@dataclass(slots=True, eq=False)
class ComState:
    """CoM state of the cart-table model in the world frame, both horizontal axes.

    The controller owns the instance it returns and overwrites it at every tick
    (preallocated): :meth:`copy` it to keep a value.

    Attributes:
        position_in_world: CoM (x, y) (m).
        velocity_in_world: CoM velocity (m/s).
        acceleration_in_world: CoM acceleration (m/s^2).
        jerk_in_world: Jerk (m/s^3) applied over the period that led to this state.
        zmp_in_world: Cart-table ZMP :math:`p = c - z_c / g \\, \\ddot c` (m).
        tick: Number of periods since the controller was built or reset.
    """

    position_in_world: FloatArray
    velocity_in_world: FloatArray
    acceleration_in_world: FloatArray
    jerk_in_world: FloatArray
    zmp_in_world: FloatArray
    tick: int = 0

    @classmethod
    def at_rest(cls, position_in_world: npt.ArrayLike) -> ComState:
        """A CoM at rest at ``position_in_world`` (m), its ZMP under it."""
        position = np.array(position_in_world, dtype=float).reshape(2)
        return cls(position, np.zeros(2), np.zeros(2), np.zeros(2), position.copy())

    def copy(self) -> ComState:
        """An independent copy."""
        return ComState(
            self.position_in_world.copy(),
            self.velocity_in_world.copy(),
            self.acceleration_in_world.copy(),
            self.jerk_in_world.copy(),
            self.zmp_in_world.copy(),
            self.tick,
        )


def _xy(name: str, value: npt.ArrayLike | None) -> FloatArray:
    array = np.zeros(2) if value is None else np.asarray(value, dtype=float).reshape(-1)
    if array.shape != (2,) or not np.all(np.isfinite(array)):
        raise PreviewError(f"{name} = {value!r}: must be 2 finite numbers (x, y)")
    return array


class PreviewController:
    """Servo preview controller of [Kajita2003]_ on both axes, stepped once per period.

    Time convention: the controller's state is :math:`x_k` at tick k. :meth:`step` takes the
    window :math:`p^{ref}_k, \\dots, p^{ref}_{k+N_L}` (row 0 is the reference *now*, for the
    error :math:`e_k`; rows 1..N_L are previewed), applies :math:`u_k` and returns
    :math:`x_{k+1}`. Replanning is nothing but a different future window: the state is the
    output of a jerk integrator, so position, velocity and acceleration never jump; between
    two ticks the acceleration changes by at most :math:`|u_k| T`.

    Args:
        gains: From :meth:`PreviewGains.compute`.
        initial_com_in_world: CoM (x, y) (m) at rest, or a full :class:`ComState`.

    Raises:
        PreviewError: a wrong shape or non-finite value.
    """

    def __init__(self, gains: PreviewGains, initial_com_in_world: npt.ArrayLike | ComState) -> None:
        self._gains = gains
        self._n = gains.n_preview
        self._window_shape = (gains.n_preview + 1, 2)
        self._A = np.ascontiguousarray(gains.state_matrix)
        T = gains.dt
        self._T1, self._T2, self._T3 = T, 0.5 * T * T, T**3 / 6.0  # rows of A and b
        self._c2 = float(gains.output_matrix[2])  # -z_c / g; output_matrix[0] = 1
        self._gi = gains.gain_integral
        self._gx = gains.gain_state.copy()
        self._gx0, self._gx1, self._gx2 = (float(v) for v in gains.gain_state)
        self._gd = gains.gain_preview.copy()
        # state as Python floats (cheaper than numpy for 3-vectors): c, c', c'' per axis
        self._sx = [0.0, 0.0, 0.0]
        self._sy = [0.0, 0.0, 0.0]
        self._ex = 0.0  # sum of e_x (m)
        self._ey = 0.0
        self._ux = 0.0
        self._uy = 0.0
        self._initialize_integral = True
        self._state = ComState.at_rest(np.zeros(2))
        self.reset(initial_com_in_world)

    @property
    def _x(self) -> FloatArray:
        """The state as a (3, 2) array: rows c, c', c''; columns x, y (a new array)."""
        return np.array([self._sx, self._sy]).T

    def _set_x(self, x: FloatArray) -> None:
        self._sx = [float(v) for v in x[:, 0]]
        self._sy = [float(v) for v in x[:, 1]]

    @property
    def gains(self) -> PreviewGains:
        """The gains."""
        return self._gains

    @property
    def n_preview(self) -> int:
        """N_L: :meth:`step` needs a window of N_L + 1 rows."""
        return self._n

    @property
    def state(self) -> ComState:
        """The current state :math:`x_k` (owned, overwritten by :meth:`step`)."""
        return self._state

    def state_floats(self) -> tuple[float, float, float, float, float, float, float, float]:
        """The state as Python floats, for cheap per-tick copies:
        ``(c_x, c'_x, c''_x, u_x, c_y, c'_y, c''_y, u_y)`` (m, m/s, m/s^2, m/s^3)."""
        cx, vx, ax = self._sx
        cy, vy, ay = self._sy
        return cx, vx, ax, self._ux, cy, vy, ay, self._uy

    @property
    def error_integral(self) -> FloatArray:
        """:math:`\\sum_i e_i` (m) per axis, a new array."""
        return np.array([self._ex, self._ey])

    def reset(
        self,
        com_state: npt.ArrayLike | ComState,
        *,
        error_integral: npt.ArrayLike | None = None,
    ) -> None:
        """Set the state without any continuity (a new start).

        Args:
            com_state: A :class:`ComState` (position, velocity and acceleration are used),
                or a CoM position (x, y) (m) at rest.
            error_integral: :math:`\\sum e` (m) per axis; default: set at the next
                :meth:`step` from its window so that the controller starts as the
                incremental optimal law would from this state (see :meth:`_start_integral`).
        """
        if isinstance(com_state, ComState):
            position = _xy("position_in_world", com_state.position_in_world)
            velocity = _xy("velocity_in_world", com_state.velocity_in_world)
            acceleration = _xy("acceleration_in_world", com_state.acceleration_in_world)
        else:
            position = _xy("initial_com_in_world", com_state)
            velocity = np.zeros(2)
            acceleration = np.zeros(2)
        self._sx = [float(position[0]), float(velocity[0]), float(acceleration[0])]
        self._sy = [float(position[1]), float(velocity[1]), float(acceleration[1])]
        self._initialize_integral = error_integral is None
        self._ex, self._ey = (float(v) for v in _xy("error_integral", error_integral))
        self._ux = self._uy = 0.0
        self._state.tick = 0
        self._publish()

    def _publish(self) -> None:
        cx, vx, ax = self._sx
        cy, vy, ay = self._sy
        state = self._state
        position = state.position_in_world
        position[0] = cx
        position[1] = cy
        velocity = state.velocity_in_world
        velocity[0] = vx
        velocity[1] = vy
        acceleration = state.acceleration_in_world
        acceleration[0] = ax
        acceleration[1] = ay
        jerk = state.jerk_in_world
        jerk[0] = self._ux
        jerk[1] = self._uy
        zmp = state.zmp_in_world
        zmp[0] = cx + self._c2 * ax
        zmp[1] = cy + self._c2 * ay

    def jerk_command(self, zmp_ref_window: FloatArray) -> FloatArray:
        """:math:`u_k` (m/s^3, per axis) for this window, without stepping; a new array.

        Uses :math:`\\sum_{i \\le k} e_i` including the error of tick k, as :meth:`step`.
        """
        window = self._checked(zmp_ref_window)
        x = self._x
        p = x[0] + self._c2 * x[2]
        error_sum = self.error_integral + (p - window[0])
        return np.asarray(-self._gi * error_sum - self._gx @ x - self._gd @ window[1:], dtype=float)

    def _checked(self, window: FloatArray) -> FloatArray:
        if window.shape != (self._n + 1, 2):
            raise PreviewError(
                f"zmp_ref_window has shape {window.shape}: expected ({self._n + 1}, 2) "
                "(N_L + 1 samples of the ZMP reference x, y, from now)"
            )
        return window

    def step(self, zmp_ref_window: FloatArray) -> ComState:
        """Advance one period: :math:`x_{k+1} = A x_k + b u_k` with the control law above.

        Args:
            zmp_ref_window: (N_L + 1, 2) ZMP reference (m, world), row j at tick k + j.

        Returns:
            The state :math:`x_{k+1}` (owned by the controller, overwritten next tick).

        Raises:
            PreviewError: wrong window shape.
        """
        window = zmp_ref_window
        if window.shape != self._window_shape:
            self._checked(window)
        if self._initialize_integral:
            self._start_integral(window)
        cx, vx, ax = self._sx
        cy, vy, ay = self._sy
        ref_x, ref_y = window[0].tolist()
        # e_k = c x_k - p_ref_k, summed (integral action)
        c2 = self._c2
        ex = self._ex + cx + c2 * ax - ref_x
        ey = self._ey + cy + c2 * ay - ref_y
        self._ex = ex
        self._ey = ey
        # u_k = -G_i sum(e) - G_x x_k - sum_j G_d(j) p_ref_{k+j}: one (N_L,) x (N_L, 2) product
        preview_x, preview_y = np.dot(self._gd, window[1:]).tolist()
        gi, gx0, gx1, gx2 = self._gi, self._gx0, self._gx1, self._gx2
        ux = -(gi * ex + gx0 * cx + gx1 * vx + gx2 * ax + preview_x)
        uy = -(gi * ey + gx0 * cy + gx1 * vy + gx2 * ay + preview_y)
        # x_{k+1} = A x_k + b u_k
        T1, T2, T3 = self._T1, self._T2, self._T3
        self._sx = [cx + T1 * vx + T2 * ax + T3 * ux, vx + T1 * ax + T2 * ux, ax + T1 * ux]
        self._sy = [cy + T1 * vy + T2 * ay + T3 * uy, vy + T1 * ay + T2 * uy, ay + T1 * uy]
        self._ux = ux
        self._uy = uy
        self._state.tick += 1
        self._publish()
        return self._state

    def _start_integral(self, window: FloatArray) -> None:
        """Initial error integral that makes the summed law equal to the incremental one.

        The optimal law is incremental: :math:`\\Delta u_k = -G_i e_k - G_x \\Delta x_k -
        \\sum_j G_d(j) \\Delta p^{ref}_{k+j}`. Summed from the first tick it gives the law of
        :meth:`step` plus the constant :math:`u_{-1} + G_x x_{-1} + \\sum_j G_d(j)
        p^{ref}_{j-1}`, which is folded into the integral here, with :math:`u_{-1} = 0` and
        the state one period earlier :math:`x_{-1} = A^{-1} x_0` (constant-acceleration
        history, exact for a CoM at rest). Without it a walk whose first window already
        holds a shift of the reference (or which starts away from the origin) begins with a
        jerk spike and a ZMP excursion of centimetres.
        """
        x_previous = np.linalg.solve(self._A, self._x)
        constant = self._gx @ x_previous + self._gd @ window[:-1]
        self._ex, self._ey = (float(v) for v in -constant / self._gi)
        self._initialize_integral = False

    def reanchor(
        self,
        measured: ComState,
        *,
        gain: float = 1.0,
        bumpless: bool = True,
    ) -> None:
        """Pull the model state towards a measured CoM state (state feedback).

        The state moves by ``gain * (measured - model)`` (position, velocity, acceleration):
        ``gain = 1`` puts it on the measurement, a small gain each tick (e.g. 0.01-0.05, a
        time constant of dt / gain) acts as an observer-like correction that keeps the
        reference continuous to within ``gain`` times the tracking error per tick.

        With ``bumpless`` the error integral is shifted so that the jerk command for the same
        reference window is unchanged by the correction (bumpless transfer): the
        acceleration stays continuous in its slope, and the integral action then winds the
        difference out smoothly along the closed-loop modes. Without it the next jerk jumps
        by :math:`-(G_x + G_i c^T)\\,\\delta x`.

        Args:
            measured: Measured CoM state (position, velocity, acceleration used).
            gain: Share of the difference applied, in (0, 1].
            bumpless: Keep the next jerk command unchanged.

        Raises:
            PreviewError: ``gain`` out of (0, 1], non-finite measurement.
        """
        if not (math.isfinite(gain) and 0.0 < gain <= 1.0):
            raise PreviewError(f"gain = {gain!r}: must be in (0, 1]")
        x = self._x
        delta = np.empty((3, 2))
        delta[0] = _xy("measured.position_in_world", measured.position_in_world) - x[0]
        delta[1] = _xy("measured.velocity_in_world", measured.velocity_in_world) - x[1]
        delta[2] = _xy("measured.acceleration_in_world", measured.acceleration_in_world) - x[2]
        delta *= gain
        self._set_x(x + delta)
        if bumpless:
            # u depends on x through -G_x x - G_i (sum + c x): keep G_x x + G_i (sum + c x).
            shift = (self._gx @ delta) / self._gi + delta[0] + self._c2 * delta[2]
            self._ex -= float(shift[0])
            self._ey -= float(shift[1])
        self._publish()
