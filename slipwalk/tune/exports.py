"""What a study leaves in ``DIR``: ``trials.csv``, ``pareto.csv`` and ``pareto.png``,
``tuned.toml``, and the held-out comparison (``holdout.csv``, ``holdout.json``)."""

from __future__ import annotations

import csv
import logging
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from slipwalk.core.config import dump_toml, parse_override
from slipwalk.outputs import write_json, write_text_atomic
from slipwalk.parallel_runs import run_jobs
from slipwalk.tune_config import TuneConfig

if TYPE_CHECKING:
    pass

from slipwalk.tune.objectives import aggregate, choose, pareto_front, rule_text
from slipwalk.tune.spec import DIRECTIONS, OBJECTIVES, CourseSpec, TuneSetup
from slipwalk.tune.study import _states
from slipwalk.tune.trials import CSV_FIELDS, config_id, value_overrides, walk_jobs

__all__ = [
    "export",
    "holdout",
    "pareto_figure",
    "plot_pareto",
    "trial_entries",
    "tuned_toml",
]

logger = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------
# Exports
# --------------------------------------------------------------------------------------------


def trial_entries(study: Any, space: TuneConfig) -> list[dict[str, Any]]:
    """A row per trial: number, state, objectives, constraint, failure, tuned values."""
    entries = []
    states = _states()
    for t in study.get_trials(deepcopy=False):
        metrics = t.user_attrs.get("metrics") or {}
        values = t.user_attrs.get("config_values") or {}
        constraint = (t.user_attrs.get("constraints") or [None])[0]
        entry: dict[str, Any] = {
            "trial": t.number,
            "state": t.state.name,
            "feasible": t.state == states.COMPLETE and constraint is not None and constraint <= 0,
            "falls": None,
            "slip_distance_m": None,
            "speed_mps": None,
            "false_alarms_per_step": metrics.get("false_alarms_per_step"),
            "crossed": metrics.get("crossed"),
            "constraint": constraint,
            "baseline": bool(t.user_attrs.get("baseline")),
            "failure": t.user_attrs.get("failure", ""),
            "config": t.user_attrs.get("config_id", ""),
        }
        if t.state == states.COMPLETE and t.values is not None:
            entry.update(zip(OBJECTIVES, t.values, strict=True))
        for p in space.params:
            entry[p.key] = values.get(p.key)
        entries.append(entry)
    return entries


def _write_csv(path: Path, rows: Sequence[Mapping[str, Any]], fields: Sequence[str]) -> None:
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, list(fields), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def _nested(overrides: Sequence[str]) -> dict[str, Any]:
    """``section.key=value`` overrides as a nested mapping (the later ones win)."""
    root: dict[str, Any] = {}
    for text in overrides:
        parts, value = parse_override(text)
        node = root
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return root


def tuned_toml(
    out: Path,
    base_course: CourseSpec,
    overrides: Sequence[str],
    chosen: Mapping[str, Any],
    slip_tolerance: float = 0.0,
) -> str:
    """The text of ``tuned.toml``: an include of the course, the overrides, the chosen values."""
    scenario, here = Path(base_course.path).resolve(), out.resolve()
    # Relative when DIR and the scenario share a folder below the root (a moved checkout
    # keeps working), absolute otherwise.
    shared = os.path.commonpath([scenario, here])
    include = os.path.relpath(scenario, here) if shared != here.anchor else str(scenario)
    values = {k: v for k, v in chosen["values"].items()}
    data: dict[str, Any] = {"include": [include], **_nested([*overrides, *value_overrides(values)])}
    header = (
        f"Tuned by `slipwalk tune` (trial {chosen['trial']}): falls {chosen['falls']:.3g}, "
        f"slip distance {chosen['slip_distance_m']:.3g} m, speed {chosen['speed_mps']:.3g} m/s, "
        f"false alarms {chosen['false_alarms_per_step']:.3g} per step.\n"
        f"Chosen {rule_text(slip_tolerance)}.\n"
        "Run with: slipwalk walk --config this-file"
    )
    return dump_toml(data, header=header)


def _readable_axis(axis: Any, values: Sequence[float]) -> None:
    """Plain tick labels on one axis of the Pareto plot, whatever the spread of the values.

    Trials that differ by 1e-7 would get an offset ("1e-7+2.9604e-1") and long labels that
    overlap: the axis spans at least 2 % of the largest value (and 1e-3), centred on the
    values, with at most 5 ticks and no offset.
    """
    from matplotlib.ticker import MaxNLocator, ScalarFormatter

    finite = [float(v) for v in values if v is not None and math.isfinite(v)]
    if finite:
        lo, hi = min(finite), max(finite)
        min_span = max(0.02 * max(abs(lo), abs(hi)), 1e-3)
        pad = max(min_span - (hi - lo), 0.0) / 2.0 + 0.05 * max(hi - lo, min_span)
        limits = (lo - pad, hi + pad)
        if axis.axis_name == "x":
            axis.axes.set_xlim(*limits)
        else:
            axis.axes.set_ylim(*limits)
    axis.set_major_locator(MaxNLocator(nbins=5, min_n_ticks=3))
    formatter = ScalarFormatter(useOffset=False)
    formatter.set_scientific(False)
    axis.set_major_formatter(formatter)


def plot_pareto(entries: Sequence[Mapping[str, Any]], chosen: Any, path: Path) -> None:
    """Slip distance against speed for every complete trial, the front and the choice."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = pareto_figure(entries, chosen)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def pareto_figure(entries: Sequence[Mapping[str, Any]], chosen: Any) -> Any:
    """The figure of :func:`plot_pareto` (a matplotlib Figure, not yet saved)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [e for e in entries if e["falls"] is not None]
    front = {e["trial"] for e in pareto_front([e for e in done if e["feasible"]])}
    fig, ax = plt.subplots(figsize=(7, 5))
    for feasible, marker in ((False, "x"), (True, "o")):
        sel = [e for e in done if bool(e["feasible"]) is feasible and e["trial"] not in front]
        if sel:
            ax.scatter(
                [e["slip_distance_m"] for e in sel],
                [e["speed_mps"] for e in sel],
                c=[e["falls"] for e in sel],
                cmap="RdYlGn_r",
                vmin=0.0,
                vmax=1.0,
                marker=marker,
                alpha=0.5,
                label="infeasible (false alarms)" if not feasible else "feasible",
            )
    sel = [e for e in done if e["trial"] in front]
    if sel:
        sc = ax.scatter(
            [e["slip_distance_m"] for e in sel],
            [e["speed_mps"] for e in sel],
            c=[e["falls"] for e in sel],
            cmap="RdYlGn_r",
            vmin=0.0,
            vmax=1.0,
            s=80,
            edgecolors="black",
            label="Pareto front (feasible)",
        )
        fig.colorbar(sc, ax=ax, label="falls (share of walks)")
    if chosen is not None:
        ax.scatter(
            [chosen["slip_distance_m"]],
            [chosen["speed_mps"]],
            marker="*",
            s=300,
            facecolors="none",
            edgecolors="blue",
            label=f"chosen: trial {chosen['trial']}",
        )
    for e in done:
        ax.annotate(str(e["trial"]), (e["slip_distance_m"], e["speed_mps"]), fontsize=7)
    ax.set_xlabel("mean slip distance per walk (m)")
    ax.set_ylabel("mean course speed (m/s)")
    ax.set_title("slipwalk tune: trials (colour: share of walks that fell)")
    ax.grid(True, alpha=0.3)
    _readable_axis(ax.xaxis, [e["slip_distance_m"] for e in done])
    _readable_axis(ax.yaxis, [e["speed_mps"] for e in done])
    if done:
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def export(
    study: Any, out: Path, setup: TuneSetup
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], dict[str, Any] | None]:
    """Write ``trials.csv``, ``pareto.csv``, ``pareto.png`` and (if any) ``tuned.toml``.

    Returns:
        (every trial's entry, the front's entries, the chosen entry with ``values`` or None).
    """
    entries = trial_entries(study, setup.space)
    keys = [p.key for p in setup.space.params]
    fields = [
        "trial",
        "state",
        "feasible",
        *OBJECTIVES,
        "false_alarms_per_step",
        "crossed",
        "constraint",
        "baseline",
        "failure",
        "config",
        *keys,
    ]
    _write_csv(out / "trials.csv", entries, fields)
    feasible = [e for e in entries if e["feasible"]]
    front = [dict(e) for e in pareto_front(feasible)]
    best = choose(front, setup.space.slip_tolerance)
    chosen: dict[str, Any] | None = None
    for e in front:
        e["chosen"] = best is not None and e["trial"] == best["trial"]
    _write_csv(out / "pareto.csv", front, ["chosen", *fields])
    if best is not None:
        trial = study.trials[int(best["trial"])]
        chosen = {**best, "values": dict(trial.user_attrs["config_values"])}
        text = tuned_toml(
            out, setup.courses[0], setup.overrides, chosen, setup.space.slip_tolerance
        )
        write_text_atomic(out / "tuned.toml", text)
    else:
        stale = out / "tuned.toml"
        if stale.exists():
            stale.unlink()
    try:
        plot_pareto(entries, best, out / "pareto.png")
    except ImportError as exc:  # pragma: no cover - matplotlib is a dependency
        logger.warning("no plot: %s", exc)
    return entries, front, chosen


def holdout(
    setup: TuneSetup,
    chosen: Mapping[str, Any],
    courses: Sequence[CourseSpec],
    seeds: Sequence[int],
    progress: bool | None,
) -> dict[str, Any]:
    """The default and the tuned configuration on held-out walks; writes ``holdout.json``."""
    out = Path(setup.out)
    values = dict(chosen["values"])
    tuned_cfg = config_id(values)
    jobs = walk_jobs("default", courses, seeds, setup.overrides)
    jobs += walk_jobs(tuned_cfg, courses, seeds, [*setup.overrides, *value_overrides(values)])
    rows = run_jobs(
        jobs,
        out / "walks",
        out / "holdout.csv",
        CSV_FIELDS,
        workers=setup.jobs,
        progress=progress,
        label="holdout",
        executor=setup.executor,
    )
    result: dict[str, Any] = {
        "courses": [c.name for c in courses],
        "seeds": list(seeds),
        "objectives": dict(zip(OBJECTIVES, DIRECTIONS, strict=True)),
        "false_alarms_limit": setup.space.false_alarms_limit,
        "rule": rule_text(setup.space.slip_tolerance),
        "default": {
            "config": "default",
            **aggregate([r for r in rows if r["config"] == "default"]),
        },
        "tuned": {
            "config": tuned_cfg,
            "trial": chosen["trial"],
            "values": values,
            **aggregate([r for r in rows if r["config"] == tuned_cfg]),
        },
        "tuning": {k: chosen.get(k) for k in (*OBJECTIVES, "false_alarms_per_step")},
    }
    write_json(out / "holdout.json", result)
    return result
