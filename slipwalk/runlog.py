"""Per-tick run logs: columnar, written incrementally, readable after an interruption.

A run log is a folder (``DIR/log/``) holding

* ``schema.json``: every column's name, shape per tick, dtype, unit and meaning;
* ``part-000000.npz``, ``part-000001.npz``, ...: consecutive chunks of ticks, one array per
  column (first axis: ticks). Each chunk is written to a temporary file and renamed, so a run
  that is interrupted or killed leaves only whole chunks; on a normal stop, or on
  ``KeyboardInterrupt`` inside ``with RunLogWriter(...)``, the partial chunk is flushed too.

:func:`read_run_log` concatenates the chunks into one array per column.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.core.errors import InputFileError
from slipwalk.outputs import write_text_atomic

__all__ = ["Column", "RunLogWriter", "read_run_log", "read_schema"]

SCHEMA = "schema.json"


@dataclass(frozen=True)
class Column:
    """One logged quantity.

    Attributes:
        name: Column name (``left.mu_qp``: a foot's columns carry its name as prefix).
        shape: Shape per tick (``()`` for a scalar).
        dtype: numpy dtype name.
        unit: Unit (``"1"``, ``"-"`` for flags and labels).
        doc: Meaning, with its frame.
    """

    name: str
    shape: tuple[int, ...]
    dtype: str
    unit: str
    doc: str


class RunLogWriter:
    """Append ticks to a run log; flushes a chunk every ``flush_every`` ticks.

    A tick is given one of two ways, the same for every tick of a writer:

    * column by column: fill row :attr:`index` of each of :attr:`buffers`, then
      :meth:`commit`;
    * whole: every column's values as one flat sequence of numbers, in column order at
      :attr:`row_slices`, to :meth:`commit_row` (one copy into a float64 block instead of
      one NumPy assignment per column; each column is cast to its dtype when the chunk is
      written, the same cast as an assignment into its buffer, so the log holds the same
      values either way).
    """

    def __init__(self, folder: str | Path, columns: list[Column], flush_every: int = 500):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        for old in self.folder.glob("part-*.npz"):
            old.unlink()
        self.columns = {c.name: c for c in columns}
        if len(self.columns) != len(columns):
            raise ValueError("duplicate column names")
        self.flush_every = flush_every
        self._buffers = {
            c.name: np.zeros((flush_every, *c.shape), dtype=np.dtype(c.dtype)) for c in columns
        }
        self._n = 0
        self._part = 0
        self.ticks = 0
        slices: dict[str, slice] = {}
        width = 0
        for c in columns:
            size = int(np.prod(c.shape, dtype=np.int64))
            slices[c.name] = slice(width, width + size)
            width += size
        self._row_slices = slices
        self._row_width = width
        self._rows: npt.NDArray[np.float64] | None = None  # the block of commit_row
        self._by_row: bool | None = None  # how this writer takes its ticks, once known
        schema = {
            "format": "slipwalk-runlog-1",
            "columns": [
                {
                    "name": c.name,
                    "shape": list(c.shape),
                    "dtype": c.dtype,
                    "unit": c.unit,
                    "doc": c.doc,
                }
                for c in columns
            ],
        }
        write_text_atomic(self.folder / SCHEMA, json.dumps(schema, indent=1) + "\n")

    @property
    def buffers(self) -> Mapping[str, npt.NDArray[Any]]:
        """Column name -> the chunk buffer (fill row :attr:`index`)."""
        return self._buffers

    @property
    def index(self) -> int:
        """Row of the buffers that the next :meth:`commit` closes."""
        return self._n

    @property
    def row_slices(self) -> Mapping[str, slice]:
        """Column name -> where its values sit in the flat row of :meth:`commit_row` (a
        column of shape ``(3,)`` takes 3 numbers, in C order)."""
        return self._row_slices

    @property
    def row_width(self) -> int:
        """How many numbers a row of :meth:`commit_row` holds."""
        return self._row_width

    def _take_ticks(self, by_row: bool) -> None:
        if self._by_row is None:
            self._by_row = by_row
        elif self._by_row != by_row:
            raise ValueError("a run log takes every tick the same way: commit() or commit_row()")

    def commit(self) -> None:
        """Close the current row (its buffers filled); write a chunk when they are full."""
        self._take_ticks(False)
        self._close_row()

    def commit_row(self, row: Sequence[float]) -> None:
        """Log one tick given whole: :attr:`row_width` numbers (floats, ints or bools),
        every column's values in column order (:attr:`row_slices`)."""
        self._take_ticks(True)
        if self._rows is None:
            self._rows = np.zeros((self.flush_every, self.row_width))
        self._rows[self._n] = row
        self._close_row()

    def _close_row(self) -> None:
        self._n += 1
        self.ticks += 1
        if self._n == self.flush_every:
            self.flush()

    def flush(self) -> None:
        """Write the rows so far as a chunk (atomically)."""
        if self._n == 0:
            return
        path = self.folder / f"part-{self._part:06d}.npz"
        tmp = self.folder / f".part-{self._part:06d}.tmp.npz"
        n = self._n
        if self._rows is not None:  # each column from the block, cast as an assignment casts
            for name, buffer in self._buffers.items():
                buffer[:n] = self._rows[:n, self._row_slices[name]].reshape(buffer[:n].shape)
        arrays: dict[str, Any] = {k: v[:n] for k, v in self._buffers.items()}
        np.savez(tmp, allow_pickle=False, **arrays)
        os.replace(tmp, path)
        self._part += 1
        self._n = 0

    def close(self) -> None:
        """Flush what remains."""
        self.flush()

    def __enter__(self) -> RunLogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def read_schema(folder: str | Path) -> list[Column]:
    """The columns of a run log.

    Raises:
        InputFileError: the folder or its schema is missing or corrupt.
    """
    path = Path(folder) / SCHEMA
    if not path.is_file():
        raise InputFileError(str(folder), f"not a run log: {SCHEMA} is missing")
    try:
        data = json.loads(path.read_text())
        return [
            Column(c["name"], tuple(c["shape"]), c["dtype"], c["unit"], c["doc"])
            for c in data["columns"]
        ]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise InputFileError(str(path), f"corrupt run-log schema: {exc}") from None


def read_run_log(folder: str | Path) -> dict[str, npt.NDArray[Any]]:
    """Concatenate every chunk of a run log into one array per column.

    Raises:
        InputFileError: missing schema, a chunk that cannot be read (naming it), or a chunk
            that lacks a column of the schema.
    """
    folder = Path(folder)
    columns = read_schema(folder)
    parts = sorted(folder.glob("part-*.npz"))
    pieces: dict[str, list[npt.NDArray[Any]]] = {c.name: [] for c in columns}
    for part in parts:
        try:
            with np.load(part) as data:
                for c in columns:
                    if c.name not in data:
                        raise InputFileError(str(part), f"column {c.name!r} is missing")
                    pieces[c.name].append(data[c.name])
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
            raise InputFileError(str(part), f"corrupt or truncated log chunk: {exc}") from None
    out: dict[str, npt.NDArray[Any]] = {}
    for c in columns:
        if pieces[c.name]:
            out[c.name] = np.concatenate(pieces[c.name])
        else:
            out[c.name] = np.zeros((0, *c.shape), dtype=np.dtype(c.dtype))
    return out
