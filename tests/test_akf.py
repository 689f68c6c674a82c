"""Tests of the adaptive Kalman filter (Eqs. 24-38) and the LIPM CoM estimator (Eqs. 15-23).

Randomness is seeded everywhere. The differential tests compare the fast filter with a slow,
line-by-line transcription of the paper's equations; the LIPM tests simulate walking CoM
trajectories that satisfy Eq. 15 exactly and measure them with noisy ZMP and accelerometer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pytest
from scipy.linalg import expm

from slipwalk.core.config import from_mapping
from slipwalk.core.errors import ConfigError, FieldError
from slipwalk.estimation.akf import AdaptiveKalmanFilter
from slipwalk.estimation.lipm import (
    ComStateEstimator,
    base_position_velocity,
    com_acceleration_from_imu,
    imu_acceleration_from_specific_force,
    lipm_matrices,
    zmp_from_contacts,
)
from slipwalk.estimation.state_config import ComEstimatorConfig

FloatArray = npt.NDArray[np.float64]

G = 9.81
Z_C = 0.6
DT = 0.001


# --------------------------------------------------------------------------------------------
# Slow reference: Eqs. 24-38 line by line
# --------------------------------------------------------------------------------------------


def reference_akf(
    A: FloatArray,
    B: FloatArray,
    C: FloatArray,
    x0: FloatArray,
    P0: FloatArray,
    Q0: FloatArray,
    R0: FloatArray,
    N_Q: float,
    N_R: float,
    u_seq: FloatArray,
    z_seq: FloatArray,
    adaptive: bool = True,
) -> list[tuple[FloatArray, FloatArray, FloatArray, FloatArray]]:
    """The paper's equations, transcribed without any optimization: (x, P, Q, R) per step."""
    x, P, Q, R = x0.copy(), P0.copy(), Q0.copy(), R0.copy()
    e_bar = np.zeros(C.shape[0])  # paper: e_bar_0 = 0
    lam_bar = np.zeros(A.shape[0])  # paper: Lambda_bar_0 = 0
    alpha_1 = (N_R - 1.0) / N_R  # Eq. 30
    alpha_2 = (N_Q - 1.0) / N_Q  # Eq. 36
    eye = np.eye(A.shape[0])
    out = []
    for u, z in zip(u_seq, z_seq, strict=True):
        x_prior = A @ x + B @ u  # Eq. 24
        P_prior = A @ P @ A.T + Q  # Eq. 25
        e = z - C @ x_prior  # Eq. 28
        if adaptive:
            e_bar = alpha_1 * e_bar + e / N_R  # Eq. 32
            dR = np.outer(e - e_bar, e - e_bar) / (N_R - 1.0) - C @ P_prior @ C.T / N_R  # 31
            R = np.abs(np.diag(np.diag(alpha_1 * R + dR)))  # Eq. 29
        K = P_prior @ C.T @ np.linalg.inv(C @ P_prior @ C.T + R)  # Eq. 27
        x_post = x_prior + K @ e  # Eq. 26
        P_post = (eye - K @ C) @ P_prior  # Eq. 33
        if adaptive:
            lam = x_post - x_prior  # Eq. 37
            lam_bar = alpha_2 * lam_bar + lam / N_Q  # Eq. 38
            dQ = (P_post - A @ P @ A.T) / N_Q + np.outer(lam - lam_bar, lam - lam_bar) / (
                N_Q - 1.0
            )  # Eq. 35
            Q = np.abs(np.diag(np.diag(alpha_2 * Q + dQ)))  # Eq. 34
        x, P = x_post, P_post
        out.append((x.copy(), P.copy(), Q.copy(), R.copy()))
    return out


def _spd(rng: np.random.Generator, n: int, scale: float, floor: float) -> FloatArray:
    m = rng.standard_normal((n, n))
    return m @ m.T * scale + np.eye(n) * floor


def _rel_err(got: FloatArray, want: FloatArray) -> float:
    scale = max(float(np.max(np.abs(want))), 1e-300)
    return float(np.max(np.abs(got - want))) / scale


# Tolerance of the differential tests. The fast filter evaluates the same equations in another
# order (closed-form 2x2 inverse instead of LU, P^- - K (C P^-) instead of (I - K C) P^-,
# symmetrized P): each step differs by a few ulps (~1e-16 relative), which the recursion
# carries on. Mostly the difference stays below 1e-12; but with short windows on noisy data
# the adaptive recursion amplifies any rounding (measured: perturbing P0 by one ulp in the
# reference alone grows to 3e-11 over 2000 samples at N = 50). So the tolerance is RTOL, or
# 10x the reference's own sensitivity to a one-ulp perturbation, measured in each test.
RTOL = 1e-12
ULP = 1.0 + 2.0**-52


def _compare(
    f: AdaptiveKalmanFilter,
    ref: list[tuple[FloatArray, FloatArray, FloatArray, FloatArray]],
    ref_ulp: list[tuple[FloatArray, FloatArray, FloatArray, FloatArray]],
    u_seq: FloatArray,
    z_seq: FloatArray,
) -> None:
    """x, P, Q, R agree with ``ref`` sample by sample (``ref_ulp``: ``ref`` with P0 * ULP)."""
    sensitivity = 0.0
    for k, (u, z) in enumerate(zip(u_seq, z_seq, strict=True)):
        x = f.update(u, z)
        for a, b in zip(ref_ulp[k], ref[k], strict=True):
            sensitivity = max(sensitivity, _rel_err(a, b))
        tol = max(RTOL, 10.0 * sensitivity)
        for name, got, want in zip("xPQR", (x, f.P, f.Q, f.R), ref[k], strict=True):
            err = _rel_err(got, want)
            assert err <= tol, (
                f"sample {k}: {name} differs from Eqs. 24-38 by {err:.2e} (relative), "
                f"tolerance {tol:.2e} (the reference's own one-ulp sensitivity {sensitivity:.2e})"
            )


def _lipm_data(rng: np.random.Generator, n: int) -> tuple[FloatArray, FloatArray]:
    """Realistic magnitudes: jerk inputs of a few m/s^3, ZMP of a few cm."""
    t = np.arange(n) * DT
    u = 5.0 * np.sin(2 * np.pi * 1.3 * t)[:, None] * np.array([1.0, -0.7]) + rng.normal(
        0.0, 50.0, (n, 2)
    )
    z = 0.03 * np.sin(2 * np.pi * 0.9 * t)[:, None] + rng.normal(0.0, 0.005, (n, 2))
    return u, z


@pytest.mark.parametrize(
    ("N_Q", "N_R", "n"),
    [(50.0, 50.0, 2000), (200.0, 100.0, 2000), (1000.0, 60.0, 1000), (2.0, 2.0, 80), (7, 5, 150)],
)
def test_akf_matches_reference_on_lipm(N_Q: float, N_R: float, n: int) -> None:
    rng = np.random.default_rng(10)
    m = lipm_matrices(DT, Z_C, G)
    u, z = _lipm_data(rng, n)
    x0 = rng.normal(0.0, 0.01, 6)
    P0 = np.diag([1e-4, 1e-4, 1e-2, 1e-2, 1.0, 1.0])
    Q0 = np.diag([1e-10, 1e-10, 1e-8, 1e-8, 1e-3, 1e-3])
    R0 = np.eye(2) * 1e-4
    f = AdaptiveKalmanFilter(m.A, m.B, m.C, x0, P0, Q0, R0, N_Q, N_R)
    ref = reference_akf(m.A, m.B, m.C, x0, P0, Q0, R0, float(N_Q), float(N_R), u, z)
    ref_ulp = reference_akf(m.A, m.B, m.C, x0, P0 * ULP, Q0, R0, float(N_Q), float(N_R), u, z)
    _compare(f, ref, ref_ulp, u, z)


@pytest.mark.parametrize(("nx", "nu", "nz"), [(3, 1, 1), (6, 2, 2), (5, 2, 3)])
@pytest.mark.parametrize("adaptive", [True, False])
def test_akf_matches_reference_on_random_systems(nx: int, nu: int, nz: int, adaptive: bool) -> None:
    """Random stable systems, full (non-diagonal) Q0 and R0, 1, 2 and 3 measurements."""
    rng = np.random.default_rng(100 + 10 * nx + nz)
    A = rng.standard_normal((nx, nx))
    A *= 0.95 / max(abs(np.linalg.eigvals(A)))  # spectral radius 0.95
    B = rng.standard_normal((nx, nu))
    C = rng.standard_normal((nz, nx))
    P0 = _spd(rng, nx, 1.0 / nx, 0.1)
    Q0 = _spd(rng, nx, 0.01, 0.0)
    R0 = _spd(rng, nz, 0.1, 0.01)
    x0 = rng.standard_normal(nx)
    n = 500
    u = rng.standard_normal((n, nu))
    x_true = np.zeros(nx)
    z = np.empty((n, nz))
    for k in range(n):
        x_true = A @ x_true + B @ u[k] + 0.1 * rng.standard_normal(nx)
        z[k] = C @ x_true + 0.3 * rng.standard_normal(nz)
    f = AdaptiveKalmanFilter(A, B, C, x0, P0, Q0, R0, 50, 60, adaptive=adaptive)
    ref = reference_akf(A, B, C, x0, P0, Q0, R0, 50.0, 60.0, u, z, adaptive=adaptive)
    ref_ulp = reference_akf(A, B, C, x0, P0 * ULP, Q0, R0, 50.0, 60.0, u, z, adaptive=adaptive)
    _compare(f, ref, ref_ulp, u, z)


def test_fixed_kf_holds_q_and_r() -> None:
    m = lipm_matrices(DT, Z_C, G)
    Q0 = np.diag([1e-10, 2e-10, 1e-8, 2e-8, 1e-3, 2e-3])
    R0 = np.array([[1e-4, 2e-5], [2e-5, 3e-4]])
    f = AdaptiveKalmanFilter(m.A, m.B, m.C, np.zeros(6), np.eye(6), Q0, R0, 50, 50, adaptive=False)
    u, z = _lipm_data(np.random.default_rng(3), 200)
    f.run_batch(u, z)
    np.testing.assert_array_equal(f.Q, Q0)
    np.testing.assert_array_equal(f.R, R0)


def test_run_batch_equals_update() -> None:
    m = lipm_matrices(DT, Z_C, G)
    args = (m.A, m.B, m.C, np.zeros(6), np.eye(6) * 0.01, np.eye(6) * 1e-6, np.eye(2) * 1e-4)
    u, z = _lipm_data(np.random.default_rng(4), 300)
    a = AdaptiveKalmanFilter(*args, 60, 60)
    b = AdaptiveKalmanFilter(*args, 60, 60)
    batch = a.run_batch(u, z)
    rows = np.array([b.update(u[k], z[k]).copy() for k in range(len(u))])
    np.testing.assert_array_equal(batch, rows)
    np.testing.assert_array_equal(a.P, b.P)


def test_reset_restores_initial_state() -> None:
    m = lipm_matrices(DT, Z_C, G)
    x0 = np.arange(6.0) * 0.01
    f = AdaptiveKalmanFilter(m.A, m.B, m.C, x0, np.eye(6), np.eye(6) * 1e-6, np.eye(2), 50, 50)
    u, z = _lipm_data(np.random.default_rng(5), 100)
    first = f.run_batch(u, z)
    f.update(np.array([np.nan, 0.0]), z[0])
    f.reset()
    assert f.invalid_count == 0 and f.samples == 0
    np.testing.assert_array_equal(f.x, x0)
    np.testing.assert_array_equal(f.run_batch(u, z), first)


def test_non_finite_samples_are_skipped() -> None:
    """A skipped sample is exactly as if it had not been received; outputs stay finite."""
    rng = np.random.default_rng(6)
    m = lipm_matrices(DT, Z_C, G)
    args = (m.A, m.B, m.C, np.zeros(6), np.eye(6) * 0.01, np.eye(6) * 1e-6, np.eye(2) * 1e-4)
    u, z = _lipm_data(rng, 400)
    bad = np.sort(rng.choice(400, size=40, replace=False))
    u_bad, z_bad = u.copy(), z.copy()
    for i, k in enumerate(bad):
        kind = i % 4
        if kind == 0:
            u_bad[k, 0] = np.nan
        elif kind == 1:
            z_bad[k, 1] = np.inf
        elif kind == 2:
            z_bad[k, 0] = -np.inf
        else:
            u_bad[k, 1] = np.nan
            z_bad[k, 0] = np.nan
    f = AdaptiveKalmanFilter(*args, 50, 50)
    out = np.empty((400, 6))
    for k in range(400):
        before = f.x
        out[k] = f.update(u_bad[k], z_bad[k])
        if k in bad:
            assert not f.valid
            np.testing.assert_array_equal(out[k], before)
    assert f.invalid_count == len(bad)
    assert np.all(np.isfinite(out)) and np.all(np.isfinite(f.P))
    keep = np.setdiff1d(np.arange(400), bad)
    g = AdaptiveKalmanFilter(*args, 50, 50)
    np.testing.assert_array_equal(out[keep], g.run_batch(u[keep], z[keep]))


def test_singular_innovation_covariance_skips_the_measurement_update() -> None:
    # P0 = Q0 = R0 = 0 and a zero residual: S = C P^- C^T + R = 0 (Eq. 27 undefined).
    m = lipm_matrices(DT, Z_C, G)
    zeros6 = np.zeros((6, 6))
    for adaptive in (True, False):
        f = AdaptiveKalmanFilter(
            m.A, m.B, m.C, np.zeros(6), zeros6, zeros6, np.zeros((2, 2)), 50, 50, adaptive
        )
        u = np.array([1.0, -2.0])
        x = f.update(u, m.C @ m.B @ u)  # z = C x^-: zero residual, so R_1 = 0 too (Eq. 31)
        assert f.singular_count == 1
        np.testing.assert_allclose(x, m.B @ u, rtol=0, atol=1e-15)
        assert np.all(np.isfinite(f.P)) and np.all(np.isfinite(f.R))


def test_constructor_rejects_bad_arguments() -> None:
    m = lipm_matrices(DT, Z_C, G)
    ok = (m.A, m.B, m.C, np.zeros(6), np.eye(6), np.eye(6), np.eye(2))
    with pytest.raises(ValueError, match="N_Q"):
        AdaptiveKalmanFilter(*ok, 1.5, 50)
    with pytest.raises(ValueError, match="N_R"):
        AdaptiveKalmanFilter(*ok, 50, 1)
    with pytest.raises(ValueError, match="R0"):
        AdaptiveKalmanFilter(*ok[:6], np.eye(3), 50, 50)
    with pytest.raises(ValueError, match="finite"):
        AdaptiveKalmanFilter(*ok[:5], np.full((6, 6), np.nan), np.eye(2), 50, 50)
    f = AdaptiveKalmanFilter(*ok, 50, 50)
    with pytest.raises(ValueError, match="shape"):
        f.update(np.zeros(3), np.zeros(2))


# --------------------------------------------------------------------------------------------
# LIPM model (Eqs. 15-23, 39-40)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n_axes", [1, 2, 3])
def test_lipm_matrices_are_eq_20(n_axes: int) -> None:
    T = 0.002
    m = lipm_matrices(T, Z_C, G, n_axes=n_axes)
    eye, zero = np.eye(n_axes), np.zeros((n_axes, n_axes))
    A = np.block([[eye, eye * T, eye * 0.5 * T**2], [zero, eye, eye * T], [zero, zero, eye]])
    B = np.vstack([zero, zero, eye * T])
    C = np.hstack([eye, zero, -Z_C / G * eye])
    np.testing.assert_array_equal(m.A, A)
    np.testing.assert_array_equal(m.B, B)
    np.testing.assert_array_equal(m.C, C)
    # A is the exact discretization of Eq. 18's triple integrator; "zoh" B is exact too
    # (Van Loan: the integral of expm(F s) G over one period). 1e-12: expm's accuracy.
    F = np.block([[zero, eye, zero], [zero, zero, eye], [zero, zero, zero]])
    Gm = np.vstack([zero, zero, eye])
    np.testing.assert_allclose(expm(F * T), m.A, rtol=0, atol=1e-12)
    big = np.zeros((4 * n_axes, 4 * n_axes))
    big[: 3 * n_axes, : 3 * n_axes] = F
    big[: 3 * n_axes, 3 * n_axes :] = Gm
    zoh = lipm_matrices(T, Z_C, G, n_axes=n_axes, input_matrix="zoh")
    np.testing.assert_allclose(expm(big * T)[: 3 * n_axes, 3 * n_axes :], zoh.B, atol=1e-15)


def test_lipm_measurement_is_eq_19() -> None:
    """For a state that obeys Eq. 15, C x is the ZMP."""
    rng = np.random.default_rng(7)
    m = lipm_matrices(DT, Z_C, G)
    c, c_dot, p = rng.normal(0, 0.1, 2), rng.normal(0, 0.3, 2), rng.normal(0, 0.1, 2)
    c_ddot = G / Z_C * (c - p)  # Eq. 15
    np.testing.assert_allclose(m.C @ np.concatenate([c, c_dot, c_ddot]), p, atol=1e-15)


def test_lipm_matrices_reject_bad_parameters() -> None:
    with pytest.raises(ValueError, match="dt"):
        lipm_matrices(0.0, Z_C)
    with pytest.raises(ValueError, match="n_axes"):
        lipm_matrices(DT, Z_C, n_axes=4)


def _rot(axis_angle: FloatArray) -> FloatArray:
    a = np.asarray(axis_angle, dtype=np.float64)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.asarray(expm(k))


def test_com_acceleration_eq_23_against_rigid_body_finite_differences() -> None:
    """A rigid base moving and rotating: Eq. 23 vs central differences of the positions."""
    rng = np.random.default_rng(8)
    r_imu_in_base = np.array([0.05, -0.02, 0.12])
    c_offset_in_base = np.array([0.04, 0.01, 0.08])  # p_b - c, fixed in the base (rigid)
    w_amp, w_freq, w_ph = rng.uniform(0.3, 1.5, 3), rng.uniform(0.5, 2.0, 3), rng.uniform(0, 6, 3)
    p_amp, p_freq = rng.uniform(0.05, 0.2, 3), rng.uniform(0.5, 2.0, 3)

    def rot(t: float) -> FloatArray:
        return _rot(w_amp / w_freq * np.sin(w_freq * t + w_ph))

    def p_b(t: float) -> FloatArray:
        return np.asarray(p_amp * np.sin(p_freq * t))

    def p_imu(t: float) -> FloatArray:
        return p_b(t) + rot(t) @ r_imu_in_base

    def com(t: float) -> FloatArray:
        return p_b(t) - rot(t) @ c_offset_in_base

    def omega(t: float, h: float = 1e-5) -> FloatArray:
        r_dot = (rot(t + h) - rot(t - h)) / (2 * h)
        w = r_dot @ rot(t).T  # [omega]x = R_dot R^T, world frame
        return np.array([w[2, 1], w[0, 2], w[1, 0]])

    h = 1e-3
    for t in (0.3, 1.1, 2.7):
        acc_imu = (p_imu(t + h) - 2 * p_imu(t) + p_imu(t - h)) / h**2
        acc_com = (com(t + h) - 2 * com(t) + com(t - h)) / h**2
        w = omega(t)
        w_dot = (omega(t + h) - omega(t - h)) / (2 * h)
        c_offset_in_world = rot(t) @ c_offset_in_base
        got = com_acceleration_from_imu(acc_imu, w, w_dot, rot(t), r_imu_in_base, c_offset_in_world)
        # Central differences with h = 1e-3 on signals of ~1 rad/s, ~1 Hz: O(h^2) = 1e-6
        # relative truncation error on accelerations of ~1 m/s^2; 1e-4 m/s^2 leaves margin for
        # the nested differences of omega.
        np.testing.assert_allclose(got, acc_com, rtol=0, atol=1e-4)
        # The paper prints Eq. 23 with "+" signs: with r and c_offset as defined (Eqs. 39-40)
        # that sign is wrong, and the difference is the full lever-arm term.
        s = rot(t) @ r_imu_in_base + c_offset_in_world
        as_printed = acc_imu + np.cross(w, np.cross(w, s)) + np.cross(w_dot, s)
        assert np.max(np.abs(as_printed - acc_com)) > 100 * 1e-4


def test_imu_acceleration_from_specific_force_removes_gravity() -> None:
    rot = _rot(np.array([0.2, -0.4, 1.0]))
    still = rot.T @ np.array([0.0, 0.0, G])  # accelerometer at rest reads +g along "up"
    np.testing.assert_allclose(
        imu_acceleration_from_specific_force(still, rot, G), np.zeros(3), atol=1e-14
    )


def test_base_position_velocity_eqs_39_40_rigid_body() -> None:
    rng = np.random.default_rng(9)
    c, c_dot, w = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    offset = np.array([0.03, -0.01, 0.1])
    p_b, v_b = base_position_velocity(c, c_dot, w, offset)
    np.testing.assert_allclose(p_b, c + offset, atol=1e-15)
    np.testing.assert_allclose(v_b, c_dot + np.cross(w, offset), atol=1e-15)


def test_zmp_from_contacts_hand_computed() -> None:
    # Left foot at (0, 0.10) with its CoP at (+0.02, -0.01): rho_L = (0.02, 0.09), load 300 N.
    # Right foot at (0.30, -0.10) with CoP (-0.01, +0.005): rho_R = (0.29, -0.095), 100 N.
    # Eq. 16: x = (0.02 * 300 + 0.29 * 100) / 400 = 0.0875,
    #         y = (0.09 * 300 - 0.095 * 100) / 400 = 0.04375.
    zmp, valid = zmp_from_contacts(
        [0.0, 0.10, 0.0], [0.02, -0.01, 0.0], [100.0, 50.0, 50.0, 100.0],
        [0.30, -0.10, 0.0], [-0.01, 0.005, 0.0], [25.0, 25.0, 25.0, 25.0],
    )  # fmt: skip
    assert valid
    np.testing.assert_allclose(zmp, [0.0875, 0.04375], rtol=0, atol=1e-15)
    # Single support on the right: the ZMP is the right CoP.
    zmp, valid = zmp_from_contacts([0, 0.1], [0.02, 0], 0.0, [0.3, -0.1], [0.01, 0.0], 500.0)
    assert valid
    np.testing.assert_allclose(zmp, [0.31, -0.1], atol=1e-15)


def test_zmp_from_contacts_without_load_is_flagged_and_finite() -> None:
    for left, right in ((0.0, 0.0), (0.3, 0.2), (-5.0, 0.5), (np.nan, 100.0), (np.inf, 1.0)):
        zmp, valid = zmp_from_contacts([0, 0.1], [0, 0], left, [0.2, -0.1], [0, 0], right, 1.0)
        assert not valid, (left, right)
        assert np.all(np.isfinite(zmp))
        np.testing.assert_allclose(zmp, [0.1, 0.0])  # midpoint of rho_L and rho_R
    zmp, valid = zmp_from_contacts([np.nan, 0.1], [0, 0], 100.0, [0.2, -0.1], [0, 0], 100.0)
    assert not valid and np.all(np.isfinite(zmp))


# --------------------------------------------------------------------------------------------
# Walking LIPM simulation: convergence, adaptation, AKF vs fixed KF
# --------------------------------------------------------------------------------------------

SIGMA_ZMP = 0.005  # m, ZMP measurement noise (force-sensor ZMP)
SIGMA_ACC = 0.1  # m/s^2, CoM acceleration noise after Eq. 23 (3e-3 m/s^2/sqrt(Hz) at 1 kHz)
BIAS_ACC = 0.1  # m/s^2, constant accelerometer bias (cancels in the jerk of Eq. 21)
DURATION = 6.0  # s
SETTLE = 2.0  # s, excluded from the error statistics
N_WINDOW = 200  # N_Q = N_R (the paper asks for >= 50; the [com_estimator] default)
SEEDS = (2024, 2025)  # not the seeds the claims below were explored with

# Reference covariances of the discrete model (Eq. 20) for this noise. The jerk input of
# Eq. 21 carries the accelerometer noise as (n_k - n_{k-1}) / T, so the acceleration state
# receives an increment error of variance 2 sigma^2 per sample; through a zero-order hold it
# reaches velocity and position with T^2/2 and T^3/6 (variances T^2 sigma^2 / 2 and
# T^4 sigma^2 / 18). This noise is white only per sample: it is a first difference, so its
# long-run effect on the acceleration is zero. That is why the moment-matching Q update
# (Eqs. 34-38), which estimates the per-sample variance, need not find the best Kalman tuning.
R_TRUE = SIGMA_ZMP**2
Q_NOMINAL = (DT**4 * SIGMA_ACC**2 / 18.0, DT**2 * SIGMA_ACC**2 / 2.0, 2.0 * SIGMA_ACC**2)

# (Q0 factor, R0 factor) relative to the reference covariances.
STARTS = {
    "nominal": (1.0, 1.0),
    "R0/100": (1.0, 0.01),
    "R0*100": (1.0, 100.0),
    "Q0/100": (0.01, 1.0),
    "Q0*100": (100.0, 1.0),
    "Q0/100,R0*100": (0.01, 100.0),
    "Q0*100,R0/100": (100.0, 0.01),
}


def walking_com(
    rng: np.random.Generator, duration: float = DURATION
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """CoM (x, y) of a periodic LIPM gait with random steps, plus smooth perturbations.

    The ZMP steps from foot to foot (x: step length L, y: +-d); on each step the LIPM
    solution (Eq. 15) through the step boundaries is c - p = L/2 sinh(.)/sinh(.) in x and
    -p cosh(.)/cosh(.) in y. Sums of sinusoids are added to c, and to p so that Eq. 15 still
    holds exactly: p += delta (1 + (z_c/g) w^2). Returns c, c_dot, c_ddot, p, shape (n, 2).
    """
    t_c = math.sqrt(Z_C / G)
    n = round(duration / DT)
    step = rng.uniform(0.1, 0.25)
    half_width = rng.uniform(0.04, 0.08)
    t_step = rng.uniform(0.45, 0.65)
    t = np.arange(n) * DT + rng.uniform(0.0, t_step)
    i = np.floor(t / t_step)
    tau = (t - i * t_step - t_step / 2) / t_c
    p_x = i * step
    p_y = np.where(i % 2 == 0, 1.0, -1.0) * half_width
    sh, ch = math.sinh(t_step / (2 * t_c)), math.cosh(t_step / (2 * t_c))
    c = np.stack([p_x + step / 2 * np.sinh(tau) / sh, p_y - p_y * np.cosh(tau) / ch], axis=1)
    c_dot = np.stack([step / (2 * t_c) * np.cosh(tau) / sh, -p_y * np.sinh(tau) / (t_c * ch)], 1)
    p = np.stack([p_x, p_y], axis=1)
    for axis in range(2):
        for _ in range(3):
            a, w, ph = (
                rng.uniform(0.002, 0.01),
                2 * np.pi * rng.uniform(0.2, 1.5),
                rng.uniform(0, 6),
            )
            c[:, axis] += a * np.sin(w * t + ph)
            c_dot[:, axis] += a * w * np.cos(w * t + ph)
            p[:, axis] += a * np.sin(w * t + ph) * (1.0 + t_c**2 * w**2)
    c_ddot = (c - p) / t_c**2  # Eq. 15
    return c, c_dot, c_ddot, p


@dataclass(frozen=True)
class RunResult:
    pos_rms: float  # m, after SETTLE
    vel_rms: float  # m/s, after SETTLE
    pos_rms_early: float  # m, over [SETTLE, (SETTLE + DURATION) / 2]
    pos_rms_late: float  # m, over [(SETTLE + DURATION) / 2, DURATION]
    q_acc: float  # median over t > SETTLE of Q's acceleration entry (m^2/s^4)
    r_zmp: float  # median over t > SETTLE of R's x entry (m^2)


def _run(
    c: FloatArray,
    c_dot: FloatArray,
    acc_meas: FloatArray,
    zmp_meas: FloatArray,
    q_factor: float,
    r_factor: float,
    adaptive: bool,
) -> RunResult:
    est = ComStateEstimator(
        DT,
        Z_C,
        G,
        N_Q=N_WINDOW,
        N_R=N_WINDOW,
        q0_diag=(Q_NOMINAL[0] * q_factor, Q_NOMINAL[1] * q_factor, Q_NOMINAL[2] * q_factor),
        r0=R_TRUE * r_factor,
        adaptive=adaptive,
    )
    n = len(c)
    pos = np.empty((n, 2))
    vel = np.empty((n, 2))
    q_acc = np.empty(n)
    r_zmp = np.empty(n)
    akf = est.filter
    for k in range(n):
        c_hat, c_dot_hat, _ = est.update(acc_meas[k], zmp_meas[k])
        pos[k] = c_hat
        vel[k] = c_dot_hat
        q_acc[k] = akf.Q[4, 4]
        r_zmp[k] = akf.R[0, 0]
    k0, k1 = round(SETTLE / DT), round((SETTLE + DURATION) / 2 / DT)
    e_pos, e_vel = pos - c, vel - c_dot
    return RunResult(
        pos_rms=float(np.sqrt(np.mean(e_pos[k0:] ** 2))),
        vel_rms=float(np.sqrt(np.mean(e_vel[k0:] ** 2))),
        pos_rms_early=float(np.sqrt(np.mean(e_pos[k0:k1] ** 2))),
        pos_rms_late=float(np.sqrt(np.mean(e_pos[k1:] ** 2))),
        q_acc=float(np.median(q_acc[k0:])),
        r_zmp=float(np.median(r_zmp[k0:])),
    )


Runs = dict[tuple[int, str, bool], RunResult]

# The starts for which the AKF is claimed to beat the fixed KF (see the test's docstring).
BEATS_FIXED_KF = ("R0/100", "Q0*100", "Q0*100,R0/100", "Q0/100,R0*100")


@pytest.fixture(scope="module")
def walking_runs() -> Runs:
    """The AKF from every start of STARTS, and the fixed KF from those of BEATS_FIXED_KF."""
    results = {}
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        c, c_dot, c_ddot, p = walking_com(rng)
        n = len(c)
        zmp_meas = p + rng.normal(0.0, SIGMA_ZMP, (n, 2))
        bias = BIAS_ACC * np.where(rng.random(2) < 0.5, -1.0, 1.0)
        acc_meas = np.hstack([c_ddot + bias + rng.normal(0.0, SIGMA_ACC, (n, 2)), np.zeros((n, 1))])
        for name, (fq, fr) in STARTS.items():
            results[seed, name, True] = _run(c, c_dot, acc_meas, zmp_meas, fq, fr, True)
            if name in BEATS_FIXED_KF:
                results[seed, name, False] = _run(c, c_dot, acc_meas, zmp_meas, fq, fr, False)
    return results


def test_akf_converges_from_every_start(
    walking_runs: Runs,
) -> None:
    """Bounded, non-growing error from every wrong initialization.

    A convergence claim, not an accuracy one: 20 mm and 0.1 m/s are a fraction of the motion
    (steps of 0.1-0.25 m in 0.45-0.65 s, i.e. 0.2-0.5 m/s); the error must not grow between
    the two halves of the evaluation window (x1.5 allows for the walk's own variability).
    """
    for seed in SEEDS:
        for name in STARTS:
            r = walking_runs[seed, name, True]
            where = f"seed {seed}, start {name}: {r}"
            assert r.pos_rms < 0.020, where
            assert r.vel_rms < 0.100, where
            assert r.pos_rms_late < 1.5 * r.pos_rms_early + 1e-3, where


def test_akf_adapts_r_from_every_start(
    walking_runs: Runs,
) -> None:
    """From R0 100x too small or too large, R settles within a factor 10 of the true variance.

    Factor 10 (not 2): R is estimated jointly with Q from the same residuals (Eq. 31 subtracts
    C P^- C^T, which depends on the adapted Q), so only the order of magnitude is identified.
    The statistic is the median over the evaluation window: with N_R = 200 the estimate
    fluctuates from sample to sample (5-95 % range down to 0.01 R_true in some runs), so a
    single final sample is not a measure of where it settled.
    """
    for seed in SEEDS:
        for name in STARTS:
            ratio = walking_runs[seed, name, True].r_zmp / R_TRUE
            assert 0.1 < ratio < 10.0, f"seed {seed}, start {name}: R / R_true = {ratio:.3g}"


@pytest.mark.parametrize("name", ["nominal", "R0/100", "Q0/100", "Q0*100", "Q0*100,R0/100"])
def test_akf_adapts_q_unless_r0_too_large(walking_runs: Runs, name: str) -> None:
    """Q's acceleration entry settles within a factor 10 of 2 sigma^2 (see Q_NOMINAL).

    Not claimed when R0 starts 100x too large: there the residuals are explained by R and the
    Q update (Eqs. 34-38) drives Q's acceleration entry towards 0 instead (1e-1 and 1e-6 of
    2 sigma^2 in the exploration runs), which happens to be the better tuning here.
    """
    for seed in SEEDS:
        ratio = walking_runs[seed, name, True].q_acc / Q_NOMINAL[2]
        assert 0.1 < ratio < 10.0, f"seed {seed}, start {name}: Q_acc / (2 sigma^2) = {ratio:.3g}"


@pytest.mark.parametrize("name", BEATS_FIXED_KF)
def test_akf_beats_fixed_kf_with_the_same_wrong_start(walking_runs: Runs, name: str) -> None:
    """Lower position and velocity RMS than the fixed-covariance KF started the same way.

    Restricted to the starts where this held in every exploration run (6 seeds, N = 200). It
    did NOT hold (the fixed KF was better) for "nominal" (14 vs 13 mm), "R0*100" (7.5 vs
    4.7 mm) and "Q0/100" (10 vs 4.7 mm): the AKF converges to the per-sample covariances of
    Q_NOMINAL's comment, and for this jerk-input model a fixed KF with a small Q is better.
    """
    for seed in SEEDS:
        akf, kf = walking_runs[seed, name, True], walking_runs[seed, name, False]
        where = f"seed {seed}, start {name}: AKF {akf} vs KF {kf}"
        assert akf.pos_rms < kf.pos_rms, where
        assert akf.vel_rms < kf.vel_rms, where


# --------------------------------------------------------------------------------------------
# ComStateEstimator: initialization, bad input, configuration
# --------------------------------------------------------------------------------------------


def test_com_estimator_initializes_from_eq_19_and_skips_bad_samples() -> None:
    est = ComStateEstimator(DT, Z_C, G)
    c, c_dot, c_ddot = est.update([np.nan, 0.0], [0.0, 0.0])
    assert not est.initialized and est.invalid_count == 1
    acc, zmp = np.array([0.5, -0.2]), np.array([0.01, 0.02])
    c, c_dot, c_ddot = est.update(acc, zmp)
    assert est.initialized
    np.testing.assert_allclose(c, zmp + Z_C / G * acc, atol=1e-15)  # Eq. 19 inverted
    np.testing.assert_allclose(c_ddot, acc, atol=1e-15)
    np.testing.assert_array_equal(c_dot, [0.0, 0.0])
    held = est.filter.x
    for bad_acc, bad_zmp in (([np.inf, 0.0, 0.0], zmp), (acc, [0.0, np.nan])):
        est.update(bad_acc, bad_zmp)
        np.testing.assert_array_equal(est.filter.x, held)
    assert est.invalid_count == 3
    # After the gap, the jerk (Eq. 21) is taken against the last valid acceleration: the
    # estimator continues exactly as one that never received the bad samples.
    est.update(acc + 1.0, zmp)
    clean = ComStateEstimator(DT, Z_C, G)
    clean.update(acc, zmp)
    clean.update(acc + 1.0, zmp)
    np.testing.assert_array_equal(est.filter.x, clean.filter.x)


def test_com_estimator_stays_finite_with_random_bad_samples() -> None:
    rng = np.random.default_rng(12)
    c, _, c_ddot, p = walking_com(rng, duration=2.0)
    n = len(c)
    acc = c_ddot + rng.normal(0.0, SIGMA_ACC, (n, 2))
    zmp = p + rng.normal(0.0, SIGMA_ZMP, (n, 2))
    bad = rng.random(n) < 0.05
    acc[bad & (rng.random(n) < 0.5), 0] = np.nan
    zmp[bad & (acc[:, 0] == acc[:, 0]), 1] = np.inf
    est = ComStateEstimator.from_config(ComEstimatorConfig(com_height=Z_C))
    out = np.array([np.concatenate(est.update(acc[k], zmp[k])) for k in range(n)])
    assert est.invalid_count == int(np.count_nonzero(bad))
    assert np.all(np.isfinite(out))


def test_com_estimator_from_config_matches_constructor() -> None:
    cfg = ComEstimatorConfig(com_height=0.7, n_q=80, n_r=90, adaptive=False, r0_zmp=4e-5)
    est = ComStateEstimator.from_config(cfg)
    assert est.filter.N_Q == 80 and est.filter.N_R == 90 and not est.filter.adaptive
    np.testing.assert_allclose(est.filter.R, np.eye(2) * 4e-5)
    np.testing.assert_allclose(est.model.C[0, 4], -0.7 / cfg.gravity)


def test_com_config_rejects_a_period_too_long_for_the_lipm() -> None:
    with pytest.raises(FieldError) as info:
        ComEstimatorConfig(dt=0.05, com_height=0.6)
    assert info.value.key == "dt"
    with pytest.raises(FieldError):
        ComEstimatorConfig(n_q=1.0)


def test_com_config_loads_from_a_mapping_with_key_checks() -> None:
    cfg = from_mapping(ComEstimatorConfig, {"dt": 0.002, "n_q": 50, "input_matrix": "zoh"})
    assert cfg.dt == 0.002 and cfg.n_q == 50.0 and cfg.input_matrix == "zoh"
    assert ComStateEstimator.from_config(cfg).model.B[0, 0] == pytest.approx(0.002**3 / 6)
    with pytest.raises(ConfigError, match="n_r"):
        from_mapping(ComEstimatorConfig, {"n_rr": 10})


def test_predict_is_the_time_update_alone() -> None:
    """Eqs. 24-25 without a measurement: x = A x + B u, P = A P A^T + Q; the statistics held."""
    rng = np.random.default_rng(5)
    n, nu, nz = 4, 2, 2
    A = np.eye(n) + 0.01 * rng.standard_normal((n, n))
    B = rng.standard_normal((n, nu))
    C = rng.standard_normal((nz, n))
    L = rng.standard_normal((n, n))
    P0 = L @ L.T + np.eye(n)
    Q0 = np.diag(rng.uniform(0.1, 1.0, n))
    kf = AdaptiveKalmanFilter(A, B, C, rng.standard_normal(n), P0, Q0, np.eye(nz), 50, 50)
    x, P, Q, R = kf.x, kf.P, kf.Q, kf.R
    u = rng.standard_normal(nu)
    kf.predict(u)
    np.testing.assert_allclose(kf.x, A @ x + B @ u, atol=1e-14)
    np.testing.assert_allclose(kf.P, A @ P @ A.T + Q, atol=1e-12)
    np.testing.assert_array_equal(kf.Q, Q)
    np.testing.assert_array_equal(kf.R, R)
    assert kf.predicted_count == 1 and kf.valid
    kf.predict([np.nan, 0.0])  # skipped like a non-finite update
    assert not kf.valid and kf.invalid_count == 1 and kf.predicted_count == 1
