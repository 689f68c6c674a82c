"""Output folders: every command writes its results with the resolved configuration beside them.

A folder holds the outputs of one run. :func:`claim_out_dir` is how a command takes a folder:

* a one-shot command (``walk``, ``estimate``) refuses a folder that already holds the outputs
  of a run, of any command, unless ``overwrite`` is given; then it first deletes what that
  run wrote (its files and what ``report`` and ``view`` derived from them), never a file it
  does not know;
* ``bench`` replaces its own earlier run (its two files are rewritten whole and nothing is
  derived from them, so nothing old can remain beside the new ones) and refuses a folder of
  another kind;
* a resuming command (``course``, ``sweep``, ``tune``) continues a folder that holds its own
  kind of run (the runs already done are not run again) and refuses one of another kind;
  with ``overwrite`` it deletes the old run and starts afresh.

:func:`prepare_out_dir` only creates a folder (the walks of a course use it for their own
folders, which the course manages). Every JSON and TOML summary is written atomically: a
temporary file in the same folder, then :func:`os.replace`, so that a reader never sees half
a file and an interrupted write leaves the previous version.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from slipwalk.core.config import dump_toml, to_mapping
from slipwalk.core.errors import InputFileError, OutputDirError

__all__ = [
    "OVERWRITE_HELP",
    "RESUMING",
    "RUN_OUTPUTS",
    "SELF_REPLACING",
    "claim_out_dir",
    "detect_run",
    "prepare_out_dir",
    "write_json",
    "write_resolved_config",
    "write_text_atomic",
]

logger = logging.getLogger(__name__)

#: What each command writes at the top of its folder, the first entries being the ones that
#: identify it. ``report/`` and ``view.html`` are derived by ``slipwalk report`` and ``view``.
RUN_OUTPUTS: dict[str, tuple[str, ...]] = {
    "tune": (
        "study.db",
        "tune.json",
        "trials.csv",
        "pareto.csv",
        "pareto.png",
        "tuned.toml",
        "holdout.json",
        "holdout.csv",
        "walks",
    ),
    "sweep": ("sweep.json", "sweep.csv", "summary.csv", "runs"),
    "course": ("course.json", "runs.csv", "course.png", "runs"),
    "bench": ("bench.json",),
    "estimate": ("estimates.csv", "summary.json"),
    "walk": ("metrics.json", "log", "urdf"),
}
#: The number of leading entries of :data:`RUN_OUTPUTS` that identify a command's folder.
_IDENTIFYING = {"tune": 3, "sweep": 2, "course": 2, "bench": 1, "estimate": 2, "walk": 2}
_DERIVED = ("report", "view.html", "config.toml")
#: Commands that continue the run already in their folder.
RESUMING = frozenset({"course", "sweep", "tune"})
#: Commands that rewrite every file of their earlier run whole (nothing is derived from them).
SELF_REPLACING = frozenset({"bench"})
_CONFIG_HEADER = "# Resolved configuration of `slipwalk "
#: The help of every command's ``--overwrite``.
OVERWRITE_HELP = "replace the run already in the output folder (its outputs are deleted first)"


def prepare_out_dir(path: str | Path) -> Path:
    """Create ``path`` (and parents) and check that files can be written in it."""
    out = Path(path)
    try:
        if out.exists() and not out.is_dir():
            raise InputFileError(str(out), "the output path exists and is not a folder")
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".slipwalk-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputFileError(
            str(out), f"cannot write in the output folder: {exc.strerror or exc}"
        ) from None
    return out


def detect_run(folder: Path) -> str | None:
    """The command whose outputs ``folder`` holds, or None (missing, empty, or unknown files)."""
    if not folder.is_dir():
        return None
    for command, names in RUN_OUTPUTS.items():
        if any((folder / name).exists() for name in names[: _IDENTIFYING[command]]):
            return command
    config = folder / "config.toml"
    if config.is_file():
        try:
            first = config.read_text(encoding="utf-8", errors="replace").split("\n", 1)[0]
        except OSError:
            return None
        if first.startswith(_CONFIG_HEADER):
            command = first[len(_CONFIG_HEADER) :].split("`", 1)[0]
            return command if command in RUN_OUTPUTS else None
    return None


def _clear_run(folder: Path, command: str) -> list[str]:
    """Delete what a ``command`` run wrote in ``folder``; returns the names deleted."""
    removed = []
    for name in (*RUN_OUTPUTS[command], *_DERIVED):
        target = folder / name
        if not (target.exists() or target.is_symlink()):
            continue
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        else:
            target.unlink()
        removed.append(name)
    return removed


def claim_out_dir(path: str | Path, command: str, *, overwrite: bool = False) -> Path:
    """Take ``path`` as the output folder of a ``slipwalk command`` run (see the module doc).

    Raises:
        OutputDirError: the folder holds another run and ``overwrite`` is not given.
        InputFileError: the path is a file, or the folder cannot be created or written.
    """
    out = Path(path)
    try:
        found = detect_run(out)
    except OSError as exc:
        raise InputFileError(str(out), f"cannot read the output folder: {exc.strerror}") from None
    if found is not None:
        reusable = found == command and command in RESUMING | SELF_REPLACING
        if overwrite:
            try:
                removed = _clear_run(out, found)
            except OSError as exc:
                raise InputFileError(
                    str(out), f"--overwrite: cannot delete the old run: {exc.strerror or exc}"
                ) from None
            logger.info("--overwrite: deleted %s of the old %s run in %s", removed, found, out)
        elif not reusable:
            raise OutputDirError(str(out), found, command)
    return prepare_out_dir(out)


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file in the same folder."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` as JSON atomically (NaN and inf become null)."""
    write_text_atomic(path, json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n")


def write_resolved_config(out_dir: Path, settings: Any, command: str) -> Path:
    """Write ``out_dir/config.toml`` atomically: every key of the configuration as it was used."""
    path = out_dir / "config.toml"
    header = (
        f"Resolved configuration of `slipwalk {command}` (every key, defaults included).\n"
        "Rerun with: slipwalk <command> --config this-file"
    )
    write_text_atomic(path, dump_toml(to_mapping(settings), header=header))
    return path
