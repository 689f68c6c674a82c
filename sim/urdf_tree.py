"""The kinematic tree of a URDF file: link masses, joints and fixed transforms.

A small read-only parser (``xml.etree``), enough to describe a robot before loading it in a
simulator: the actuated joints and their limits, the mass of a subtree (the foot below an
ankle force/torque sensor) and the pose of a frame link relative to its body (the sole frame
on the foot).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from slipwalk.core.errors import InputFileError

__all__ = ["UrdfJoint", "UrdfTree", "parse_urdf"]

MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True, slots=True)
class UrdfJoint:
    """One joint of a URDF.

    Attributes:
        name: Joint name.
        kind: ``revolute``, ``continuous``, ``prismatic``, ``fixed``, ...
        parent: Parent link.
        child: Child link.
        xyz: Origin of the child frame in the parent frame (m).
        rpy: Roll, pitch, yaw of the child frame in the parent frame (rad).
        lower: Lower position limit (rad or m), -inf if none.
        upper: Upper position limit, +inf if none.
        effort: Effort limit (N m or N), +inf if none.
        velocity: Velocity limit (rad/s or m/s), +inf if none.
    """

    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float

    def transform(self) -> npt.NDArray[np.float64]:
        """Homogeneous transform (4 x 4) of the child frame in the parent frame at q = 0."""
        return _homogeneous(self.xyz, self.rpy)


def _homogeneous(
    xyz: tuple[float, float, float], rpy: tuple[float, float, float]
) -> npt.NDArray[np.float64]:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    t = np.eye(4)
    t[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    t[:3, 3] = xyz
    return t


@dataclass(frozen=True)
class UrdfTree:
    """Links (with masses) and joints of a URDF, in file order.

    Attributes:
        path: The file.
        robot_name: The ``<robot name=...>``.
        link_masses: Mass of each link (kg), 0 for a link without an inertial block.
        joints: Every joint, in file order.
    """

    path: Path
    robot_name: str
    link_masses: dict[str, float]
    joints: tuple[UrdfJoint, ...]

    @property
    def root(self) -> str:
        """The root link (the one that is nobody's child)."""
        children = {j.child for j in self.joints}
        roots = [name for name in self.link_masses if name not in children]
        if len(roots) != 1:
            raise InputFileError(str(self.path), f"expected one root link, found {roots}")
        return roots[0]

    @property
    def total_mass(self) -> float:
        """Sum of the link masses (kg)."""
        return float(sum(self.link_masses.values()))

    def movable_joints(self) -> tuple[UrdfJoint, ...]:
        """Revolute, continuous and prismatic joints, in file order."""
        return tuple(j for j in self.joints if j.kind in MOVABLE)

    def joint(self, name: str) -> UrdfJoint:
        """The joint called ``name``."""
        for j in self.joints:
            if j.name == name:
                return j
        raise InputFileError(str(self.path), f"no joint named {name!r}")

    def parent_joint(self, link: str) -> UrdfJoint:
        """The joint whose child is ``link``."""
        self._require_link(link)
        for j in self.joints:
            if j.child == link:
                return j
        raise InputFileError(str(self.path), f"link {link!r} is the root: it has no parent joint")

    def subtree_mass(self, link: str) -> float:
        """Mass of ``link`` and every link below it (kg)."""
        self._require_link(link)
        total = self.link_masses[link]
        for j in self.joints:
            if j.parent == link:
                total += self.subtree_mass(j.child)
        return total

    def fixed_transform(self, ancestor: str, link: str) -> npt.NDArray[np.float64]:
        """Pose (4 x 4) of ``link`` in ``ancestor``, joined only by fixed joints.

        Raises:
            InputFileError: ``link`` is not below ``ancestor`` through fixed joints only.
        """
        self._require_link(ancestor)
        self._require_link(link)
        t = np.eye(4)
        current = link
        while current != ancestor:
            j = self.parent_joint(current)
            if j.kind != "fixed":
                raise InputFileError(
                    str(self.path),
                    f"{link!r} is not rigidly attached to {ancestor!r} (joint {j.name!r} "
                    f"is {j.kind})",
                )
            t = j.transform() @ t
            current = j.parent
        return t

    def has_link(self, name: str) -> bool:
        """``name`` is a link of the file."""
        return name in self.link_masses

    def _require_link(self, name: str) -> None:
        if name not in self.link_masses:
            raise InputFileError(str(self.path), f"no link named {name!r}")


def _floats(text: str | None, n: int, default: float = 0.0) -> tuple[float, ...]:
    if not text:
        return (default,) * n
    values = tuple(float(v) for v in text.split())
    if len(values) != n:
        raise ValueError(f"expected {n} numbers, got {text!r}")
    return values


def _limit(elem: ET.Element | None, key: str, default: float) -> float:
    if elem is None or elem.get(key) is None:
        return default
    return float(elem.get(key, default))


def parse_urdf(path: str | Path) -> UrdfTree:
    """Read the links and joints of the URDF at ``path``.

    Raises:
        InputFileError: missing file, invalid XML, or a malformed number.
    """
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise InputFileError(str(path), "URDF file not found") from None
    except ET.ParseError as exc:
        raise InputFileError(str(path), f"not valid XML: {exc}") from None
    try:
        masses: dict[str, float] = {}
        for link in root.findall("link"):
            mass = link.find("inertial/mass")
            masses[link.get("name", "")] = (
                float(mass.get("value", 0.0)) if mass is not None else 0.0
            )
        joints = []
        for j in root.findall("joint"):
            origin = j.find("origin")
            limit = j.find("limit")
            kind = j.get("type", "")
            continuous = kind == "continuous"
            xyz = _floats(origin.get("xyz") if origin is not None else None, 3)
            rpy = _floats(origin.get("rpy") if origin is not None else None, 3)
            joints.append(
                UrdfJoint(
                    name=j.get("name", ""),
                    kind=kind,
                    parent=j.find("parent").get("link", ""),  # type: ignore[union-attr]
                    child=j.find("child").get("link", ""),  # type: ignore[union-attr]
                    xyz=(xyz[0], xyz[1], xyz[2]),
                    rpy=(rpy[0], rpy[1], rpy[2]),
                    lower=-math.inf if continuous else _limit(limit, "lower", -math.inf),
                    upper=math.inf if continuous else _limit(limit, "upper", math.inf),
                    effort=_limit(limit, "effort", math.inf),
                    velocity=_limit(limit, "velocity", math.inf),
                )
            )
    except (ValueError, AttributeError) as exc:
        raise InputFileError(str(path), f"malformed URDF: {exc}") from None
    return UrdfTree(path, root.get("name", ""), masses, tuple(joints))
