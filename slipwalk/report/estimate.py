"""``slipwalk report`` of an estimate output: ``summary.json``, ``estimates.csv``, ``config.toml``.

The source log named in ``summary.json`` is read again, when it is still there, for the
tangential force, the acceleration and the ``label`` column (the true slip: ``slipping``).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.core.errors import InputFileError, UserError
from slipwalk.report.common import FloatArray, Report, read_json
from slipwalk.report.html import scalar_rows, table
from slipwalk.report.series import Series, first_true, time_figures

__all__ = ["write_estimate"]

_STATE_INDEX = {"no_slip": 0, "tends_to_slip": 1, "slipping": 2}


def _read_estimates(path: Path) -> tuple[dict[str, list[str]], int]:
    """The columns of estimates.csv (text cells by header) and the number of samples."""
    if not path.is_file():
        raise InputFileError(str(path), "missing: the per-sample estimates of this output")
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputFileError(str(path), f"cannot be read: {exc}") from None
    if len(rows) < 2:
        raise InputFileError(str(path), "no samples (a header and at least one row expected)")
    header = rows[0]
    cols: dict[str, list[str]] = {h: [] for h in header}
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise InputFileError(
                f"{path}: line {line}",
                f"{len(row)} fields, expected {len(header)} (a truncated file?)",
            )
        for h, cell in zip(header, row, strict=True):
            cols[h].append(cell)
    return cols, len(rows) - 1


def _float_col(cols: Mapping[str, list[str]], name: str, path: Path) -> FloatArray:
    """A numeric column of estimates.csv (empty cells read as NaN)."""
    if name not in cols:
        raise InputFileError(str(path), f"column {name!r} is missing")
    try:
        return np.asarray([float(v) if v.strip() else math.nan for v in cols[name]])
    except ValueError as exc:
        raise InputFileError(str(path), f"column {name!r}: {exc}") from None


def _state_col(cols: Mapping[str, list[str]], name: str, path: Path) -> npt.NDArray[np.int64]:
    """A state column of estimates.csv as values 0-2 (Eq. 51)."""
    if name not in cols:
        raise InputFileError(str(path), f"column {name!r} is missing")
    out = np.empty(len(cols[name]), dtype=np.int64)
    for k, v in enumerate(cols[name]):
        if v not in _STATE_INDEX:
            raise InputFileError(
                f"{path}: line {k + 2}",
                f"column {name!r}: {v!r} is not a state ({', '.join(_STATE_INDEX)})",
            )
        out[k] = _STATE_INDEX[v]
    return out


def _find_source_log(folder: Path, logged: str) -> Path | None:
    """The source log named in summary.json: as given, from the working folder, or in ``folder``."""
    p = Path(logged)
    candidates = [p] if p.is_absolute() else [Path.cwd() / p, folder / p, folder / p.name]
    return next((c for c in candidates if c.is_file()), None)


def write_estimate(
    folder: Path, out: Path, report: Report, settings: Any, zoom_s: float
) -> list[tuple[str, str]]:
    """Draw an estimate output's Figs. 9-11 into ``out``; return the page's sections.

    Time series from ``folder/estimates.csv`` (estimates in N, or 1 in the coefficient
    domain; contact, slip_detected, state per sample); the tangential force (N), the
    acceleration (m/s^2) and the true slip (``label`` = ``slipping``) from the source log.
    """
    summary = read_json(folder / "summary.json", "summary (slipwalk estimate)")
    path = folder / "estimates.csv"
    cols, n = _read_estimates(path)
    expected = summary.get("samples")
    if isinstance(expected, int) and expected != n:
        raise InputFileError(
            str(path),
            f"{n} samples, but summary.json counts {expected} (a truncated or replaced file?)",
        )
    est_cfg = settings.estimator
    prefix = "mu" if any(h.startswith("mu_c_") for h in cols) else "F"
    axes = tuple(h[len(prefix) + 3 :] for h in cols if h.startswith(f"{prefix}_c_"))
    if not axes:
        raise InputFileError(str(path), "no estimate columns (F_c_<axis> or mu_c_<axis>)")
    coefficient = prefix == "mu"
    unit = "1" if coefficient else "N"
    t = _float_col(cols, "t", path)
    estimates = {
        q: np.stack([_float_col(cols, f"{prefix}_{q}_{a}", path) for a in axes], axis=1)
        for q in ("s", "st", "c", "suf")
    }
    contact = _float_col(cols, "contact", path) > 0.5
    detected = _float_col(cols, "slip_detected", path) > 0.5
    state_foot = _state_col(cols, "state", path)
    states = {
        a: _state_col(cols, f"state_{a}", path) if f"state_{a}" in cols else state_foot
        for a in axes
    }
    logged = str(summary.get("log", ""))
    src = _find_source_log(folder, logged) if logged else None
    signals: dict[str, FloatArray] | None = None
    labels: list[str] | None = None
    missing_note = ""
    if src is None:
        missing_note = f"source log {logged or '(not named in summary.json)'} not found"
        report.notes.append(
            f"The source log {logged or '(not named in summary.json)'} was not found: the "
            "tangential force, the acceleration and the true slip (label) are not shown."
        )
    else:
        from slipwalk.estimation.replay import read_log

        try:
            rec = read_log(src, settings.log, needs_sole_force=est_cfg.detector == "sole_force")
        except UserError as exc:
            rec = None
            missing_note = "source log unreadable"
            report.notes.append(f"The source log could not be read again ({exc}).")
        if rec is not None and len(rec) != n:
            missing_note = "source log changed"
            report.notes.append(
                f"The source log {src} has {len(rec)} samples, estimates.csv {n}: not used."
            )
        elif rec is not None:
            signals = rec.signals
            labels = rec.labels
    true_slip = None
    if labels is not None:
        true_slip = np.asarray([lab == "slipping" for lab in labels], dtype=bool)
    bias = np.asarray(est_cfg.accel_bias, dtype=np.float64)
    source_text = f"{path}" + (f" and the source log {src}" if signals is not None else "")
    series = Series(
        foot="",
        t=t,
        axes=axes,
        estimates=estimates,
        contact=contact,
        contact_label="contact (estimates.csv contact, Step 2)",
        state=states,
        state_label="the predicted state of this axis (estimates.csv state_<axis>, Eq. 51)",
        detected=detected,
        fx=signals["fx"] if signals is not None else None,
        fy=signals["fy"] if signals is not None else None,
        fz=signals["fz"] if signals is not None else None,
        ax=signals["ax"] - bias[0] if signals is not None and "ax" in signals else None,
        ay=signals["ay"] - bias[1] if signals is not None and "ay" in signals else None,
        true_slip=true_slip,
        true_slip_label="true slip (label = slipping)",
        first_slip=first_true(t, true_slip),
        source=source_text,
    )
    time_figures(
        out,
        report,
        series,
        unit=unit,
        coefficient=coefficient,
        contact_threshold=float(est_cfg.contact_threshold),
        accel_threshold=float(est_cfg.accel_threshold),
        zoom_s=zoom_s,
        fall_time_s=None,
        missing_note=missing_note,
    )
    sections = [("Summary (summary.json)", table(("key", "value", "unit"), scalar_rows(summary)))]
    final = summary.get("final_estimates")
    if isinstance(final, dict) and final:
        keys = list(next(iter(final.values())))
        rows = [
            [axis, *(vals.get(k) for k in keys)]
            for axis, vals in final.items()
            if isinstance(vals, dict)
        ]
        sections.append(
            (
                f"Final estimates ({summary.get('estimate_unit', unit)})",
                table(("axis", *keys), rows),
            )
        )
    counts = summary.get("state_samples")
    if isinstance(counts, dict):
        sections.append(
            (
                "Samples in contact per predicted state",
                table(("state", "samples"), list(counts.items())),
            )
        )
    confusion = summary.get("confusion")
    if isinstance(confusion, dict) and confusion:
        keys = list(next(iter(confusion.values())))
        rows = [
            [label, *(row.get(k) for k in keys)]
            for label, row in confusion.items()
            if isinstance(row, dict)
        ]
        sections.append(
            (
                "Confusion: label (rows) against predicted state (samples)",
                table(("label", *keys), rows),
            )
        )
    return sections
