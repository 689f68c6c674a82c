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
from slipwalk.controller.walk_pattern import FootTarget

__all__ = [
    "feet_mean_yaw",
    "posture_acceleration",
    "swing_acceleration",
    "trunk_acceleration",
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


def trunk_acceleration(trunk: FrameTerms, yaw: float, gains: TaskGains) -> FloatArray:
    """Trunk angular acceleration (world axes, rad/s^2): level, facing ``yaw``, at rest."""
    err = pin.log3(yaw_rotation(yaw) @ trunk.rotation_to_world.T)
    return gains.kp * err - gains.kd * trunk.velocity[3:]


def swing_acceleration(
    foot: FrameTerms, target: FootTarget, gains: TaskGains, out: FloatArray
) -> FloatArray:
    """6-D acceleration of a swing sole tracking ``target`` (into ``out``; [linear; angular])."""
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
    return gains.kp * (np.asarray(q_reference) - np.asarray(q)) - gains.kd * np.asarray(v)
