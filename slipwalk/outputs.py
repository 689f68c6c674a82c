"""Output folders: every command writes its results with the resolved configuration beside them."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from slipwalk.config import dump_toml, to_mapping
from slipwalk.errors import InputFileError

__all__ = ["prepare_out_dir", "write_json", "write_resolved_config"]


def prepare_out_dir(path: str | Path) -> Path:
    """Create ``path`` (and parents); a file in the way is a clear error."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputFileError(str(out), "the output path exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputFileError(str(out), f"cannot create the output folder: {exc.strerror}") from None
    return out


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` as JSON atomically (NaN and inf become null)."""
    target = Path(path)
    tmp = target.with_suffix(target.suffix + ".tmp")
    tmp.write_text(json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n")
    os.replace(tmp, target)


def write_resolved_config(out_dir: Path, settings: Any, command: str) -> Path:
    """Write ``out_dir/config.toml``: every key of the configuration as it was used."""
    path = out_dir / "config.toml"
    header = (
        f"Resolved configuration of `slipwalk {command}` (every key, defaults included).\n"
        "Rerun with: slipwalk <command> --config this-file"
    )
    path.write_text(dump_toml(to_mapping(settings), header=header))
    return path
