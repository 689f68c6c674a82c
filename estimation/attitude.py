r"""Base attitude from inertial sensors: two sequential estimators (paper, section 4.3.1).

Hashlamon et al. 2015, section 4.3.1 and Eq. 14, after the authors' sequential estimator
(the paper's reference 38): a Kalman filter estimates the gravity vector in the IMU frame from
the accelerometer, and an extended Kalman filter on the attitude quaternion uses that
estimate and the rate gyro.

Conventions: quaternions are Hamilton, stored (w, x, y, z), and ``q`` is the attitude of the
IMU frame in the world frame, :math:`A_I^w = R(q)`: :math:`v^w = R(q) v^I`. The world z axis
points up, gravity is :math:`g^w = [0, 0, -g]`, and an accelerometer measures the specific
force :math:`f^I = A_I^{wT} (\dot v^w - g^w)` (at rest, :math:`+g` along the IMU's up).
Angular velocities are in the IMU frame (rad/s). Noise densities: a white noise of density
N sampled every ``dt`` has the per-sample standard deviation :math:`N/\sqrt{dt}`.

Stage 1, :class:`GravityKalmanFilter`, a linear (time-varying) Kalman filter on
:math:`g^I = A_I^{wT} g^w`, the gravity vector in the IMU frame (m/s^2). A world-fixed vector
seen from the rotating IMU obeys :math:`\dot g^I = -\omega^I \times g^I`, discretized exactly
for a constant rate over a sample:

.. math::
    g^I_k = \exp(-[\omega^I_k T]_\times)\, g^I_{k-1} + w_k, \qquad
    f^I_k = -g^I_k + v_k,

with :math:`\mathrm{Cov}(w_k) = (N_\omega^2 + N_t^2)\,T\,(|g^I|^2 I - g^I g^{IT})` (gyro
noise, plus :math:`N_t` for the gyro errors this stage does not model: bias, scale factor)
and :math:`\mathrm{Cov}(v_k) = \sigma^2 I`, :math:`\sigma^2 = (N_a^2 + N_{lin}^2)/T +
(\kappa\,||f| - g|)^2`: the accelerometer noise, the body's linear acceleration (a
disturbance the filter cannot separate from gravity, modeled as white), and an inflation
that grows when the reading's norm departs from g (dynamic motion). Beyond ``accel_gate``
the correction is skipped. Only the part of the linear acceleration that changes the norm
is detected: a lateral acceleration at constant norm still tilts the estimate, low-pass
filtered with the stage's time constant
:math:`\tau_1 \approx \sqrt{N_a^2 + N_{lin}^2} / (g \sqrt{N_\omega^2 + N_t^2})` (about 1 s
with the defaults). A gyro bias :math:`\beta` leaves a tilt lag of about
:math:`|\beta_\perp| \tau_1` rad (1.1 deg for 0.02 rad/s): with the paper's sequential
structure, stage 2's bias estimate does not reach stage 1 (feeding it back closes a loop
that diverged in simulation).

Stage 2, :class:`QuaternionEKF`, a multiplicative (error-state) EKF on the quaternion and the
gyro bias :math:`b` (rad/s): nominal :math:`q_k = q_{k-1} \otimes \exp((\omega_k - b) T / 2)`,
error :math:`q_{true} = q \otimes \exp(\delta\theta / 2)`, state error
:math:`[\delta\theta, \delta b]` (6), error dynamics
:math:`\Phi = [[\exp(-[(\omega - b) T]_\times), -T I], [0, I]]`, measurement the stage-1
estimate :math:`\hat g^I = R(q)^T g^w + v` with :math:`H = [[R^T g^w]_\times, 0]` and
:math:`\mathrm{Cov}(v) = P_1 + \sigma_2^2 I` (stage 1's covariance, plus a floor because its
errors are correlated in time). The 3-parameter error keeps the covariance full rank and the
quaternion unit norm (it is renormalized after every step), which an additive EKF on the
four quaternion components would not.

Yaw is unobservable: gravity fixes roll and pitch only. By default (``tilt_only``) the
stage-2 gain is projected on the plane normal to the vertical, for the attitude and the bias
errors, and the covariance is updated in Joseph form for that gain: the heading is then
exactly the integrated rate gyro minus the bias estimate, and drifts with the vertical bias
component. Without the projection, the stage-1 errors (correlated with the motion) leak
through the weak observability of the vertical bias at small tilts and made the heading
drift far faster than the raw gyro in simulation.

Eq. 14, :func:`base_rotation_from_imu`: :math:`A_b = A_I^w A_b^I`, with
:math:`A_b^I = A_I^{bT}` the fixed IMU mounting.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from estimation.state_config import AttitudeConfig

__all__ = [
    "AttitudeEstimator",
    "GravityKalmanFilter",
    "QuaternionEKF",
    "base_rotation_from_imu",
    "quaternion_from_roll_pitch_yaw",
    "quaternion_multiply",
    "quaternion_to_rotation_matrix",
    "roll_pitch_yaw_from_quaternion",
    "roll_pitch_yaw_from_rotation_matrix",
]

FloatArray = npt.NDArray[np.float64]
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

_isfinite = math.isfinite
_sqrt = math.sqrt
_sin = math.sin
_cos = math.cos


# --------------------------------------------------------------------------------------------
# Rotation helpers (pure Python floats: cheaper than numpy for 3- and 4-vectors)
# --------------------------------------------------------------------------------------------


def _quat_mul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def _quat_exp(rx: float, ry: float, rz: float) -> Quat:
    """The unit quaternion of the rotation vector (rx, ry, rz) (rad)."""
    angle = _sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-8:
        # Taylor expansion: sin(a/2)/a = 1/2 - a^2/48.
        s = 0.5 - angle * angle / 48.0
        return (1.0 - angle * angle / 8.0, rx * s, ry * s, rz * s)
    half = 0.5 * angle
    s = _sin(half) / angle
    return (_cos(half), rx * s, ry * s, rz * s)


def _quat_normalize(q: Quat) -> Quat:
    w, x, y, z = q
    n = _sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:  # canonical hemisphere, w >= 0
        n = -n
    return (w / n, x / n, y / n, z / n)


def _rot_transposed(rx: float, ry: float, rz: float) -> tuple[Vec3, Vec3, Vec3]:
    """:math:`\\exp(-[r]_\\times)`, the transpose of the rotation of vector r (Rodrigues)."""
    angle2 = rx * rx + ry * ry + rz * rz
    if angle2 < 1e-12:
        a = 1.0 - angle2 / 6.0
        b = 0.5 - angle2 / 24.0
    else:
        angle = _sqrt(angle2)
        a = _sin(angle) / angle
        b = (1.0 - _cos(angle)) / angle2
    # R = I + a [r]x + b [r]x^2; its transpose is I - a [r]x + b [r]x^2.
    xx, yy, zz = rx * rx, ry * ry, rz * rz
    xy, xz, yz = rx * ry, rx * rz, ry * rz
    return (
        (1.0 - b * (yy + zz), a * rz + b * xy, -a * ry + b * xz),
        (-a * rz + b * xy, 1.0 - b * (xx + zz), a * rx + b * yz),
        (a * ry + b * xz, -a * rx + b * yz, 1.0 - b * (xx + yy)),
    )


def _rot_from_quat(q: Quat) -> tuple[Vec3, Vec3, Vec3]:
    w, x, y, z = q
    return (
        (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)),
        (2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)),
        (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)),
    )


def _quat_from_rpy(roll: float, pitch: float, yaw: float) -> Quat:
    cr, sr = _cos(0.5 * roll), _sin(0.5 * roll)
    cp, sp = _cos(0.5 * pitch), _sin(0.5 * pitch)
    cy, sy = _cos(0.5 * yaw), _sin(0.5 * yaw)
    return _quat_normalize(
        (
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        )
    )


def _rpy_from_rot(m: tuple[Vec3, Vec3, Vec3]) -> Vec3:
    s = -m[2][0]
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    return (math.atan2(m[2][1], m[2][2]), math.asin(s), math.atan2(m[1][0], m[0][0]))


def _inv_spd3(m: list[list[float]]) -> tuple[Vec3, Vec3, Vec3] | None:
    """Inverse of a symmetric 3x3 matrix by cofactors, None if singular or not finite."""
    (a, b, c), (_, d, e), (_, _, f) = m
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    if not (_isfinite(det) and det > 1e-12 * a * d * f and a > 0.0 and d > 0.0 and f > 0.0):
        return None
    inv = 1.0 / det
    c11 = (a * f - c * c) * inv
    c12 = (b * c - a * e) * inv
    c22 = (a * d - b * b) * inv
    c00 *= inv
    c01 *= inv
    c02 *= inv
    return ((c00, c01, c02), (c01, c11, c12), (c02, c12, c22))


def _as_quat(name: str, value: npt.ArrayLike) -> Quat:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 4 finite numbers (w, x, y, z), got {value!r}")
    w, x, y, z = arr.tolist()
    if not _sqrt(w * w + x * x + y * y + z * z) > 1e-9:
        raise ValueError(f"{name} must not be zero, got {value!r}")
    return _quat_normalize((w, x, y, z))


def quaternion_multiply(q1: npt.ArrayLike, q2: npt.ArrayLike) -> FloatArray:
    """Hamilton product ``q1 * q2`` of quaternions (w, x, y, z)."""
    a = np.asarray(q1, dtype=np.float64).tolist()
    b = np.asarray(q2, dtype=np.float64).tolist()
    if len(a) != 4 or len(b) != 4:
        raise ValueError("quaternions must have 4 items (w, x, y, z)")
    return np.array(_quat_mul((a[0], a[1], a[2], a[3]), (b[0], b[1], b[2], b[3])))


def quaternion_to_rotation_matrix(q: npt.ArrayLike) -> FloatArray:
    """The rotation matrix of a quaternion (w, x, y, z) (normalized first)."""
    return np.array(_rot_from_quat(_as_quat("q", q)))


def quaternion_from_roll_pitch_yaw(roll: float, pitch: float, yaw: float) -> FloatArray:
    """Quaternion (w, x, y, z) of ``Rz(yaw) Ry(pitch) Rx(roll)`` (ZYX Euler angles, rad)."""
    return np.array(_quat_from_rpy(roll, pitch, yaw))


def roll_pitch_yaw_from_rotation_matrix(rot: npt.ArrayLike) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) in rad of ``rot = Rz(yaw) Ry(pitch) Rx(roll)``.

    Roll and pitch depend only on the last row of ``rot`` (the world vertical in the rotated
    frame), so they are independent of the yaw.
    """
    m = np.asarray(rot, dtype=np.float64)
    if m.shape != (3, 3):
        raise ValueError(f"rot must have shape (3, 3), got {m.shape}")
    r = m.tolist()
    return _rpy_from_rot(((r[0][0], r[0][1], r[0][2]), (r[1][0], r[1][1], r[1][2]),
                          (r[2][0], r[2][1], r[2][2])))  # fmt: skip


def roll_pitch_yaw_from_quaternion(q: npt.ArrayLike) -> tuple[float, float, float]:
    """ZYX Euler angles (roll, pitch, yaw) in rad of a quaternion (w, x, y, z)."""
    return _rpy_from_rot(_rot_from_quat(_as_quat("q", q)))


def base_rotation_from_imu(
    rot_imu_in_world: npt.ArrayLike, rot_imu_in_base: npt.ArrayLike
) -> FloatArray:
    r"""Eq. 14: :math:`A_b = A_I^w A_b^I = A_I^w (A_I^b)^T`.

    Args:
        rot_imu_in_world: :math:`A_I^w`, rotation world <- IMU, shape (3, 3).
        rot_imu_in_base: :math:`A_I^b`, the fixed IMU mounting, rotation base <- IMU.

    Returns:
        :math:`A_b`, rotation world <- base, shape (3, 3).
    """
    a_iw = np.asarray(rot_imu_in_world, dtype=np.float64)
    a_ib = np.asarray(rot_imu_in_base, dtype=np.float64)
    if a_iw.shape != (3, 3) or a_ib.shape != (3, 3):
        raise ValueError(f"rotations must have shape (3, 3), got {a_iw.shape}, {a_ib.shape}")
    return a_iw @ a_ib.T


def _vec3_or_none(value: npt.ArrayLike) -> Vec3 | None:
    """Three finite floats, or None if a value is not finite (shape errors raise)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,):
        raise ValueError(f"expected 3 items, got shape {arr.shape}")
    x, y, z = arr.tolist()
    if _isfinite(x) and _isfinite(y) and _isfinite(z):
        return (x, y, z)
    return None


# --------------------------------------------------------------------------------------------
# Stage 1: gravity Kalman filter
# --------------------------------------------------------------------------------------------


class GravityKalmanFilter:
    r"""Stage 1: linear Kalman filter on the gravity vector in the IMU frame (module notes).

    Args:
        dt: Sampling period T (s).
        gravity: g (m/s^2).
        gyro_noise_density: :math:`N_\omega` (rad/s/sqrt(Hz)).
        tilt_rate_noise_density: :math:`N_t` (rad/s/sqrt(Hz)), extra rate noise for the
            gyro errors stage 1 does not model (bias, scale factor).
        accel_noise_density: :math:`N_a` (m/s^2/sqrt(Hz)).
        linear_accel_density: :math:`N_{lin}` (m/s^2/sqrt(Hz)), the body's linear
            acceleration seen as white accelerometer noise.
        accel_inflation_gain: :math:`\kappa` (1): the accelerometer std grows by
            :math:`\kappa\,||f| - g|`.
        accel_gate: :math:`||f| - g|` (m/s^2) above which the correction is skipped.
        initial_std: Initial std of each component of :math:`g^I` (m/s^2).

    Attributes:
        accel_used: Whether the last sample corrected the estimate (inside the gate).
        valid: Whether the last sample was finite.
        invalid_count: Number of skipped non-finite samples.
        singular_count: Number of corrections skipped for a singular innovation covariance.
        initialized: Whether an accelerometer sample has set the initial estimate.
    """

    __slots__ = (
        "_P",
        "_dt",
        "_g",
        "_g_out",
        "_gate",
        "_gravity",
        "_gs",
        "_initial_var",
        "_kappa2",
        "_ps",
        "_q_scale",
        "_r_base",
        "accel_used",
        "initialized",
        "invalid_count",
        "singular_count",
        "valid",
    )

    def __init__(
        self,
        dt: float,
        gravity: float = 9.81,
        gyro_noise_density: float = 5e-4,
        tilt_rate_noise_density: float = 3e-3,
        accel_noise_density: float = 3e-3,
        linear_accel_density: float = 0.03,
        accel_inflation_gain: float = 3.0,
        accel_gate: float = 4.0,
        initial_std: float = 0.5,
    ) -> None:
        for name, value in (("dt", dt), ("gravity", gravity), ("accel_gate", accel_gate)):
            if not (_isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        for name, value in (
            ("gyro_noise_density", gyro_noise_density),
            ("tilt_rate_noise_density", tilt_rate_noise_density),
            ("accel_noise_density", accel_noise_density),
            ("linear_accel_density", linear_accel_density),
            ("accel_inflation_gain", accel_inflation_gain),
            ("initial_std", initial_std),
        ):
            if not (_isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        self._dt = float(dt)
        self._gravity = float(gravity)
        self._q_scale = (gyro_noise_density**2 + tilt_rate_noise_density**2) * self._dt
        self._r_base = (accel_noise_density**2 + linear_accel_density**2) / self._dt
        if not self._r_base > 0.0:
            raise ValueError("accel_noise_density and linear_accel_density must not both be 0")
        self._kappa2 = accel_inflation_gain**2
        self._gate = float(accel_gate)
        self._initial_var = float(initial_std) ** 2
        self._g = np.zeros(3)
        self._g_out = self._g.view()
        self._g_out.flags.writeable = False
        self._P = np.zeros((3, 3))
        self._gs: Vec3 = (0.0, 0.0, -self._gravity)
        self._ps = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.reset()

    @classmethod
    def from_config(cls, cfg: AttitudeConfig) -> GravityKalmanFilter:
        """Build from the ``[attitude]`` configuration section."""
        return cls(
            dt=cfg.dt,
            gravity=cfg.gravity,
            gyro_noise_density=cfg.gyro_noise_density,
            tilt_rate_noise_density=cfg.tilt_rate_noise_density,
            accel_noise_density=cfg.accel_noise_density,
            linear_accel_density=cfg.linear_accel_density,
            accel_inflation_gain=cfg.accel_inflation_gain,
            accel_gate=cfg.accel_gate,
            initial_std=cfg.gravity * cfg.initial_tilt_std,
        )

    def reset(self) -> None:
        """Uninitialized: the next accelerometer sample sets the estimate."""
        v = self._initial_var
        self._set((0.0, 0.0, -self._gravity), (v, 0.0, 0.0, v, 0.0, v))
        self.accel_used = False
        self.initialized = False
        self.valid = True
        self.invalid_count = 0
        self.singular_count = 0

    @property
    def gravity_in_imu(self) -> FloatArray:
        """A copy of the gravity estimate :math:`\\hat g^I` (m/s^2)."""
        return self._g.copy()

    @property
    def gravity_view(self) -> FloatArray:
        """The live estimate :math:`\\hat g^I`, read-only, overwritten by each update."""
        return self._g_out

    @property
    def P(self) -> FloatArray:
        """A copy of the covariance of :math:`\\hat g^I` ((m/s^2)^2)."""
        return self._P.copy()

    @property
    def P_view(self) -> FloatArray:
        """The live covariance, read-only use: overwritten by each update."""
        return self._P

    def initialize(self, accel_in_imu: npt.ArrayLike) -> bool:
        """Set :math:`\\hat g^I = -g f / |f|` from one reading; False if it has no direction."""
        f = _vec3_or_none(accel_in_imu)
        if f is None:
            return False
        fx, fy, fz = f
        n = _sqrt(fx * fx + fy * fy + fz * fz)
        if not (_isfinite(n) and n > 1e-6 * self._gravity):
            return False
        s = -self._gravity / n
        v = self._initial_var
        self._set((fx * s, fy * s, fz * s), (v, 0.0, 0.0, v, 0.0, v))
        self.initialized = True
        return True

    def update(self, omega_in_imu: npt.ArrayLike, accel_in_imu: npt.ArrayLike) -> FloatArray:
        """Propagate with the rate gyro, correct with the accelerometer.

        Args:
            omega_in_imu: Angular velocity of the IMU, IMU frame (rad/s) (bias-corrected if
                available).
            accel_in_imu: Accelerometer reading (specific force), IMU frame (m/s^2).

        Returns:
            :math:`\\hat g^I` (m/s^2), a read-only view overwritten by the next update. The
            first valid sample initializes it from the accelerometer.
        """
        w = _vec3_or_none(omega_in_imu)
        f = _vec3_or_none(accel_in_imu)
        if w is None or f is None:
            self.valid = False
            self.invalid_count += 1
            return self._g_out
        self.valid = True
        self._step(w, f)
        return self._g_out

    def _step(self, w: Vec3, f: Vec3) -> None:
        """One update with finite inputs (the caller checked them).

        Written with Python floats on the 6 entries of the symmetric covariance: for 3x3
        matrices this is several times faster than numpy calls.
        """
        if not self.initialized:
            self.accel_used = self.initialize(f)
            return
        dt = self._dt
        (f00, f01, f02), (f10, f11, f12), (f20, f21, f22) = _rot_transposed(
            w[0] * dt, w[1] * dt, w[2] * dt
        )
        hx, hy, hz = self._gs
        # Prediction: g^- = F g.
        gx = f00 * hx + f01 * hy + f02 * hz
        gy = f10 * hx + f11 * hy + f12 * hz
        gz = f20 * hx + f21 * hy + f22 * hz
        # P^- = F P F^T + Q(g^-), Q = q (|g|^2 I - g g^T).
        p00, p01, p02, p11, p12, p22 = self._ps
        a00 = f00 * p00 + f01 * p01 + f02 * p02
        a01 = f00 * p01 + f01 * p11 + f02 * p12
        a02 = f00 * p02 + f01 * p12 + f02 * p22
        a10 = f10 * p00 + f11 * p01 + f12 * p02
        a11 = f10 * p01 + f11 * p11 + f12 * p12
        a12 = f10 * p02 + f11 * p12 + f12 * p22
        a20 = f20 * p00 + f21 * p01 + f22 * p02
        a21 = f20 * p01 + f21 * p11 + f22 * p12
        a22 = f20 * p02 + f21 * p12 + f22 * p22
        qs = self._q_scale
        n2 = gx * gx + gy * gy + gz * gz
        m00 = a00 * f00 + a01 * f01 + a02 * f02 + qs * (n2 - gx * gx)
        m01 = a00 * f10 + a01 * f11 + a02 * f12 - qs * gx * gy
        m02 = a00 * f20 + a01 * f21 + a02 * f22 - qs * gx * gz
        m11 = a10 * f10 + a11 * f11 + a12 * f12 + qs * (n2 - gy * gy)
        m12 = a10 * f20 + a11 * f21 + a12 * f22 - qs * gy * gz
        m22 = a20 * f20 + a21 * f21 + a22 * f22 + qs * (n2 - gz * gz)
        # Correction with f = -g + v: innovation y = f + g^-, S = P^- + r I.
        fx, fy, fz = f
        dev = _sqrt(fx * fx + fy * fy + fz * fz) - self._gravity
        s_inv = None
        if abs(dev) <= self._gate:
            r = self._r_base + self._kappa2 * dev * dev
            s_inv = _inv_spd3([[m00 + r, m01, m02], [m01, m11 + r, m12], [m02, m12, m22 + r]])
            if s_inv is None:
                self.singular_count += 1
        if s_inv is None:
            self.accel_used = False
            self._set((gx, gy, gz), (m00, m01, m02, m11, m12, m22))
            return
        self.accel_used = True
        (i00, i01, i02), (_, i11, i12), (_, _, i22) = s_inv
        # M = P^- S^-1 = -K (H = -I).
        k00 = m00 * i00 + m01 * i01 + m02 * i02
        k01 = m00 * i01 + m01 * i11 + m02 * i12
        k02 = m00 * i02 + m01 * i12 + m02 * i22
        k10 = m01 * i00 + m11 * i01 + m12 * i02
        k11 = m01 * i01 + m11 * i11 + m12 * i12
        k12 = m01 * i02 + m11 * i12 + m12 * i22
        k20 = m02 * i00 + m12 * i01 + m22 * i02
        k21 = m02 * i01 + m12 * i11 + m22 * i12
        k22 = m02 * i02 + m12 * i12 + m22 * i22
        yx, yy, yz = fx + gx, fy + gy, fz + gz
        g_new = (
            gx - (k00 * yx + k01 * yy + k02 * yz),
            gy - (k10 * yx + k11 * yy + k12 * yz),
            gz - (k20 * yx + k21 * yy + k22 * yz),
        )
        # P = (I - K H) P^- = P^- - M P^-, symmetrized.
        p_new = (
            m00 - (k00 * m00 + k01 * m01 + k02 * m02),
            m01 - 0.5 * (k00 * m01 + k01 * m11 + k02 * m12 + k10 * m00 + k11 * m01 + k12 * m02),
            m02 - 0.5 * (k00 * m02 + k01 * m12 + k02 * m22 + k20 * m00 + k21 * m01 + k22 * m02),
            m11 - (k10 * m01 + k11 * m11 + k12 * m12),
            m12 - 0.5 * (k10 * m02 + k11 * m12 + k12 * m22 + k20 * m01 + k21 * m11 + k22 * m12),
            m22 - (k20 * m02 + k21 * m12 + k22 * m22),
        )
        self._set(g_new, p_new)

    def _set(self, g: Vec3, p: tuple[float, float, float, float, float, float]) -> None:
        """Store the estimate and its covariance (upper triangle, row by row)."""
        self._gs = g
        self._ps = p
        self._g[:] = g
        p00, p01, p02, p11, p12, p22 = p
        self._P[...] = ((p00, p01, p02), (p01, p11, p12), (p02, p12, p22))


# --------------------------------------------------------------------------------------------
# Stage 2: quaternion EKF with gyro bias
# --------------------------------------------------------------------------------------------


class QuaternionEKF:
    r"""Stage 2: multiplicative EKF on the IMU quaternion and the gyro bias (module notes).

    Args:
        dt: Sampling period T (s).
        gravity: g (m/s^2).
        gyro_noise_density: :math:`N_\omega` (rad/s/sqrt(Hz)).
        gyro_bias_random_walk: Bias random walk density (rad/s^2/sqrt(Hz)).
        gyro_bias_initial_std: Initial bias std (rad/s).
        initial_tilt_std: Initial roll and pitch std (rad).
        initial_yaw_std: Initial yaw std (rad).
        tilt_only: Project the correction on the horizontal plane (module notes), so that
            the gravity measurement changes neither the yaw nor the vertical bias.

    Attributes:
        valid: Whether the last call had finite inputs.
        invalid_count: Number of skipped non-finite calls.
        singular_count: Number of corrections skipped for a singular innovation covariance.
    """

    __slots__ = (
        "_H",
        "_IKH",
        "_K",
        "_K63",
        "_K_blocks",
        "_P",
        "_P0",
        "_PHt",
        "_Phi",
        "_PhiP",
        "_Pi",
        "_Q",
        "_S",
        "_S_inv",
        "_b",
        "_b_out",
        "_dt",
        "_dx",
        "_eye6",
        "_g_world_z",
        "_q",
        "_q_out",
        "_tilt_only",
        "_tmp66",
        "_y",
        "invalid_count",
        "singular_count",
        "valid",
    )

    def __init__(
        self,
        dt: float,
        gravity: float = 9.81,
        gyro_noise_density: float = 5e-4,
        gyro_bias_random_walk: float = 1e-4,
        gyro_bias_initial_std: float = 0.03,
        initial_tilt_std: float = 0.05,
        initial_yaw_std: float = 0.01,
        tilt_only: bool = True,
    ) -> None:
        for name, value in (("dt", dt), ("gravity", gravity)):
            if not (_isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        for name, value in (
            ("gyro_noise_density", gyro_noise_density),
            ("gyro_bias_random_walk", gyro_bias_random_walk),
            ("gyro_bias_initial_std", gyro_bias_initial_std),
            ("initial_tilt_std", initial_tilt_std),
            ("initial_yaw_std", initial_yaw_std),
        ):
            if not (_isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        self._dt = float(dt)
        self._g_world_z = -float(gravity)
        self._q = np.array([1.0, 0.0, 0.0, 0.0])
        self._q_out = self._q.view()
        self._q_out.flags.writeable = False
        self._b = np.zeros(3)
        self._b_out = self._b.view()
        self._b_out.flags.writeable = False
        self._P0 = np.diag(
            [
                initial_tilt_std**2,
                initial_tilt_std**2,
                initial_yaw_std**2,
                gyro_bias_initial_std**2,
                gyro_bias_initial_std**2,
                gyro_bias_initial_std**2,
            ]
        )
        self._P = self._P0.copy()
        self._Q = np.diag(
            [gyro_noise_density**2 * self._dt] * 3 + [gyro_bias_random_walk**2 * self._dt] * 3
        )
        self._Phi = np.eye(6)
        self._Phi[0:3, 3:6] = -self._dt * np.eye(3)
        self._PhiP = np.zeros((6, 6))
        self._tmp66 = np.zeros((6, 6))
        self._H = np.zeros((3, 6))
        self._PHt = np.zeros((6, 3))
        self._S = np.zeros((3, 3))
        self._S_inv = np.zeros((3, 3))
        self._K = np.zeros((6, 3))
        self._K_blocks = self._K.reshape(2, 3, 3)
        self._y = np.zeros(3)
        self._dx = np.zeros(6)
        self._tilt_only = bool(tilt_only)
        self._Pi = np.zeros((3, 3))
        self._K63 = np.zeros((6, 3))
        self._IKH = np.zeros((6, 6))
        self._eye6 = np.eye(6)
        self.valid = True
        self.invalid_count = 0
        self.singular_count = 0

    @classmethod
    def from_config(cls, cfg: AttitudeConfig) -> QuaternionEKF:
        """Build from the ``[attitude]`` configuration section."""
        return cls(
            dt=cfg.dt,
            gravity=cfg.gravity,
            gyro_noise_density=cfg.gyro_noise_density,
            gyro_bias_random_walk=cfg.gyro_bias_random_walk,
            gyro_bias_initial_std=cfg.gyro_bias_initial_std,
            initial_tilt_std=cfg.initial_tilt_std,
            initial_yaw_std=cfg.initial_yaw_std,
            tilt_only=cfg.tilt_only_correction,
        )

    def reset(self) -> None:
        """Identity attitude, zero bias, initial covariance, zero counters."""
        self._q[:] = (1.0, 0.0, 0.0, 0.0)
        self._b.fill(0.0)
        np.copyto(self._P, self._P0)
        self.valid = True
        self.invalid_count = 0
        self.singular_count = 0

    def initialize(self, quaternion: npt.ArrayLike, gyro_bias: npt.ArrayLike | None = None) -> None:
        """Set the attitude (and bias) and restore the initial covariance."""
        self._q[:] = _as_quat("quaternion", quaternion)
        if gyro_bias is not None:
            b = _vec3_or_none(gyro_bias)
            if b is None:
                raise ValueError(f"gyro_bias must be finite, got {gyro_bias!r}")
            self._b[:] = b
        np.copyto(self._P, self._P0)

    @property
    def quaternion(self) -> FloatArray:
        """A copy of :math:`q` (w, x, y, z), world <- IMU, unit norm."""
        return self._q.copy()

    @property
    def quaternion_view(self) -> FloatArray:
        """The live quaternion, read-only, overwritten by each update."""
        return self._q_out

    @property
    def gyro_bias(self) -> FloatArray:
        """A copy of the gyro bias estimate, IMU frame (rad/s)."""
        return self._b.copy()

    @property
    def gyro_bias_view(self) -> FloatArray:
        """The live gyro bias estimate, read-only."""
        return self._b_out

    @property
    def P(self) -> FloatArray:
        """A copy of the error covariance of :math:`[\\delta\\theta, \\delta b]`, (6, 6)."""
        return self._P.copy()

    @property
    def rotation_matrix(self) -> FloatArray:
        """:math:`A_I^w = R(q)`, rotation world <- IMU, shape (3, 3)."""
        q = self._q.tolist()
        return np.array(_rot_from_quat((q[0], q[1], q[2], q[3])))

    def predict(self, gyro_in_imu: npt.ArrayLike) -> FloatArray:
        """Propagate with one rate gyro sample (rad/s, IMU frame); returns the quaternion view.

        A non-finite sample is skipped and counted.
        """
        w = _vec3_or_none(gyro_in_imu)
        if w is None:
            self.valid = False
            self.invalid_count += 1
            return self._q_out
        self.valid = True
        self._predict(w)
        return self._q_out

    def _predict(self, w: Vec3) -> None:
        dt = self._dt
        bx, by, bz = self._b.tolist()
        rx, ry, rz = (w[0] - bx) * dt, (w[1] - by) * dt, (w[2] - bz) * dt
        q = self._q.tolist()
        self._q[:] = _quat_normalize(_quat_mul((q[0], q[1], q[2], q[3]), _quat_exp(rx, ry, rz)))
        # Error dynamics: d(dtheta)/dt = -[w]x dtheta - db; discrete Phi = [[R^T, -T I], [0, I]].
        Phi = self._Phi
        Phi[0:3, 0:3] = _rot_transposed(rx, ry, rz)
        np.matmul(Phi, self._P, out=self._PhiP)
        np.matmul(self._PhiP, Phi.T, out=self._tmp66)
        np.add(self._tmp66, self._Q, out=self._P)

    def correct(self, gravity_in_imu: npt.ArrayLike, cov: npt.ArrayLike) -> FloatArray:
        """Correct with a measured gravity vector in the IMU frame (m/s^2).

        Args:
            gravity_in_imu: Measured :math:`g^I` (stage 1's estimate), shape (3,).
            cov: Its covariance ((m/s^2)^2), shape (3, 3), symmetric positive definite.

        Returns:
            The quaternion view. Non-finite inputs are skipped and counted.
        """
        z = _vec3_or_none(gravity_in_imu)
        c = np.asarray(cov, dtype=np.float64)
        if c.shape != (3, 3):
            raise ValueError(f"cov must have shape (3, 3), got {c.shape}")
        if z is None or not np.all(np.isfinite(c)):
            self.valid = False
            self.invalid_count += 1
            return self._q_out
        self.valid = True
        self._correct(z, c)
        return self._q_out

    def _correct(self, z: Vec3, cov: FloatArray) -> None:
        qw, qx, qy, qz = self._q.tolist()
        b0, b1, b2 = self._b.tolist()
        # h = R^T g^w = g_z * (third row of R).
        gz = self._g_world_z
        hx = gz * 2.0 * (qx * qz - qw * qy)
        hy = gz * 2.0 * (qy * qz + qw * qx)
        hz = gz * (1.0 - 2.0 * (qx * qx + qy * qy))
        H = self._H
        H[:, 0:3] = ((0.0, -hz, hy), (hz, 0.0, -hx), (-hy, hx, 0.0))  # [h]x
        P = self._P
        PHt = self._PHt
        np.matmul(P, H.T, out=PHt)
        S = self._S
        np.matmul(H, PHt, out=S)
        S += cov
        m = S.tolist()
        s_inv = _inv_spd3(
            [
                [m[0][0], 0.5 * (m[0][1] + m[1][0]), 0.5 * (m[0][2] + m[2][0])],
                [0.0, m[1][1], 0.5 * (m[1][2] + m[2][1])],
                [0.0, 0.0, m[2][2]],
            ]
        )
        if s_inv is None:
            self.singular_count += 1
            return
        Si = self._S_inv
        Si[...] = s_inv
        K = self._K
        np.matmul(PHt, Si, out=K)
        tmp = self._tmp66
        if self._tilt_only:
            # K' = blockdiag(I - u u^T, I - u u^T) K, u the vertical in the IMU frame: the
            # correction changes neither the heading nor the vertical bias component.
            n2 = hx * hx + hy * hy + hz * hz
            ux, uy, uz = hx, hy, hz
            Pi = self._Pi
            Pi[...] = (
                (1.0 - ux * ux / n2, -ux * uy / n2, -ux * uz / n2),
                (-ux * uy / n2, 1.0 - uy * uy / n2, -uy * uz / n2),
                (-ux * uz / n2, -uy * uz / n2, 1.0 - uz * uz / n2),
            )
            K_blocks = self._K_blocks  # K as (2, 3, 3): attitude rows, bias rows
            np.matmul(Pi, K_blocks, out=K_blocks)
        y = self._y
        y[:] = (z[0] - hx, z[1] - hy, z[2] - hz)
        dx = np.matmul(K, y, out=self._dx).tolist()
        # Reset: q <- q * exp(dtheta / 2), b <- b + db.
        self._q[:] = _quat_normalize(_quat_mul((qw, qx, qy, qz), _quat_exp(dx[0], dx[1], dx[2])))
        b = self._b
        b[:] = (b0 + dx[3], b1 + dx[4], b2 + dx[5])
        if self._tilt_only:
            # Joseph form, valid for the projected (suboptimal) gain:
            # P = (I - K H) P (I - K H)^T + K R K^T.
            ikh = self._IKH
            np.matmul(K, H, out=ikh)
            np.subtract(self._eye6, ikh, out=ikh)
            np.matmul(ikh, P, out=tmp)
            np.matmul(tmp, ikh.T, out=P)
            KR = self._K63
            np.matmul(K, cov, out=KR)
            np.matmul(KR, K.T, out=tmp)
            P += tmp
        else:
            # P = (I - K H) P = P - K (H P), H P = (P H^T)^T.
            np.matmul(K, PHt.T, out=tmp)
            np.subtract(P, tmp, out=P)
        np.add(P, P.T, out=tmp)
        np.multiply(tmp, 0.5, out=P)


# --------------------------------------------------------------------------------------------
# The two stages together
# --------------------------------------------------------------------------------------------


class AttitudeEstimator:
    r"""IMU attitude (section 4.3.1) and base attitude (Eq. 14) from gyro and accelerometer.

    Per sample: stage 1 propagates the gravity estimate with the raw rate gyro and corrects it
    with the accelerometer; stage 2 propagates the quaternion with the rate gyro minus its
    bias estimate and corrects it with stage 1's estimate. (Feeding stage 2's bias back into
    stage 1 closes a loop through the unobservable vertical bias; in simulation it diverged,
    so the stages stay sequential, as in the paper.)
    The first valid sample initializes the attitude from the accelerometer, yaw = 0.

    A sample with a non-finite value is skipped (everything held, ``invalid_count``
    incremented); outputs are never NaN. Yaw is the integrated gyro (unobservable, it drifts).

    Args:
        gravity_filter: Stage 1.
        ekf: Stage 2.
        gravity_measurement_std: :math:`\sigma_2` (m/s^2), added to stage 1's covariance to
            form stage 2's measurement noise.
        imu_quaternion_in_base: :math:`A_I^b` as a quaternion (w, x, y, z), for Eq. 14.

    Attributes:
        gravity_filter, ekf: The two stages.
        invalid_count: Number of skipped samples.
        samples: Number of samples so far.
    """

    __slots__ = (
        "_cov",
        "_rot_base_in_imu",
        "_sigma2_sq",
        "ekf",
        "gravity_filter",
        "invalid_count",
        "samples",
    )

    def __init__(
        self,
        gravity_filter: GravityKalmanFilter,
        ekf: QuaternionEKF,
        gravity_measurement_std: float = 0.3,
        imu_quaternion_in_base: npt.ArrayLike = (1.0, 0.0, 0.0, 0.0),
    ) -> None:
        if not (_isfinite(gravity_measurement_std) and gravity_measurement_std > 0.0):
            raise ValueError(
                f"gravity_measurement_std must be a finite number > 0, got "
                f"{gravity_measurement_std!r}"
            )
        self.gravity_filter = gravity_filter
        self.ekf = ekf
        self._sigma2_sq = float(gravity_measurement_std) ** 2
        q_ib = _as_quat("imu_quaternion_in_base", imu_quaternion_in_base)
        self._rot_base_in_imu = np.array(_rot_from_quat(q_ib)).T  # A_b^I = (A_I^b)^T
        self._cov = np.zeros((3, 3))
        self.invalid_count = 0
        self.samples = 0

    @classmethod
    def from_config(cls, cfg: AttitudeConfig) -> AttitudeEstimator:
        """Build both stages from the ``[attitude]`` configuration section."""
        return cls(
            GravityKalmanFilter.from_config(cfg),
            QuaternionEKF.from_config(cfg),
            gravity_measurement_std=cfg.gravity_measurement_std,
            imu_quaternion_in_base=cfg.imu_quaternion_in_base,
        )

    def reset(self) -> None:
        """Both stages back to uninitialized, counters zeroed."""
        self.gravity_filter.reset()
        self.ekf.reset()
        self.invalid_count = 0
        self.samples = 0

    @property
    def initialized(self) -> bool:
        """Whether a valid sample has initialized the attitude."""
        return self.gravity_filter.initialized

    @property
    def quaternion(self) -> FloatArray:
        """A copy of the IMU quaternion (w, x, y, z), world <- IMU."""
        return self.ekf.quaternion

    @property
    def rotation_matrix(self) -> FloatArray:
        """:math:`A_I^w`, rotation world <- IMU, shape (3, 3)."""
        return self.ekf.rotation_matrix

    @property
    def base_rotation_matrix(self) -> FloatArray:
        """:math:`A_b = A_I^w A_b^I` (Eq. 14), rotation world <- base, shape (3, 3)."""
        return self.ekf.rotation_matrix @ self._rot_base_in_imu

    @property
    def gyro_bias(self) -> FloatArray:
        """A copy of the gyro bias estimate, IMU frame (rad/s)."""
        return self.ekf.gyro_bias

    @property
    def gravity_in_imu(self) -> FloatArray:
        """A copy of stage 1's gravity estimate, IMU frame (m/s^2)."""
        return self.gravity_filter.gravity_in_imu

    def roll_pitch_yaw(self) -> tuple[float, float, float]:
        """ZYX Euler angles of the IMU in the world (rad); yaw is gyro-integrated."""
        q = self.ekf.quaternion_view.tolist()
        return _rpy_from_rot(_rot_from_quat((q[0], q[1], q[2], q[3])))

    def roll_pitch(self) -> tuple[float, float]:
        """Roll and pitch of the IMU (rad), the observable part of the attitude."""
        roll, pitch, _ = self.roll_pitch_yaw()
        return roll, pitch

    def update(self, gyro_in_imu: npt.ArrayLike, accel_in_imu: npt.ArrayLike) -> FloatArray:
        """Process one IMU sample.

        Args:
            gyro_in_imu: Rate gyro, IMU frame (rad/s), shape (3,).
            accel_in_imu: Accelerometer (specific force), IMU frame (m/s^2), shape (3,).

        Returns:
            The quaternion (w, x, y, z), world <- IMU, as a read-only view overwritten by the
            next update (copy it to keep it).

        Raises:
            ValueError: inputs of the wrong shape.
        """
        self.samples += 1
        w = _vec3_or_none(gyro_in_imu)
        f = _vec3_or_none(accel_in_imu)
        stage1 = self.gravity_filter
        ekf = self.ekf
        if w is None or f is None:
            self.invalid_count += 1
            return ekf.quaternion_view
        if not stage1.initialized:
            if not stage1.initialize(f):
                self.invalid_count += 1
                return ekf.quaternion_view
            gx, gy, gz = stage1.gravity_view.tolist()
            # Roll and pitch from the up direction -g in the IMU frame, yaw = 0.
            ekf.initialize(
                _quat_from_rpy(math.atan2(-gy, -gz), math.atan2(gx, _sqrt(gy * gy + gz * gz)), 0.0)
            )
            return ekf.quaternion_view
        stage1._step(w, f)
        ekf._predict(w)
        cov = self._cov
        s2 = self._sigma2_sq
        p00, p01, p02, p11, p12, p22 = stage1._ps
        cov[...] = ((p00 + s2, p01, p02), (p01, p11 + s2, p12), (p02, p12, p22 + s2))
        ekf._correct(stage1._gs, cov)
        return ekf.quaternion_view
