"""``slipwalk report`` of a course output: ``course.json`` and ``runs.csv``."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from slipwalk.core.errors import InputFileError
from slipwalk.report.common import FigureFile, Report, number, read_json
from slipwalk.report.html import column_header, table, unit_of
from slipwalk.report.spread import read_rows

__all__ = ["write_course"]


def _check_course(summary: Mapping[str, Any], path: Path) -> None:
    """Raise InputFileError naming ``path`` unless ``summary`` has the shape of course.json."""

    def bad(what: str) -> InputFileError:
        return InputFileError(str(path), f"corrupt course summary: {what}")

    modes = summary.get("modes")
    if not isinstance(modes, dict) or not modes:
        raise bad("'modes' must map each mode to {mu_crit, grid}")
    for mode, data in modes.items():
        if not isinstance(data, dict) or not isinstance(data.get("grid"), list):
            raise bad(f"modes.{mode} must hold a 'grid' list")
        if "mu_crit" not in data or (
            data["mu_crit"] is not None and number(data["mu_crit"]) is None
        ):
            raise bad(f"modes.{mode}.mu_crit must be a number or null")
        for i, cell in enumerate(data["grid"]):
            if not isinstance(cell, dict):
                raise bad(f"modes.{mode}.grid[{i}] is not an object")
            for key in ("mu", "runs", "crossed"):
                if key not in cell:
                    raise bad(f"modes.{mode}.grid[{i}] lacks {key!r}")
            if not isinstance(cell["runs"], int) or not isinstance(cell["crossed"], int):
                raise bad(f"modes.{mode}.grid[{i}]: runs and crossed must be integers")
            if cell["mu"] is not None and number(cell["mu"]) is None:
                raise bad(f"modes.{mode}.grid[{i}].mu must be a number or null")
    if "headline" in summary and not isinstance(summary["headline"], dict):
        raise bad("'headline' must be an object")


_RUN_COLUMNS = (
    "run",
    "mode",
    "mu",
    "seed",
    "status",
    "fell",
    "crossed",
    "time_to_goal_s",
    "walking_speed_mps",
    "slip_events",
    "recall",
    "precision",
    "false_alarms_per_step",
    "mu_error_mae",
    "mu_error_mae_patches",
    "error",
)


def _read_runs(path: Path) -> list[dict[str, str]]:
    """The rows of runs.csv (a dict per run, the CSV's text values)."""
    return read_rows(path, ("run", "mode", "status"), "a runs.csv of course")


def write_course(folder: Path, out: Path, report: Report) -> list[tuple[str, str]]:
    """Draw a course's figures into ``out``; return the page's sections (heading, HTML).

    Reads ``folder/course.json`` (mu_crit and the figures per mode and grid mu) and
    ``folder/runs.csv`` (a row per run).
    """
    from slipwalk.plots import plot_course
    from slipwalk.report.figures import plot_course_bars

    path = folder / "course.json"
    summary = read_json(path, "summary (slipwalk course)")
    _check_course(summary, path)
    runs = _read_runs(folder / "runs.csv")

    target = out / "course.png"
    tmp = out / f".course.tmp-{os.getpid()}.png"
    try:
        plot_course(summary, tmp)
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
    report.figures.append(
        FigureFile(
            target,
            "course",
            "Share of seeds that crossed without a fall against the grid mu, per mode, and "
            "mu_crit per mode (course.json modes.<mode>.grid and mu_crit).",
        )
    )
    p = plot_course_bars(out / "course_metrics.png", summary)
    report.figures.append(
        FigureFile(
            p,
            "course_bars",
            "mu_crit per mode (course.json modes.<mode>.mu_crit; 'none in grid' when no grid "
            "mu is crossed in every seed with every higher mu), and per mode and grid mu: the "
            "share of seeds crossing, the recall of slip prediction and the walking speed "
            "(course.json modes.<mode>.grid).",
        )
    )
    modes = summary["modes"]
    sections: list[tuple[str, str]] = []
    course = summary.get("course")
    if isinstance(course, dict):
        sections.append(("Course", table(("key", "value"), [[k, v] for k, v in course.items()])))
    sections.append(
        (
            "mu_crit per mode",
            table(("mode", "mu_crit (1)"), [[m, d.get("mu_crit")] for m, d in modes.items()]),
        )
    )
    headline = summary.get("headline") or {}
    if headline:
        sections.append(
            (
                "Headline",
                table(
                    ("key", "value", "unit"), [[k, v, unit_of(k, v)] for k, v in headline.items()]
                ),
            )
        )
    keys: list[str] = []
    for data in modes.values():
        for cell in data["grid"]:
            keys += [k for k in cell if k not in keys]
    rows = [[mode, *(cell.get(k) for k in keys)] for mode, d in modes.items() for cell in d["grid"]]
    header = ["mode", *(column_header(k) if k != "mu" else "mu (1)" for k in keys)]
    sections.append(("Figures per mode and grid mu (course.json)", table(header, rows)))
    shown = [c for c in _RUN_COLUMNS if runs and c in runs[0]]
    run_rows = [[r.get(c, "")[:120] for c in shown] for r in runs]
    sections.append((f"Runs ({len(runs)}, runs.csv)", table(shown, run_rows, cls="runs")))
    report.notes.append(
        "Each run's own report: slipwalk report " + str(folder / "runs" / "<run>") + "."
    )
    return sections
