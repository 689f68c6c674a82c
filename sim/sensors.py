r"""The robot's sensors: physical models and the measurement chain of each.

:class:`SensorSuite` turns the true physical quantities computed by
:class:`slipwalk.sim.world.World` into a :class:`~slipwalk.sim.readings.SensorReading`, through one
:class:`~slipwalk.sim.sensor_bank.SensorBank` that applies every channel's rate, noise, bias and
faults in one vectorized pass, from the generator given to the suite.

Physical models and sign conventions:

* **Ankle 6-axis F/T sensor** (paper, section 4.1: :math:`F_t` is measured by it). PyBullet's
  joint reaction of the ankle joint is the wrench the leg exerts on the foot, expressed in the
  foot link's principal-inertia frame, moments about the foot link's centre of mass
  (:func:`ankle_wrench_from_reaction` undoes both). The sensor reports the wrench the FOOT
  exerts on the LEG, forces in N and moments in N m about the ankle point, in the foot (sole)
  frame. Newton on the foot (mass :math:`m_f`, acceleration :math:`a`, contact force
  :math:`F_{ground}`) gives

  .. math:: F_{sensor} = F_{ground} + m_f\,(g - a),

  so a foot standing still reads the ground's wrench minus the foot's weight: fz > 0 when
  loaded, (fx, fy) along the floor's friction force on the foot. In the paper's notation
  (Eqs. 3-5, :math:`F_t` applied to the foot, :math:`F_f` the friction opposing it) the
  tangential part is :math:`-F_t`: :math:`F_f = F_t - m_f \ddot p`.
* **Accelerometers** (foot, at the sole centre; trunk IMU): the specific force
  :math:`R^T (a - g)` in the sensor frame, with :math:`a` the acceleration of the sensor point
  (the change of its velocity over one physics step) and :math:`g = (0, 0, -9.81)`: a level
  sensor at rest reads +9.81 m/s^2 on z.
* **Rate gyro**: the trunk's angular velocity in the IMU frame (rad/s).
* **Joint encoders**: position (rad) and velocity (rad/s) of each actuated joint.
* **Sole contact-force sensors** (paper, sections 4.2-4.3: l sensors per foot at known points
  of the foot frame): each PyBullet contact point's force (floor on foot, foot frame) is
  shared among the sensor points: bilinearly when they are the four corners of a rectangle
  (the default: the sole's corners; a force outside the rectangle goes to its nearest edge),
  else all to the nearest point. Each point reports (friction x, friction y, normal) in N.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from slipwalk.sim.config import CHANNEL_DIMS, SensorsConfig
from slipwalk.sim.readings import SensorReading, new_sensor_reading
from slipwalk.sim.sensor_bank import ChannelSpec, SensorBank

__all__ = [
    "SensorSuite",
    "ankle_wrench_from_reaction",
    "sole_point_weights",
    "specific_force",
]

Array = npt.NDArray[np.float64]


def ankle_wrench_from_reaction(
    reaction_in_inertial: Array,
    rotation_inertial_to_world: Array,
    com_in_world: Array,
    ankle_in_world: Array,
    rotation_foot_to_world: Array,
) -> Array:
    """The ankle F/T reading (foot on leg, foot frame, about the ankle) from PyBullet's.

    Args:
        reaction_in_inertial: PyBullet's joint reaction (fx, fy, fz, mx, my, mz): the leg's
            wrench on the foot, in the foot link's principal-inertia frame, about its CoM.
        rotation_inertial_to_world: Orientation (3 x 3) of that frame.
        com_in_world: The foot link's centre of mass (m).
        ankle_in_world: The ankle point, the ankle joint's origin (m).
        rotation_foot_to_world: Orientation (3 x 3) of the sole frame.

    Returns:
        (fx, fy, fz, mx, my, mz) in N and N m.
    """
    force_w = -(rotation_inertial_to_world @ reaction_in_inertial[:3])
    moment_com_w = -(rotation_inertial_to_world @ reaction_in_inertial[3:])
    moment_ankle_w = moment_com_w + np.cross(com_in_world - ankle_in_world, force_w)
    out = np.empty(6)
    out[:3] = rotation_foot_to_world.T @ force_w
    out[3:] = rotation_foot_to_world.T @ moment_ankle_w
    return out


def specific_force(
    acceleration_in_world: Array, rotation_sensor_to_world: Array, gravity: float
) -> Array:
    """Accelerometer reading R^T (a - g) (m/s^2), g = (0, 0, -gravity)."""
    a = acceleration_in_world.copy()
    a[2] += gravity
    return rotation_sensor_to_world.T @ a


def _corner_rectangle(points: Array) -> tuple[float, float, float, float] | None:
    """(x0, x1, y0, y1) if ``points`` are the four corners of an axis-aligned rectangle."""
    if points.shape[0] != 4:
        return None
    xs = np.unique(points[:, 0])
    ys = np.unique(points[:, 1])
    if xs.size != 2 or ys.size != 2:
        return None
    corners = {(float(x), float(y)) for x in xs for y in ys}
    if corners != {(float(p[0]), float(p[1])) for p in points}:
        return None
    return float(xs[0]), float(xs[1]), float(ys[0]), float(ys[1])


def sole_point_weights(points_in_foot: Array, contacts_in_foot: Array) -> Array:
    """Share of each contact's force taken by each sensor point: (k contacts, l points).

    Bilinear when the l = 4 points are a rectangle's corners (contacts clipped onto the
    rectangle), else everything to the nearest point. Every row sums to 1, and with the
    bilinear rule the total force and its moment about the rectangle are kept.

    Args:
        points_in_foot: (l, 2) sensor points (x, y) in the foot frame (m).
        contacts_in_foot: (k, 2) contact points (x, y) in the foot frame (m).
    """
    k = contacts_in_foot.shape[0]
    rect = _corner_rectangle(points_in_foot)
    if rect is None:
        d = np.linalg.norm(contacts_in_foot[:, None, :] - points_in_foot[None, :, :], axis=2)
        w = np.zeros((k, points_in_foot.shape[0]))
        w[np.arange(k), np.argmin(d, axis=1)] = 1.0
        return w
    x0, x1, y0, y1 = rect
    u = np.clip((contacts_in_foot[:, 0] - x0) / (x1 - x0), 0.0, 1.0)  # 0 at x0, 1 at x1
    v = np.clip((contacts_in_foot[:, 1] - y0) / (y1 - y0), 0.0, 1.0)
    px = points_in_foot[:, 0] == x1  # point at x1?
    py = points_in_foot[:, 1] == y1
    wu = np.where(px[None, :], u[:, None], 1.0 - u[:, None])
    wv = np.where(py[None, :], v[:, None], 1.0 - v[:, None])
    return wu * wv


class SensorSuite:
    """Every sensor of one robot, with its rate, noise and faults.

    Args:
        config: The ``[sensors]`` section.
        n_joints: Number of actuated joints.
        sole_size: (length, width) of the sole (m), which scales ``config.sole_points``.
        dt_physics: Physics step (s).
        rng: Generator of every channel's noise and faults (owned by the suite from now on).
        reuse_buffers: Return the same read-only arrays every tick, overwritten by the next
            reading (see :class:`~slipwalk.sim.sensor_bank.SensorBank`); default new arrays.

    Attributes:
        config: The section.
        sole_points_in_foot: (l, 2) sensor points (x, y) in the foot frame (m).
        bank: The channels' measurement models, in the order of
            :data:`slipwalk.sim.config.CHANNEL_DIMS`.
    """

    def __init__(
        self,
        config: SensorsConfig,
        n_joints: int,
        sole_size: tuple[float, float],
        dt_physics: float,
        rng: np.random.Generator,
        reuse_buffers: bool = False,
    ) -> None:
        self.config = config
        half = np.array([0.5 * sole_size[0], 0.5 * sole_size[1]])
        self.sole_points_in_foot: Array = np.asarray(config.sole_points, dtype=float) * half
        n_points = self.sole_points_in_foot.shape[0]
        # (groups, dim) in the bank, and the shape of the reading's array.
        shapes: dict[str, tuple[int, int, tuple[int, ...]]] = {
            "ankle_ft": (2, 6, (2, 6)),
            "foot_accelerometer": (2, 3, (2, 3)),
            "imu_accelerometer": (1, 3, (3,)),
            "imu_gyro": (1, 3, (3,)),
            "joint_position": (1, n_joints, (n_joints,)),
            "joint_velocity": (1, n_joints, (n_joints,)),
            "sole_force": (2, 3 * n_points, (2, n_points, 3)),
        }
        specs = [
            ChannelSpec(
                name,
                config.channel(name),
                shapes[name][0],
                shapes[name][1],
                axes=axes if axes > 1 else 0,
                shape=shapes[name][2],
            )
            for name, axes in CHANNEL_DIMS.items()
        ]
        self.bank = SensorBank(specs, dt_physics, rng, reuse_buffers)
        self._n_points = n_points
        self._sole_channel = list(CHANNEL_DIMS).index("sole_force")
        rect = _corner_rectangle(self.sole_points_in_foot)
        self._rect = rect
        if rect is not None:
            pts = self.sole_points_in_foot
            self._corner_of_point = tuple(
                2 * int(p[0] == rect[1]) + int(p[1] == rect[3]) for p in pts
            )

    def reset(self) -> None:
        """Forget held readings (after a world reset)."""
        self.bank.reset()

    def sole_forces(self, contacts_in_foot: Array, forces_in_foot: Array) -> Array:
        """(l, 3) true forces at the sensor points from k contact points of one foot.

        Args:
            contacts_in_foot: (k, 2) contact positions (x, y) in the foot frame (m).
            forces_in_foot: (k, 3) floor-on-foot forces at them, foot frame (N).
        """
        if contacts_in_foot.shape[0] == 0:
            return np.zeros((self._n_points, 3))
        w = sole_point_weights(self.sole_points_in_foot, contacts_in_foot)
        return w.T @ forces_in_foot

    def sole_forces_from_contacts(
        self, contacts: list[tuple[float, float, float, float, float]]
    ) -> list[float]:
        """Fast path of :meth:`sole_forces`: the flattened (l x 3) forces at the points.

        Args:
            contacts: Per contact point (x, y, fx, fy, fz): position and floor-on-foot force
                in the foot frame (m, N).
        """
        n = self._n_points
        out = [0.0] * (3 * n)
        if not contacts:
            return out
        rect = self._rect
        if rect is None:
            w = sole_point_weights(
                self.sole_points_in_foot, np.array([c[:2] for c in contacts], dtype=float)
            )
            f = w.T @ np.array([c[2:] for c in contacts], dtype=float)
            return [float(v) for v in f.ravel()]
        # Bilinear weights are 1 - u - v + uv, v - uv, u - uv and uv: accumulate the sums of
        # f, u f, v f and u v f over the contacts, then combine them per corner.
        x0, x1, y0, y1 = rect
        lx, ly = x1 - x0, y1 - y0
        s0 = s1 = s2 = su0 = su1 = su2 = sv0 = sv1 = sv2 = sw0 = sw1 = sw2 = 0.0
        for x, y, fx, fy, fz in contacts:
            u = (x - x0) / lx
            u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
            v = (y - y0) / ly
            v = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)
            uv = u * v
            s0 += fx
            s1 += fy
            s2 += fz
            su0 += u * fx
            su1 += u * fy
            su2 += u * fz
            sv0 += v * fx
            sv1 += v * fy
            sv2 += v * fz
            sw0 += uv * fx
            sw1 += uv * fy
            sw2 += uv * fz
        return self.sole_forces_from_sums((s0, s1, s2, su0, su1, su2, sv0, sv1, sv2, sw0, sw1, sw2))

    @property
    def sole_rectangle(self) -> tuple[float, float, float, float] | None:
        """(x0, x1, y0, y1) of the sensor points when they are a rectangle's four corners
        (the bilinear rule), else None (nearest point)."""
        return self._rect

    def sole_forces_from_sums(self, sums: Sequence[float]) -> list[float]:
        """The flattened (4 x 3) corner forces from the bilinear sums over the contacts.

        Only with :attr:`sole_rectangle`. With u = (x - x0) / (x1 - x0) and
        v = (y - y0) / (y1 - y0), each clipped to [0, 1], ``sums`` are the sums over the
        contact points of f (3), u f (3), v f (3) and u v f (3), forces in the foot frame.
        """
        s0, s1, s2, su0, su1, su2, sv0, sv1, sv2, sw0, sw1, sw2 = sums
        corners = (
            (s0 - su0 - sv0 + sw0, s1 - su1 - sv1 + sw1, s2 - su2 - sv2 + sw2),  # (x0, y0)
            (sv0 - sw0, sv1 - sw1, sv2 - sw2),  # (x0, y1)
            (su0 - sw0, su1 - sw1, su2 - sw2),  # (x1, y0)
            (sw0, sw1, sw2),  # (x1, y1)
        )
        out = [0.0] * (3 * self._n_points)
        for k, c in enumerate(self._corner_of_point):
            out[3 * k], out[3 * k + 1], out[3 * k + 2] = corners[c]
        return out

    def sole_forces_due(self, step: int) -> bool:
        """The sole-force channel takes a new sample at physics step ``step``."""
        return self.bank.due(step)[self._sole_channel]

    def read(
        self,
        step: int,
        time: float,
        joint_positions: Array,
        joint_velocities: Array,
        imu_specific_force: Array,
        imu_angular_velocity: Array,
        ankle_wrench: Array,
        foot_specific_force: Array,
        sole_forces: Array,
        joint_torques: Array,
        torques_clipped: npt.NDArray[np.bool_],
    ) -> SensorReading:
        """Measure the true values (shapes as in :class:`~slipwalk.sim.readings.SensorReading`).

        Args:
            step: Physics step since the reset (0 at the reset).
            time: Simulation time (s).
        """
        x = self.bank.buffer
        for s, v in zip(
            self.bank.slices,
            (
                ankle_wrench,
                foot_specific_force,
                imu_specific_force,
                imu_angular_velocity,
                joint_positions,
                joint_velocities,
                sole_forces,
            ),
            strict=True,
        ):
            x[s] = v.ravel()
        return self._reading(step, time, joint_torques, torques_clipped)

    def read_values(
        self,
        step: int,
        time: float,
        values: Sequence[float],
        joint_torques: Array,
        torques_clipped: npt.NDArray[np.bool_],
    ) -> SensorReading:
        """:meth:`read` from one flat sequence of floats (the 1 kHz path).

        Args:
            values: Every true value, flat, in the order of
            :data:`slipwalk.sim.config.CHANNEL_DIMS`:
                ankle wrenches (2 x 6), foot specific forces (2 x 3), IMU specific force (3),
                IMU angular velocity (3), joint positions (n), joint velocities (n), sole
                forces (2 x l x 3). The sole forces are not used (any numbers will do) at a
                step where :meth:`sole_forces_due` is false.
        """
        self.bank.pack(values)
        return self._reading(step, time, joint_torques, torques_clipped)

    def read_apart(
        self,
        step: int,
        time: float,
        joint_torques: Array,
        torques_clipped: npt.NDArray[np.bool_],
        rng: np.random.Generator,
    ) -> SensorReading:
        """The last reading's true values measured again with noise and faults from ``rng``
        (:meth:`~slipwalk.sim.sensor_bank.SensorBank.measure_apart`): the suite's next
        readings are what they would have been without it."""
        values = self.bank.measure_apart(step, time, rng)
        return _new_reading(time, values, joint_torques, torques_clipped)

    def _reading(
        self,
        step: int,
        time: float,
        joint_torques: Array,
        torques_clipped: npt.NDArray[np.bool_],
    ) -> SensorReading:
        values = self.bank.measure_buffer(step, time)
        return _new_reading(time, values, joint_torques, torques_clipped)


def _new_reading(
    time: float,
    values: list[Array],
    joint_torques: Array,
    torques_clipped: npt.NDArray[np.bool_],
) -> SensorReading:
    """The reading of the bank's channel arrays (in the order of
    :data:`slipwalk.sim.config.CHANNEL_DIMS`)."""
    ft, facc, acc, gyro, q, dq, sole = values
    return new_sensor_reading(
        time=time,
        joint_positions=q,
        joint_velocities=dq,
        imu_specific_force_in_imu=acc,
        imu_angular_velocity_in_imu=gyro,
        ankle_wrench_in_foot=ft,
        foot_specific_force_in_foot=facc,
        sole_forces_in_foot=sole,
        joint_torques_applied=joint_torques,
        joint_torques_clipped=torques_clipped,
    )
