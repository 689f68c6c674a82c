"""Where a configuration file is: a path, or the name of one that ships with slipwalk.

The configurations of the repository's ``configs/`` folder are package data
(``slipwalk/configs``), so they are found from any working folder. One lookup,
:func:`find_config`, serves every command: ``--config patch_course``, ``course
patch_course``, ``--space default``, ``bench_physics_step(robot="talos")``.

A name is looked up in one folder of the shipped configurations (its *kind*: ``scenarios``,
``tune``, ``robots``...); ``FOLDER/NAME`` names another folder (``reactions/oracle``).
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from slipwalk.core.errors import InputFileError

__all__ = ["find_config", "shipped_config_dir", "shipped_configs"]


def shipped_config_dir() -> Path:
    """The folder of the shipped configurations (``configs/`` of the repository)."""
    return Path(str(importlib.resources.files("slipwalk") / "configs"))


def shipped_configs() -> dict[str, list[str]]:
    """The shipped configurations: folder (kind) -> the names in it, sorted."""
    root = shipped_config_dir()
    return {
        folder.name: sorted(p.stem for p in folder.glob("*.toml"))
        for folder in sorted(root.iterdir())
        if folder.is_dir()
    }


def find_config(text: str | Path, kind: str) -> Path:
    """The configuration file that ``text`` names.

    In this order: an existing file (a path, absolute or relative to the working folder); a
    path written from the repository's root (``configs/scenarios/default.toml``) to a shipped
    file; ``NAME`` (``NAME.toml`` also) in the shipped folder ``kind``; ``FOLDER/NAME`` in
    another shipped folder.

    Raises:
        InputFileError: nothing of that name; the message lists what ships in ``kind``.
    """
    path = Path(text)
    if path.is_file():
        return path
    root = shipped_config_dir()
    parts = path.parts
    candidates: list[Path] = []
    if len(parts) >= 2 and parts[0] == "configs":
        candidates.append(root.joinpath(*parts[1:]))
    stem = path.with_suffix("") if path.suffix == ".toml" else path
    if len(stem.parts) == 1:
        candidates.append(root / kind / f"{stem.name}.toml")
    elif len(stem.parts) == 2 and not stem.is_absolute():
        candidates.append(root / stem.parts[0] / f"{stem.parts[1]}.toml")
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    folder = root / kind
    names = sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []
    raise InputFileError(
        str(text),
        f"configuration file not found, nor a shipped {kind.rstrip('s')} of that name "
        f"(shipped: {', '.join(names) or 'none'}; `slipwalk config --list` shows them all)",
    )
