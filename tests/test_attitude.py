"""Tests of the two-stage attitude estimator (section 4.3.1) and of Eq. 14.

Seeded simulations of an IMU on a walking torso: smooth random roll, pitch and yaw
trajectories (the body rates follow from the Euler-angle kinematics), a rate gyro with white
noise and a constant bias, an accelerometer with white noise and moderate linear
accelerations. Angles in the assertions are in degrees.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pytest
from scipy.spatial.transform import Rotation

from slipwalk.core.errors import FieldError
from slipwalk.estimation.attitude import (
    AttitudeEstimator,
    GravityKalmanFilter,
    QuaternionEKF,
    base_rotation_from_imu,
    quaternion_from_roll_pitch_yaw,
    quaternion_multiply,
    quaternion_to_rotation_matrix,
    roll_pitch_yaw_from_quaternion,
    roll_pitch_yaw_from_rotation_matrix,
)
from slipwalk.estimation.state_config import AttitudeConfig

FloatArray = npt.NDArray[np.float64]

G = 9.81
DT = 0.001
GYRO_DENSITY = 5e-4  # rad/s/sqrt(Hz), as in AttitudeConfig
ACCEL_DENSITY = 3e-3  # m/s^2/sqrt(Hz), as in AttitudeConfig


def _random_quaternions(rng: np.random.Generator, n: int) -> FloatArray:
    q = rng.standard_normal((n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


# --------------------------------------------------------------------------------------------
# Rotation helpers and Eq. 14
# --------------------------------------------------------------------------------------------


def test_rotation_helpers_agree_with_scipy() -> None:
    rng = np.random.default_rng(1)
    for q in _random_quaternions(rng, 50):
        rot = quaternion_to_rotation_matrix(q)
        want = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()  # scipy: (x, y, z, w)
        np.testing.assert_allclose(rot, want, atol=1e-14)
        roll, pitch, yaw = roll_pitch_yaw_from_quaternion(q)
        want_ypr = Rotation.from_matrix(want).as_euler("ZYX")  # intrinsic z-y'-x''
        np.testing.assert_allclose([yaw, pitch, roll], want_ypr, atol=1e-9)
        np.testing.assert_allclose(
            quaternion_to_rotation_matrix(quaternion_from_roll_pitch_yaw(roll, pitch, yaw)),
            rot,
            atol=1e-12,
        )
        np.testing.assert_allclose(
            roll_pitch_yaw_from_rotation_matrix(rot), (roll, pitch, yaw), atol=1e-12
        )
    q1, q2 = _random_quaternions(rng, 2)
    np.testing.assert_allclose(
        quaternion_to_rotation_matrix(quaternion_multiply(q1, q2)),
        quaternion_to_rotation_matrix(q1) @ quaternion_to_rotation_matrix(q2),
        atol=1e-14,
    )


def test_base_rotation_eq_14() -> None:
    """A_b = A_I^w A_b^I recovers the base attitude from the IMU's and the mounting."""
    rng = np.random.default_rng(2)
    for q_base, q_mount in _random_quaternions(rng, 20).reshape(10, 2, 4):
        rot_base_in_world = quaternion_to_rotation_matrix(q_base)
        rot_imu_in_base = quaternion_to_rotation_matrix(q_mount)
        rot_imu_in_world = rot_base_in_world @ rot_imu_in_base
        np.testing.assert_allclose(
            base_rotation_from_imu(rot_imu_in_world, rot_imu_in_base), rot_base_in_world, atol=1e-14
        )


def test_estimator_base_rotation_uses_the_mounting() -> None:
    mount = quaternion_from_roll_pitch_yaw(0.0, 0.0, math.pi / 2)  # IMU yawed 90 deg in base
    est = AttitudeEstimator.from_config(AttitudeConfig(imu_quaternion_in_base=tuple(mount)))
    # IMU pitched by +0.2 rad about its own y axis, which is the base's -x axis.
    rot_imu = quaternion_to_rotation_matrix(quaternion_from_roll_pitch_yaw(0.0, 0.2, 0.0))
    est.update(np.zeros(3), rot_imu.T @ np.array([0.0, 0.0, G]))
    want = rot_imu @ quaternion_to_rotation_matrix(mount).T
    np.testing.assert_allclose(est.base_rotation_matrix, want, atol=1e-12)


# --------------------------------------------------------------------------------------------
# Simulation of an IMU on a walking torso
# --------------------------------------------------------------------------------------------


def imu_trajectory(
    rng: np.random.Generator,
    duration: float = 5.0,
    gyro_bias: FloatArray | None = None,
    linear_accel_amplitude: tuple[float, float] = (0.2, 0.6),
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """True quaternions and gyro/accelerometer readings, shape (n, 4), (n, 3), (n, 3).

    Roll and pitch: sums of 3 sinusoids of 0.03-0.12 rad at 0.2-2 Hz (up to ~20 deg); yaw: a
    turn of up to 0.3 rad/s plus sinusoids. Body rates from the ZYX kinematics, sampled at the
    middle of each period (the rate over [t_{k-1}, t_k]); bias of up to 0.025 rad/s per axis.
    World linear acceleration: 3 sinusoids per axis of 0.2-0.6 m/s^2 at 0.3-2 Hz.
    """
    n = round(duration / DT)
    amp = rng.uniform(0.03, 0.12, (3, 3))
    amp[2] = rng.uniform(0.05, 0.3, 3)
    freq = rng.uniform(0.2, 2.0, (3, 3))
    freq[2] = rng.uniform(0.1, 1.0, 3)
    phase = rng.uniform(0.0, 2 * np.pi, (3, 3))
    yaw0, yaw_rate = rng.uniform(-np.pi, np.pi), rng.uniform(-0.3, 0.3)
    lin_amp = rng.uniform(*linear_accel_amplitude, (3, 3))
    lin_freq = rng.uniform(0.3, 2.0, (3, 3))
    lin_phase = rng.uniform(0.0, 2 * np.pi, (3, 3))
    bias = rng.uniform(-0.025, 0.025, 3) if gyro_bias is None else gyro_bias

    def euler(t: FloatArray) -> tuple[FloatArray, FloatArray]:
        w = 2 * np.pi * freq
        arg = w * t[:, None, None] + phase
        e = np.sum(amp * np.sin(arg), axis=2)
        e_dot = np.sum(amp * w * np.cos(arg), axis=2)
        e[:, 2] += yaw0 + yaw_rate * t
        e_dot[:, 2] += yaw_rate
        return e, e_dot

    def body_rate(t: FloatArray) -> FloatArray:
        e, e_dot = euler(t)
        roll, pitch = e[:, 0], e[:, 1]
        d_roll, d_pitch, d_yaw = e_dot.T
        return np.stack(
            [
                d_roll - d_yaw * np.sin(pitch),
                d_pitch * np.cos(roll) + d_yaw * np.sin(roll) * np.cos(pitch),
                -d_pitch * np.sin(roll) + d_yaw * np.cos(roll) * np.cos(pitch),
            ],
            axis=1,
        )

    t: FloatArray = np.arange(n, dtype=np.float64) * DT
    t_mid: FloatArray = t - DT / 2  # the rate over [t_{k-1}, t_k]
    e, _ = euler(t)
    quats = np.array([quaternion_from_roll_pitch_yaw(*row) for row in e])
    gyro = body_rate(t_mid) + bias + GYRO_DENSITY / math.sqrt(DT) * rng.standard_normal((n, 3))
    lin = np.sum(lin_amp * np.sin(2 * np.pi * lin_freq * t[:, None, None] + lin_phase), axis=2)
    rots = Rotation.from_quat(quats[:, [1, 2, 3, 0]]).as_matrix()
    specific_force = np.einsum("kji,kj->ki", rots, lin + np.array([0.0, 0.0, G]))  # R^T (a - g)
    accel = specific_force + ACCEL_DENSITY / math.sqrt(DT) * rng.standard_normal((n, 3))
    return quats, gyro, accel, bias


def run_estimator(
    est: AttitudeEstimator, gyro: FloatArray, accel: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Quaternions and (roll, pitch, yaw) after each sample."""
    n = len(gyro)
    quats = np.empty((n, 4))
    rpy = np.empty((n, 3))
    for k in range(n):
        quats[k] = est.update(gyro[k], accel[k])
        rpy[k] = est.roll_pitch_yaw()
    return quats, rpy


def _angle_error_deg(estimated: FloatArray, true: FloatArray) -> FloatArray:
    return np.degrees((estimated - true + np.pi) % (2 * np.pi) - np.pi)


SEEDS = (2024, 2025, 2026)  # not the seeds the bounds below were explored with


@pytest.mark.parametrize("seed", SEEDS)
def test_roll_pitch_accuracy_on_walking_motion(seed: int) -> None:
    """Roll and pitch errors after 1 s of convergence: max < 3.5 deg, RMS < 2 deg.

    Error budget: stage 1 integrates the raw gyro, so a bias leaves a tilt lag of about
    |bias_horizontal| * tau_1, at most 0.035 rad/s * 1 s = 2.0 deg here; the linear
    accelerations (0.5 m/s^2 RMS per axis, 0.3-2 Hz) tilt the gravity estimate by their
    low-passed part, about 0.05 rad * 0.3 = 0.9 deg RMS and 1.5 deg at the peaks.
    """
    rng = np.random.default_rng(seed)
    true_q, gyro, accel, _ = imu_trajectory(rng)
    est = AttitudeEstimator.from_config(AttitudeConfig())
    quats, rpy = run_estimator(est, gyro, accel)
    true_rpy = np.array([roll_pitch_yaw_from_quaternion(q) for q in true_q])
    err = _angle_error_deg(rpy[:, :2], true_rpy[:, :2])[round(1.0 / DT) :]
    max_err = np.max(np.abs(err), axis=0)
    rms_err = np.sqrt(np.mean(err**2, axis=0))
    assert np.all(max_err < 3.5), f"seed {seed}: max |roll, pitch error| = {max_err} deg"
    assert np.all(rms_err < 2.0), f"seed {seed}: RMS roll, pitch error = {rms_err} deg"
    assert np.all(np.isfinite(quats))


def test_yaw_is_gyro_integrated_and_drifts_with_the_vertical_bias() -> None:
    """A still, level IMU: roll and pitch stay at 0; yaw integrates the vertical gyro bias.

    Gravity carries no heading information, so the estimated yaw is the integral of the
    vertical bias b_z (unobservable) plus the integrated gyro noise, of std
    N sqrt(t) = 5e-4 * sqrt(4) = 1e-3 rad = 0.06 deg; tolerance 0.2 deg.
    """
    rng = np.random.default_rng(3)
    n = 4000
    bias = np.array([0.01, -0.02, 0.015])
    gyro = bias + GYRO_DENSITY / math.sqrt(DT) * rng.standard_normal((n, 3))
    accel = np.array([0.0, 0.0, G]) + ACCEL_DENSITY / math.sqrt(DT) * rng.standard_normal((n, 3))
    est = AttitudeEstimator.from_config(AttitudeConfig())
    _, rpy = run_estimator(est, gyro, accel)
    t_end = (n - 1) * DT  # the first sample initializes the attitude
    assert abs(math.degrees(rpy[-1, 2] - bias[2] * t_end)) < 0.2
    # The horizontal bias is observable. Stage 2 learns it from stage 1's output, whose own
    # lag settles with tau_1 = 1 s, so after 4 s it has converged part of the way only:
    # claimed, at least half of the initial error (0.022 rad/s) removed.
    b_err = np.linalg.norm(est.gyro_bias[:2] - bias[:2])
    assert b_err < 0.5 * np.linalg.norm(bias[:2]), est.gyro_bias
    # The vertical component is not corrected, up to the projection on the *estimated*
    # vertical, tilted by the stage-1 lag (< 2 deg): |b_z| < sin(2 deg) * 0.025 rad/s.
    assert abs(est.gyro_bias[2]) < math.sin(math.radians(2.0)) * 0.025
    # Roll/pitch: the stage-1 lag of the raw horizontal bias, |b_xy| tau_1 = 0.022 rad/s * 1 s
    # = 1.3 deg, decays only as stage 1 converges; bound 2 deg.
    assert np.max(np.abs(np.degrees(rpy[-1000:, :2]))) < 2.0


def test_quaternion_stays_unit_norm() -> None:
    """Fast rotations and noise for 20 s: |q| = 1 to rounding at every sample (1e-15 * 100)."""
    rng = np.random.default_rng(4)
    est = AttitudeEstimator.from_config(AttitudeConfig())
    norms = np.empty(20000)
    for k in range(20000):
        w = 3.0 * np.sin(np.array([1.0, 1.7, 2.3]) * k * DT) + rng.normal(0, 0.1, 3)
        q = est.update(w, np.array([0.0, 0.0, G]) + rng.normal(0.0, 2.0, 3))
        norms[k] = np.linalg.norm(q)
    assert np.max(np.abs(norms - 1.0)) < 1e-13


# --------------------------------------------------------------------------------------------
# The stages on their own
# --------------------------------------------------------------------------------------------


def test_gravity_filter_propagation_is_exact_rotation() -> None:
    """Consistent noise-free readings under fast rotation: g^I tracks R^T g^w to rounding.

    The prediction exp(-[w T]x) g is exact for a rate constant over the period, which the
    simulated rotation is; the corrections then see zero innovation.
    """
    q = quaternion_from_roll_pitch_yaw(0.3, -0.2, 1.0)
    w = np.array([0.7, -1.1, 0.4])
    step = Rotation.from_rotvec(w * DT)
    rot = Rotation.from_quat([q[1], q[2], q[3], q[0]])
    f = GravityKalmanFilter(DT, G)
    g_world = np.array([0.0, 0.0, -G])
    worst = 0.0
    for _ in range(3000):
        g_true = rot.as_matrix().T @ g_world
        f.update(w, -g_true)  # the rate w over the period that ended at this sample
        worst = max(worst, float(np.max(np.abs(f.gravity_in_imu - g_true))))
        rot = rot * step
    # 3000 rotations of a 9.81 m/s^2 vector: rounding grows to ~3000 * 1e-15 * 10 = 3e-11.
    assert worst < 1e-9
    assert f.accel_used


def test_gravity_filter_skips_accelerometer_far_from_g() -> None:
    f = GravityKalmanFilter(DT, G, accel_gate=4.0)
    f.update(np.zeros(3), np.array([0.0, 0.0, G]))
    assert f.initialized
    g_before = f.gravity_in_imu
    f.update(np.zeros(3), np.array([0.0, 3.0, 0.5]))  # |f| = 3 m/s^2: free fall, jolt
    assert not f.accel_used
    np.testing.assert_array_equal(f.gravity_in_imu, g_before)
    f.update(np.zeros(3), np.array([0.0, 0.2, G]))
    assert f.accel_used


def test_the_attitude_starts_from_a_sample_at_rest() -> None:
    """A robot whose first accelerometer samples are lost starts while its trunk shakes: a
    specific force of 7.9 m/s^2 pitched 23 deg (the settling transient of a walk) must not
    set the tilt; the first sample within ``initial_accel_tolerance`` of g does, and the
    ones before it are not counted invalid (they are finite)."""
    est = AttitudeEstimator.from_config(AttitudeConfig())
    est.update(np.zeros(3), np.array([np.nan, np.nan, np.nan]))
    transient = np.array([3.13, -0.01, 7.24])  # |f| = 7.89 m/s^2
    est.update(np.zeros(3), transient)
    assert not est.gravity_filter.initialized and est.invalid_count == 1
    pitch = math.radians(2.0)
    at_rest = G * np.array([-math.sin(pitch), 0.0, math.cos(pitch)])  # IMU pitched by 2 deg
    est.update(np.zeros(3), at_rest)
    assert est.gravity_filter.initialized and est.invalid_count == 1
    _, p, _ = roll_pitch_yaw_from_quaternion(est.quaternion)
    assert p == pytest.approx(pitch, abs=1e-9)


def test_quaternion_ekf_estimates_the_horizontal_bias() -> None:
    """Exact gravity measurements on a still, tilted IMU.

    The bias components normal to the vertical converge (to 1e-3 rad/s within 5 s: the
    estimate's std after 5 s is ~4e-4 rad/s from the covariance); the vertical one is never
    corrected (tilt_only), and the yaw error grows as its integral.
    """
    q = quaternion_from_roll_pitch_yaw(0.3, -0.2, 0.5)
    rot = quaternion_to_rotation_matrix(q)
    bias = np.array([0.02, -0.015, 0.01])
    ekf = QuaternionEKF(DT, G)
    ekf.initialize(q)
    g_in_imu = rot.T @ np.array([0.0, 0.0, -G])
    up_in_imu = rot.T @ np.array([0.0, 0.0, 1.0])
    for _ in range(5000):
        ekf.predict(bias)
        ekf.correct(g_in_imu, np.eye(3) * 0.3**2)
    b_err = ekf.gyro_bias - bias
    np.testing.assert_allclose(b_err - (b_err @ up_in_imu) * up_in_imu, 0.0, atol=1e-3)
    # Projected on the *estimated* vertical, which differs from the true one by the attitude
    # error (< 1e-3 rad here): the leak is < 1e-3 * |horizontal correction| < 3e-5 rad/s.
    assert abs(ekf.gyro_bias @ up_in_imu) < 3e-5
    # Yaw error = integral of the vertical bias (5 s * its vertical component).
    rot_err = ekf.rotation_matrix @ rot.T
    yaw_err = math.atan2(rot_err[1, 0], rot_err[0, 0])
    assert abs(yaw_err - 5.0 * (bias @ up_in_imu)) < 1e-3


# --------------------------------------------------------------------------------------------
# Invalid samples
# --------------------------------------------------------------------------------------------


def test_invalid_samples_are_held_and_counted() -> None:
    est = AttitudeEstimator.from_config(AttitudeConfig())
    q = est.update(np.array([np.nan, 0.0, 0.0]), np.array([0.0, 0.0, G]))
    assert not est.initialized and est.invalid_count == 1
    np.testing.assert_array_equal(q, [1.0, 0.0, 0.0, 0.0])
    est.update(np.zeros(3), np.zeros(3))  # no direction to initialize from: invalid too
    assert not est.initialized and est.invalid_count == 2
    est.update(np.array([0.1, 0.0, 0.0]), np.array([0.0, 1.0, G]))
    assert est.initialized
    held = est.quaternion
    bias = est.gyro_bias
    for gyro, accel in (
        ([np.inf, 0.0, 0.0], [0.0, 0.0, G]),
        ([0.0, 0.0, 0.0], [0.0, np.nan, G]),
        ([np.nan] * 3, [np.nan] * 3),
    ):
        np.testing.assert_array_equal(est.update(np.array(gyro), np.array(accel)), held)
        np.testing.assert_array_equal(est.gyro_bias, bias)
    assert est.invalid_count == 5
    for stage in (GravityKalmanFilter(DT), QuaternionEKF(DT)):
        if isinstance(stage, GravityKalmanFilter):
            stage.update([0.0, np.nan, 0.0], [0.0, 0.0, G])
        else:
            stage.predict([0.0, np.nan, 0.0])
            stage.correct([0.0, 0.0, np.inf], np.eye(3))
        assert stage.invalid_count >= 1 and not stage.valid


def test_bad_input_samples_are_counted_and_outputs_stay_finite() -> None:
    """5 % of the samples carry a NaN or an inf: counted, outputs finite, accuracy degraded.

    A skipped sample holds the whole state, as the robustness rule asks: the rotation of that
    period is lost. At a 5 % drop rate that acts as a 5 % gyro scale-factor error, i.e. an
    extra rate error of 0.05 * |w| (|w| up to ~1.5 rad/s here) that stage 1 corrects with
    tau_1 = 1 s: up to 0.05 * 1.5 rad/s * 1 s = 4.3 deg on top of the clean error in the
    worst case, ~1.5 deg for the typical 0.5 rad/s. Bound: 3.5 + 1.5 = 5 deg.
    """
    rng = np.random.default_rng(5)
    true_q, gyro, accel, _ = imu_trajectory(rng, duration=3.0)
    n = len(gyro)
    bad = rng.random(n) < 0.05
    which = rng.integers(0, 6, n)
    values = np.array([np.nan, np.inf, -np.inf])[rng.integers(0, 3, n)]
    for k in np.flatnonzero(bad):
        (gyro if which[k] < 3 else accel)[k, which[k] % 3] = values[k]
    est = AttitudeEstimator.from_config(AttitudeConfig())
    quats, rpy = run_estimator(est, gyro, accel)
    assert est.invalid_count == int(np.count_nonzero(bad))
    assert np.all(np.isfinite(quats)) and np.all(np.isfinite(rpy))
    assert np.all(np.isfinite(est.gyro_bias)) and np.all(np.isfinite(est.gravity_in_imu))
    true_rpy = np.array([roll_pitch_yaw_from_quaternion(q) for q in true_q])
    err = _angle_error_deg(rpy[:, :2], true_rpy[:, :2])[round(1.0 / DT) :]
    assert np.max(np.abs(err)) < 5.0


# --------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------


def test_from_config_passes_the_settings() -> None:
    cfg = AttitudeConfig(dt=0.002, gravity=9.8, gravity_measurement_std=0.5)
    est = AttitudeEstimator.from_config(cfg)
    est.update(np.zeros(3), np.array([0.0, 0.0, 9.8]))
    np.testing.assert_allclose(est.gravity_in_imu, [0.0, 0.0, -9.8], atol=1e-15)
    assert QuaternionEKF.from_config(cfg).P[3, 3] == pytest.approx(cfg.gyro_bias_initial_std**2)


def test_attitude_config_validation() -> None:
    with pytest.raises(FieldError) as info:
        AttitudeConfig(imu_quaternion_in_base=(1.0, 0.1, 0.0, 0.0))
    assert info.value.key == "imu_quaternion_in_base"
    with pytest.raises(FieldError) as info:
        AttitudeConfig(accel_gate=10.0)
    assert info.value.key == "accel_gate"
    with pytest.raises(FieldError):
        AttitudeConfig(gyro_noise_density=-1.0)
