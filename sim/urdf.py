"""URDF of the SURALP-like biped, generated from :class:`~slipwalk.sim.config.BipedConfig`.

The robot (paper, section 6 and Table I): a trunk ``trunk`` (the floating base, arms and head
lumped in) and two 6-DoF legs with joints ``{left,right}_{hip_yaw, hip_roll, hip_pitch, knee,
ankle_pitch, ankle_roll}``. The hip axes intersect at the hip point, the ankle axes at the
ankle point; the knee axis is ``upper_leg_length`` below the hip, the ankle point
``lower_leg_length`` below the knee and ``sole_to_ankle`` above the sole. The foot body
``{side}_foot_link`` (below the ankle roll joint, which carries the ankle F/T sensor) has a box
collision of ``foot_length`` x ``foot_width``; fixed frame links ``left_foot`` and
``right_foot`` sit at the sole centres (x forward, z up) and ``imu`` on the trunk.

Every link has an inertial block (PyBullet gives a link without one a mass of 1 kg): frame
links get ``frame_link_mass``. The inertias are those of solid boxes, cylinders and spheres of
the links' sizes, diagonal in the link frame. The file name holds a hash of the content, so
runs with different robots in parallel never write over each other's file.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from slipwalk.sim.config import LEG_JOINTS, BipedConfig

__all__ = ["biped_joint_names", "biped_standing_pose", "biped_urdf", "write_urdf"]

_SIDES = (("left", 1.0), ("right", -1.0))
_MIRRORED = (True, True, False, False, False, True)  # yaw, roll, pitch, knee, pitch, roll
_AXES = ("0 0 1", "1 0 0", "0 1 0", "0 1 0", "0 1 0", "1 0 0")
_FRAME_INERTIA = 1e-6  # kg m^2, inertia of the frame links (negligible, but not zero)


def biped_joint_names() -> tuple[str, ...]:
    """Actuated joints of the generated biped, in order: left leg then right leg."""
    return tuple(f"{side}_{j}" for side, _ in _SIDES for j in LEG_JOINTS)


def biped_standing_pose(config: BipedConfig) -> tuple[float, ...]:
    """Standing joint positions (rad) in the order of :func:`biped_joint_names`."""
    left = config.standing_pose
    right = tuple(-q if m else q for q, m in zip(left, _MIRRORED, strict=True))
    return (*left, *right)


def _leg_limits(config: BipedConfig, sign: float) -> list[tuple[float, float]]:
    out = []
    for lo, hi, mirrored in zip(config.joint_lower, config.joint_upper, _MIRRORED, strict=True):
        out.append((-hi, -lo) if mirrored and sign < 0 else (lo, hi))
    return out


def _f(x: float) -> str:
    return f"{x:.9g}"


def _v(*xs: float) -> str:
    return " ".join(_f(x) for x in xs)


def _inertial(
    mass: float, com: tuple[float, float, float], ixx: float, iyy: float, izz: float
) -> str:
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_v(*com)}" rpy="0 0 0"/>\n'
        f'      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" '
        f'izz="{_f(izz)}"/>\n'
        "    </inertial>\n"
    )


def _box_inertia(mass: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    return (
        mass * (sy * sy + sz * sz) / 12.0,
        mass * (sx * sx + sz * sz) / 12.0,
        mass * (sx * sx + sy * sy) / 12.0,
    )


def _cylinder_inertia(mass: float, radius: float, length: float) -> tuple[float, float, float]:
    side = mass * (3.0 * radius * radius + length * length) / 12.0
    return side, side, 0.5 * mass * radius * radius


def _sphere_inertia(mass: float, radius: float) -> tuple[float, float, float]:
    i = 0.4 * mass * radius * radius
    return i, i, i


def _geometry(kind: str, size: tuple[float, ...]) -> str:
    if kind == "box":
        return f'<box size="{_v(*size)}"/>'
    if kind == "cylinder":
        return f'<cylinder radius="{_f(size[0])}" length="{_f(size[1])}"/>'
    return f'<sphere radius="{_f(size[0])}"/>'


def _shape(
    tag: str, kind: str, size: tuple[float, ...], xyz: tuple[float, float, float], material: str
) -> str:
    mat = f'      <material name="{material}"/>\n' if tag == "visual" else ""
    return (
        f"    <{tag}>\n"
        f'      <origin xyz="{_v(*xyz)}" rpy="0 0 0"/>\n'
        f"      <geometry>{_geometry(kind, size)}</geometry>\n"
        f"{mat}"
        f"    </{tag}>\n"
    )


def _link(name: str, body: str) -> str:
    return f"  <link name={quoteattr(name)}>\n{body}  </link>\n"


def _joint(
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    axis: str | None = None,
    limits: tuple[float, float, float, float] | None = None,
) -> str:
    text = (
        f'  <joint name="{name}" type="{kind}">\n'
        f'    <parent link="{parent}"/>\n'
        f'    <child link="{child}"/>\n'
        f'    <origin xyz="{_v(*xyz)}" rpy="0 0 0"/>\n'
    )
    if axis is not None:
        text += f'    <axis xyz="{axis}"/>\n'
    if limits is not None:
        lo, hi, effort, velocity = limits
        text += (
            f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{_f(effort)}" '
            f'velocity="{_f(velocity)}"/>\n'
            '    <dynamics damping="0" friction="0"/>\n'
        )
    return text + "  </joint>\n"


def _frame_link(name: str, mass: float) -> str:
    i = _FRAME_INERTIA
    return _link(name, _inertial(mass, (0.0, 0.0, 0.0), i, i, i))


def biped_urdf(config: BipedConfig, name: str = "suralp") -> str:
    """The URDF text of the biped described by ``config``.

    Args:
        config: Dimensions (m), masses (kg) and limits (rad, N m, rad/s).
        name: The robot's name in the file.
    """
    c = config
    parts = [
        '<?xml version="1.0"?>\n',
        "<!-- Generated by slipwalk.sim.urdf from [robot.biped]; do not edit. -->\n",
        f"<robot name={quoteattr(name)}>\n",
        '  <material name="trunk"><color rgba="0.55 0.6 0.7 1"/></material>\n',
        '  <material name="leg"><color rgba="0.8 0.8 0.82 1"/></material>\n',
        '  <material name="joint"><color rgba="0.25 0.25 0.3 1"/></material>\n',
        '  <material name="foot"><color rgba="0.2 0.3 0.6 1"/></material>\n',
    ]
    sx, sy, sz = c.trunk_size
    trunk_body = _inertial(
        c.trunk_mass, (0.0, 0.0, c.trunk_com_z), *_box_inertia(c.trunk_mass, sx, sy, sz)
    )
    trunk_body += _shape("visual", "box", c.trunk_size, (0.0, 0.0, c.trunk_box_z), "trunk")
    trunk_body += _shape("collision", "box", c.trunk_size, (0.0, 0.0, c.trunk_box_z), "trunk")
    parts.append(_link("trunk", trunk_body))
    parts.append(_frame_link("imu", c.frame_link_mass))
    parts.append(_joint("imu_fixed", "fixed", "trunk", "imu", c.imu_position))

    hub = 0.06  # m, radius of the hub spheres at the hip and ankle (inertia and visual)
    for side, sign in _SIDES:
        limits = _leg_limits(c, sign)
        names = [f"{side}_{j}" for j in LEG_JOINTS]
        links = [
            f"{side}_hip_yaw_link",
            f"{side}_hip_roll_link",
            f"{side}_thigh_link",
            f"{side}_shank_link",
            f"{side}_ankle_link",
            f"{side}_foot_link",
        ]
        origins: list[tuple[float, float, float]] = [
            (0.0, sign * 0.5 * c.hip_width, -c.hip_offset_z),
            (0.0, 0.0, 0.0),
            (0.0, 0.0, 0.0),
            (0.0, 0.0, -c.upper_leg_length),
            (0.0, 0.0, -c.lower_leg_length),
            (0.0, 0.0, 0.0),
        ]
        parents = ["trunk", *links[:-1]]
        for i in range(6):
            lo, hi = limits[i]
            parts.append(
                _joint(
                    names[i],
                    "revolute",
                    parents[i],
                    links[i],
                    origins[i],
                    _AXES[i],
                    (lo, hi, c.torque_limits[i], c.velocity_limits[i]),
                )
            )
            parts.append(_link(links[i], _leg_link_body(c, i, hub)))
        sole = (c.ankle_offset_x, 0.0, -c.sole_to_ankle)
        parts.append(_frame_link(f"{side}_foot", c.frame_link_mass))
        parts.append(_joint(f"{side}_foot_fixed", "fixed", links[-1], f"{side}_foot", sole))
    parts.append("</robot>\n")
    return "".join(parts)


def _leg_link_body(c: BipedConfig, index: int, hub: float) -> str:
    """Inertial, visual and collision blocks of leg link ``index`` (order of LEG_JOINTS)."""
    r = c.leg_radius
    if index == 0:
        body = _inertial(c.hip_yaw_mass, (0.0, 0.0, 0.0), *_sphere_inertia(c.hip_yaw_mass, hub))
        return body + _shape("visual", "sphere", (hub,), (0.0, 0.0, 0.0), "joint")
    if index == 1:
        body = _inertial(c.hip_roll_mass, (0.0, 0.0, 0.0), *_sphere_inertia(c.hip_roll_mass, hub))
        return body + _shape("visual", "sphere", (0.8 * hub,), (0.0, 0.0, 0.0), "joint")
    if index in (2, 3):
        length = c.upper_leg_length if index == 2 else c.lower_leg_length
        mass = c.thigh_mass if index == 2 else c.shank_mass
        centre = (0.0, 0.0, -0.5 * length)
        body = _inertial(mass, centre, *_cylinder_inertia(mass, r, length))
        body += _shape("visual", "cylinder", (r, length), centre, "leg")
        if c.leg_collisions and length > 3.0 * r:
            # Shortened by r at each end, so that thigh and shank never touch at the knee.
            body += _shape("collision", "cylinder", (r, length - 2.0 * r), centre, "leg")
        return body
    if index == 4:
        body = _inertial(c.ankle_mass, (0.0, 0.0, 0.0), *_sphere_inertia(c.ankle_mass, 0.5 * hub))
        return body + _shape("visual", "sphere", (0.7 * hub,), (0.0, 0.0, 0.0), "joint")
    # Foot: the sole plate (collision) and the structure between it and the ankle.
    h = c.sole_to_ankle
    com = (c.ankle_offset_x, 0.0, -0.5 * h)
    body = _inertial(
        c.foot_mass, com, *_box_inertia(c.foot_mass, c.foot_length, c.foot_width, 0.5 * h)
    )
    plate = (c.foot_length, c.foot_width, c.sole_thickness)
    plate_centre = (c.ankle_offset_x, 0.0, -h + 0.5 * c.sole_thickness)
    body += _shape("visual", "box", plate, plate_centre, "foot")
    pillar = h - c.sole_thickness
    body += _shape(
        "visual",
        "box",
        (0.4 * c.foot_length, 0.5 * c.foot_width, pillar),
        (0.0, 0.0, -0.5 * pillar),
        "joint",
    )
    body += _shape("collision", "box", plate, plate_centre, "foot")
    return body


def write_urdf(text: str, directory: str | Path, stem: str) -> Path:
    """Write ``text`` to ``directory/{stem}-{hash}.urdf`` and return the path.

    The name holds the first 16 hex digits of the content's SHA-256, so the same robot maps to
    the same file and different robots never clash; the file is written to a temporary name
    and renamed, so parallel writers of the same robot are safe.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = directory / f"{stem}-{digest}.urdf"
    if path.exists() and path.read_text() == text:
        return path
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{stem}-", suffix=".urdf.tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
