r"""CoM state estimation on the linear inverted pendulum model (paper, section 4.3.2).

Hashlamon et al. 2015, Eqs. 15-23 and 39-40. The CoM moves at the constant height
:math:`z_c` with the LIPM dynamics (Eq. 15)

.. math::
    \ddot{\mathbf c} = \frac{g}{z_c} (\mathbf c - \mathbf p_{ZMP}),

where the ZMP is measured by the feet force sensors (Eqs. 16-17). Per horizontal axis the
state is :math:`[c, \dot c, \ddot c]`, the input is the CoM jerk, and the measurement is the
ZMP (Eqs. 18-20):

.. math::
    x_k = \begin{bmatrix} I & IT & I T^2/2 \\ 0 & I & IT \\ 0 & 0 & I \end{bmatrix} x_{k-1}
        + \begin{bmatrix} 0 \\ 0 \\ IT \end{bmatrix} \dddot c_k + w_{k-1}, \qquad
    p_{ZMP,k} = \begin{bmatrix} I & 0 & -\tfrac{z_c}{g} I \end{bmatrix} x_k + v_k,

with the jerk from successive IMU-derived CoM accelerations (Eq. 21),
:math:`\dddot c_k = (\ddot c_k - \ddot c_{k-1}) / T`, and the CoM acceleration from the IMU
by Eq. 23. The state vector is stacked as in the paper, all positions first:
:math:`x = [c_x, c_y, \dot c_x, \dot c_y, \ddot c_x, \ddot c_y]` for two axes.

The paper writes Eq. 20 with :math:`3 \times 3` blocks for :math:`\mathbf c = [c_x, c_y,
z_c]`. With :math:`z_c` constant the vertical rows carry no information (:math:`\dot c_z =
\ddot c_z = 0`, and the vertical row of Eq. 19 would read :math:`p_z = z_c`, which is not a
measurement: the leg force, not the LIPM, balances gravity), so the model reduces to the
decoupled x and y axes: ``n_axes = 2`` is the default and what :class:`ComStateEstimator`
uses; :func:`lipm_matrices` builds 1, 2 or 3 axes.

Input matrix: the paper's :math:`B = [0, 0, T]^T` (``input_matrix="paper"``) lets the jerk
reach the acceleration only; ``"zoh"`` uses the exact zero-order-hold discretization
:math:`B = [T^3/6, T^2/2, T]^T` of a piecewise-constant jerk. At 1 kHz they differ by
:math:`O(T^2)` in velocity.

Jerk input and accelerometer bias: since the acceleration enters only through differences,
a constant accelerometer bias cancels in Eq. 21, and the ZMP measurement fixes the absolute
acceleration level.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from slipwalk.estimation.akf import AdaptiveKalmanFilter
from slipwalk.estimation.state_config import ComEstimatorConfig

__all__ = [
    "ComStateEstimator",
    "LipmModel",
    "base_position_velocity",
    "com_acceleration_from_imu",
    "imu_acceleration_from_specific_force",
    "lipm_matrices",
    "zmp_from_contacts",
]

FloatArray = npt.NDArray[np.float64]
InputMatrix = Literal["paper", "zoh"]

_isfinite = math.isfinite


@dataclass(frozen=True)
class LipmModel:
    """Discrete LIPM of Eq. 20.

    Attributes:
        A: State transition, shape (3 n, 3 n).
        B: Input (jerk) matrix, shape (3 n, n).
        C: ZMP measurement matrix (Eq. 19), shape (n, 3 n).
        dt: Sampling period T (s).
        com_height: CoM height z_c (m).
        gravity: Gravity acceleration g (m/s^2).
        n_axes: Number of axes n.
    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    dt: float
    com_height: float
    gravity: float
    n_axes: int

    def position_slice(self) -> slice:
        """Where :math:`\\mathbf c` is in the state vector."""
        return slice(0, self.n_axes)

    def velocity_slice(self) -> slice:
        """Where :math:`\\dot{\\mathbf c}` is in the state vector."""
        return slice(self.n_axes, 2 * self.n_axes)

    def acceleration_slice(self) -> slice:
        """Where :math:`\\ddot{\\mathbf c}` is in the state vector."""
        return slice(2 * self.n_axes, 3 * self.n_axes)


def lipm_matrices(
    dt: float,
    com_height: float,
    gravity: float = 9.81,
    n_axes: int = 2,
    input_matrix: InputMatrix = "paper",
) -> LipmModel:
    """The discrete A, B, C of Eq. 20 for ``n_axes`` decoupled axes.

    Args:
        dt: Sampling period T (s), > 0.
        com_height: CoM height z_c (m), > 0.
        gravity: Gravity acceleration g (m/s^2), > 0.
        n_axes: 1, 2 (x, y: default) or 3 (the paper's literal form, see the module notes).
        input_matrix: ``"paper"`` (B = [0, 0, T]) or ``"zoh"`` (B = [T^3/6, T^2/2, T]).

    Raises:
        ValueError: a non-positive or non-finite parameter, or an unknown option.
    """
    for name, value in (("dt", dt), ("com_height", com_height), ("gravity", gravity)):
        if not (_isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    if n_axes not in (1, 2, 3):
        raise ValueError(f"n_axes must be 1, 2 or 3, got {n_axes!r}")
    if input_matrix not in ("paper", "zoh"):
        raise ValueError(f"input_matrix must be 'paper' or 'zoh', got {input_matrix!r}")
    T = float(dt)
    a1 = np.array([[1.0, T, 0.5 * T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    if input_matrix == "paper":
        b1 = np.array([[0.0], [0.0], [T]])
    else:
        b1 = np.array([[T**3 / 6.0], [0.5 * T * T], [T]])
    c1 = np.array([[1.0, 0.0, -com_height / gravity]])
    eye = np.eye(n_axes)
    return LipmModel(
        A=np.kron(a1, eye),
        B=np.kron(b1, eye),
        C=np.kron(c1, eye),
        dt=T,
        com_height=float(com_height),
        gravity=float(gravity),
        n_axes=n_axes,
    )


def _vec3(name: str, value: npt.ArrayLike) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    x, y, z = arr.tolist()
    return x, y, z


def imu_acceleration_from_specific_force(
    accel_in_imu: npt.ArrayLike,
    rot_imu_in_world: npt.ArrayLike,
    gravity: float = 9.81,
    out: FloatArray | None = None,
) -> FloatArray:
    r"""The IMU's linear acceleration in the world frame, :math:`\dot v_I^w` of Eq. 23.

    An accelerometer measures the specific force :math:`f = A^T(\dot v - g^w)` with
    :math:`g^w = [0, 0, -g]`: at rest it reads :math:`+g` along its "up" axis. Hence
    :math:`\dot v_I^w = A_I^w f + g^w`.

    Args:
        accel_in_imu: Accelerometer reading, IMU frame (m/s^2), shape (3,).
        rot_imu_in_world: :math:`A_I^w`, rotation world <- IMU, shape (3, 3).
        gravity: g (m/s^2).
        out: Optional output buffer, shape (3,).

    Returns:
        :math:`\dot v_I^w` (m/s^2), shape (3,).
    """
    result = np.matmul(np.asarray(rot_imu_in_world, dtype=np.float64), accel_in_imu, out=out)
    result[2] -= gravity
    return result


def com_acceleration_from_imu(
    acc_imu_in_world: npt.ArrayLike,
    omega_in_world: npt.ArrayLike,
    omega_dot_in_world: npt.ArrayLike,
    rot_base_in_world: npt.ArrayLike,
    r_imu_in_base: npt.ArrayLike,
    c_offset_in_world: npt.ArrayLike,
    out: FloatArray | None = None,
) -> FloatArray:
    r"""CoM acceleration from the IMU's, Eq. 23, with the rigid-body sign convention.

    With :math:`\mathbf s = A_b \mathbf r + \mathbf c_{offset}` the lever arm from the CoM to
    the IMU (:math:`\mathbf r` is the IMU position in the base frame, and
    :math:`\mathbf c_{offset} = \mathbf p_b - \mathbf c`, the base origin relative to the CoM,
    as Eqs. 39-40 define it), rigid-body kinematics give

    .. math::
        \ddot{\mathbf c} = \dot{\mathbf v}_I^w - \dot{\boldsymbol\omega} \times \mathbf s
            - \boldsymbol\omega \times (\boldsymbol\omega \times \mathbf s).

    The paper prints Eq. 23 with ``+`` signs; those hold only for the opposite lever arm
    :math:`-\mathbf s` (from the IMU to the CoM), which contradicts the definitions of
    :math:`\mathbf r` and of Eqs. 39-40. The test suite checks this function against a
    finite-difference rigid-body motion.

    Args:
        acc_imu_in_world: :math:`\dot v_I^w`, the IMU's linear acceleration in the world
            frame, gravity removed (m/s^2); see :func:`imu_acceleration_from_specific_force`.
        omega_in_world: Angular velocity of the base (= of the IMU), world frame (rad/s).
        omega_dot_in_world: Its time derivative, world frame (rad/s^2).
        rot_base_in_world: :math:`A_b`, rotation world <- base, shape (3, 3).
        r_imu_in_base: IMU position in the base frame (m).
        c_offset_in_world: :math:`\mathbf p_b - \mathbf c`, world frame (m).
        out: Optional output buffer, shape (3,).

    Returns:
        :math:`\ddot{\mathbf c}` in the world frame (m/s^2), shape (3,).
    """
    ax, ay, az = _vec3("acc_imu_in_world", acc_imu_in_world)
    wx, wy, wz = _vec3("omega_in_world", omega_in_world)
    dx, dy, dz = _vec3("omega_dot_in_world", omega_dot_in_world)
    rx, ry, rz = _vec3("r_imu_in_base", r_imu_in_base)
    ox, oy, oz = _vec3("c_offset_in_world", c_offset_in_world)
    rot = np.asarray(rot_base_in_world, dtype=np.float64)
    if rot.shape != (3, 3):
        raise ValueError(f"rot_base_in_world must have shape (3, 3), got {rot.shape}")
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rot.tolist()
    sx = r00 * rx + r01 * ry + r02 * rz + ox
    sy = r10 * rx + r11 * ry + r12 * rz + oy
    sz = r20 * rx + r21 * ry + r22 * rz + oz
    # omega x s, then omega x (omega x s), and omega_dot x s.
    ux = wy * sz - wz * sy
    uy = wz * sx - wx * sz
    uz = wx * sy - wy * sx
    vx = wy * uz - wz * uy
    vy = wz * ux - wx * uz
    vz = wx * uy - wy * ux
    tx = dy * sz - dz * sy
    ty = dz * sx - dx * sz
    tz = dx * sy - dy * sx
    result = np.empty(3, dtype=np.float64) if out is None else out
    result[0] = ax - tx - vx
    result[1] = ay - ty - vy
    result[2] = az - tz - vz
    return result


def base_position_velocity(
    com_position_in_world: npt.ArrayLike,
    com_velocity_in_world: npt.ArrayLike,
    omega_base_in_world: npt.ArrayLike,
    c_offset_in_world: npt.ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    r"""Base position and velocity from the CoM estimate, Eqs. 39-40.

    .. math::
        \mathbf p_b = \hat{\mathbf c} + \mathbf c_{offset}, \qquad
        \mathbf v_b = \dot{\hat{\mathbf c}} + \boldsymbol\omega_b^w \times \mathbf c_{offset}.

    Args:
        com_position_in_world: :math:`\hat{\mathbf c}` (m), shape (3,) (with :math:`z_c`).
        com_velocity_in_world: :math:`\dot{\hat{\mathbf c}}` (m/s), shape (3,).
        omega_base_in_world: :math:`\boldsymbol\omega_b^w` (rad/s), shape (3,).
        c_offset_in_world: :math:`\mathbf p_b - \mathbf c` (m), shape (3,).

    Returns:
        ``(position_base_in_world, velocity_base_in_world)``, each shape (3,).
    """
    c = np.asarray(com_position_in_world, dtype=np.float64)
    c_dot = np.asarray(com_velocity_in_world, dtype=np.float64)
    wx, wy, wz = _vec3("omega_base_in_world", omega_base_in_world)
    ox, oy, oz = _vec3("c_offset_in_world", c_offset_in_world)
    if c.shape != (3,) or c_dot.shape != (3,):
        raise ValueError(
            f"CoM position and velocity must have shape (3,), got {c.shape}, {c_dot.shape}"
        )
    p_b = c + np.array([ox, oy, oz])
    v_b = c_dot + np.array([wy * oz - wz * oy, wz * ox - wx * oz, wx * oy - wy * ox])
    return p_b, v_b


def zmp_from_contacts(
    pos_foot_left_in_world: npt.ArrayLike,
    cop_left_in_world: npt.ArrayLike,
    normal_forces_left: npt.ArrayLike,
    pos_foot_right_in_world: npt.ArrayLike,
    cop_right_in_world: npt.ArrayLike,
    normal_forces_right: npt.ArrayLike,
    min_total_force: float = 1.0,
) -> tuple[FloatArray, bool]:
    r"""The ZMP from the feet force sensors, Eqs. 16-17.

    .. math::
        \boldsymbol\rho_m = \mathbf p_m + \mathbf p_{m,CoP}, \qquad
        \mathbf p_{ZMP} = \frac{\boldsymbol\rho_L \sum_i {}^L F_N^i
            + \boldsymbol\rho_R \sum_i {}^R F_N^i}{\sum_i {}^R F_N^i + \sum_i {}^L F_N^i}.

    Each foot's load :math:`\sum_i F_N^i` is clipped at zero (a foot cannot pull the ground;
    small negative readings are sensor offsets). Only the horizontal components are returned.

    Args:
        pos_foot_left_in_world: :math:`\mathbf p_L`, left foot frame origin (m), 2 or 3 items.
        cop_left_in_world: :math:`\mathbf p_{L,CoP}`, the left CoP relative to
            :math:`\mathbf p_L`, world axes (m), same length.
        normal_forces_left: :math:`{}^L F_N^i`, the l normal forces of the left sole (N), or
            their sum.
        pos_foot_right_in_world, cop_right_in_world, normal_forces_right: Same, right foot.
        min_total_force: Total normal force (N) below which the ZMP is undefined (flight).

    Returns:
        ``(zmp_in_world, valid)``: the ZMP x, y (m), shape (2,), and whether the total normal
        force reached ``min_total_force``. When it did not (or a value is not finite), the
        ZMP returned is the midpoint of :math:`\boldsymbol\rho_L` and
        :math:`\boldsymbol\rho_R` (or zeros if those are not finite), never NaN, and
        ``valid`` is False.
    """
    rho = []
    for pos, cop in (
        (pos_foot_left_in_world, cop_left_in_world),
        (pos_foot_right_in_world, cop_right_in_world),
    ):
        p = np.asarray(pos, dtype=np.float64)
        c = np.asarray(cop, dtype=np.float64)
        if p.shape not in ((2,), (3,)) or c.shape != p.shape:
            raise ValueError(
                f"foot positions and CoPs must have shape (2,) or (3,), got {p.shape}, {c.shape}"
            )
        rho.append(p[:2] + c[:2])  # Eq. 17
    f_left = float(np.sum(np.asarray(normal_forces_left, dtype=np.float64)))
    f_right = float(np.sum(np.asarray(normal_forces_right, dtype=np.float64)))
    rho_left, rho_right = rho
    finite_rho = bool(np.all(np.isfinite(rho_left)) and np.all(np.isfinite(rho_right)))
    f_left = max(f_left, 0.0) if _isfinite(f_left) else math.nan
    f_right = max(f_right, 0.0) if _isfinite(f_right) else math.nan
    total = f_left + f_right
    if not (finite_rho and _isfinite(total) and total >= min_total_force and total > 0.0):
        if finite_rho:
            return 0.5 * (rho_left + rho_right), False
        return np.zeros(2), False
    zmp = (rho_left * f_left + rho_right * f_right) / total  # Eq. 16
    return zmp, True


class ComStateEstimator:
    r"""CoM position, velocity and acceleration from the ZMP and the IMU (Eqs. 20-38).

    An :class:`~slipwalk.estimation.akf.AdaptiveKalmanFilter` on the model of :func:`lipm_matrices`
    (x and y), fed with the jerk of Eq. 21 computed from successive CoM accelerations and
    corrected by the measured ZMP.

    Initialization: the first valid sample sets :math:`\ddot c = \ddot c_{IMU}`,
    :math:`c = p_{ZMP} + (z_c/g)\,\ddot c` (Eq. 19 inverted) and :math:`\dot c = 0`; later
    samples are filtered. A sample with a non-finite acceleration or ZMP is skipped (the
    state is held and ``invalid_count`` incremented); the next jerk is taken against the
    last valid acceleration, so that the acceleration state stays consistent.

    Args:
        dt: Sampling period T (s).
        com_height: z_c (m).
        gravity: g (m/s^2).
        N_Q, N_R: Window lengths of the Q and R updates (>= 2; paper: >= 50).
        q0_diag: Initial Q diagonal per state kind: (position m^2, velocity m^2/s^2,
            acceleration m^2/s^4), repeated for each axis.
        r0: Initial ZMP measurement variance (m^2), each axis.
        p0_diag: Initial state variances (position, velocity, acceleration).
        adaptive: False for the fixed-covariance Kalman filter baseline.
        input_matrix: ``"paper"`` or ``"zoh"``, see :func:`lipm_matrices`.

    Attributes:
        model: The :class:`LipmModel`.
        filter: The underlying :class:`~slipwalk.estimation.akf.AdaptiveKalmanFilter`.
        initialized: Whether a valid sample has initialized the state.
    """

    __slots__ = (
        "_acc_prev",
        "_c",
        "_c_ddot",
        "_c_dot",
        "_inv_dt",
        "_out",
        "_p0",
        "_x_init",
        "filter",
        "initialized",
        "model",
    )

    N_AXES = 2

    def __init__(
        self,
        dt: float,
        com_height: float,
        gravity: float = 9.81,
        N_Q: float = 200.0,
        N_R: float = 200.0,
        q0_diag: tuple[float, float, float] = (1e-10, 1e-8, 1e-3),
        r0: float = 1e-4,
        p0_diag: tuple[float, float, float] = (1e-4, 1e-2, 1.0),
        adaptive: bool = True,
        input_matrix: InputMatrix = "paper",
    ) -> None:
        n = self.N_AXES
        self.model = lipm_matrices(dt, com_height, gravity, n, input_matrix)
        if len(q0_diag) != 3 or len(p0_diag) != 3:
            raise ValueError("q0_diag and p0_diag must have 3 items (position, velocity, accel)")
        for name, values in (("q0_diag", q0_diag), ("p0_diag", p0_diag), ("r0", (r0,))):
            if not all(_isfinite(v) and v >= 0.0 for v in values):
                raise ValueError(f"{name} must be finite and >= 0, got {values!r}")
        Q0 = np.diag(np.repeat(np.asarray(q0_diag, dtype=np.float64), n))
        self._p0 = np.diag(np.repeat(np.asarray(p0_diag, dtype=np.float64), n))
        R0 = np.eye(n) * float(r0)
        self.filter = AdaptiveKalmanFilter(
            self.model.A,
            self.model.B,
            self.model.C,
            np.zeros(3 * n),
            self._p0,
            Q0,
            R0,
            N_Q,
            N_R,
            adaptive=adaptive,
        )
        self._inv_dt = 1.0 / float(dt)
        self._acc_prev = (0.0, 0.0)  # the last valid CoM acceleration (x, y), for Eq. 21
        self._x_init = np.zeros(3 * n)
        x_view = self.filter.x_view
        self._c = x_view[self.model.position_slice()]
        self._c_dot = x_view[self.model.velocity_slice()]
        self._c_ddot = x_view[self.model.acceleration_slice()]
        self._out = (self._c, self._c_dot, self._c_ddot)
        self.initialized = False

    @classmethod
    def from_config(cls, cfg: ComEstimatorConfig) -> ComStateEstimator:
        """Build from the ``[com_estimator]`` configuration section."""
        return cls(
            dt=cfg.dt,
            com_height=cfg.com_height,
            gravity=cfg.gravity,
            N_Q=cfg.n_q,
            N_R=cfg.n_r,
            q0_diag=(cfg.q0_position, cfg.q0_velocity, cfg.q0_acceleration),
            r0=cfg.r0_zmp,
            p0_diag=(cfg.p0_position, cfg.p0_velocity, cfg.p0_acceleration),
            adaptive=cfg.adaptive,
            input_matrix=cfg.input_matrix,
        )

    def reset(self) -> None:
        """Back to the initial filter and to the uninitialized state."""
        self.filter.reset()
        self._acc_prev = (0.0, 0.0)
        self.initialized = False

    @property
    def invalid_count(self) -> int:
        """Number of skipped samples (non-finite acceleration or ZMP)."""
        return self.filter.invalid_count

    @property
    def com_position(self) -> FloatArray:
        """A copy of :math:`\\hat c` (x, y), world frame (m)."""
        return self._c.copy()

    @property
    def com_velocity(self) -> FloatArray:
        """A copy of :math:`\\hat{\\dot c}` (x, y), world frame (m/s)."""
        return self._c_dot.copy()

    @property
    def com_acceleration(self) -> FloatArray:
        """A copy of :math:`\\hat{\\ddot c}` (x, y), world frame (m/s^2)."""
        return self._c_ddot.copy()

    def update(
        self, com_accel_in_world: npt.ArrayLike, zmp_in_world: npt.ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Process one sample.

        Args:
            com_accel_in_world: CoM acceleration from the IMU, Eq. 23 (m/s^2), 2 or 3 items
                (a vertical component is ignored).
            zmp_in_world: Measured ZMP, Eq. 16 (m), 2 items.

        Returns:
            ``(c, c_dot, c_ddot)``, each shape (2,) (x, y), world frame, in m, m/s and
            m/s^2: read-only views overwritten by the next update (copy them to keep them).

        Raises:
            ValueError: wrong shapes.
        """
        acc_in = np.asarray(com_accel_in_world, dtype=np.float64)
        if acc_in.shape not in ((2,), (3,)) or np.shape(zmp_in_world) != (2,):
            raise ValueError(
                "com_accel_in_world must have 2 or 3 items and zmp_in_world 2, got "
                f"shapes {acc_in.shape} and {np.shape(zmp_in_world)}"
            )
        ax, ay = acc_in[:2].tolist()
        px, py = np.asarray(zmp_in_world, dtype=np.float64).tolist()
        akf = self.filter
        if not self.initialized:
            if not (_isfinite(ax) and _isfinite(ay) and _isfinite(px) and _isfinite(py)):
                akf.mark_invalid()
                return self._out
            k = self.model.com_height / self.model.gravity
            x = self._x_init
            x[0], x[1] = px + k * ax, py + k * ay  # Eq. 19 inverted, c_dot = 0
            x[2] = x[3] = 0.0
            x[4], x[5] = ax, ay
            akf.set_state(x, self._p0)
            self._acc_prev = (ax, ay)
            self.initialized = True
            return self._out
        # Eq. 21: jerk input from the last valid acceleration.
        inv_dt = self._inv_dt
        ax_prev, ay_prev = self._acc_prev
        akf._update_from_floats(((ax - ax_prev) * inv_dt, (ay - ay_prev) * inv_dt, px, py))
        if akf.valid:
            self._acc_prev = (ax, ay)
        return self._out
