r"""The walker's task laws: desired accelerations from references, shared with cross-checks.

Each law is a second-order PD around a reference with its feed-forward acceleration,
:math:`\ddot x_{des} = \ddot x_{ref} + k_p (x_{ref} - x) + k_d (\dot x_{ref} - \dot x)`;
orientations use the rotation vector :math:`\log(R_{ref} R^T)` in world axes.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from slipwalk.controller.config import TaskGains
from slipwalk.controller.robot_model import FrameTerms
from slipwalk.controller.walk_pattern import FootTarget, PatternSample

__all__ = [
    "dcm_com_acceleration",
    "dcm_com_acceleration_reference",
    "feet_mean_yaw",
    "posture_acceleration",
    "posture_acceleration_reference",
    "swing_acceleration",
    "swing_acceleration_reference",
    "trunk_acceleration",
    "trunk_acceleration_reference",
    "yaw_rotation",
]

FloatArray = npt.NDArray[np.float64]


def yaw_rotation(yaw: float) -> FloatArray:
    """Rotation about the world z axis by ``yaw`` (rad)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def feet_mean_yaw(left_yaw: float, right_yaw: float) -> float:
    """Mean heading of the two feet (rad), the short way round."""
    yaw = 0.5 * (left_yaw + right_yaw)
    if abs(left_yaw - right_yaw) > math.pi:
        yaw += math.pi
    return yaw


# The laws below run every tick on 3-vectors: their element-wise arithmetic is written on
# Python floats (the same operations in the same order as on arrays, so the same floats,
# without NumPy's cost per call); the rotation products stay NumPy's.


def _pd(
    feed_forward: list[float],
    kp: float,
    error: list[float],
    kd: float,
    reference_velocity: list[float],
    velocity: list[float],
) -> list[float]:
    """``feed_forward + kp * error + kd * (reference_velocity - velocity)``, per element."""
    return [
        a + kp * e + kd * (r - v)
        for a, e, r, v in zip(feed_forward, error, reference_velocity, velocity, strict=True)
    ]


def trunk_acceleration(trunk: FrameTerms, yaw: float, gains: TaskGains) -> FloatArray:
    """Trunk angular acceleration (world axes, rad/s^2): level, facing ``yaw``, at rest."""
    err = pin.log3(yaw_rotation(yaw) @ trunk.rotation_to_world.T).tolist()
    kp, kd = gains.kp, gains.kd
    return np.array(
        [kp * e - kd * w for e, w in zip(err, trunk.velocity[3:].tolist(), strict=True)]
    )


def swing_acceleration(
    foot: FrameTerms, target: FootTarget, gains: TaskGains, out: FloatArray
) -> FloatArray:
    """6-D acceleration of a swing sole tracking ``target`` (into ``out``; [linear; angular])."""
    kp, kd = gains.kp, gains.kd
    velocity = foot.velocity.tolist()
    position_error = [
        p - q
        for p, q in zip(
            target.position_in_world.tolist(), foot.position_in_world.tolist(), strict=True
        )
    ]
    rot_err = pin.log3(yaw_rotation(target.yaw_in_world) @ foot.rotation_to_world.T).tolist()
    out[:] = _pd(
        target.linear_acceleration_in_world.tolist(),
        kp,
        position_error,
        kd,
        target.linear_velocity_in_world.tolist(),
        velocity[:3],
    ) + _pd(
        target.angular_acceleration_in_world.tolist(),
        kp,
        rot_err,
        kd,
        target.angular_velocity_in_world.tolist(),
        velocity[3:],
    )
    return out


def dcm_com_acceleration(
    com: FloatArray,
    com_velocity: FloatArray,
    sample: PatternSample,
    omega: float,
    dcm_gain: float,
    gains: TaskGains,
    zmp_command_out: FloatArray,
    acceleration_out: FloatArray,
) -> None:
    r"""The CoM acceleration (m/s^2, world) of the DCM feedback around the pattern's
    ``sample``, and the ZMP it commands (m, x y), into the two buffers.

    With :math:`\xi = c + \dot c / \omega` (``omega`` in 1/s), the commanded ZMP is
    :math:`p = p_{ref} + (1 + k_\xi / \omega)(\xi - \xi_{ref})` and
    :math:`\ddot c_{xy} = \omega^2 (c - p)`; the height by PD around the reference.
    """
    w = omega
    cx, cy, cz = com.tolist()
    vx, vy, vz = com_velocity.tolist()
    rx, ry, rz = sample.com_position_in_world.tolist()
    rvx, rvy, rvz = sample.com_velocity_in_world.tolist()
    px, py = sample.zmp_model_in_world.tolist()
    gain = 1.0 + dcm_gain / w
    zx = px + gain * ((cx + vx / w) - (rx + rvx / w))
    zy = py + gain * ((cy + vy / w) - (ry + rvy / w))
    zmp_command_out[:] = (zx, zy)
    w2 = w * w
    acceleration_out[:] = (
        w2 * (cx - zx),
        w2 * (cy - zy),
        sample.com_acceleration_in_world[2] + gains.kp * (rz - cz) + gains.kd * (rvz - vz),
    )


def dcm_com_acceleration_reference(
    com: FloatArray,
    com_velocity: FloatArray,
    sample: PatternSample,
    omega: float,
    dcm_gain: float,
    gains: TaskGains,
    zmp_command_out: FloatArray,
    acceleration_out: FloatArray,
) -> None:
    """:func:`dcm_com_acceleration` on arrays (the reference its tests compare it with)."""
    w = omega
    c, cd = com, com_velocity
    c_ref, cd_ref = sample.com_position_in_world, sample.com_velocity_in_world
    xi = c[:2] + cd[:2] / w
    xi_ref = c_ref[:2] + cd_ref[:2] / w
    zmp_command_out[:] = sample.zmp_model_in_world + (1.0 + dcm_gain / w) * (xi - xi_ref)
    acceleration_out[:2] = w * w * (c[:2] - zmp_command_out)
    acceleration_out[2] = (
        sample.com_acceleration_in_world[2]
        + gains.kp * (c_ref[2] - c[2])
        + gains.kd * (cd_ref[2] - cd[2])
    )


def trunk_acceleration_reference(trunk: FrameTerms, yaw: float, gains: TaskGains) -> FloatArray:
    """:func:`trunk_acceleration` on arrays (the reference its tests compare it with)."""
    err = pin.log3(yaw_rotation(yaw) @ trunk.rotation_to_world.T)
    return gains.kp * err - gains.kd * trunk.velocity[3:]


def swing_acceleration_reference(
    foot: FrameTerms, target: FootTarget, gains: TaskGains, out: FloatArray
) -> FloatArray:
    """:func:`swing_acceleration` on arrays (the reference its tests compare it with)."""
    out[:3] = (
        target.linear_acceleration_in_world
        + gains.kp * (target.position_in_world - foot.position_in_world)
        + gains.kd * (target.linear_velocity_in_world - foot.velocity[:3])
    )
    rot_err = pin.log3(yaw_rotation(target.yaw_in_world) @ foot.rotation_to_world.T)
    out[3:] = (
        target.angular_acceleration_in_world
        + gains.kp * rot_err
        + gains.kd * (target.angular_velocity_in_world - foot.velocity[3:])
    )
    return out


def posture_acceleration(
    q_reference: npt.ArrayLike, q: npt.ArrayLike, v: npt.ArrayLike, gains: TaskGains
) -> FloatArray:
    """Joint accelerations towards a posture, at rest (rad/s^2)."""
    kp, kd = gains.kp, gains.kd
    return np.array(
        [
            kp * (r - x) - kd * w
            for r, x, w in zip(
                np.asarray(q_reference, dtype=np.float64).tolist(),
                np.asarray(q, dtype=np.float64).tolist(),
                np.asarray(v, dtype=np.float64).tolist(),
                strict=True,
            )
        ]
    )


def posture_acceleration_reference(
    q_reference: npt.ArrayLike, q: npt.ArrayLike, v: npt.ArrayLike, gains: TaskGains
) -> FloatArray:
    """:func:`posture_acceleration` on arrays (the reference its tests compare it with)."""
    return gains.kp * (np.asarray(q_reference) - np.asarray(q)) - gains.kd * np.asarray(v)
