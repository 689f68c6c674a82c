"""``slipwalk course``: every (mode, mu, seed) of a course, in parallel, and its headline figures.

A course is a scenario (``configs/scenarios/NAME.toml``) whose ``[course]`` section says what
the mu grid sets: a floor patch's coefficient (``vary = "patch"``), the lower end of a random
patchwork's range (``"patchwork_min"``, the floor's layout seeded by the run's seed), or
nothing (``"none"``). Each run is a :func:`~slipwalk.walk_run.run_walk` in its own process,
written to ``DIR/runs/<mode>_mu<mu>_s<seed>/``; a row per run goes to ``DIR/runs.csv`` as it
finishes. A run whose ``metrics.json`` exists is not run again (resume); a run that crashes
is recorded with its error and the others go on.

Headline figures (``DIR/course.json``):

* **mu_crit** per mode: the lowest grid mu that is crossed (the goal reached without a fall)
  in every seed, and every higher grid mu too (a monotone definition, so that one lucky mu
  below a failing one does not count); ``null`` when no grid mu qualifies;
* **mu_safe** per mode: the same with safe crossings only, those whose walk slid at most
  ``course.max_slip_distance`` (crossing by sliding through does not count);
* the ratios mu_crit(slip_aware) / mu_crit(none) and slip_aware / oracle, and the same for
  mu_safe;
* per (mode, mu): falls, crossings, walking speed, time to the goal, slip events and
  distance, prediction recall, precision, median lead time, false alarms per step,
  controller utilization, friction-estimate error;
* the speed of slip_aware against none at the grid's highest mu (the nominal floor).
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import statistics
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from slipwalk.core.errors import UserError
from slipwalk.course_config import CourseConfig
from slipwalk.executor_config import LOCAL, ExecutorConfig
from slipwalk.outputs import prepare_out_dir, write_json
from slipwalk.parallel_runs import METRIC_FIELDS, RunJob, result_row, run_jobs

__all__ = [
    "CourseConfig",
    "RunSpec",
    "apply_mu",
    "course_summary",
    "mu_crit",
    "parse_seeds",
    "run_course",
]

logger = logging.getLogger(__name__)

MODES = ("none", "slip_aware", "oracle")
CSV_FIELDS = ("run", "mode", "mu", "seed", "status", "error", *METRIC_FIELDS)


@dataclass(frozen=True)
class RunSpec:
    """One run of a course."""

    mode: str
    mu: float
    seed: int

    @property
    def name(self) -> str:
        """Folder name: ``slip_aware_mu0.050_s3``."""
        return f"{self.mode}_mu{self.mu:.3f}_s{self.seed}"


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"1,3,5"`` or ``"0-4,10"`` to a list of seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if not part:
                continue
            if "-" in part:
                lo, hi = part.split("-", 1)
                seeds.extend(range(int(lo), int(hi) + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise UserError(f"--seeds {text!r}: expected seeds like 0-9 or 1,3,5") from None
    if not seeds or any(s < 0 for s in seeds):
        raise UserError(f"--seeds {text!r}: expected non-negative seeds like 0-9")
    return sorted(set(seeds))


def apply_mu(settings: Any, mu: float, seed: int, mode: str | None = None) -> Any:
    """The settings of one run: the grid's mu where the course says, the run's seed and (if
    given) the reactions mode."""
    course: CourseConfig = settings.course
    floor = settings.floor
    if course.vary == "patch":
        if course.patch_index >= len(floor.patches):
            raise UserError(
                f"course.patch_index = {course.patch_index}: the floor has "
                f"{len(floor.patches)} patches"
            )
        patches = list(floor.patches)
        patches[course.patch_index] = dataclasses.replace(patches[course.patch_index], mu=mu)
        floor = dataclasses.replace(floor, patches=tuple(patches))
    elif course.vary == "patchwork_min":
        gen = floor.generator
        hi = max(gen.mu_range[1], mu)
        floor = dataclasses.replace(
            floor, generator=dataclasses.replace(gen, mu_range=(mu, hi), seed=seed)
        )
    run = dataclasses.replace(settings.run, seed=seed, progress=False)
    reactions = settings.reactions
    if mode is not None:
        reactions = dataclasses.replace(reactions, mode=mode)
    return dataclasses.replace(settings, floor=floor, run=run, reactions=reactions)


def _labels(spec: RunSpec) -> dict[str, Any]:
    return {"mode": spec.mode, "mu": spec.mu, "seed": spec.seed}


def _row(spec: RunSpec, metrics: dict[str, Any] | None, error: str = "") -> dict[str, Any]:
    return result_row(spec.name, _labels(spec), metrics, error)


def _job(settings: Any, spec: RunSpec) -> RunJob:
    """The walk of a spec: the course's settings, its mu, seed and mode applied in the worker."""
    prepare = functools.partial(apply_mu, mu=spec.mu, seed=spec.seed, mode=spec.mode)
    return RunJob(spec.name, _labels(spec), settings, prepare)


def run_course(
    settings: Any,
    out_dir: str | Path,
    *,
    modes: Sequence[str],
    mu_grid: Sequence[float],
    seeds: Sequence[int],
    jobs: int,
    progress: bool | None = None,
    executor: ExecutorConfig = LOCAL,
) -> dict[str, Any]:
    """Run (or resume) a course and write ``runs.csv``, ``course.json`` and ``course.png``.

    ``jobs`` local processes run the walks, or the ``executor``'s Ray cluster does.
    """
    for m in modes:
        if m not in MODES:
            raise UserError(f"--modes: unknown mode {m!r} (known: {', '.join(MODES)})")
    if settings.course.vary == "none":
        mu_grid = [math.nan]
    out = prepare_out_dir(out_dir)
    (out / "runs").mkdir(exist_ok=True)
    specs = [RunSpec(m, float(mu), int(s)) for m in modes for mu in mu_grid for s in seeds]
    rows = run_jobs(
        [_job(settings, spec) for spec in specs],
        out / "runs",
        out / "runs.csv",
        CSV_FIELDS,
        workers=max(1, jobs),
        progress=progress,
        label="course",
        executor=executor,
    )
    summary = course_summary(
        rows, modes, mu_grid, max_slip_distance=settings.course.max_slip_distance
    )
    summary["course"] = {
        "vary": settings.course.vary,
        "modes": list(modes),
        "mu_grid": [None if math.isnan(m) else m for m in mu_grid],
        "seeds": list(seeds),
    }
    write_json(out / "course.json", summary)
    try:
        from slipwalk.plots import plot_course

        plot_course(summary, out / "course.png")
    except ImportError as exc:  # pragma: no cover - matplotlib is a dependency
        logger.warning("no plot: %s", exc)
    return summary


def _median(values: Iterable[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None and v != "" and math.isfinite(float(v))]
    return statistics.median(vals) if vals else None


def _mean(values: Iterable[Any]) -> float | None:
    vals = [float(v) for v in values if v is not None and v != "" and math.isfinite(float(v))]
    return statistics.fmean(vals) if vals else None


def mu_crit(crossed_by_mu: dict[float, bool]) -> float | None:
    """The lowest mu crossed in every seed, with every higher mu crossed too (None if none)."""
    best = None
    for mu in sorted(crossed_by_mu, reverse=True):
        if not crossed_by_mu[mu]:
            break
        best = mu
    return best


def _safe(row: dict[str, Any], max_slip_distance: float) -> bool:
    slip = row.get("slip_distance_m")
    if not row.get("crossed") or slip is None or slip == "":
        return False
    return math.isfinite(float(slip)) and float(slip) <= max_slip_distance


def course_summary(
    rows: Sequence[dict[str, Any]],
    modes: Sequence[str],
    mu_grid: Sequence[float],
    *,
    max_slip_distance: float = 0.25,
) -> dict[str, Any]:
    """Aggregate the per-run rows into the figures of ``course.json``."""
    per_mode: dict[str, Any] = {}
    for mode in modes:
        cells = []
        crossed_by_mu: dict[float, bool] = {}
        safe_by_mu: dict[float, bool] = {}
        for mu in mu_grid:
            runs = [
                r
                for r in rows
                if r["mode"] == mode
                and (
                    (math.isnan(mu) and (r["mu"] is None or math.isnan(float(r["mu"]))))
                    or (not math.isnan(mu) and float(r["mu"]) == mu)
                )
            ]
            ok = [r for r in runs if r["status"] == "ok"]
            falls = sum(bool(r["fell"]) for r in ok)
            crossed = sum(bool(r["crossed"]) for r in ok)
            safe = sum(_safe(r, max_slip_distance) for r in ok)
            if not math.isnan(mu):
                crossed_by_mu[mu] = bool(ok) and crossed == len(runs)
                safe_by_mu[mu] = bool(ok) and safe == len(runs)
            cells.append(
                {
                    "mu": None if math.isnan(mu) else mu,
                    "runs": len(runs),
                    "errors": len(runs) - len(ok),
                    "falls": falls,
                    "crossed": crossed,
                    "crossed_safely": safe,
                    "walking_speed_mps": _mean(r.get("walking_speed_mps") for r in ok),
                    "time_to_goal_s": _median(r.get("time_to_goal_s") for r in ok),
                    "slip_events": _mean(r.get("slip_events") for r in ok),
                    "slip_distance_m": _mean(r.get("slip_distance_m") for r in ok),
                    "recall": _mean(r.get("recall") for r in ok),
                    "precision": _mean(r.get("precision") for r in ok),
                    "lead_time_s_median": _median(r.get("lead_time_s_median") for r in ok),
                    "false_alarms_per_step": _mean(r.get("false_alarms_per_step") for r in ok),
                    "controller_utilization": _mean(r.get("controller_utilization") for r in ok),
                    "mu_error_mae": _mean(r.get("mu_error_mae") for r in ok),
                    "mu_error_mae_patches": _mean(r.get("mu_error_mae_patches") for r in ok),
                }
            )
        per_mode[mode] = {
            "mu_crit": mu_crit(crossed_by_mu) if crossed_by_mu else None,
            "mu_safe": mu_crit(safe_by_mu) if safe_by_mu else None,
            "grid": cells,
        }
    summary: dict[str, Any] = {"modes": per_mode}

    ratios: dict[str, float | None] = {}
    for key in ("mu_crit", "mu_safe"):
        aware = per_mode.get("slip_aware", {}).get(key)
        for other in ("none", "oracle"):
            ref = per_mode.get(other, {}).get(key)
            if aware is not None and ref:
                ratios[f"{key}_slip_aware_over_{other}"] = aware / ref
    valid_grid = [m for m in mu_grid if not math.isnan(m)]
    if valid_grid and "none" in per_mode and "slip_aware" in per_mode:
        top = max(valid_grid)
        base = next(c for c in per_mode["none"]["grid"] if c["mu"] == top)
        aware = next(c for c in per_mode["slip_aware"]["grid"] if c["mu"] == top)
        if base["walking_speed_mps"] and aware["walking_speed_mps"] is not None:
            ratios[f"speed_slip_aware_over_none_at_mu_{top:g}"] = (
                aware["walking_speed_mps"] / base["walking_speed_mps"]
            )
        ratios[f"false_alarms_per_step_slip_aware_at_mu_{top:g}"] = aware["false_alarms_per_step"]
    summary["headline"] = ratios
    return summary
