"""What the rest of the project needs to know about a robot: :class:`RobotDescription`.

One description for every robot, built from :class:`~slipwalk.sim.config.RobotConfig` by
:func:`describe_robot`: the generated SURALP-like biped (``kind = "generated"``) or a URDF
file such as Talos (``kind = "urdf"``). On both, the sole frames are links named
``left_foot`` and ``right_foot`` (origin at the sole centre, x forward, z up), the trunk is
``trunk`` and the IMU ``imu`` (added as fixed frames to an imported URDF when missing), so a
controller written against the description does not assume one robot.
"""

from __future__ import annotations

import logging
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from slipwalk.core.errors import FieldError
from slipwalk.sim.config import RobotConfig
from slipwalk.sim.urdf import biped_joint_names, biped_standing_pose, biped_urdf, write_urdf
from slipwalk.sim.urdf_import import prepare_urdf, resolve_package_uri
from slipwalk.sim.urdf_tree import UrdfTree, parse_urdf

__all__ = ["FOOT_FRAMES", "RobotDescription", "default_urdf_dir", "describe_robot"]

logger = logging.getLogger(__name__)

#: Names of the (left, right) sole frames on every robot.
FOOT_FRAMES = ("left_foot", "right_foot")


@dataclass(frozen=True, slots=True)
class RobotDescription:
    """A robot as the simulator, the controller and the estimators see it.

    Attributes:
        name: Robot name.
        urdf_path: The URDF to load (PyBullet, pinocchio with a free-flyer, placo).
        root_link: Root link of the URDF, the floating base.
        joint_names: Actuated joints, in the order of every joint vector (q, dq, torques).
        torque_limits: Torque limit per joint (N m).
        position_limits: (lower, upper) per joint (rad).
        standing_joint_positions: Standing configuration per joint (rad), feet flat.
        foot_frames: ``("left_foot", "right_foot")``: sole-centre frames, x forward, z up.
        foot_links: (left, right) foot bodies carrying the sole collision, below the ankle
            force/torque sensors.
        ankle_joints: (left, right) joints holding the ankle F/T sensors (parents of
            ``foot_links``); the sensor point is their origin, the ankle point.
        ankle_in_foot: Ankle point in the sole frame, per foot (m).
        sole_size: Sole (length along x, width along y) (m).
        trunk_link: ``"trunk"``.
        imu_link: ``"imu"``, the trunk IMU frame.
        total_mass: Mass of the robot (kg).
        foot_masses: Mass below each ankle F/T sensor, (left, right) (kg): m_f of Eq. 4.
    """

    name: str
    urdf_path: Path
    root_link: str
    joint_names: tuple[str, ...]
    torque_limits: tuple[float, ...]
    position_limits: tuple[tuple[float, float], ...]
    standing_joint_positions: tuple[float, ...]
    foot_frames: tuple[str, str]
    foot_links: tuple[str, str]
    ankle_joints: tuple[str, str]
    ankle_in_foot: tuple[tuple[float, float, float], tuple[float, float, float]]
    sole_size: tuple[float, float]
    trunk_link: str
    imu_link: str
    total_mass: float
    foot_masses: tuple[float, float]

    @property
    def n_joints(self) -> int:
        """Number of actuated joints."""
        return len(self.joint_names)

    def joint_index(self, name: str) -> int:
        """Position of joint ``name`` in the joint vectors."""
        return self.joint_names.index(name)


def default_urdf_dir() -> Path:
    """Where generated URDF files go by default: ``$TMPDIR/slipwalk-urdf``."""
    return Path(tempfile.gettempdir()) / "slipwalk-urdf"


def _ankle_in_sole(tree: UrdfTree, foot_link: str, sole: str) -> tuple[float, float, float]:
    t_foot_sole = tree.fixed_transform(foot_link, sole)
    p = np.linalg.inv(t_foot_sole) @ np.array([0.0, 0.0, 0.0, 1.0])
    return float(p[0]), float(p[1]), float(p[2])


def describe_robot(config: RobotConfig, directory: str | Path | None = None) -> RobotDescription:
    """Build the robot of ``config``, writing its URDF under ``directory``.

    Args:
        config: The ``[robot]`` section.
        directory: Folder for the generated (or adapted) URDF; default :func:`default_urdf_dir`.

    Raises:
        InputFileError: the URDF (kind ``"urdf"``) or a package it needs is missing.
        FieldError: a link or joint named in ``[robot.urdf]`` is not in the file.
    """
    directory = Path(directory) if directory is not None else default_urdf_dir()
    if config.kind == "generated":
        return _describe_generated(config, directory)
    return _describe_urdf(config, directory)


def _describe_generated(config: RobotConfig, directory: Path) -> RobotDescription:
    b = config.biped
    path = write_urdf(biped_urdf(b, config.name), directory, config.name)
    tree = parse_urdf(path)
    names = biped_joint_names()
    joints = [tree.joint(n) for n in names]
    foot_links = ("left_foot_link", "right_foot_link")
    return RobotDescription(
        name=config.name,
        urdf_path=path,
        root_link=tree.root,
        joint_names=names,
        torque_limits=tuple(j.effort for j in joints),
        position_limits=tuple((j.lower, j.upper) for j in joints),
        standing_joint_positions=biped_standing_pose(b),
        foot_frames=FOOT_FRAMES,
        foot_links=foot_links,
        ankle_joints=("left_ankle_roll", "right_ankle_roll"),
        ankle_in_foot=(
            _ankle_in_sole(tree, foot_links[0], FOOT_FRAMES[0]),
            _ankle_in_sole(tree, foot_links[1], FOOT_FRAMES[1]),
        ),
        sole_size=(b.foot_length, b.foot_width),
        trunk_link="trunk",
        imu_link="imu",
        total_mass=tree.total_mass,
        foot_masses=(tree.subtree_mass(foot_links[0]), tree.subtree_mass(foot_links[1])),
    )


def _require_links(tree: UrdfTree, key: str, names: tuple[str, ...]) -> None:
    for name in names:
        if not tree.has_link(name):
            close = sorted(n for n in tree.link_masses if n.split("_")[0] in name)[:8]
            raise FieldError(
                f"robot.urdf.{key}", name, f"a link of {tree.path.name} (e.g. {', '.join(close)})"
            )


def _describe_urdf(config: RobotConfig, directory: Path) -> RobotDescription:
    u = config.urdf
    source = resolve_package_uri(u.path)
    original = parse_urdf(source)
    _require_links(original, "foot_links", u.foot_links)
    _require_links(original, "sole_frames", u.sole_frames)
    _require_links(original, "trunk_link", (u.trunk_link,))
    _require_links(original, "imu_link", (u.imu_link,))
    aliases = {
        FOOT_FRAMES[0]: u.sole_frames[0],
        FOOT_FRAMES[1]: u.sole_frames[1],
        "trunk": u.trunk_link,
        "imu": u.imu_link,
    }
    path = prepare_urdf(
        source, aliases, set(original.link_masses), directory, config.name, u.frame_link_mass
    )
    tree = parse_urdf(path)
    movable = {j.name: j for j in tree.movable_joints()}
    names = u.joint_names or tuple(movable)
    for name in names:
        if name not in movable:
            raise FieldError("robot.urdf.joint_names", name, f"a movable joint of {source.name}")
    joints = [movable[n] for n in names]
    if u.torque_limits:
        torque = tuple(u.torque_limits)
        if len(torque) != len(names):
            raise FieldError(
                "robot.urdf.torque_limits",
                list(torque),
                f"a list of {len(names)} numbers, one per actuated joint, or empty",
            )
    else:
        torque = tuple(j.effort for j in joints)
        for j in joints:
            if not math.isfinite(j.effort) or j.effort <= 0.0:
                raise FieldError(
                    "robot.urdf.torque_limits",
                    [],
                    f"a list of {len(names)} limits: joint {j.name!r} has no effort limit",
                )
    standing = dict.fromkeys(names, 0.0)
    for name, q in zip(u.standing_joint_names, u.standing_joint_positions, strict=True):
        if name not in standing:
            raise FieldError(
                "robot.urdf.standing_joint_names", name, "names of actuated joints (joint_names)"
            )
        standing[name] = q
    ankle_joints = (
        tree.parent_joint(u.foot_links[0]).name,
        tree.parent_joint(u.foot_links[1]).name,
    )
    description = RobotDescription(
        name=config.name,
        urdf_path=path,
        root_link=tree.root,
        joint_names=tuple(names),
        torque_limits=torque,
        position_limits=tuple((j.lower, j.upper) for j in joints),
        standing_joint_positions=tuple(standing[n] for n in names),
        foot_frames=FOOT_FRAMES,
        foot_links=(u.foot_links[0], u.foot_links[1]),
        ankle_joints=ankle_joints,
        ankle_in_foot=(
            _ankle_in_sole(tree, u.foot_links[0], FOOT_FRAMES[0]),
            _ankle_in_sole(tree, u.foot_links[1], FOOT_FRAMES[1]),
        ),
        sole_size=u.sole_size,
        trunk_link="trunk",
        imu_link="imu",
        total_mass=tree.total_mass,
        foot_masses=(tree.subtree_mass(u.foot_links[0]), tree.subtree_mass(u.foot_links[1])),
    )
    logger.debug("robot %s from %s: %d joints", config.name, source, len(names))
    return description
