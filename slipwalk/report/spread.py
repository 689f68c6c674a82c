"""Spreads over seeds for the tables of ``slipwalk report`` (sweeps and studies).

A spread is the count, the mean and the sample standard deviation of the finite values of a
metric (``None``, empty CSV cells and NaN left out); it is shown as ``mean ± sd`` rounded to
the precision of the figures (3 significant digits, 2 for the deviation).
"""

from __future__ import annotations

import csv
import math
import statistics
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from slipwalk.core.errors import InputFileError

__all__ = ["Spread", "read_rows", "spread", "value_of"]


@dataclass(frozen=True)
class Spread:
    """Count, mean and sample standard deviation (0 for one value) of a metric's values."""

    n: int
    mean: float | None
    sd: float | None

    def text(self) -> str:
        """``mean ± sd`` (``n/a`` without a value)."""
        if self.mean is None:
            return "n/a"
        if not self.sd:
            return f"{self.mean:.3g}"
        return f"{self.mean:.3g} ± {self.sd:.2g}"


def value_of(cell: Any) -> float | None:
    """A CSV cell (or a number) as a float: ``True``/``False`` as 1/0; None if not finite."""
    if cell is None or cell == "":
        return None
    if isinstance(cell, bool) or cell in ("True", "False"):
        return float(cell in (True, "True"))
    try:
        v = float(cell)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def spread(cells: Iterable[Any]) -> Spread:
    """The :class:`Spread` of the finite values among ``cells``."""
    values = [v for v in (value_of(c) for c in cells) if v is not None]
    if not values:
        return Spread(0, None, None)
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return Spread(len(values), statistics.fmean(values), sd)


def read_rows(path: Path, need: Sequence[str], what: str) -> list[dict[str, str]]:
    """The rows of a CSV file that must have the columns ``need``.

    Raises:
        InputFileError: missing, unreadable, without a needed column, or truncated.
    """
    if not path.is_file():
        raise InputFileError(str(path), f"missing: {what}")
    try:
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            rows = list(reader)
            fields = reader.fieldnames or []
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputFileError(str(path), f"cannot be read: {exc}") from None
    for column in need:
        if column not in fields:
            raise InputFileError(str(path), f"column {column!r} is missing ({what})")
    for line, row in enumerate(rows, start=2):
        if None in row or any(v is None for v in row.values()):
            raise InputFileError(f"{path}: line {line}", "wrong number of fields (truncated?)")
    return rows
