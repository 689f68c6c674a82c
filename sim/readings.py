"""What one physics tick returns: :class:`SensorReading` (for the controller and the
estimators) and :class:`GroundTruth` (for metrics only).

Frames and units: "world" is x forward, y left, z up, the floor at z = 0; "foot" is the sole
frame (origin at the sole centre, x forward, z normal to the sole, up); "IMU" is the IMU
link's frame. Arrays indexed by foot have the left foot at index 0 and the right at 1.
The reading's arrays are read-only views: copy before modifying. What a tick returns stays
valid after later ticks, unless the world was made with ``reuse_buffers=True`` (then the next
tick overwrites the arrays in place).

Sign conventions of the sensors (see :mod:`slipwalk.sim.sensors`):

* ``ankle_wrench_in_foot[i] = (fx, fy, fz, mx, my, mz)``: the wrench the foot exerts on the
  leg at the ankle F/T sensor, forces in N, moments in N m about the ankle point, both
  expressed in the foot frame. A foot standing still reads the ground's contact wrench
  (moved to the ankle) minus the foot's weight: fz > 0 when loaded, and (fx, fy) has the sign
  of the floor's friction force on the foot. A sliding foot of mass m_f with acceleration a
  reads ``F_ground + m_f (g - a)``.
* ``foot_specific_force_in_foot[i]`` and ``imu_specific_force_in_imu``: accelerometers,
  the specific force a - g (m/s^2) in the sensor's frame: +9.81 on z for a level foot at
  rest.
* ``sole_forces_in_foot[i, k]``: the force (N) the floor exerts on the sole at sensor point
  k, in the foot frame: (friction x, friction y, normal), normal > 0 when pressed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
import numpy.typing as npt

__all__ = [
    "FootTruth",
    "GroundTruth",
    "SensorReading",
    "new_foot_truth",
    "new_ground_truth",
    "new_sensor_reading",
]

Array = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, slots=True)
class SensorReading:
    """Every sensor of the robot at one tick (held between a sensor's samples; NaN = dropout).

    Attributes:
        time: Simulation time (s).
        joint_positions: Encoders, per actuated joint (rad), order of
            ``RobotDescription.joint_names``.
        joint_velocities: Joint velocities (rad/s).
        imu_specific_force_in_imu: Trunk IMU accelerometer, a - g in the IMU frame (m/s^2).
        imu_angular_velocity_in_imu: Trunk IMU rate gyro, in the IMU frame (rad/s).
        ankle_wrench_in_foot: (2, 6) ankle F/T sensors, foot on leg, foot frame, moments about
            the ankle point (N, N m).
        foot_specific_force_in_foot: (2, 3) foot accelerometers at the sole centre, a - g in
            the foot frame (m/s^2).
        sole_forces_in_foot: (2, l, 3) sole contact-force sensors: floor on sole at each of
            the l sensor points, foot frame (N).
        joint_torques_applied: Torques applied this tick, after clipping (N m).
        joint_torques_clipped: Which commanded torques exceeded their limit.
    """

    time: float
    joint_positions: Array
    joint_velocities: Array
    imu_specific_force_in_imu: Array
    imu_angular_velocity_in_imu: Array
    ankle_wrench_in_foot: Array
    foot_specific_force_in_foot: Array
    sole_forces_in_foot: Array
    joint_torques_applied: Array
    joint_torques_clipped: BoolArray


@dataclass(frozen=True, slots=True)
class FootTruth:
    """The true contact state of one foot at one tick.

    Attributes:
        in_contact: The foot's collision touches the floor (some positive normal force).
        n_contact_points: Number of PyBullet contact points of the foot.
        force_in_world: Total contact force of the floor on the foot (N).
        moment_in_world: Its moment about the sole centre, world axes (N m).
        cop_in_world: Centre of pressure, the normal-force-weighted mean of the contact points
            (m); NaN out of contact.
        normal_force: F_N, the sum of the contact points' normal forces (N).
        tangential_force: |F_t|, the norm of the force's component in the floor plane (N).
        sole_position_in_world: Sole centre (m).
        sole_velocity_in_world: Velocity of the sole centre, v + w x r from the foot's CoM
            velocity (m/s); the floor is static, so this is the sliding velocity.
        sliding_speed: Norm of its component in the floor plane (m/s).
        mu: True Coulomb coefficient under the foot, normal-force-weighted over its contact
            points (a foot across two patches gets the weighted mean); NaN out of contact.
        mu_static: True static coefficient (mu x static_ratio with the emulation on, else mu).
        mu_applied: Coefficient applied by the engine this tick (mu(v) with the emulation,
            else mu).
        friction_limit: mu x F_N, the Coulomb friction force available (N).
    """

    in_contact: bool
    n_contact_points: int
    force_in_world: Array
    moment_in_world: Array
    cop_in_world: Array
    normal_force: float
    tangential_force: float
    sole_position_in_world: Array
    sole_velocity_in_world: Array
    sliding_speed: float
    mu: float
    mu_static: float
    mu_applied: float
    friction_limit: float

    @property
    def friction_ratio(self) -> float:
        """|F_t| / F_N (1); NaN out of contact."""
        return self.tangential_force / self.normal_force if self.normal_force > 0.0 else np.nan


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """The true state of the world at one tick, for metrics only.

    Attributes:
        time: Simulation time (s).
        feet: (left, right) :class:`FootTruth`.
        other_contact: A link other than the feet touches the floor.
        base_position_in_world: Origin of the root link's URDF frame (m).
        base_orientation_in_world: Its orientation, quaternion (x, y, z, w).
        base_linear_velocity_in_world: Velocity of the root frame's origin (m/s).
        base_angular_velocity_in_world: Angular velocity of the root link (rad/s).
        com_position_in_world: Centre of mass of the whole robot (m).
        com_velocity_in_world: Its velocity (m/s).
        joint_positions: True joint positions (rad).
        joint_velocities: True joint velocities (rad/s).
        trunk_height: Height of the trunk frame's origin (m).
        trunk_tilt: Angle between the trunk's z axis and the vertical (rad).
        fallen: trunk_height or trunk_tilt beyond the ``[sim]`` limits.
    """

    time: float
    feet: tuple[FootTruth, FootTruth]
    other_contact: bool
    base_position_in_world: Array
    base_orientation_in_world: Array
    base_linear_velocity_in_world: Array
    base_angular_velocity_in_world: Array
    com_position_in_world: Array
    com_velocity_in_world: Array
    joint_positions: Array
    joint_velocities: Array
    trunk_height: float
    trunk_tilt: float
    fallen: bool


# ---- Fast constructors, for the 1 kHz loop ----------------------------------------------------

_T = TypeVar("_T")


def _fast_init(cls: type[_T]) -> Callable[..., _T]:
    """A constructor of the frozen, slotted dataclass ``cls``, same arguments, same object.

    The dataclass ``__init__`` of a frozen class sets each field with
    ``object.__setattr__(self, name, value)``; this one calls the slots' own setters, about
    twice as fast (four objects per tick).
    """
    fields = dataclasses.fields(cls)  # type: ignore[arg-type]
    for f in fields:
        if not f.init or f.default is not dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{f.name}: only plain fields are supported")
    names = [f.name for f in fields]
    namespace: dict[str, Any] = {"_new": object.__new__, "_cls": cls}
    namespace.update({f"_set_{n}": cls.__dict__[n].__set__ for n in names})
    body = "".join(f"    _set_{n}(self, {n})\n" for n in names)
    code = f"def new({', '.join(names)}):\n    self = _new(_cls)\n{body}    return self\n"
    exec(code, namespace)  # generated from the field names, as dataclasses does
    new: Callable[..., _T] = namespace["new"]
    new.__name__ = new.__qualname__ = f"new_{cls.__name__}"
    new.__doc__ = f"Same as ``{cls.__name__}(...)``, faster (see :func:`_fast_init`)."
    return new


if TYPE_CHECKING:  # type-checked as the classes themselves
    new_foot_truth = FootTruth
    new_ground_truth = GroundTruth
    new_sensor_reading = SensorReading
else:
    new_foot_truth = _fast_init(FootTruth)
    new_ground_truth = _fast_init(GroundTruth)
    new_sensor_reading = _fast_init(SensorReading)
