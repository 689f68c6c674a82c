"""``slipwalk report`` of a sweep output: ``sweep.json`` and ``sweep.csv``.

Tables: the sweep's arguments; per grid point, the runs, errors and ``mean ± sd`` over its
seeds of the main metrics; per grid key, the same pooled over the seeds and the other keys'
values. Figures: per grid key, ``sweep_<key>.png``, the crossings, the slip distance and the
walking speed against the key's values (mean and standard deviation, pooled likewise).
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from slipwalk.core.errors import InputFileError
from slipwalk.report.common import FigureFile, Report, read_json
from slipwalk.report.html import column_header, table
from slipwalk.report.spread import read_rows, spread, value_of

__all__ = ["SWEEP_METRICS", "grid_values", "write_sweep"]

#: The metrics of the tables (``crossed`` and ``fell`` as shares of the runs).
SWEEP_METRICS = (
    "crossed",
    "fell",
    "slip_distance_m",
    "walking_speed_mps",
    "time_to_goal_s",
    "false_alarms_per_step",
    "recall",
)
_PLOTTED = (
    ("crossed", "share of runs crossing (1)"),
    ("slip_distance_m", "slip distance (m)"),
    ("walking_speed_mps", "walking speed (m/s)"),
)


def grid_values(rows: Sequence[Mapping[str, str]], key: str) -> list[str]:
    """The values of ``key`` in ``rows`` (CSV text), numerically sorted when all are numbers."""
    values = list(dict.fromkeys(r[key] for r in rows))
    numbers = [value_of(v) for v in values]
    if any(v in ("True", "False") for v in values):
        return values
    order = [(n, v) for n, v in zip(numbers, values, strict=True) if n is not None]
    if len(order) < len(values):
        return values
    return [v for _, v in sorted(order, key=lambda p: p[0])]


def _metric_cells(runs: Sequence[Mapping[str, str]]) -> list[str]:
    ok = [r for r in runs if r.get("status") == "ok"]
    return [spread(r.get(m) for r in ok).text() for m in SWEEP_METRICS]


def _header() -> list[str]:
    return [f"{column_header(m)} mean ± sd" for m in SWEEP_METRICS]


def _plot_key(path: Path, key: str, values: Sequence[str], rows: Sequence[Any]) -> Path:
    from slipwalk.report.figures import figure_of_kind, save_figure

    fig, axes = figure_of_kind("sweep_key", 1, len(_PLOTTED))
    numeric = all(value_of(v) is not None for v in values) and not any(
        v in ("True", "False") for v in values
    )
    x = [value_of(v) if numeric else i for i, v in enumerate(values)]
    for ax, (metric, label) in zip(axes[0], _PLOTTED, strict=True):
        stats = [
            spread(r.get(metric) for r in rows if r[key] == v and r.get("status") == "ok")
            for v in values
        ]
        ax.errorbar(
            x,
            [s.mean if s.mean is not None else float("nan") for s in stats],
            yerr=[s.sd or 0.0 for s in stats],
            marker="o",
            capsize=4,
        )
        if not numeric:
            ax.set_xticks(x, list(values))
        ax.set_xlabel(key)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"sweep: against {key} (mean ± sd over seeds and the other keys)")
    return save_figure(fig, path)


def write_sweep(folder: Path, out: Path, report: Report) -> list[tuple[str, str]]:
    """Draw a sweep's figures into ``out``; return the page's sections (heading, HTML)."""
    record = read_json(folder / "sweep.json", "arguments (slipwalk sweep)")
    grid = record.get("grid")
    if not isinstance(grid, dict):
        raise InputFileError(str(folder / "sweep.json"), "corrupt: 'grid' must map keys to values")
    keys = list(grid)
    rows = read_rows(folder / "sweep.csv", ["run", *keys, "seed", "status"], "a sweep.csv")
    sections: list[tuple[str, str]] = []
    about: list[list[Any]] = [
        ["grid", "; ".join(f"{k}: {len(v)} values" for k, v in grid.items()) or "none"],
        ["seeds", record.get("seeds")],
        ["runs", len(rows)],
        ["not ok", sum(r["status"] != "ok" for r in rows)],
    ]
    sections.append(("Sweep (sweep.json)", table(("key", "value"), about)))
    values = {k: grid_values(rows, k) for k in keys}
    point_rows = []
    for point in itertools.product(*(values[k] for k in keys)):
        mine = [r for r in rows if all(r[k] == v for k, v in zip(keys, point, strict=True))]
        if mine:
            errors = sum(r["status"] != "ok" for r in mine)
            point_rows.append([*point, len(mine), errors, *_metric_cells(mine)])
    sections.append(
        (
            "Per grid point: mean ± sd over the seeds (sweep.csv)",
            table([*keys, "runs", "errors", *_header()], point_rows),
        )
    )
    for key in keys:
        key_rows = []
        for v in values[key]:
            mine = [r for r in rows if r[key] == v]
            key_rows.append([v, len(mine), *_metric_cells(mine)])
        sections.append(
            (
                f"Per {key}: mean ± sd over the seeds and the other keys",
                table([key, "runs", *_header()], key_rows),
            )
        )
        name = key.replace(".", "_").replace("/", "_")
        path = _plot_key(out / f"sweep_{name}.png", key, values[key], rows)
        report.figures.append(
            FigureFile(
                path,
                "sweep_key",
                f"Crossings, slip distance and walking speed against {key}: mean and standard "
                "deviation over the runs with status ok at each value, pooled over the seeds "
                "and the other grid keys (sweep.csv).",
            )
        )
    report.notes.append(
        "Each run's own report: slipwalk report " + str(folder / "runs" / "<run>") + "."
    )
    return sections
