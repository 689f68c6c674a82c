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
the correction is skipped. The estimate starts from the first finite sample whose norm is
within ``initial_accel_tolerance`` of g (the robot at rest: a transient would set a wrong
tilt that stage 1 then takes seconds to correct). Only the part of the linear acceleration
that changes the norm is detected: a lateral acceleration at constant norm still tilts the
estimate, low-pass filtered with the stage's time constant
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
import struct

import numpy as np
import numpy.typing as npt

from slipwalk.estimation.state_config import AttitudeConfig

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
#: A 3x3 matrix, row by row.
Mat3 = tuple[float, float, float, float, float, float, float, float, float]
#: The upper triangle of a symmetric 3x3 matrix, row by row: (m00, m01, m02, m11, m12, m22).
Sym3 = tuple[float, float, float, float, float, float]
#: The covariance of stage 2 by blocks: the upper triangle of P_tt (6), P_tb row by row (9),
#: the upper triangle of P_bb (6).
Cov6 = tuple[float, ...]

_isfinite = math.isfinite
_sqrt = math.sqrt
_sin = math.sin
_cos = math.cos
_ndarray = np.ndarray
_FLOAT64 = np.dtype(np.float64)
# Write n floats into a float64 numpy buffer: half the cost of a slice assignment from a tuple.
_pack7 = struct.Struct("7d").pack_into
_pack12 = struct.Struct("12d").pack_into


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


def _quat_normalize(q: Quat) -> Quat:
    w, x, y, z = q
    n = _sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:  # canonical hemisphere, w >= 0
        n = -n
    return (w / n, x / n, y / n, z / n)


def _quat_times_exp(q: Quat, rx: float, ry: float, rz: float) -> Quat:
    """:math:`q \\otimes \\exp(r / 2)`, normalized to the hemisphere w >= 0.

    r = (rx, ry, rz) is a rotation vector (rad), in the frame of q. The quaternion of r,
    the Hamilton product and the normalization are written out in one function (the filters'
    hot path): :func:`_quat_mul` then :func:`_quat_normalize`, same operations.
    """
    # The unit quaternion (ew, ex, ey, ez) of r.
    angle = _sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-8:
        # Taylor expansion: sin(a/2)/a = 1/2 - a^2/48.
        s = 0.5 - angle * angle / 48.0
        ew = 1.0 - angle * angle / 8.0
    else:
        half = 0.5 * angle
        s = _sin(half) / angle
        ew = _cos(half)
    ex, ey, ez = rx * s, ry * s, rz * s
    aw, ax, ay, az = q
    w = aw * ew - ax * ex - ay * ey - az * ez
    x = aw * ex + ax * ew + ay * ez - az * ey
    y = aw * ey - ax * ez + ay * ew + az * ex
    z = aw * ez + ax * ey - ay * ex + az * ew
    n = _sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return (w / n, x / n, y / n, z / n)


def _rot_transposed(rx: float, ry: float, rz: float) -> Mat3:
    """:math:`\\exp(-[r]_\\times)`, the transpose of the rotation of vector r (Rodrigues).

    Returned row by row as 9 floats (r00, r01, r02, r10, ..., r22).
    """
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
        1.0 - b * (yy + zz), a * rz + b * xy, -a * ry + b * xz,
        -a * rz + b * xy, 1.0 - b * (xx + zz), a * rx + b * yz,
        a * ry + b * xz, -a * rx + b * yz, 1.0 - b * (xx + yy),
    )  # fmt: skip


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


def _inv_spd3(a: float, b: float, c: float, d: float, e: float, f: float) -> Sym3 | None:
    """Inverse of the symmetric 3x3 matrix [[a, b, c], [b, d, e], [c, e, f]] by cofactors.

    Both the argument and the result are upper triangles, row by row; None if the matrix is
    singular or not finite.
    """
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    if not (_isfinite(det) and det > 1e-12 * a * d * f and a > 0.0 and d > 0.0 and f > 0.0):
        return None
    inv = 1.0 / det
    return (c00 * inv, c01 * inv, c02 * inv, (a * f - c * c) * inv, (b * c - a * e) * inv,
            (a * d - b * b) * inv)  # fmt: skip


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
    if type(value) is _ndarray and value.dtype is _FLOAT64 and value.shape == (3,):
        x, y, z = value.tolist()  # fast path: the usual input
    else:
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
        initial_accel_tolerance: :math:`||f| - g|` (m/s^2) above which a sample does not
            initialize the estimate: the first reading is taken at rest, and a robot that
            starts while its first samples are lost must not take its tilt from a transient.

    Attributes:
        accel_used: Whether the last sample corrected the estimate (inside the gate).
        valid: Whether the last sample was finite.
        invalid_count: Number of skipped non-finite samples.
        singular_count: Number of corrections skipped for a singular innovation covariance.
        initialized: Whether an accelerometer sample has set the initial estimate.
    """

    __slots__ = (
        "_P",
        "_buf",
        "_buf_mem",
        "_dt",
        "_g",
        "_g_out",
        "_gate",
        "_gravity",
        "_gs",
        "_init_tolerance",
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
        initial_accel_tolerance: float = 0.5,
    ) -> None:
        for name, value in (
            ("dt", dt),
            ("gravity", gravity),
            ("accel_gate", accel_gate),
            ("initial_accel_tolerance", initial_accel_tolerance),
        ):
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
        self._init_tolerance = float(initial_accel_tolerance)
        # The estimate is kept as Python floats (_gs, _ps) and published, after each update,
        # to one numpy buffer that holds both the estimate and its covariance.
        self._buf = np.zeros(12)
        self._buf_mem = self._buf.data  # the same memory, for _pack12
        self._g = self._buf[:3]
        self._g_out = self._g.view()
        self._g_out.flags.writeable = False
        self._P = self._buf[3:].reshape(3, 3)
        self._gs: Vec3 = (0.0, 0.0, -self._gravity)
        self._ps: Sym3 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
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
            initial_accel_tolerance=cfg.initial_accel_tolerance,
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
        """Set :math:`\\hat g^I = -g f / |f|` from one reading at rest; False (nothing set) if
        it is not finite or its norm is not within ``initial_accel_tolerance`` of g."""
        f = _vec3_or_none(accel_in_imu)
        if f is None:
            return False
        fx, fy, fz = f
        n = _sqrt(fx * fx + fy * fy + fz * fz)
        if not (_isfinite(n) and n > 1e-6 * self._gravity):
            return False
        if abs(n - self._gravity) > self._init_tolerance:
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
        f00, f01, f02, f10, f11, f12, f20, f21, f22 = _rot_transposed(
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
            s_inv = _inv_spd3(m00 + r, m01, m02, m11 + r, m12, m22 + r)
            if s_inv is None:
                self.singular_count += 1
        if s_inv is None:
            self.accel_used = False
            self._set((gx, gy, gz), (m00, m01, m02, m11, m12, m22))
            return
        self.accel_used = True
        i00, i01, i02, i11, i12, i22 = s_inv
        # M = P^- S^-1 = -K (H = -I). P^- and S = P^- + r I commute, so M is symmetric: its
        # upper triangle.
        k00 = m00 * i00 + m01 * i01 + m02 * i02
        k01 = m00 * i01 + m01 * i11 + m02 * i12
        k02 = m00 * i02 + m01 * i12 + m02 * i22
        k11 = m01 * i01 + m11 * i11 + m12 * i12
        k12 = m01 * i02 + m11 * i12 + m12 * i22
        k22 = m02 * i02 + m12 * i12 + m22 * i22
        yx, yy, yz = fx + gx, fy + gy, fz + gz
        g_new = (
            gx - (k00 * yx + k01 * yy + k02 * yz),
            gy - (k01 * yx + k11 * yy + k12 * yz),
            gz - (k02 * yx + k12 * yy + k22 * yz),
        )
        # P = (I - K H) P^- = (I - M) P^- = r S^-1 P^- = r M (since I - M = r S^-1): exact,
        # symmetric, and free of the cancellation of P^- - M P^- when M is close to I.
        p_new = (r * k00, r * k01, r * k02, r * k11, r * k12, r * k22)
        self._set(g_new, p_new)

    def _set(self, g: Vec3, p: Sym3) -> None:
        """Store the estimate and its covariance (upper triangle, row by row), and publish both."""
        self._gs = g
        self._ps = p
        gx, gy, gz = g
        p00, p01, p02, p11, p12, p22 = p
        _pack12(self._buf_mem, 0, gx, gy, gz, p00, p01, p02, p01, p11, p12, p02, p12, p22)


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

    Implementation: the state is kept as Python floats, which for these sizes are several
    times faster than numpy calls: the quaternion ``_qs``, the bias ``_bs``, and the 6x6
    covariance in 3x3 blocks, :math:`P = [[P_{\theta\theta}, P_{\theta b}],
    [P_{\theta b}^T, P_{bb}]]`, as 21 floats ``_ps`` (:data:`Cov6`). The quaternion and the
    bias are published to one numpy buffer (the read-only views) after each public call.
    """

    __slots__ = (
        "_P0s",
        "_b_out",
        "_bs",
        "_buf",
        "_buf_mem",
        "_dt",
        "_dt2",
        "_g_world_z",
        "_ps",
        "_q_att",
        "_q_bias",
        "_q_out",
        "_qs",
        "_tilt_only",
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
        self._dt2 = self._dt * self._dt
        self._g_world_z = -float(gravity)
        # Q = diag(q_att I, q_bias I).
        self._q_att = float(gyro_noise_density) ** 2 * self._dt
        self._q_bias = float(gyro_bias_random_walk) ** 2 * self._dt
        tilt2 = float(initial_tilt_std) ** 2
        yaw2 = float(initial_yaw_std) ** 2
        bias2 = float(gyro_bias_initial_std) ** 2
        self._P0s: Cov6 = (
            tilt2, 0.0, 0.0, tilt2, 0.0, yaw2,  # P_tt
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  # P_tb
            bias2, 0.0, 0.0, bias2, 0.0, bias2,  # P_bb
        )  # fmt: skip
        self._ps: Cov6 = self._P0s
        self._qs: Quat = (1.0, 0.0, 0.0, 0.0)
        self._bs: Vec3 = (0.0, 0.0, 0.0)
        self._buf = np.zeros(7)  # published (q, b)
        self._buf_mem = self._buf.data  # the same memory, for _pack7
        self._q_out = self._buf[:4].view()
        self._q_out.flags.writeable = False
        self._b_out = self._buf[4:].view()
        self._b_out.flags.writeable = False
        self._tilt_only = bool(tilt_only)
        self.valid = True
        self.invalid_count = 0
        self.singular_count = 0
        self._publish()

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
        self._qs = (1.0, 0.0, 0.0, 0.0)
        self._bs = (0.0, 0.0, 0.0)
        self._ps = self._P0s
        self._publish()
        self.valid = True
        self.invalid_count = 0
        self.singular_count = 0

    def initialize(self, quaternion: npt.ArrayLike, gyro_bias: npt.ArrayLike | None = None) -> None:
        """Set the attitude (and bias) and restore the initial covariance."""
        q = _as_quat("quaternion", quaternion)
        if gyro_bias is not None:
            b = _vec3_or_none(gyro_bias)
            if b is None:
                raise ValueError(f"gyro_bias must be finite, got {gyro_bias!r}")
            self._bs = b
        self._qs = q
        self._ps = self._P0s
        self._publish()

    def _publish(self) -> None:
        """Copy the quaternion and the bias to the numpy buffer behind the views."""
        _pack7(self._buf_mem, 0, *self._qs, *self._bs)

    @property
    def quaternion(self) -> FloatArray:
        """A copy of :math:`q` (w, x, y, z), world <- IMU, unit norm."""
        return self._q_out.copy()

    @property
    def quaternion_view(self) -> FloatArray:
        """The live quaternion, read-only, overwritten by each update."""
        return self._q_out

    @property
    def gyro_bias(self) -> FloatArray:
        """A copy of the gyro bias estimate, IMU frame (rad/s)."""
        return self._b_out.copy()

    @property
    def gyro_bias_view(self) -> FloatArray:
        """The live gyro bias estimate, read-only."""
        return self._b_out

    @property
    def P(self) -> FloatArray:
        """A copy of the error covariance of :math:`[\\delta\\theta, \\delta b]`, (6, 6)."""
        a00, a01, a02, a11, a12, a22, *b, d00, d01, d02, d11, d12, d22 = self._ps
        b00, b01, b02, b10, b11, b12, b20, b21, b22 = b
        return np.array(
            [
                [a00, a01, a02, b00, b01, b02],
                [a01, a11, a12, b10, b11, b12],
                [a02, a12, a22, b20, b21, b22],
                [b00, b10, b20, d00, d01, d02],
                [b01, b11, b21, d01, d11, d12],
                [b02, b12, b22, d02, d12, d22],
            ]
        )

    @property
    def rotation_matrix(self) -> FloatArray:
        """:math:`A_I^w = R(q)`, rotation world <- IMU, shape (3, 3)."""
        return np.array(_rot_from_quat(self._qs))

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
        self._publish()
        return self._q_out

    def _predict(self, w: Vec3) -> None:
        """Propagation with a finite sample; the views are not updated (see :meth:`_publish`)."""
        dt = self._dt
        bx, by, bz = self._bs
        rx, ry, rz = (w[0] - bx) * dt, (w[1] - by) * dt, (w[2] - bz) * dt
        self._qs = _quat_times_exp(self._qs, rx, ry, rz)
        # Error dynamics: d(dtheta)/dt = -[w]x dtheta - db; discrete Phi = [[F, -T I], [0, I]]
        # with F = R^T = exp(-[w T]x). By blocks, Phi P Phi^T + Q is
        #   P_tt <- F P_tt F^T - T (F P_tb + (F P_tb)^T) + T^2 P_bb + q_att I,
        #   P_tb <- F P_tb - T P_bb,     P_bb <- P_bb + q_bias I.
        f00, f01, f02, f10, f11, f12, f20, f21, f22 = _rot_transposed(rx, ry, rz)
        (a00, a01, a02, a11, a12, a22,
         b00, b01, b02, b10, b11, b12, b20, b21, b22,
         d00, d01, d02, d11, d12, d22) = self._ps  # fmt: skip
        T = dt
        T2 = self._dt2
        # C = F P_tb.
        c00 = f00 * b00 + f01 * b10 + f02 * b20
        c01 = f00 * b01 + f01 * b11 + f02 * b21
        c02 = f00 * b02 + f01 * b12 + f02 * b22
        c10 = f10 * b00 + f11 * b10 + f12 * b20
        c11 = f10 * b01 + f11 * b11 + f12 * b21
        c12 = f10 * b02 + f11 * b12 + f12 * b22
        c20 = f20 * b00 + f21 * b10 + f22 * b20
        c21 = f20 * b01 + f21 * b11 + f22 * b21
        c22 = f20 * b02 + f21 * b12 + f22 * b22
        # X = F P_tt.
        x00 = f00 * a00 + f01 * a01 + f02 * a02
        x01 = f00 * a01 + f01 * a11 + f02 * a12
        x02 = f00 * a02 + f01 * a12 + f02 * a22
        x10 = f10 * a00 + f11 * a01 + f12 * a02
        x11 = f10 * a01 + f11 * a11 + f12 * a12
        x12 = f10 * a02 + f11 * a12 + f12 * a22
        x20 = f20 * a00 + f21 * a01 + f22 * a02
        x21 = f20 * a01 + f21 * a11 + f22 * a12
        x22 = f20 * a02 + f21 * a12 + f22 * a22
        qa = self._q_att
        qb = self._q_bias
        self._ps = (
            # P_tt = X F^T - T (C + C^T) + T^2 P_bb + q_att I (upper triangle).
            x00 * f00 + x01 * f01 + x02 * f02 - T * (c00 + c00) + T2 * d00 + qa,
            x00 * f10 + x01 * f11 + x02 * f12 - T * (c01 + c10) + T2 * d01,
            x00 * f20 + x01 * f21 + x02 * f22 - T * (c02 + c20) + T2 * d02,
            x10 * f10 + x11 * f11 + x12 * f12 - T * (c11 + c11) + T2 * d11 + qa,
            x10 * f20 + x11 * f21 + x12 * f22 - T * (c12 + c21) + T2 * d12,
            x20 * f20 + x21 * f21 + x22 * f22 - T * (c22 + c22) + T2 * d22 + qa,
            # P_tb = C - T P_bb.
            c00 - T * d00, c01 - T * d01, c02 - T * d02,
            c10 - T * d01, c11 - T * d11, c12 - T * d12,
            c20 - T * d02, c21 - T * d12, c22 - T * d22,
            # P_bb + q_bias I.
            d00 + qb, d01, d02, d11 + qb, d12, d22 + qb,
        )  # fmt: skip

    def correct(self, gravity_in_imu: npt.ArrayLike, cov: npt.ArrayLike) -> FloatArray:
        """Correct with a measured gravity vector in the IMU frame (m/s^2).

        Args:
            gravity_in_imu: Measured :math:`g^I` (stage 1's estimate), shape (3,).
            cov: Its covariance ((m/s^2)^2), shape (3, 3), symmetric positive definite (only
                its symmetric part is used).

        Returns:
            The quaternion view. Non-finite inputs are skipped and counted.
        """
        z = _vec3_or_none(gravity_in_imu)
        c = np.asarray(cov, dtype=np.float64)
        if c.shape != (3, 3):
            raise ValueError(f"cov must have shape (3, 3), got {c.shape}")
        (c00, c01, c02), (c10, c11, c12), (c20, c21, c22) = c.tolist()
        if z is None or not all(map(_isfinite, (c00, c01, c02, c10, c11, c12, c20, c21, c22))):
            self.valid = False
            self.invalid_count += 1
            return self._q_out
        self.valid = True
        self._correct(z, (c00, 0.5 * (c01 + c10), 0.5 * (c02 + c20), c11, 0.5 * (c12 + c21), c22))
        self._publish()
        return self._q_out

    def _correct(self, z: Vec3, cov: Sym3) -> None:
        """Correction with finite inputs; the views are not updated (see :meth:`_publish`).

        With :math:`G = P H^T` (6x3), :math:`S = H G + R` and the optimal gain
        :math:`M = G S^{-1}`, the gain used is :math:`K = \\Pi M` (``tilt_only``:
        :math:`\\Pi = \\mathrm{blockdiag}(I - u u^T, I - u u^T)`, u the unit vertical in the IMU
        frame; else :math:`\\Pi = I`). The covariance update, Joseph form for that gain,
        :math:`(I - K H) P (I - K H)^T + K R K^T`, expands to

        .. math::
            P - \\Pi W - W \\Pi + \\Pi W \\Pi = P - W + E W E, \\qquad
            W = M G^T = G S^{-1} G^T, \\quad E = I - \\Pi,

        and since :math:`E = \\mathrm{blockdiag}(u u^T, u u^T)`, the block (i, j) of
        :math:`E W E` is :math:`(u^T W_{ij} u)\\, u u^T`. With :math:`\\Pi = I` this is the
        plain :math:`P - K H P`.
        """
        qw, qx, qy, qz = self._qs
        # h = R^T g^w = g_z * (third row of R).
        gz = self._g_world_z
        hx = gz * 2.0 * (qx * qz - qw * qy)
        hy = gz * 2.0 * (qy * qz + qw * qx)
        hz = gz * (1.0 - 2.0 * (qx * qx + qy * qy))
        (a00, a01, a02, a11, a12, a22,
         b00, b01, b02, b10, b11, b12, b20, b21, b22,
         d00, d01, d02, d11, d12, d22) = self._ps  # fmt: skip
        # G = P H^T with H = [[h]x, 0]: row r of G is h x (P[r, 0], P[r, 1], P[r, 2]), the
        # rows of P_tt for r < 3 and the columns of P_tb for r >= 3.
        g00, g01, g02 = hy * a02 - hz * a01, hz * a00 - hx * a02, hx * a01 - hy * a00
        g10, g11, g12 = hy * a12 - hz * a11, hz * a01 - hx * a12, hx * a11 - hy * a01
        g20, g21, g22 = hy * a22 - hz * a12, hz * a02 - hx * a22, hx * a12 - hy * a02
        g30, g31, g32 = hy * b20 - hz * b10, hz * b00 - hx * b20, hx * b10 - hy * b00
        g40, g41, g42 = hy * b21 - hz * b11, hz * b01 - hx * b21, hx * b11 - hy * b01
        g50, g51, g52 = hy * b22 - hz * b12, hz * b02 - hx * b22, hx * b12 - hy * b02
        # S = H G + R = [h]x (rows 0-2 of G) + R (upper triangle).
        r00, r01, r02, r11, r12, r22 = cov
        s_inv = _inv_spd3(
            hy * g20 - hz * g10 + r00,
            hy * g21 - hz * g11 + r01,
            hy * g22 - hz * g12 + r02,
            hz * g01 - hx * g21 + r11,
            hz * g02 - hx * g22 + r12,
            hx * g12 - hy * g02 + r22,
        )
        if s_inv is None:
            self.singular_count += 1
            return
        i00, i01, i02, i11, i12, i22 = s_inv
        # M = G S^-1, row by row.
        m00 = g00 * i00 + g01 * i01 + g02 * i02
        m01 = g00 * i01 + g01 * i11 + g02 * i12
        m02 = g00 * i02 + g01 * i12 + g02 * i22
        m10 = g10 * i00 + g11 * i01 + g12 * i02
        m11 = g10 * i01 + g11 * i11 + g12 * i12
        m12 = g10 * i02 + g11 * i12 + g12 * i22
        m20 = g20 * i00 + g21 * i01 + g22 * i02
        m21 = g20 * i01 + g21 * i11 + g22 * i12
        m22 = g20 * i02 + g21 * i12 + g22 * i22
        m30 = g30 * i00 + g31 * i01 + g32 * i02
        m31 = g30 * i01 + g31 * i11 + g32 * i12
        m32 = g30 * i02 + g31 * i12 + g32 * i22
        m40 = g40 * i00 + g41 * i01 + g42 * i02
        m41 = g40 * i01 + g41 * i11 + g42 * i12
        m42 = g40 * i02 + g41 * i12 + g42 * i22
        m50 = g50 * i00 + g51 * i01 + g52 * i02
        m51 = g50 * i01 + g51 * i11 + g52 * i12
        m52 = g50 * i02 + g51 * i12 + g52 * i22
        # Correction M y of [dtheta, db], innovation y = z - h.
        yx, yy, yz = z[0] - hx, z[1] - hy, z[2] - hz
        t0 = m00 * yx + m01 * yy + m02 * yz
        t1 = m10 * yx + m11 * yy + m12 * yz
        t2 = m20 * yx + m21 * yy + m22 * yz
        e0 = m30 * yx + m31 * yy + m32 * yz
        e1 = m40 * yx + m41 * yy + m42 * yz
        e2 = m50 * yx + m51 * yy + m52 * yz
        # W = M G^T (upper triangle; w_rc for rows r, columns c of the 6x6 matrix).
        w00 = m00 * g00 + m01 * g01 + m02 * g02
        w01 = m00 * g10 + m01 * g11 + m02 * g12
        w02 = m00 * g20 + m01 * g21 + m02 * g22
        w03 = m00 * g30 + m01 * g31 + m02 * g32
        w04 = m00 * g40 + m01 * g41 + m02 * g42
        w05 = m00 * g50 + m01 * g51 + m02 * g52
        w11 = m10 * g10 + m11 * g11 + m12 * g12
        w12 = m10 * g20 + m11 * g21 + m12 * g22
        w13 = m10 * g30 + m11 * g31 + m12 * g32
        w14 = m10 * g40 + m11 * g41 + m12 * g42
        w15 = m10 * g50 + m11 * g51 + m12 * g52
        w22 = m20 * g20 + m21 * g21 + m22 * g22
        w23 = m20 * g30 + m21 * g31 + m22 * g32
        w24 = m20 * g40 + m21 * g41 + m22 * g42
        w25 = m20 * g50 + m21 * g51 + m22 * g52
        w33 = m30 * g30 + m31 * g31 + m32 * g32
        w34 = m30 * g40 + m31 * g41 + m32 * g42
        w35 = m30 * g50 + m31 * g51 + m32 * g52
        w44 = m40 * g40 + m41 * g41 + m42 * g42
        w45 = m40 * g50 + m41 * g51 + m42 * g52
        w55 = m50 * g50 + m51 * g51 + m52 * g52
        if self._tilt_only:
            # K = Pi M: each 3-block v of the correction becomes v - u (u . v), u = h / |h|,
            # so that the correction changes neither the heading nor the vertical bias.
            inv_n2 = 1.0 / (hx * hx + hy * hy + hz * hz)
            k = (hx * t0 + hy * t1 + hz * t2) * inv_n2
            t0, t1, t2 = t0 - hx * k, t1 - hy * k, t2 - hz * k
            k = (hx * e0 + hy * e1 + hz * e2) * inv_n2
            e0, e1, e2 = e0 - hx * k, e1 - hy * k, e2 - hz * k
            # u u^T (upper triangle) and the scalars u^T W_ij u of E W E (docstring).
            uxx, uxy, uxz = hx * hx * inv_n2, hx * hy * inv_n2, hx * hz * inv_n2
            uyy, uyz, uzz = hy * hy * inv_n2, hy * hz * inv_n2, hz * hz * inv_n2
            s_tt = uxx * w00 + uyy * w11 + uzz * w22 + 2.0 * (uxy * w01 + uxz * w02 + uyz * w12)
            s_tb = (uxx * w03 + uyy * w14 + uzz * w25
                    + uxy * (w04 + w13) + uxz * (w05 + w23) + uyz * (w15 + w24))  # fmt: skip
            s_bb = uxx * w33 + uyy * w44 + uzz * w55 + 2.0 * (uxy * w34 + uxz * w35 + uyz * w45)
        else:
            uxx = uxy = uxz = uyy = uyz = uzz = s_tt = s_tb = s_bb = 0.0
        # Reset: q <- q * exp(dtheta / 2), b <- b + db.
        self._qs = _quat_times_exp((qw, qx, qy, qz), t0, t1, t2)
        bx, by, bz = self._bs
        self._bs = (bx + e0, by + e1, bz + e2)
        # P <- P - W + E W E, by blocks.
        self._ps = (
            a00 - w00 + s_tt * uxx, a01 - w01 + s_tt * uxy, a02 - w02 + s_tt * uxz,
            a11 - w11 + s_tt * uyy, a12 - w12 + s_tt * uyz, a22 - w22 + s_tt * uzz,
            b00 - w03 + s_tb * uxx, b01 - w04 + s_tb * uxy, b02 - w05 + s_tb * uxz,
            b10 - w13 + s_tb * uxy, b11 - w14 + s_tb * uyy, b12 - w15 + s_tb * uyz,
            b20 - w23 + s_tb * uxz, b21 - w24 + s_tb * uyz, b22 - w25 + s_tb * uzz,
            d00 - w33 + s_bb * uxx, d01 - w34 + s_bb * uxy, d02 - w35 + s_bb * uxz,
            d11 - w44 + s_bb * uyy, d12 - w45 + s_bb * uyz, d22 - w55 + s_bb * uzz,
        )  # fmt: skip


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
        return _rpy_from_rot(_rot_from_quat(self.ekf._qs))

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
            return ekf._q_out
        if not stage1.initialized:
            if not stage1.initialize(f):
                # No direction (|f| = 0) is an invalid sample; a sample away from g is
                # not (the robot is not at rest yet: wait for one that is).
                if f[0] * f[0] + f[1] * f[1] + f[2] * f[2] <= (1e-6 * stage1._gravity) ** 2:
                    self.invalid_count += 1
                return ekf._q_out
            gx, gy, gz = stage1._gs
            # Roll and pitch from the up direction -g in the IMU frame, yaw = 0.
            ekf.initialize(
                _quat_from_rpy(math.atan2(-gy, -gz), math.atan2(gx, _sqrt(gy * gy + gz * gz)), 0.0)
            )
            return ekf._q_out
        stage1._step(w, f)
        ekf._predict(w)
        # Stage 2's measurement: stage 1's estimate, with covariance P_1 + sigma_2^2 I.
        s2 = self._sigma2_sq
        p00, p01, p02, p11, p12, p22 = stage1._ps
        ekf._correct(stage1._gs, (p00 + s2, p01, p02, p11 + s2, p12, p22 + s2))
        ekf._publish()
        return ekf._q_out
