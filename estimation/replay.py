"""Replay of a recorded foot log through the slip predictor (``slipwalk estimate``).

:func:`read_log` reads a CSV with a header row, or a headerless one whose columns are named in
order (``_`` skips a column), maps it onto the estimator's inputs and units
(:class:`~slipwalk.estimation.config.LogConfig`), and reports any unreadable cell with its file,
line and column. Empty cells and ``nan`` are kept as NaN: the predictor flags those samples
invalid, holds its state and counts them.

The file is UTF-8 text (a leading byte-order mark is skipped); every line has exactly as many
fields as the header (or ``--columns``) names. A ``label`` cell is one of :data:`LABELS`, or
empty for a sample without a label (left out of the confusion table): anything else, such as
a label cut mid-word by a truncated recording, is an error naming its line, not a new class.

:func:`summarize` condenses a replay into the figures written to ``summary.json``;
:func:`write_estimates_csv` writes one row per sample.
"""

from __future__ import annotations

import contextlib
import csv
import difflib
import io
import logging
import math
import os
import tempfile
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import numpy.typing as npt

from slipwalk.core.errors import FieldError, InputFileError, LogFormatError
from slipwalk.estimation.config import EstimatorConfig, LogConfig
from slipwalk.estimation.friction_estimator import SlipState
from slipwalk.estimation.slip_predictor import PredictionLog

__all__ = [
    "KNOWN_COLUMNS",
    "LABELS",
    "RecordedLog",
    "read_log",
    "summarize",
    "write_estimates_csv",
]

logger = logging.getLogger(__name__)

KNOWN_COLUMNS = ("t", "fx", "fy", "fz", "ax", "ay", "az", "ffx", "ffy", "label")
_FORCE = ("fx", "fy", "fz", "ffx", "ffy")
_ACCEL = ("ax", "ay", "az")
STATE_LABELS = tuple(s.label for s in SlipState)
#: The values a ``label`` cell may hold: the foot in the air, or its true slip state.
LABELS = ("swing", *STATE_LABELS)


@dataclass(frozen=True)
class RecordedLog:
    """A log mapped onto the estimator's inputs (SI units, the estimator's signs).

    Attributes:
        path: The file it came from.
        t: Time of each sample (s).
        signals: ``fx, fy, fz, ax, ay`` and, when present, ``az, ffx, ffy`` (N, m/s^2).
        labels: The ``label`` column, or None.
        lines: 1-based line number of each sample in the file.
    """

    path: str
    t: npt.NDArray[np.float64]
    signals: dict[str, npt.NDArray[np.float64]]
    labels: list[str] | None
    lines: npt.NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.t.shape[0])


def _parse_float(text: str, path: str, line: int, column: str) -> float:
    text = text.strip()
    if not text:
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise LogFormatError(path, f"{text!r} is not a number", line=line, column=column) from None


def _check_label(text: str, path: str, line: int, column: str, last: bool) -> str:
    label = text.strip()
    if label == "" or label in LABELS:
        return label
    cut = [known for known in LABELS if known.startswith(label)]
    if cut:
        hint = f"; cut short from {cut[0]!r}?" + (" (the last line of the file)" if last else "")
    else:
        close = difflib.get_close_matches(label, LABELS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
    raise LogFormatError(
        path,
        f"label {label!r} is not one of {', '.join(LABELS)} (or empty: no label){hint}",
        line=line,
        column=column,
    )


def _read_rows(p: Path) -> list[list[str]]:
    """The CSV rows of ``p``; undecodable or unparsable text is a :class:`LogFormatError`."""
    spath = str(p)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputFileError(spath, f"cannot read the log: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LogFormatError(
            spath,
            f"byte 0x{raw[exc.start]:02x} is not UTF-8 text; a foot log is a CSV text file",
            line=raw[: exc.start].count(b"\n") + 1,
        ) from None
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        return list(reader)
    except csv.Error as exc:
        raise LogFormatError(
            spath, f"not CSV text ({exc}); a foot log is a CSV text file", line=reader.line_num
        ) from None


def _looks_numeric(row: list[str]) -> bool:
    for cell in row:
        try:
            float(cell)
        except ValueError:
            if cell.strip():
                return False
    return True


def read_log(
    path: str | Path,
    config: LogConfig | None = None,
    *,
    columns: list[str] | None = None,
    rate: float | None = None,
    needs_sole_force: bool = False,
) -> RecordedLog:
    """Read and map a foot log.

    Args:
        path: CSV file.
        config: Column names, units and signs (defaults: the known names, SI, no flips).
        columns: For a headerless file, the name of each column in order (``_`` skips one);
            names are the known signals (``t fx fy fz ax ay az ffx ffy label``).
        rate: Sample rate (Hz) when the log has no ``t`` column (overrides ``config.rate``).
        needs_sole_force: Require ``ffx, ffy`` (the ``sole_force`` detector).

    Raises:
        InputFileError: missing or empty file.
        LogFormatError: unreadable cell (with line and column), missing required column,
            a header where none is expected, non-increasing time.
    """
    config = config or LogConfig()
    if rate is not None and not (math.isfinite(rate) and rate > 0.0):
        raise FieldError("rate", rate, "a finite sample rate > 0, in Hz")
    p = Path(path)
    spath = str(p)
    if not p.is_file():
        raise InputFileError(spath, "log file not found" if not p.exists() else "not a file")
    rows = _read_rows(p)
    # Drop trailing empty lines but keep line numbering of the rest.
    numbered = [(i + 1, row) for i, row in enumerate(rows) if any(c.strip() for c in row)]
    if not numbered:
        raise InputFileError(spath, "the log is empty")

    mapping = config.columns
    if columns is not None:
        for name in columns:
            if name != "_" and name not in KNOWN_COLUMNS:
                raise LogFormatError(
                    spath,
                    f"--columns names unknown column {name!r}; known: "
                    f"{' '.join(KNOWN_COLUMNS)} (and _ to skip one)",
                )
        dupes = [n for n, c in Counter(columns).items() if c > 1 and n != "_"]
        if dupes:
            raise LogFormatError(spath, f"--columns names {dupes[0]!r} twice")
        first_line, first = numbered[0]
        numeric = [i for i, name in enumerate(columns) if name not in ("_", "label")]
        if not _looks_numeric([first[i] for i in numeric if i < len(first)]):
            raise LogFormatError(
                spath,
                "--columns was given but this line is not numeric; drop --columns to read "
                "the header",
                line=first_line,
            )
        header = columns
        data = numbered
        index = {name: i for i, name in enumerate(header) if name != "_"}
    else:
        header_line, header = numbered[0]
        if _looks_numeric(header):
            raise LogFormatError(
                spath,
                "no header row: name the columns with --columns (e.g. --columns t,fx,fy,fz,"
                "ax,ay,az)",
                line=header_line,
            )
        header = [h.strip() for h in header]
        data = numbered[1:]
        by_name = {h: i for i, h in enumerate(header)}
        index = {}
        for known in KNOWN_COLUMNS:
            wanted = getattr(mapping, known)
            if wanted in by_name:
                index[known] = by_name[wanted]
    required = ["fx", "fy", "fz"] + (["ffx", "ffy"] if needs_sole_force else ["ax", "ay"])
    missing = [r for r in required if r not in index]
    if missing:
        shown = getattr(mapping, missing[0]) if columns is None else missing[0]
        hint = ""
        if columns is None:
            close = difflib.get_close_matches(shown, header, n=1)
            hint = (
                f"; did you mean {close[0]!r} (map it with log.columns.{missing[0]})?"
                if close
                else ""
            )
        if columns is None and sum(_looks_numeric([h]) and bool(h) for h in header) > 1:
            hint += (
                "; the first line looks like data, not a header: name the columns with "
                "--columns (e.g. --columns t,fx,fy,fz,ax,ay,az,label)"
            )
        raise LogFormatError(
            spath,
            f"required column {shown!r} is missing{hint} (columns found: {', '.join(header)})",
            column=shown,
        )
    if not data:
        raise InputFileError(spath, "the log has a header but no samples")

    n = len(data)
    width = len(header)
    values: dict[str, list[float]] = {k: [] for k in index if k != "label"}
    label_values: list[str] = []
    lines = np.empty(n, dtype=np.int64)
    names_shown = {k: (getattr(mapping, k) if columns is None else k) for k in index}
    named_by = "--columns names" if columns is not None else "the header has"
    last_line = numbered[-1][0]
    for j, (line, row) in enumerate(data):
        if len(row) != width:
            raise LogFormatError(
                spath,
                f"{len(row)} fields, expected {width} ({named_by} {width} columns)",
                line=line,
            )
        lines[j] = line
        for name, col in index.items():
            if name == "label":
                label_values.append(
                    _check_label(row[col], spath, line, names_shown[name], line == last_line)
                )
            else:
                values[name].append(_parse_float(row[col], spath, line, names_shown[name]))

    labels = label_values if "label" in index else None
    signals: dict[str, npt.NDArray[np.float64]] = {}
    for name, vals in values.items():
        if name == "t":
            continue
        arr = np.asarray(vals, dtype=np.float64)
        if name in _FORCE:
            axis = {"fx": 0, "fy": 1, "fz": 2, "ffx": 0, "ffy": 1}[name]
            arr = arr * (config.force_scale * config.force_sign[axis])
        else:
            axis = _ACCEL.index(name)
            arr = arr * (config.accel_scale * config.accel_sign[axis])
        signals[name] = arr

    sample_rate = rate if rate is not None else config.rate
    if "t" in values:
        if rate is not None:
            logger.warning("%s: the log has a t column; --rate %g is not used", spath, rate)
        with np.errstate(over="ignore"):
            t = np.asarray(values["t"], dtype=np.float64) * config.time_scale
        bad = ~np.isfinite(t)
        if bad.any():
            k = int(np.argmax(bad))
            raise LogFormatError(
                spath, "time is not a finite number", line=int(lines[k]), column=names_shown["t"]
            )
        with np.errstate(over="ignore"):
            back = np.diff(t) <= 0.0
        if back.any():
            k = int(np.argmax(back)) + 1
            raise LogFormatError(
                spath,
                f"time does not increase ({t[k - 1]:g} s, then {t[k]:g} s)",
                line=int(lines[k]),
                column=names_shown["t"],
            )
    elif sample_rate > 0:
        t = np.arange(n, dtype=np.float64) / sample_rate
    else:
        raise LogFormatError(
            spath, "the log has no t column: give the sample rate with --rate HZ (or log.rate)"
        )
    return RecordedLog(path=spath, t=t, signals=signals, labels=labels, lines=lines)


def _runs(mask: npt.NDArray[np.bool_]) -> int:
    """Number of runs of True in a boolean array."""
    if mask.size == 0:
        return 0
    m = mask.astype(np.int8)
    return int(m[0]) + int(np.count_nonzero(np.diff(m) == 1))


def summarize(
    log: RecordedLog, pred: PredictionLog, config: EstimatorConfig, *, max_lines: int = 20
) -> dict[str, Any]:
    """The figures of ``summary.json`` for a replay.

    Keys: ``samples``, ``duration_s``, ``contact_samples``, ``state_samples`` (samples per
    state among valid samples in contact), ``swing_samples``, ``slip_events`` (runs of
    detected slip), ``predicted_slipping_runs``, ``controller_utilization`` (share of contact
    samples flagged tends_to_slip or slipping, the paper's figure), ``final_estimates`` per
    axis, ``invalid_samples`` with the first lines, and ``confusion`` (label x state) when
    the log has a label column.
    """
    valid = pred.valid
    in_contact = valid & pred.contact
    state_samples = {
        s.label: int(np.count_nonzero(in_contact & (pred.state == s.value))) for s in SlipState
    }
    n_contact = int(np.count_nonzero(in_contact))
    flagged = state_samples["tends_to_slip"] + state_samples["slipping"]
    prefix = "F" if pred.domain == "force" else "mu"
    unit = "N" if pred.domain == "force" else "1"
    final: dict[str, dict[str, float]] = {}
    for i, axis in enumerate(pred.axis_names):
        final[axis] = {
            f"{prefix}_c": float(pred.f_c[-1, i]),
            f"{prefix}_s": float(pred.f_s[-1, i]),
            f"{prefix}_st": float(pred.f_st[-1, i]),
            f"{prefix}_suf": float(pred.f_suf[-1, i]),
        }
    invalid_idx = np.flatnonzero(~valid)
    summary: dict[str, Any] = {
        "log": log.path,
        "samples": len(log),
        "duration_s": float(log.t[-1] - log.t[0]) if len(log) > 1 else 0.0,
        "axes": config.axes,
        "domain": config.domain,
        "detector": config.detector,
        "estimate_unit": unit,
        "contact_samples": n_contact,
        "swing_samples": int(np.count_nonzero(valid & ~pred.contact)),
        "state_samples": state_samples,
        "slip_events": _runs(pred.slip_detected & in_contact),
        "slip_detected_samples": int(np.count_nonzero(pred.slip_detected & in_contact)),
        "predicted_slipping_runs": _runs(in_contact & (pred.state == SlipState.SLIPPING)),
        "controller_utilization": flagged / n_contact if n_contact else 0.0,
        "final_estimates": final,
        "invalid_samples": int(invalid_idx.size),
        "invalid_lines": [int(log.lines[k]) for k in invalid_idx[:max_lines]],
    }
    if log.labels is not None:
        table: dict[str, dict[str, int]] = {}
        state_names = np.array(
            [
                "invalid" if not v else ("no_contact" if not c else STATE_LABELS[s])
                for v, c, s in zip(valid, pred.contact, pred.state, strict=True)
            ]
        )
        labels = np.array(log.labels)
        for label in sorted(set(log.labels) - {""}):
            row = state_names[labels == label]
            counts = Counter(row.tolist())
            table[label] = {
                name: int(counts.get(name, 0)) for name in ("no_contact", *STATE_LABELS, "invalid")
            }
        summary["confusion"] = table
    if invalid_idx.size:
        logger.warning(
            "%s: %d invalid samples (NaN, inf, missing or implausible values), first at line %d;"
            " the estimator held its state through them",
            log.path,
            invalid_idx.size,
            int(log.lines[invalid_idx[0]]),
        )
    return summary


def write_estimates_csv(path: str | Path, t: npt.ArrayLike, pred: PredictionLog) -> None:
    """Write one row per sample: t, valid, contact, slip_detected, state, then per axis its
    state and the four estimates (``F_c_x, F_s_x, F_st_x, F_suf_x``... in N, or ``mu_c_x``...
    in the coefficient domain)."""
    prefix = "F" if pred.domain == "force" else "mu"
    header = ["t", "valid", "contact", "slip_detected", "state"]
    for axis in pred.axis_names:
        header += [f"state_{axis}"] + [f"{prefix}_{q}_{axis}" for q in ("c", "s", "st", "suf")]
    t_arr = np.asarray(t, dtype=np.float64)
    n_axes = len(pred.axis_names)
    target = Path(path)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            _write_estimate_rows(fh, header, t_arr, pred, n_axes)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _write_estimate_rows(
    fh: TextIO,
    header: list[str],
    t_arr: npt.NDArray[np.float64],
    pred: PredictionLog,
    n_axes: int,
) -> None:
    fh.write(",".join(header) + "\n")
    labels = STATE_LABELS
    for k in range(t_arr.shape[0]):
        parts = [
            f"{t_arr[k]:.6f}",
            "1" if pred.valid[k] else "0",
            "1" if pred.contact[k] else "0",
            "1" if pred.slip_detected[k] else "0",
            labels[pred.state[k]],
        ]
        for i in range(n_axes):
            parts.append(labels[pred.axis_state[k, i]])
            parts += [
                f"{pred.f_c[k, i]:.6g}",
                f"{pred.f_s[k, i]:.6g}",
                f"{pred.f_st[k, i]:.6g}",
                f"{pred.f_suf[k, i]:.6g}",
            ]
        fh.write(",".join(parts) + "\n")
