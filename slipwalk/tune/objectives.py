"""The objectives of a trial from its walks, the feasible Pareto front, and the choice among it."""

from __future__ import annotations

import logging
import statistics
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import optuna

from slipwalk.tune.spec import DIRECTIONS, OBJECTIVES

__all__ = [
    "aggregate",
    "choose",
    "course_speed",
    "pareto_front",
    "rule_text",
    "trial_constraints",
]

logger = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------
# Objectives
# --------------------------------------------------------------------------------------------


def course_speed(row: Mapping[str, Any]) -> float:
    """The course speed of a walk's row (m/s); see the module's objectives."""
    goal = float(row.get("goal_distance_m") or 0.0)
    if goal > 0.0:
        if row.get("crossed") and row.get("time_to_goal_s"):
            return goal / float(row["time_to_goal_s"])
        limit = float(row.get("time_limit_s") or 0.0) or float(row.get("duration_s") or 0.0)
        return float(row.get("distance_m") or 0.0) / limit if limit > 0.0 else 0.0
    return float(row.get("walking_speed_mps") or 0.0)


def _fmean(values: Sequence[float]) -> float | None:
    return statistics.fmean(values) if values else None


def aggregate(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The objectives and the constraint's figure over walks' rows (those with status ok)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    return {
        "runs": len(rows),
        "errors": len(rows) - len(ok),
        "falls": _fmean([float(bool(r.get("fell"))) for r in ok]),
        "slip_distance_m": _fmean([float(r.get("slip_distance_m") or 0.0) for r in ok]),
        "speed_mps": _fmean([course_speed(r) for r in ok]),
        "false_alarms_per_step": _fmean([float(r.get("false_alarms_per_step") or 0.0) for r in ok]),
        "crossed": _fmean([float(bool(r.get("crossed"))) for r in ok]),
        "walking_speed_mps": _fmean([float(r.get("walking_speed_mps") or 0.0) for r in ok]),
    }


def trial_constraints(trial: optuna.trial.FrozenTrial) -> tuple[float, ...]:
    """Optuna's ``constraints_func``: ``(mean false alarms per step - limit,)``, <= 0 feasible."""
    return tuple(float(c) for c in trial.user_attrs.get("constraints", (1.0,)))


def _dominates(a: Sequence[float], b: Sequence[float]) -> bool:
    """``a`` dominates ``b`` (both as minimized values)."""
    return all(x <= y for x, y in zip(a, b, strict=True)) and any(
        x < y for x, y in zip(a, b, strict=True)
    )


def _minimized(entry: Mapping[str, Any]) -> tuple[float, ...]:
    return tuple(
        float(entry[o]) if d == "minimize" else -float(entry[o])
        for o, d in zip(OBJECTIVES, DIRECTIONS, strict=True)
    )


def pareto_front(entries: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The entries (with the ``OBJECTIVES`` keys) no other entry dominates, in input order."""
    values = [_minimized(e) for e in entries]
    return [
        e
        for i, e in enumerate(entries)
        if not any(_dominates(values[j], values[i]) for j in range(len(entries)) if j != i)
    ]


def choose(
    front: Sequence[Mapping[str, Any]], slip_tolerance: float = 0.0
) -> Mapping[str, Any] | None:
    """The trade-off (:func:`rule_text`) among ``front``'s entries.

    The fewest falls; among those, the entries whose slip distance is at most
    ``(1 + slip_tolerance)`` times the least count as tied; among those the fastest, then
    the lowest trial number. ``slip_tolerance = 0`` is the plain lexicographic order.
    """
    if not front:
        return None
    fewest = min(float(e["falls"]) for e in front)
    safe = [e for e in front if float(e["falls"]) == fewest]
    least = min(float(e["slip_distance_m"]) for e in safe)
    tied = [e for e in safe if float(e["slip_distance_m"]) <= least * (1.0 + slip_tolerance)]
    return min(
        tied,
        key=lambda e: (-float(e["speed_mps"]), float(e["slip_distance_m"]), int(e["trial"])),
    )


def rule_text(slip_tolerance: float) -> str:
    """The trade-off rule in words."""
    within = (
        f"slip distance within {100 * slip_tolerance:g} % of the least"
        if slip_tolerance > 0
        else "least slip distance"
    )
    return (
        f"among the feasible complete trials (the Pareto front): fewest falls, then {within}, "
        "then highest speed, then lowest trial number"
    )
