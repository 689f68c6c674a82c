"""Import of an existing URDF (Talos, ...) onto the project's frame names.

:func:`prepare_urdf` writes a copy of the file in which

* ``package://PKG/...`` mesh URIs are replaced by absolute paths, so PyBullet, pinocchio and
  placo load it without ``ROS_PACKAGE_PATH``;
* fixed frame links ``left_foot`` and ``right_foot`` (at the sole frames), ``trunk`` (at the
  trunk link) and ``imu`` (at the IMU link) are added when the file lacks them, so that
  placo's ``HumanoidRobot`` and the simulator find the same names on every robot.

Packages are searched in ``ROS_PACKAGE_PATH`` and in the ``cmeel.prefix/share`` folder of
every ``sys.path`` entry, where the ``example-robot-data`` wheel installs its robots.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

from slipwalk.core.errors import InputFileError
from slipwalk.sim.urdf import write_urdf

__all__ = ["package_search_dirs", "prepare_urdf", "resolve_package_uri"]

_PACKAGE_URI = re.compile(r'filename="package://([^"/]+)/([^"]*)"')


def package_search_dirs() -> list[Path]:
    """Folders that may hold ROS-style packages, in search order."""
    dirs = [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    for entry in sys.path:
        share = Path(entry or ".") / "cmeel.prefix" / "share"
        if share.is_dir():
            dirs.append(share)
    return dirs


def _package_dir(package: str) -> Path | None:
    for d in package_search_dirs():
        if d.name == package and d.is_dir():
            return d
        if (d / package).is_dir():
            return d / package
    return None


def resolve_package_uri(uri: str) -> Path:
    """An absolute path for ``uri``: ``package://PKG/rest``, or a plain (relative) path.

    Raises:
        InputFileError: the package is not found, or the file does not exist.
    """
    if uri.startswith("package://"):
        package, _, rest = uri[len("package://") :].partition("/")
        base = _package_dir(package)
        if base is None:
            hint = (
                " (pip install example-robot-data==6.0.0)"
                if package == "example-robot-data"
                else ""
            )
            raise InputFileError(
                uri,
                f"package {package!r} not found in ROS_PACKAGE_PATH or cmeel.prefix/share{hint}",
            )
        path = base / rest
    else:
        path = Path(uri).expanduser()
    if not path.is_file():
        raise InputFileError(str(path), "URDF file not found")
    return path.resolve()


def _alias(name: str, parent: str, mass: float) -> str:
    return (
        f'  <link name="{name}">\n'
        "    <inertial>\n"
        '      <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        f'      <mass value="{mass:.9g}"/>\n'
        '      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>\n'
        "    </inertial>\n"
        "  </link>\n"
        f'  <joint name="{name}_alias_fixed" type="fixed">\n'
        f'    <parent link="{parent}"/>\n'
        f'    <child link="{name}"/>\n'
        '    <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        "  </joint>\n"
    )


def prepare_urdf(
    source: Path,
    aliases: dict[str, str],
    existing_links: set[str],
    directory: str | Path,
    stem: str,
    frame_link_mass: float,
) -> Path:
    """Write the loadable copy of ``source`` (see the module docstring) and return its path.

    Args:
        source: The original URDF file.
        aliases: New frame name -> link it is attached to (identity transform); a name that is
            already a link of the file is skipped.
        existing_links: Links of the file.
        directory: Where the copy goes (content-hashed name, see
        :func:`slipwalk.sim.urdf.write_urdf`). stem: Start of the file name.
        frame_link_mass: Mass of each added frame link (kg).
    """
    text = source.read_text()
    base = source.parent

    def absolute(match: re.Match[str]) -> str:
        package, rest = match.group(1), match.group(2)
        pkg_dir = _package_dir(package)
        if pkg_dir is None:
            # The meshes of robots from a package tree are usually next to the robots folder.
            raise InputFileError(
                str(source), f"mesh package {package!r} not found (needed for {rest!r})"
            )
        return f'filename="{(pkg_dir / rest).resolve()}"'

    text = _PACKAGE_URI.sub(absolute, text)
    text = re.sub(
        r'filename="(?!/)(?![a-z]+://)([^"]+\.(?:stl|STL|dae|DAE|obj|OBJ))"',
        lambda m: f'filename="{(base / m.group(1)).resolve()}"',
        text,
    )
    added = "".join(
        _alias(name, parent, frame_link_mass)
        for name, parent in aliases.items()
        if name not in existing_links and name != parent
    )
    end = text.rfind("</robot>")
    if end < 0:
        raise InputFileError(str(source), "no </robot> closing tag")
    text = text[:end] + "  <!-- Frames added by slipwalk.sim.urdf_import -->\n" + added + text[end:]
    return write_urdf(text, directory, stem)
