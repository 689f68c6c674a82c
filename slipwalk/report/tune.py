"""``slipwalk report`` of a tune output: ``tune.json``, ``trials.csv`` and ``pareto.csv``.

Tables: the study (its storage, the trials by state); the feasible Pareto front (the chosen
trial marked); every trial with its objectives; the parameter importances per objective
(Optuna's PED-ANOVA evaluator, which needs no more than the study: read from its storage,
``DIR/study.db`` or the database of ``--storage``; the importances are left out, with a note,
when the storage cannot be read or the study has too few complete trials). Figures:
``pareto.png`` (slip distance against speed, the front and the choice) and
``tune_history.png`` (each objective against the trial number, with the best feasible value
so far).
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from slipwalk.core.errors import InputFileError
from slipwalk.report.common import FigureFile, Report, read_json
from slipwalk.report.html import column_header, table
from slipwalk.report.spread import read_rows, value_of

__all__ = ["parameter_importances", "write_tune"]

logger = logging.getLogger(__name__)

_OBJECTIVES = (
    ("falls", "minimize", "share of walks that fell (1)"),
    ("slip_distance_m", "minimize", "mean slip distance (m)"),
    ("speed_mps", "maximize", "mean course speed (m/s)"),
)


def _entries(rows: Sequence[Mapping[str, str]]) -> list[dict[str, Any]]:
    """trials.csv rows as the entries :func:`slipwalk.tune.pareto_figure` draws."""
    entries = []
    for r in rows:
        entry: dict[str, Any] = {
            "trial": int(r["trial"]),
            "feasible": r.get("feasible") == "True",
            "state": r.get("state", ""),
        }
        for name, _, _ in _OBJECTIVES:
            entry[name] = value_of(r.get(name))
        if any(entry[name] is None for name, _, _ in _OBJECTIVES):
            for name, _, _ in _OBJECTIVES:
                entry[name] = None
        entries.append(entry)
    return entries


def _plot_history(path: Path, entries: Sequence[Mapping[str, Any]]) -> Path:
    from slipwalk.report.figures import figure_of_kind, save_figure

    fig, axes = figure_of_kind("tune_history", len(_OBJECTIVES), 1, sharex=True)
    done = sorted((e for e in entries if e["falls"] is not None), key=lambda e: e["trial"])
    for ax, (name, direction, label) in zip(axes[:, 0], _OBJECTIVES, strict=True):
        for feasible, marker in ((True, "o"), (False, "x")):
            sel = [e for e in done if e["feasible"] is feasible]
            ax.scatter(
                [e["trial"] for e in sel],
                [e[name] for e in sel],
                marker=marker,
                label="feasible" if feasible else "infeasible (false alarms)",
            )
        best: list[float] = []
        xs: list[int] = []
        for e in done:
            if e["feasible"]:
                v = float(e[name])
                if best:
                    v = min(v, best[-1]) if direction == "minimize" else max(v, best[-1])
                best.append(v)
                xs.append(e["trial"])
        if best:
            ax.step(xs, best, where="post", color="black", label="best feasible so far")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("trial number")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("slipwalk tune: the trials' objectives in the order they were numbered")
    return save_figure(fig, path)


def _reopen_url(url: str) -> str:
    """The stored (password-less) URL of a study, as SQLAlchemy reads it."""
    from slipwalk.study_storage import sqlalchemy_url

    return sqlalchemy_url(url.replace(":***@", "@"))


def parameter_importances(storage_url: str, study_name: str) -> dict[str, dict[str, float]]:
    """Per objective, each parameter's importance to reaching its best trials.

    Optuna's PED-ANOVA: the top 10 % of the complete trials against all of them, the
    importances summing to 1 (all 0 with too few complete trials).

    Raises:
        Exception: whatever Optuna raises (an unreachable storage, too few trials).
    """
    import optuna

    from slipwalk.tune import quiet_optuna

    result: dict[str, dict[str, float]] = {}
    with quiet_optuna(), warnings.catch_warnings():
        study = optuna.load_study(study_name=study_name, storage=_reopen_url(storage_url))
        warnings.simplefilter("ignore")
        for i, (name, direction, _) in enumerate(_OBJECTIVES):
            evaluator = optuna.importance.PedAnovaImportanceEvaluator()
            sign = 1.0 if direction == "minimize" else -1.0  # PED-ANOVA: lower is better

            def target(trial: Any, i: int = i, sign: float = sign) -> float:
                return sign * float(trial.values[i])

            result[name] = optuna.importance.get_param_importances(
                study, evaluator=evaluator, target=target
            )
    return result


def _importance_section(
    record: Mapping[str, Any], study: str, report: Report
) -> tuple[str, str] | None:
    url = record.get("storage")
    if not isinstance(url, str):
        report.notes.append("No parameter importances: tune.json names no storage.")
        return None
    try:
        importances = parameter_importances(url, study)
    except Exception as exc:  # a storage gone, too few trials: the rest of the report stands
        text = str(exc).strip().splitlines()
        report.notes.append(
            f"No parameter importances ({type(exc).__name__}: {text[0] if text else ''})."
        )
        return None
    params = sorted({p for values in importances.values() for p in values})
    if not params:
        report.notes.append("No parameter importances: the study has no complete trial.")
        return None
    rows = [[p, *(importances[o].get(p) for o, _, _ in _OBJECTIVES)] for p in params]
    header = ["parameter", *(f"{o} importance (1)" for o, _, _ in _OBJECTIVES)]
    return ("Parameter importances per objective (Optuna, PED-ANOVA)", table(header, rows))


def write_tune(folder: Path, out: Path, report: Report) -> list[tuple[str, str]]:
    """Draw a study's figures into ``out``; return the page's sections (heading, HTML)."""
    from slipwalk.report.figures import save_figure
    from slipwalk.tune import pareto_figure

    record_all = read_json(folder / "tune.json", "arguments (slipwalk tune)")
    studies = record_all.get("studies")
    if not isinstance(studies, dict) or not studies:
        raise InputFileError(str(folder / "tune.json"), "corrupt: no 'studies'")
    rows = read_rows(folder / "trials.csv", ["trial", "state", "feasible"], "a trials.csv")
    front = read_rows(folder / "pareto.csv", ["chosen", "trial"], "a pareto.csv")
    study = str(list(studies)[-1])  # the one trials.csv is of, unless another was added since
    record = studies[study]
    states: dict[str, int] = {}
    for r in rows:
        states[r["state"]] = states.get(r["state"], 0) + 1
    about = [
        ["study", study],
        ["storage", record.get("storage")],
        ["trials", "; ".join(f"{k}: {v}" for k, v in sorted(states.items())) or "none"],
        ["courses", ", ".join(str(c.get("name")) for c in record.get("courses", []))],
        ["seeds", record.get("seeds")],
    ]
    sections: list[tuple[str, str]] = [("Study (tune.json)", table(("key", "value"), about))]
    shown = [c for c in (front[0] if front else {}) if c not in ("config", "baseline", "state")]
    sections.append(
        (
            f"Pareto front of the feasible trials ({len(front)}, pareto.csv)",
            table([column_header(c) for c in shown], [[r[c] for c in shown] for r in front]),
        )
    )
    wanted = ["trial", "state", "feasible", "falls", "slip_distance_m", "speed_mps"]
    wanted += ["false_alarms_per_step", "failure"]
    columns = [c for c in wanted if not rows or c in rows[0]]
    sections.append(
        (
            f"Trials ({len(rows)}, trials.csv)",
            table([column_header(c) for c in columns], [[r[c] for c in columns] for r in rows]),
        )
    )
    importance = _importance_section(record, study, report)
    if importance is not None:
        sections.append(importance)
    entries = _entries(rows)
    chosen_rows = [r for r in front if r["chosen"] == "True"]
    chosen = None
    if chosen_rows:
        chosen = {
            "trial": int(chosen_rows[0]["trial"]),
            **{n: value_of(chosen_rows[0].get(n)) for n, _, _ in _OBJECTIVES},
        }
        if any(chosen[n] is None for n, _, _ in _OBJECTIVES):
            chosen = None
    path = save_figure(pareto_figure(entries, chosen), out / "pareto.png")
    report.figures.append(
        FigureFile(
            path,
            "pareto",
            "Mean slip distance against mean course speed of every complete trial, coloured "
            "by the share of walks that fell; the feasible Pareto front ringed and the chosen "
            "trial starred (trials.csv, pareto.csv).",
        )
    )
    path = _plot_history(out / "tune_history.png", entries)
    report.figures.append(
        FigureFile(
            path,
            "tune_history",
            "Each objective of the complete trials against the trial number (circles "
            "feasible, crosses over the false-alarm limit) and the best feasible value so far "
            "(trials.csv).",
        )
    )
    return sections
