r"""Adaptive Kalman filter with recursive Q and R updating (paper, section 4.3.2, Eqs. 24-38).

Hashlamon et al. 2015, after Hashlamon and Erbatur's adaptive Kalman filter (the paper's
reference 44). The filter is generic over a linear time-invariant model

.. math::
    x_k = A x_{k-1} + B u_{k-1} + w_{k-1}, \qquad z_k = C x_k + v_k,

with :math:`w \sim \mathcal N(0, Q)`, :math:`v \sim \mathcal N(0, R)` (Eq. 22). One call of
:meth:`AdaptiveKalmanFilter.update` runs, in this order:

.. math::
    \hat x_k^- &= A \hat x_{k-1} + B u_{k-1} && (24) \\
    P_k^- &= A P_{k-1} A^T + Q_{k-1} && (25) \\
    e_k &= z_k - C \hat x_k^- && (28) \\
    \bar e_k &= \alpha_1 \bar e_{k-1} + e_k / N_R, \quad \alpha_1 = (N_R - 1)/N_R
        && (32, 30) \\
    \Delta R_k &= \tfrac{1}{N_R - 1}(e_k - \bar e_k)(e_k - \bar e_k)^T
        - \tfrac{1}{N_R} C P_k^- C^T && (31) \\
    R_k &= |\mathrm{diag}(\alpha_1 R_{k-1} + \Delta R_k)| && (29) \\
    K_k &= P_k^- C^T (C P_k^- C^T + R_k)^{-1} && (27) \\
    \hat x_k &= \hat x_k^- + K_k e_k && (26) \\
    P_k &= (I - K_k C) P_k^- && (33) \\
    \hat\Lambda_k &= \hat x_k - \hat x_k^- && (37) \\
    \bar\Lambda_k &= \alpha_2 \bar\Lambda_{k-1} + \hat\Lambda_k / N_Q,
        \quad \alpha_2 = (N_Q - 1)/N_Q && (38, 36) \\
    \Delta Q_k &= \tfrac{1}{N_Q}(P_k - A P_{k-1} A^T)
        + \tfrac{1}{N_Q - 1}(\hat\Lambda_k - \bar\Lambda_k)(\hat\Lambda_k - \bar\Lambda_k)^T
        && (35) \\
    Q_k &= |\mathrm{diag}(\alpha_2 Q_{k-1} + \Delta Q_k)| && (34)

so :math:`R_k` is updated with :math:`e_k` *before* the gain of Eq. 27 uses it, and
:math:`Q_k` is used by the next prediction (Eq. 25). :math:`|\mathrm{diag}(M)|` is the
diagonal matrix of the absolute values of the diagonal of :math:`M`; only diagonals are
therefore computed. :math:`\bar e_0 = 0` and :math:`\bar\Lambda_0 = 0` (paper). With
``adaptive=False`` the same class is the plain Kalman filter with :math:`Q = Q_0`,
:math:`R = R_0` held (the baseline of the paper's comparison).

Numerical notes (none changes the exact-arithmetic result):

* :math:`P_k` is symmetrized, :math:`(P_k + P_k^T)/2`, after Eq. 33;
* :math:`(I - K_k C) P_k^-` is evaluated as :math:`P_k^- - K_k (C P_k^-)`.

Robustness: a sample whose ``u`` or ``z`` has a non-finite entry is skipped (nothing changes,
``invalid_count`` is incremented). If the innovation covariance
:math:`S_k = C P_k^- C^T + R_k` is singular or non-finite, the measurement update of that
sample is skipped: the state and covariance keep their predictions (Eqs. 24-25), the
statistics :math:`\bar e, R, \bar\Lambda, Q` are held, and ``singular_count`` is incremented.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import numpy.typing as npt

__all__ = ["AdaptiveKalmanFilter"]

_log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]

#: Relative threshold on the determinant (1 and 2 measurements) or on the Cholesky pivots
#: (more measurements) below which the innovation covariance is treated as singular.
_SINGULAR_RTOL = 1e-12

_isfinite = math.isfinite


def _matrix(name: str, value: npt.ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    arr = np.array(value, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr!r}")
    return arr


def _diag_view(m: FloatArray) -> FloatArray:
    """A writable view of the diagonal of the C-contiguous square matrix ``m``."""
    n = m.shape[0]
    view = m.reshape(-1)[:: n + 1]
    if not np.shares_memory(view, m):  # pragma: no cover - reshape of a contiguous array
        raise RuntimeError("diagonal view is not a view")
    return view


class AdaptiveKalmanFilter:
    r"""The adaptive Kalman filter of Eqs. 24-38, or (``adaptive=False``) a fixed-covariance KF.

    Args:
        A: State transition matrix, shape (nx, nx).
        B: Input matrix, shape (nx, nu).
        C: Measurement matrix, shape (nz, nx).
        x0: Initial state estimate :math:`\hat x_0`, shape (nx,).
        P0: Initial state covariance, shape (nx, nx).
        Q0: Initial process noise covariance, shape (nx, nx). The adaptive filter keeps only
            its diagonal after the first update (Eq. 34).
        R0: Initial measurement noise covariance, shape (nz, nz), likewise.
        N_Q: Window length of the Q update (Eqs. 34-38), >= 2 (the paper uses >= 50).
        N_R: Window length of the R update (Eqs. 29-32), >= 2 (the paper uses >= 50).
        adaptive: False holds Q and R at Q0 and R0 (plain Kalman filter).

    Attributes:
        nx, nu, nz: Dimensions of the state, input and measurement.
        adaptive: Whether Q and R are updated.
        valid: Whether the last sample was used (finite ``u`` and ``z``).
        invalid_count: Number of samples skipped because of a non-finite input.
        singular_count: Number of measurement updates skipped because the innovation
            covariance was singular or non-finite.
        samples: Number of calls of :meth:`update` since construction or :meth:`reset`.
    """

    __slots__ = (
        "_A",
        "_AP",
        "_APAT",
        "_APAT_diag",
        "_AT",
        "_B",
        "_C",
        "_CP",
        "_CPCT",
        "_CT",
        "_KCP",
        "_N_Q",
        "_N_R",
        "_P",
        "_P0",
        "_PCT",
        "_P_diag",
        "_Pm",
        "_Q",
        "_Q0",
        "_Q_diag",
        "_Q_is_diagonal",
        "_R",
        "_R0",
        "_R_diag",
        "_R_is_diagonal",
        "_R_rows",
        "_S",
        "_S_inv",
        "_S_inv_flat",
        "_a1",
        "_a2",
        "_e",
        "_e_bar",
        "_inv_nq",
        "_inv_nq1",
        "_inv_nr",
        "_inv_nr1",
        "_k_gain",
        "_lam_bar",
        "_n_nz",
        "_q_diag",
        "_r_diag",
        "_t_nx",
        "_u",
        "_uz",
        "_x",
        "_x0",
        "_x_out",
        "_xp",
        "_z",
        "adaptive",
        "invalid_count",
        "nu",
        "nx",
        "nz",
        "predicted_count",
        "samples",
        "singular_count",
        "valid",
    )

    def __init__(
        self,
        A: npt.ArrayLike,
        B: npt.ArrayLike,
        C: npt.ArrayLike,
        x0: npt.ArrayLike,
        P0: npt.ArrayLike,
        Q0: npt.ArrayLike,
        R0: npt.ArrayLike,
        N_Q: float,
        N_R: float,
        adaptive: bool = True,
    ) -> None:
        A_arr = np.array(A, dtype=np.float64)
        if A_arr.ndim != 2 or A_arr.shape[0] != A_arr.shape[1]:
            raise ValueError(f"A must be a square matrix, got shape {A_arr.shape}")
        nx = A_arr.shape[0]
        B_arr = np.array(B, dtype=np.float64)
        if B_arr.ndim != 2 or B_arr.shape[0] != nx:
            raise ValueError(f"B must have shape ({nx}, nu), got {B_arr.shape}")
        nu = B_arr.shape[1]
        C_arr = np.array(C, dtype=np.float64)
        if C_arr.ndim != 2 or C_arr.shape[1] != nx or C_arr.shape[0] < 1:
            raise ValueError(f"C must have shape (nz, {nx}) with nz >= 1, got {C_arr.shape}")
        nz = C_arr.shape[0]
        for name, n in (("N_Q", N_Q), ("N_R", N_R)):
            if isinstance(n, bool) or not isinstance(n, int | float) or not n >= 2:
                raise ValueError(f"{name} must be a number >= 2 (paper: >= 50), got {n!r}")
        self.nx, self.nu, self.nz = nx, nu, nz
        self.adaptive = bool(adaptive)
        self._A = _matrix("A", A_arr, (nx, nx))
        self._AT = np.ascontiguousarray(self._A.T)
        self._B = _matrix("B", B_arr, (nx, nu))
        self._C = _matrix("C", C_arr, (nz, nx))
        self._CT = np.ascontiguousarray(self._C.T)
        self._x0 = _matrix("x0", x0, (nx,))
        self._P0 = _matrix("P0", P0, (nx, nx))
        self._Q0 = _matrix("Q0", Q0, (nx, nx))
        self._R0 = _matrix("R0", R0, (nz, nz))
        self._N_Q = float(N_Q)
        self._N_R = float(N_R)
        self._a1 = (self._N_R - 1.0) / self._N_R  # Eq. 30
        self._a2 = (self._N_Q - 1.0) / self._N_Q  # Eq. 36
        self._inv_nr = 1.0 / self._N_R
        self._inv_nr1 = 1.0 / (self._N_R - 1.0)
        self._inv_nq = 1.0 / self._N_Q
        self._inv_nq1 = 1.0 / (self._N_Q - 1.0)
        self._n_nz = nz

        f8 = np.float64
        # Inputs: u and z share one buffer so that one isfinite() checks both.
        self._uz = np.zeros(nu + nz, dtype=f8)
        self._u = self._uz[:nu]
        self._z = self._uz[nu:]
        # State, statistics and their work buffers.
        self._x = np.zeros(nx, dtype=f8)
        self._x_out = self._x.view()
        self._x_out.flags.writeable = False
        self._xp = np.zeros(nx, dtype=f8)
        self._t_nx = np.zeros(nx, dtype=f8)
        self._P = np.zeros((nx, nx), dtype=f8)
        self._Pm = np.zeros((nx, nx), dtype=f8)
        self._AP = np.zeros((nx, nx), dtype=f8)
        self._APAT = np.zeros((nx, nx), dtype=f8)
        self._KCP = np.zeros((nx, nx), dtype=f8)
        self._Q = np.zeros((nx, nx), dtype=f8)
        self._R = np.zeros((nz, nz), dtype=f8)
        self._CP = np.zeros((nz, nx), dtype=f8)
        self._PCT = np.zeros((nx, nz), dtype=f8)
        self._CPCT = np.zeros((nz, nz), dtype=f8)
        self._S = np.zeros((nz, nz), dtype=f8)
        self._S_inv = np.zeros((nz, nz), dtype=f8)
        self._S_inv_flat = self._S_inv.reshape(-1)
        self._k_gain = np.zeros((nx, nz), dtype=f8)
        self._e = np.zeros(nz, dtype=f8)
        self._P_diag = _diag_view(self._P)
        self._APAT_diag = _diag_view(self._APAT)
        self._Q_diag = _diag_view(self._Q)
        self._R_diag = _diag_view(self._R)
        # The vector statistics as Python floats (cheaper than numpy calls at these sizes):
        # running means (Eqs. 32, 38), and mirrors of diag(Q), diag(R) and (fixed filter) R.
        self._e_bar: list[float] = []
        self._lam_bar: list[float] = []
        self._q_diag: list[float] = []
        self._r_diag: list[float] = []
        self._R_rows: list[list[float]] = []
        self._Q_is_diagonal = False
        self._R_is_diagonal = False
        self.valid = True
        self.invalid_count = 0
        self.singular_count = 0
        self.predicted_count = 0
        self.samples = 0
        self.reset()

    # ----------------------------------------------------------------------------------------
    # State access
    # ----------------------------------------------------------------------------------------

    def reset(self) -> None:
        """Back to :math:`x_0, P_0, Q_0, R_0`, zero running means, zero counters."""
        np.copyto(self._x, self._x0)
        np.copyto(self._P, self._P0)
        np.copyto(self._Q, self._Q0)
        np.copyto(self._R, self._R0)
        self._e_bar = [0.0] * self.nz
        self._lam_bar = [0.0] * self.nx
        self._q_diag = self._Q_diag.tolist()
        self._r_diag = self._R_diag.tolist()
        self._R_rows = self._R.tolist()
        self._Q_is_diagonal = bool(np.count_nonzero(self._Q0 - np.diag(np.diag(self._Q0))) == 0)
        self._R_is_diagonal = bool(np.count_nonzero(self._R0 - np.diag(np.diag(self._R0))) == 0)
        self.valid = True
        self.invalid_count = 0
        self.singular_count = 0
        self.predicted_count = 0
        self.samples = 0

    def set_state(self, x: npt.ArrayLike, P: npt.ArrayLike | None = None) -> None:
        """Overwrite the state estimate (and, if given, its covariance).

        Q, R, the running means and the counters are kept. Used to initialize a filter from
        its first measurement.

        Raises:
            ValueError: wrong shape or non-finite value.
        """
        np.copyto(self._x, _matrix("x", x, (self.nx,)))
        if P is not None:
            np.copyto(self._P, _matrix("P", P, (self.nx, self.nx)))

    def mark_invalid(self) -> None:
        """Count a sample that the caller rejected: the state is held, as for a non-finite one."""
        self.samples += 1
        self.valid = False
        self.invalid_count += 1

    @property
    def x_view(self) -> FloatArray:
        r"""The live state buffer :math:`\hat x_k`, read-only, overwritten by each update."""
        return self._x_out

    @property
    def x(self) -> FloatArray:
        r"""A copy of the state estimate :math:`\hat x_k`, shape (nx,)."""
        return self._x.copy()

    @property
    def P(self) -> FloatArray:
        """A copy of the state covariance :math:`P_k`, shape (nx, nx)."""
        return self._P.copy()

    @property
    def Q(self) -> FloatArray:
        """A copy of the process noise covariance :math:`Q_k` (used by the next prediction)."""
        return self._Q.copy()

    @property
    def R(self) -> FloatArray:
        """A copy of the measurement noise covariance :math:`R_k`, shape (nz, nz)."""
        return self._R.copy()

    @property
    def N_Q(self) -> float:
        """Window length of the Q update."""
        return self._N_Q

    @property
    def N_R(self) -> float:
        """Window length of the R update."""
        return self._N_R

    @property
    def innovation(self) -> FloatArray:
        """A copy of the last measurement residual :math:`e_k` (Eq. 28), shape (nz,)."""
        return self._e.copy()

    # ----------------------------------------------------------------------------------------
    # One sample
    # ----------------------------------------------------------------------------------------

    def _invert_innovation(self, S: list[list[float]]) -> bool:
        """Write :math:`S^{-1}` into ``_S_inv``; False if ``S`` is singular or not finite.

        ``S`` is given as rows of Python floats; 1 and 2 measurements are inverted in closed
        form, more by a Cholesky factorization.
        """
        nz = self._n_nz
        if nz == 1:
            s = S[0][0]
            if not (_isfinite(s) and s > 0.0):
                return False
            self._S_inv_flat[0] = 1.0 / s
            return True
        if nz == 2:
            (s00, s01), (s10, s11) = S
            det = s00 * s11 - s01 * s10
            if not (_isfinite(det) and s00 > 0.0 and s11 > 0.0):
                return False
            if not det > _SINGULAR_RTOL * s00 * s11:
                return False
            inv = 1.0 / det
            self._S_inv_flat[:] = (s11 * inv, -s01 * inv, -s10 * inv, s00 * inv)
            return True
        S_arr = self._S
        S_arr[...] = S
        if not np.all(np.isfinite(S_arr)):
            return False
        try:
            L = np.linalg.cholesky(S_arr)
        except np.linalg.LinAlgError:
            return False
        pivots = np.diag(L)
        if not pivots.min() > math.sqrt(_SINGULAR_RTOL) * pivots.max():
            return False
        eye = np.eye(nz)
        np.copyto(self._S_inv, np.linalg.solve(L.T, np.linalg.solve(L, eye)))
        return True

    def update(self, u: npt.ArrayLike, z: npt.ArrayLike) -> FloatArray:
        """Process one sample: predict with ``u`` (Eqs. 24-25), correct with ``z`` (26-38).

        Args:
            u: Input :math:`u_{k-1}` applied from sample k-1 to k, shape (nu,).
            z: Measurement :math:`z_k`, shape (nz,).

        Returns:
            The state estimate :math:`\\hat x_k` as a read-only view of the filter's buffer:
            it is overwritten by the next update (copy it to keep it). A skipped (non-finite)
            sample returns the held estimate.

        Raises:
            ValueError: ``u`` or ``z`` of the wrong shape.
        """
        self.samples += 1
        ub = self._u
        zb = self._z
        if np.shape(u) != ub.shape or np.shape(z) != zb.shape:
            raise ValueError(
                f"u must have shape {ub.shape} and z shape {zb.shape}, "
                f"got {np.shape(u)} and {np.shape(z)}"
            )
        ub[...] = u
        zb[...] = z
        return self._step()

    def predict(self, u: npt.ArrayLike) -> FloatArray:
        r"""A sample without a measurement: the time update alone (Eqs. 24-25).

        :math:`\hat x_k = \hat x_k^-`, :math:`P_k = P_k^-` (symmetrized); the residual, R and
        Q statistics are held (Eqs. 26-38 need a measurement). A non-finite ``u`` is skipped
        as in :meth:`update`. Counted in ``predicted_count``.

        Raises:
            ValueError: ``u`` of the wrong shape.
        """
        self.samples += 1
        ub = self._u
        if np.shape(u) != ub.shape:
            raise ValueError(f"u must have shape {ub.shape}, got {np.shape(u)}")
        ub[...] = u
        if not all(map(_isfinite, ub.tolist())):
            self.valid = False
            self.invalid_count += 1
            return self._x_out
        self.valid = True
        self.predicted_count += 1
        self._time_update()
        np.copyto(self._x, self._xp)
        np.add(self._Pm, self._Pm.T, out=self._P)
        self._P *= 0.5
        return self._x_out

    def _time_update(self) -> None:
        """Eqs. 24-25 for the input in ``_u``: ``_xp`` and ``_Pm``; A P_{k-1} A^T is kept in
        ``_APAT`` for Eq. 35."""
        matmul = np.matmul
        matmul(self._A, self._x, out=self._xp)
        matmul(self._B, self._u, out=self._t_nx)
        self._xp += self._t_nx
        matmul(self._A, self._P, out=self._AP)
        matmul(self._AP, self._AT, out=self._APAT)
        np.add(self._APAT, self._Q, out=self._Pm)

    def _update_from_floats(self, uz: tuple[float, ...]) -> FloatArray:
        """:meth:`update` with ``u`` and ``z`` given as one tuple of nu + nz floats.

        For callers in this package that already hold the values as floats (no shape check
        beyond the length).
        """
        self.samples += 1
        self._uz[:] = uz
        return self._step()

    def _step(self) -> FloatArray:
        """Eqs. 24-38 for the input and measurement in ``_u`` and ``_z``.

        The matrix products are numpy calls; the element-wise updates of the vector statistics
        (Eqs. 29-32 and 34-38) are Python floats, with the same operations in the same order.
        """
        if not all(map(_isfinite, self._uz.tolist())):
            self.valid = False
            self.invalid_count += 1
            return self._x_out
        self.valid = True
        matmul = np.matmul
        x, xp, t_nx = self._x, self._xp, self._t_nx
        P, Pm = self._P, self._Pm
        self._time_update()  # Eqs. 24-25
        # Eq. 28: residual.
        e = self._e
        matmul(self._C, xp, out=e)
        np.subtract(self._z, e, out=e)
        CP, CPCT = self._CP, self._CPCT
        matmul(self._C, Pm, out=CP)
        matmul(CP, self._CT, out=CPCT)
        S = CPCT.tolist()  # becomes the innovation covariance C P^- C^T + R_k
        nz = self._n_nz
        if self.adaptive:
            # Eq. 32: running mean of the residual (committed only if S is invertible).
            a1, inv_nr, inv_nr1 = self._a1, self._inv_nr, self._inv_nr1
            e_list = e.tolist()
            e_bar_new = [0.0] * nz
            r_new = [0.0] * nz
            for i in range(nz):
                e_i = e_list[i]
                e_bar_i = self._e_bar[i] * a1 + e_i * inv_nr
                # Eqs. 29-31: diagonal of alpha_1 R_{k-1} + Delta R_k, in absolute value.
                d = e_i - e_bar_i
                r_i = abs(d * d * inv_nr1 - S[i][i] * inv_nr + self._r_diag[i] * a1)
                e_bar_new[i] = e_bar_i
                r_new[i] = r_i
                S[i][i] += r_i  # innovation covariance with R_k (diagonal)
        else:
            S = [
                [c + r for c, r in zip(s_row, r_row, strict=True)]
                for s_row, r_row in zip(S, self._R_rows, strict=True)
            ]
        if not self._invert_innovation(S):
            # Measurement update skipped: keep the prediction, hold the statistics.
            self.singular_count += 1
            if self.singular_count == 1 or self.singular_count % 1000 == 0:
                _log.warning(
                    "singular innovation covariance, measurement update skipped (%d times so far)",
                    self.singular_count,
                )
            np.copyto(x, xp)
            np.add(Pm, Pm.T, out=P)
            P *= 0.5
            return self._x_out
        if self.adaptive:
            self._e_bar = e_bar_new
            if not self._R_is_diagonal:
                self._R.fill(0.0)
                self._R_is_diagonal = True
            self._R_diag[:] = r_new
            self._r_diag = r_new
        # Eq. 27: gain.
        K = self._k_gain
        matmul(Pm, self._CT, out=self._PCT)
        matmul(self._PCT, self._S_inv, out=K)
        # Eq. 26: a posteriori state.
        matmul(K, e, out=t_nx)
        np.add(xp, t_nx, out=x)
        # Eq. 33: a posteriori covariance, (I - K C) P^- = P^- - K (C P^-), symmetrized.
        KCP = self._KCP
        matmul(K, CP, out=KCP)
        np.subtract(Pm, KCP, out=KCP)
        np.add(KCP, KCP.T, out=P)
        P *= 0.5
        if self.adaptive:
            a2, inv_nq, inv_nq1 = self._a2, self._inv_nq, self._inv_nq1
            lam_bar = self._lam_bar
            q_diag = self._q_diag
            x_list, xp_list = x.tolist(), xp.tolist()
            p_diag, apat_diag = self._P_diag.tolist(), self._APAT_diag.tolist()
            for i in range(self.nx):
                # Eqs. 37-38: state correction and its running mean.
                lam = x_list[i] - xp_list[i]
                lam_bar_i = lam_bar[i] * a2 + lam * inv_nq
                # Eqs. 34-36: diagonal of alpha_2 Q_{k-1} + Delta Q_k, in absolute value.
                d = lam - lam_bar_i
                dq = d * d * inv_nq1 + (p_diag[i] - apat_diag[i]) * inv_nq
                lam_bar[i] = lam_bar_i
                q_diag[i] = abs(q_diag[i] * a2 + dq)
            if not self._Q_is_diagonal:
                self._Q.fill(0.0)
                self._Q_is_diagonal = True
            self._Q_diag[:] = q_diag
        return self._x_out

    def run_batch(self, u_seq: npt.ArrayLike, z_seq: npt.ArrayLike) -> FloatArray:
        """Apply :meth:`update` to every row (log replay), continuing from the current state.

        Args:
            u_seq: Inputs, shape (n, nu).
            z_seq: Measurements, shape (n, nz).

        Returns:
            The state estimate after each sample, shape (n, nx); identical to calling
            :meth:`update` row by row.

        Raises:
            ValueError: shapes that do not match the model or each other.
        """
        u_arr = np.asarray(u_seq, dtype=np.float64)
        z_arr = np.asarray(z_seq, dtype=np.float64)
        if u_arr.ndim != 2 or u_arr.shape[1] != self.nu:
            raise ValueError(f"u_seq must have shape (n, {self.nu}), got {u_arr.shape}")
        if z_arr.ndim != 2 or z_arr.shape[1] != self.nz:
            raise ValueError(f"z_seq must have shape (n, {self.nz}), got {z_arr.shape}")
        if u_arr.shape[0] != z_arr.shape[0]:
            raise ValueError(
                f"u_seq and z_seq must have as many rows, got {u_arr.shape[0]} and {z_arr.shape[0]}"
            )
        n = u_arr.shape[0]
        out = np.empty((n, self.nx), dtype=np.float64)
        update = self.update
        for k in range(n):
            out[k] = update(u_arr[k], z_arr[k])
        return out
