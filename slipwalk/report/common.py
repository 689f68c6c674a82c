"""What the modules of ``slipwalk report`` share: the report's records and its input readers."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.core.errors import InputFileError

__all__ = [
    "BoolArray",
    "FigureFile",
    "FloatArray",
    "Report",
    "load_settings",
    "number",
    "read_json",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

"""The feet of a walk log, as the prefix of their columns."""


@dataclass(frozen=True)
class FigureFile:
    """One figure of a report.

    Attributes:
        path: The PNG.
        kind: Its kind in :data:`slipwalk.report.figures.FIGURE_SIZES_PX` (fixes its size).
        caption: What it shows and where its data come from.
    """

    path: Path
    kind: str
    caption: str


@dataclass
class Report:
    """What :func:`write_report` wrote.

    Attributes:
        kind: ``"walk"``, ``"course"`` or ``"estimate"``.
        folder: The output folder reported on.
        html: The page (``folder/report/index.html``).
        figures: The figures, in page order.
        notes: Things the report could not show, and why.
    """

    kind: str
    folder: Path
    html: Path
    figures: list[FigureFile] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def read_json(path: Path, what: str) -> dict[str, Any]:
    """The JSON object in ``path`` (``what`` names it in the error).

    Raises:
        InputFileError: missing, unreadable, corrupt or not an object.
    """
    if not path.is_file():
        raise InputFileError(str(path), f"missing: the {what} of this output")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(str(path), f"cannot be read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise InputFileError(str(path), f"corrupt or truncated JSON: {exc}") from None
    if not isinstance(data, dict):
        raise InputFileError(str(path), f"expected a JSON object, got {type(data).__name__}")
    return data


def load_settings(folder: Path, config: str | Path | None, overrides: Sequence[str]) -> Any:
    """The output's resolved configuration (``folder/config.toml`` or ``config``).

    Raises:
        InputFileError: the file is missing. ConfigError: a bad key or value.
    """
    from slipwalk.core.config import load_config
    from slipwalk.settings import Settings

    path = Path(config) if config is not None else folder / "config.toml"
    if not path.is_file():
        raise InputFileError(
            str(path), "missing: the resolved configuration of this output (or give --config)"
        )
    return load_config(Settings, path, list(overrides))


def number(value: Any) -> float | None:
    """``value`` as a finite float, or None (None, a bool, text, NaN or inf)."""
    if value is None or isinstance(value, bool):
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None
