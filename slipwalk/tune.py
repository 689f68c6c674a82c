r"""``slipwalk tune``: the predictor's margins and the reactions tuned with Optuna.

A trial sets the tuned keys (:mod:`slipwalk.tune_config`: the search space) on top of each
tuning course (a scenario, ``configs/scenarios/NAME.toml``, optionally at a mu:
``NAME:MU``) in ``reactions.mode = "slip_aware"`` (unless ``--set`` says otherwise) and walks
every (course, seed) pair. Each walk is seeded as a ``slipwalk course`` run (``run.seed``
and, in a patchwork course, the floor's layout), so that a trial's result depends only on
its values: a trial can be rerun and gives the same figures.

Objectives (over the trial's walks, the walks of every course and seed pooled)
    1. ``falls`` (minimize): the share of walks that fell, in [0, 1];
    2. ``slip_distance_m`` (minimize): the mean slip distance of a walk (m), the summed
       sliding of the stance feet (:mod:`slipwalk.metrics`);
    3. ``speed_mps`` (maximize): the mean course speed (m/s): on a course with a finish line
       (``run.goal_distance`` > 0), goal / ``time_to_goal_s`` for a walk that crossed it, and
       ``distance_m`` / the time limit (``run.duration``) for a walk that did not (it fell or
       stopped: it is charged the whole time limit); without a finish line the walk's
       ``walking_speed_mps``.

Constraint
    The mean ``false_alarms_per_step`` of the trial's walks (flag runs of the predictor with
    no slip, per step) <= ``tune.false_alarms_limit`` (default 0.5, ``--false-alarms-limit``):
    ``constraints_func`` returns ``(mean - limit,)``, feasible when <= 0, so that the sampler
    (TPE or NSGA-II with constraints) prefers feasible trials. (The untuned slip-aware
    walker measured 1.1 false alarms per step on ``patch_course`` at mu = 0.1, where it
    fell: a limit of 0.5 asks for half of that.)

Trade-off (``tuned.toml``)
    Among the feasible complete trials (the Pareto front of the three objectives over
    them): the fewest falls; among those, the trials whose slip distance is within
    ``tune.slip_tolerance`` (default 10 %) of the least count as tied; among those the
    highest speed, then the lowest trial number (:func:`choose`). Not falling comes first;
    the tolerance keeps a much slower walk from winning on a millimetre of slip
    (``slip_tolerance = 0``: the plain lexicographic order). The first trial of a new study
    is the configuration's own values (the baseline), so that the choice never falls more
    often than the defaults on the tuning walks, if the baseline is feasible.

Execution
    A trial's walks run in ``jobs`` processes (:func:`slipwalk.parallel_runs.run_jobs`; 0: in
    the trial's process), or as Ray tasks with ``--executor ray`` (:mod:`slipwalk.ray_runs`);
    ``workers`` processes run trials at once on the same study, and several ``slipwalk tune``
    commands on the same study cooperate the same way (keep ``workers x jobs`` at most the
    number of cores with the local executor). The study lives in ``DIR/study.db`` (Optuna's RDB
    storage, SQLite) or in the database of ``--storage`` (PostgreSQL, for processes on several
    machines: :mod:`slipwalk.study_storage`), with heartbeats: a trial whose process was killed
    is marked failed by the next worker, and enqueued again once. ``--trials N`` is the number
    of complete trials the study should have: a second call with the same N only exports (and
    finishes the holdout); a larger N adds trials. A worker starts no trial when the complete
    trials and those the other workers are running make N; concurrent workers may still
    overshoot N when one of theirs is started in the same instant. The sampler (multivariate TPE
    with constant liar by default) is seeded with ``--sampler-seed`` plus the worker's index and
    the number of trials already in the study, so that a resumed study does not replay its first
    samples. Inspect a study with Optuna's own command line, e.g. ``optuna trials --storage
    sqlite:///DIR/study.db --study-name slipwalk``.

Resume
    Interrupted (Ctrl-C), a trial is marked failed by Optuna (never complete); the next call
    enqueues its values again and its walks that had finished are reused (a walk's folder,
    ``DIR/walks/<config>/<course>_s<seed>/``, is named by a hash of the trial's values). A
    trial whose walk crashed is failed for good (its error in the trial's user attributes
    and in ``DIR/walks/<config>/tuning.csv``). A trial whose process was killed outright
    stays "running" until its heartbeat is older than 120 s; the next worker to start a trial
    (of this command or of another on the same study) then fails it and Optuna's
    heartbeat-stale trial callback enqueues its values again, once.

Outputs in ``DIR``: ``tune.json`` (the arguments), ``study.db`` (unless ``--storage``),
``walks/`` (the walks of the trials this command ran), ``trials.csv``
(every trial), ``pareto.csv`` (the feasible Pareto front, the chosen trial marked),
``pareto.png``, ``tuned.toml`` (an ``include`` of the first tuning course plus the base
overrides and the chosen values: ``slipwalk walk --config DIR/tuned.toml``), ``holdout.csv``
and ``holdout.json`` (the default and the tuned configuration on held-out courses and
seeds).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import json
import logging
import math
import multiprocessing
import os
import re
import signal
import statistics
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from slipwalk.core.config import dump_toml, load_config, parse_override
from slipwalk.core.errors import ConfigError, SlipwalkError, UserError
from slipwalk.executor_config import LOCAL, ExecutorConfig
from slipwalk.outputs import prepare_out_dir, write_json, write_text_atomic
from slipwalk.parallel_runs import METRIC_FIELDS, RunJob, run_jobs
from slipwalk.progress import ProgressBar
from slipwalk.settings import Settings
from slipwalk.study_storage import (
    check_storage_url,
    default_storage_url,
    open_storage,
    shown_url,
)
from slipwalk.sweep import apply_seed, check_key, check_same_base, flat_config, toml_text
from slipwalk.tune_config import TuneConfig

if TYPE_CHECKING:
    import optuna

__all__ = [
    "DIRECTIONS",
    "OBJECTIVES",
    "CourseSpec",
    "TuneResult",
    "TuneSetup",
    "aggregate",
    "choose",
    "course_speed",
    "pareto_front",
    "tune",
]

logger = logging.getLogger(__name__)

OBJECTIVES = ("falls", "slip_distance_m", "speed_mps")
DIRECTIONS = ("minimize", "minimize", "maximize")
SAMPLERS = ("tpe", "nsga2", "random")
SLIP_AWARE = 'reactions.mode="slip_aware"'

_HEARTBEAT_S = 30
_GRACE_S = 120
#: Retries of a trial whose worker died (its heartbeat stopped), by Optuna's callback.
_STALE_RETRIES = 1


class TrialError(SlipwalkError):
    """A trial that cannot be completed: ``kind`` is "error", "config" or "duplicate"."""

    def __init__(self, kind: str, message: str) -> None:
        self.kind = kind
        super().__init__(message)


@dataclass(frozen=True)
class CourseSpec:
    """A course of the tuning or the holdout: a scenario file, optionally at a mu.

    Attributes:
        name: As given (``patch_course`` or ``patch_course:0.08``), the course's label.
        path: The scenario TOML file.
        mu: The course's mu (:func:`slipwalk.course.apply_mu`), or None: the file's.
    """

    name: str
    path: str
    mu: float | None = None

    @property
    def slug(self) -> str:
        """The name in folder names: ``patch_course`` or ``patch_course-mu0.08``."""
        stem = re.sub(r"[^A-Za-z0-9._-]", "-", Path(self.name.split(":")[0]).stem)
        return stem if self.mu is None else f"{stem}-mu{self.mu:g}"


@dataclass(frozen=True)
class TuneSetup:
    """Everything a worker process needs (picklable)."""

    out: str
    study_name: str
    courses: tuple[CourseSpec, ...]
    seeds: tuple[int, ...]
    overrides: tuple[str, ...]
    space: TuneConfig
    trials: int
    jobs: int
    sampler: str
    sampler_seed: int
    storage: str = ""
    executor: ExecutorConfig = LOCAL

    @property
    def storage_url(self) -> str:
        """The study's storage: ``storage``, or the SQLite URL of ``DIR/study.db``."""
        return self.storage or default_storage_url(self.out)


@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune` returns."""

    complete: int
    failed: int
    pareto: list[dict[str, Any]]
    chosen: dict[str, Any] | None
    holdout: dict[str, Any] | None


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


# --------------------------------------------------------------------------------------------
# Configurations of a trial
# --------------------------------------------------------------------------------------------


def _get(settings: Any, key: str) -> Any:
    obj = settings
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def value_overrides(values: Mapping[str, Any]) -> list[str]:
    """``key=value`` overrides of tuned values, sorted by key."""
    return [f"{k}={toml_text(values[k])}" for k in sorted(values)]


def config_id(values: Mapping[str, Any]) -> str:
    """Folder name of a configuration: ``default`` or ``p-<hash of the tuned values>``."""
    if not values:
        return "default"
    text = "\n".join(value_overrides(values))
    return "p-" + hashlib.sha1(text.encode()).hexdigest()[:12]


def _check_space(space: TuneConfig, base: Settings) -> None:
    keys = {p.key for p in space.params}
    for p in space.params:
        check_key(p.key, "tune.params key")
        value = _get(base, p.key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise UserError(f"tune.params key {p.key!r}: only numbers can be tuned ({value!r})")
        if p.relative_to:
            check_key(p.relative_to, "tune.params relative_to")
            ref = next((q for q in space.params if q.key == p.relative_to), None)
            if ref is not None and ref.relative_to:
                raise UserError(
                    f"tune.params {p.key!r}: relative_to {p.relative_to!r} is itself relative"
                )
            if p.relative_to not in keys and not isinstance(_get(base, p.relative_to), float):
                raise UserError(f"tune.params {p.key!r}: relative_to must name a number key")


def baseline_params(space: TuneConfig, base: Settings) -> dict[str, float]:
    """The study's parameters that reproduce the configuration's own values (in range only)."""
    params: dict[str, float] = {}
    for p in space.params:
        value = float(_get(base, p.key))
        if p.relative_to:
            ref = float(_get(base, p.relative_to))
            if ref == 0.0:
                continue
            value /= ref
        if p.low <= value <= p.high:
            params[p.name] = value
    return params


def suggest(trial: optuna.trial.Trial, space: TuneConfig, base: Settings) -> dict[str, Any]:
    """Sample the trial's parameters; return the configuration values (key -> value)."""
    values: dict[str, Any] = {}
    for p in (q for q in space.params if not q.relative_to):
        if isinstance(_get(base, p.key), int):
            values[p.key] = trial.suggest_int(p.name, math.ceil(p.low), int(p.high), log=p.log)
        else:
            values[p.key] = trial.suggest_float(p.name, p.low, p.high, log=p.log)
    for p in (q for q in space.params if q.relative_to):
        factor = trial.suggest_float(p.name, p.low, p.high, log=p.log)
        ref = values.get(p.relative_to, _get(base, p.relative_to))
        # 12 significant digits: the baseline's factor times its reference gives the default
        # back exactly (0.6 / 0.8 * 0.8 = 0.5999999999999999 otherwise).
        values[p.key] = float(f"{factor * float(ref):.12g}")
    return values


def _course_settings(course: CourseSpec, overrides: Sequence[str]) -> Settings:
    return load_config(Settings, course.path, list(overrides))


@dataclass(frozen=True)
class _CoursePrepare:
    """Picklable: the seed (and the course's mu, if given) of one walk."""

    seed: int
    mu: float | None

    def __call__(self, settings: Any) -> Any:
        return apply_seed(settings, self.seed, self.mu)


CSV_FIELDS = (
    "run",
    "config",
    "course",
    "seed",
    "goal_distance_m",
    "time_limit_s",
    "status",
    "error",
    *METRIC_FIELDS,
)


def walk_jobs(
    cfg: str,
    courses: Sequence[CourseSpec],
    seeds: Sequence[int],
    overrides: Sequence[str],
) -> list[RunJob]:
    """The walks of one configuration: every (course, seed), named ``<cfg>/<course>_s<seed>``.

    Raises:
        TrialError: the configuration rejects the values (kind "config").
    """
    jobs = []
    for course in courses:
        try:
            settings = _course_settings(course, overrides)
        except ConfigError as exc:
            raise TrialError("config", f"{course.name}: {exc}") from None
        labels = {
            "config": cfg,
            "course": course.name,
            "goal_distance_m": settings.run.goal_distance,
            "time_limit_s": settings.run.duration,
        }
        for seed in seeds:
            jobs.append(
                RunJob(
                    f"{cfg}/{course.slug}_s{seed}",
                    {**labels, "seed": seed},
                    settings,
                    _CoursePrepare(seed, course.mu),
                )
            )
    return jobs


# --------------------------------------------------------------------------------------------
# The study
# --------------------------------------------------------------------------------------------


def _optuna() -> Any:
    try:
        import optuna
    except ImportError:  # pragma: no cover - a dependency of the tune command
        raise UserError("slipwalk tune needs Optuna: pip install optuna==4.9.0") from None
    return optuna


def _storage(setup: TuneSetup) -> Any:
    optuna = _optuna()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        retry = optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=_STALE_RETRIES)
    return open_storage(
        setup.storage_url,
        heartbeat_interval_s=_HEARTBEAT_S,
        grace_period_s=_GRACE_S,
        stale_trial_callback=retry,
    )


def _sampler(setup: TuneSetup, seed: int) -> Any:
    optuna = _optuna()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if setup.sampler == "tpe":
            return optuna.samplers.TPESampler(
                n_startup_trials=min(10, max(3, setup.trials // 3)),
                seed=seed,
                multivariate=True,
                constant_liar=True,
                constraints_func=trial_constraints,
            )
        if setup.sampler == "nsga2":
            return optuna.samplers.NSGAIISampler(
                population_size=max(4, min(50, setup.trials // 3)),
                seed=seed,
                constraints_func=trial_constraints,
            )
        return optuna.samplers.RandomSampler(seed=seed)


def _states() -> Any:
    return _optuna().trial.TrialState


def _count(study: Any, *states: Any) -> int:
    return len(study.get_trials(deepcopy=False, states=states))


class _Objective:
    """A trial: sample, walk every (course, seed), return the objectives."""

    def __init__(self, setup: TuneSetup, base: Settings) -> None:
        self.setup = setup
        self.base = base

    def __call__(self, trial: optuna.trial.Trial) -> tuple[float, float, float]:
        setup = self.setup
        values = suggest(trial, setup.space, self.base)
        cfg = config_id(values)
        trial.set_user_attr("config_values", values)
        trial.set_user_attr("config_id", cfg)
        states = _states()
        for other in trial.study.get_trials(deepcopy=False, states=(states.RUNNING,)):
            if other.number != trial.number and other.user_attrs.get("config_id") == cfg:
                trial.set_user_attr("failure", "duplicate")
                raise TrialError("duplicate", f"same values as the running trial {other.number}")
        try:
            jobs = walk_jobs(
                cfg, setup.courses, setup.seeds, [*setup.overrides, *value_overrides(values)]
            )
            out = Path(setup.out) / "walks"
            rows = run_jobs(
                jobs,
                out,
                prepare_out_dir(out / cfg) / "tuning.csv",
                CSV_FIELDS,
                workers=setup.jobs,
                progress=False,
                label=f"trial {trial.number}",
                executor=setup.executor,
            )
        except TrialError as exc:
            trial.set_user_attr("failure", exc.kind)
            trial.set_user_attr("error", str(exc))
            logger.warning("trial %d failed (%s): %s", trial.number, exc.kind, exc)
            raise
        except KeyboardInterrupt:
            trial.set_user_attr("failure", "interrupted")
            raise
        bad = [r for r in rows if r["status"] != "ok"]
        if bad:
            kind = "interrupted" if all(r["error"] == "interrupted" for r in bad) else "error"
            trial.set_user_attr("failure", kind)
            trial.set_user_attr("error", f"{bad[0]['run']}: {str(bad[0]['error'])[:500]}")
            if kind == "interrupted":
                raise KeyboardInterrupt
            logger.warning("trial %d failed: %s", trial.number, trial.user_attrs["error"])
            raise TrialError("error", f"{len(bad)} walk(s) failed, first {bad[0]['run']}")
        figures = aggregate(rows)
        trial.set_user_attr("metrics", figures)
        limit = setup.space.false_alarms_limit
        trial.set_user_attr("constraints", [float(figures["false_alarms_per_step"]) - limit])
        return (
            float(figures["falls"]),
            float(figures["slip_distance_m"]),
            float(figures["speed_mps"]),
        )


class _Enough:
    """Stops a worker when the study has, or is about to have, ``trials`` complete trials.

    Counted after each of the worker's trials: the complete ones plus those other workers
    are running, so that a worker does not start a trial the others are about to make
    unnecessary (if one of theirs fails, its worker goes on).
    """

    def __init__(self, trials: int) -> None:
        self.trials = trials

    def __call__(self, study: Any, trial: Any) -> None:
        states = _states()
        if _count(study, states.COMPLETE, states.RUNNING) >= self.trials:
            study.stop()


class _FailureGuard:
    """Stops a worker after ``limit`` failed trials (walks that crash for every value)."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.failures = 0

    def __call__(self, study: Any, trial: Any) -> None:
        if trial.state == _states().FAIL:
            self.failures += 1
            if self.failures >= self.limit:
                logger.error("%d trials failed in this worker: it stops", self.failures)
                study.stop()


def _work(
    setup: TuneSetup,
    worker: int,
    on_trial: Callable[[Any], None] | None = None,
) -> None:
    """One worker: trials on the shared study until it has ``setup.trials`` complete ones.

    A failed trial does not count: the worker runs another, up to as many failures as
    trials were missing when it started (at least 3), then stops.
    """
    optuna = _optuna()
    storage = _storage(setup)
    base = _course_settings(setup.courses[0], setup.overrides)
    probe = optuna.load_study(study_name=setup.study_name, storage=storage)
    states = _states()
    existing = len(probe.get_trials(deepcopy=False))
    remaining = setup.trials - _count(probe, states.COMPLETE)
    if remaining <= 0:
        return
    seed = setup.sampler_seed + 1000 * worker + existing
    study = optuna.load_study(
        study_name=setup.study_name, storage=storage, sampler=_sampler(setup, seed)
    )
    callbacks: list[Callable[[Any, Any], None]] = [
        _Enough(setup.trials),
        _FailureGuard(max(3, remaining)),
    ]
    if on_trial is not None:
        callbacks.append(lambda study, trial: on_trial(study))
    study.optimize(
        _Objective(setup, base),
        n_trials=None,
        catch=(TrialError,),
        callbacks=callbacks,
        show_progress_bar=False,
    )


def _worker_main(setup: TuneSetup, worker: int) -> None:
    """Entry point of a worker process (spawned)."""
    logging.getLogger().setLevel(logging.ERROR)  # the walks' warnings
    logger.setLevel(logging.WARNING)  # the trials' failures
    _optuna().logging.set_verbosity(logging.ERROR)
    with contextlib.suppress(KeyboardInterrupt):
        _work(setup, worker)


def _prepare_study(setup: TuneSetup, base: Settings) -> Any:
    """Create or load the study; fail stale trials; enqueue the baseline and retries."""
    optuna = _optuna()
    storage = _storage(setup)
    study = optuna.create_study(
        study_name=setup.study_name,
        storage=storage,
        directions=list(DIRECTIONS),
        load_if_exists=True,
    )
    names = [d.name.lower() for d in study.directions]
    if names != list(DIRECTIONS):
        raise UserError(
            f"{shown_url(setup.storage_url)}: study {setup.study_name!r} has directions "
            f"{names}, not {list(DIRECTIONS)} ({', '.join(OBJECTIVES)}): use another --study, "
            "--storage or --out"
        )
    study.set_user_attr("objectives", list(OBJECTIVES))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
    states = _states()
    trials = study.get_trials(deepcopy=False)
    if not trials:
        study.enqueue_trial(
            baseline_params(setup.space, base), user_attrs={"baseline": True}, skip_if_exists=True
        )
    # Retried already: by this function (an interrupted trial) or by Optuna's heartbeat-stale
    # trial callback (a trial whose heartbeat stopped).
    retried = {t.user_attrs.get("retry_of") for t in trials}
    retried |= {t.system_attrs.get("failed_trial") for t in trials}
    for t in trials:
        if (
            t.state == states.FAIL
            and t.user_attrs.get("failure") not in ("error", "config", "duplicate")
            and t.number not in retried
            and t.params
        ):
            logger.info("trial %d was interrupted: enqueued again", t.number)
            study.enqueue_trial(dict(t.params), user_attrs={"retry_of": t.number})
    return study


def _run_workers(setup: TuneSetup, workers: int, progress: bool | None) -> None:
    optuna = _optuna()
    storage = _storage(setup)
    study = optuna.load_study(study_name=setup.study_name, storage=storage)
    states = _states()
    bar = ProgressBar(setup.trials, "tune", "trials", enabled=progress)

    def show(st: Any) -> None:
        done = _count(st, states.COMPLETE)
        failed = _count(st, states.FAIL)
        bar.update(done, f"failed {failed}")

    show(study)
    try:
        if workers <= 1:
            _work(setup, 0, on_trial=show)
            return
        ctx = multiprocessing.get_context("spawn")
        procs = [ctx.Process(target=_worker_main, args=(setup, i)) for i in range(workers)]
        for p in procs:
            p.start()
        try:
            while any(p.is_alive() for p in procs):
                show(study)
                time.sleep(1.0)
        except KeyboardInterrupt:
            for p in procs:
                if p.is_alive() and p.pid is not None:
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(p.pid, signal.SIGINT)
            for p in procs:
                p.join(timeout=60)
                if p.is_alive():
                    p.terminate()
            raise
        for i, p in enumerate(procs):
            p.join()
            if p.exitcode:
                logger.error("tune worker %d exited with status %s", i, p.exitcode)
    finally:
        show(study)
        bar.close()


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


# --------------------------------------------------------------------------------------------
# Entry point
# --------------------------------------------------------------------------------------------

_RECORD_KEYS = ("courses", "seeds", "overrides", "space")


def _check_record(out: Path, record: Mapping[str, Any]) -> None:
    """Refuse a DIR whose study was made with other objectives (courses, seeds, space)."""
    path = out / "tune.json"
    if not path.is_file():
        return
    try:
        old = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return
    studies = old.get("studies", {})
    previous = studies.get(record["study"])
    if previous is None:
        return
    for key in _RECORD_KEYS:
        if previous.get(key) != record[key]:
            raise UserError(
                f"{path}: study {record['study']!r} in {out} was made with another {key} "
                f"({previous.get(key)!r}, now {record[key]!r}); its trials would not compare: "
                "use the same arguments, another --study or another --out"
            )
    for name, base in record["bases"].items():
        old_base = (previous.get("bases") or {}).get(name)
        check_same_base(path, old_base, base, f"the trials of study {record['study']!r} on {name}")


def _write_record(out: Path, record: Mapping[str, Any]) -> None:
    path = out / "tune.json"
    try:
        old = json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, json.JSONDecodeError):
        old = {}
    studies = dict(old.get("studies", {}))
    studies[record["study"]] = dict(record)
    write_json(path, {"studies": studies})


def tune(
    out_dir: str | Path,
    *,
    courses: Sequence[CourseSpec],
    seeds: Sequence[int],
    holdout_courses: Sequence[CourseSpec] = (),
    holdout_seeds: Sequence[int] = (),
    overrides: Sequence[str] = (),
    space: TuneConfig | None = None,
    trials: int = 12,
    workers: int = 1,
    jobs: int = 2,
    study_name: str = "slipwalk",
    sampler: str = "tpe",
    sampler_seed: int = 0,
    progress: bool | None = None,
    storage: str | None = None,
    executor: ExecutorConfig = LOCAL,
) -> TuneResult:
    """Run (or resume) a tuning study, export its results, evaluate the choice on the holdout.

    Args:
        out_dir: ``DIR``.
        courses: The tuning courses (at least one; the first is ``tuned.toml``'s include).
        seeds: The tuning seeds.
        holdout_courses, holdout_seeds: The held-out walks (none: no holdout); no (course,
            seed) pair may be one of the tuning's.
        overrides: ``--set`` overrides of every walk (``reactions.mode = "slip_aware"`` is
            added unless they set ``reactions.mode``).
        space: The search space and the constraint (default: :class:`TuneConfig`).
        trials: Complete trials the study should have.
        workers: Processes running trials at once (1: in this process).
        jobs: Processes running a trial's walks (0: in the trial's process).
        study_name: The study's name in its storage.
        sampler: ``"tpe"`` (multivariate TPE with constraints, constant liar for parallel
            workers), ``"nsga2"`` (NSGA-II with constraints) or ``"random"``.
        sampler_seed: Seed of the sampler (offset by the worker's index and the number of
            trials already in the study, so that a resumed study does not replay its samples).
        progress: Show progress bars (default: when stderr is a terminal).
        storage: The study's storage URL (:mod:`slipwalk.study_storage`; None:
            ``DIR/study.db``).
        executor: Where the walks run; with Ray, the trial workers run on this machine and
            submit their walks to the cluster.

    Raises:
        UserError: bad courses, seeds, space, overrides or storage; a DIR made with other
            objectives; an executor or a storage that cannot be reached.
    """
    if not courses:
        raise UserError("--courses: at least one course")
    if not seeds:
        raise UserError("--seeds: at least one seed")
    if trials < 1:
        raise UserError(f"--trials {trials}: at least 1")
    if workers < 1:
        raise UserError(f"--workers {workers}: at least 1")
    if sampler not in SAMPLERS:
        raise UserError(f"--sampler {sampler!r}: one of {', '.join(SAMPLERS)}")
    if not re.fullmatch(r"[A-Za-z0-9_.-]+", study_name):
        raise UserError(f"--study {study_name!r}: letters, digits, _, . and - only")
    space = space or TuneConfig()
    overrides = list(overrides)
    if not any(o.partition("=")[0].strip() == "reactions.mode" for o in overrides):
        overrides.insert(0, SLIP_AWARE)
    tuning_pairs = {(c.name, s) for c in courses for s in seeds}
    seen = sorted(
        f"{c.name} seed {s}"
        for c in holdout_courses
        for s in holdout_seeds
        if (c.name, s) in tuning_pairs
    )
    if seen:
        raise UserError(
            f"--holdout-courses/--holdout-seeds: {seen[0]} is also a tuning walk (the holdout "
            "must be walks the tuning did not see)"
        )
    bases = {c.name: _course_settings(c, overrides) for c in (*courses, *holdout_courses)}
    for c in (*courses, *holdout_courses):
        if c.mu is not None and bases[c.name].course.vary == "none":
            raise UserError(f'course {c.name!r}: course.vary = "none", it has no mu to set')
    base = bases[courses[0].name]
    _check_space(space, base)
    if storage is not None:
        check_storage_url(storage)
    if executor.kind == "ray":
        executor = _ray_for_workers(executor)
    out = prepare_out_dir(out_dir)
    setup = TuneSetup(
        out=str(out),
        study_name=study_name,
        courses=tuple(courses),
        seeds=tuple(seeds),
        overrides=tuple(overrides),
        space=space,
        trials=trials,
        jobs=jobs,
        sampler=sampler,
        sampler_seed=sampler_seed,
        storage=storage or "",
        executor=executor,
    )
    from slipwalk.core.config import to_mapping

    record: dict[str, Any] = {
        "study": study_name,
        "courses": [dataclasses.asdict(c) for c in courses],
        "seeds": list(seeds),
        "overrides": list(overrides),
        "space": to_mapping(space),
        "bases": {c.name: flat_config(bases[c.name]) for c in courses},
        "holdout_courses": [dataclasses.asdict(c) for c in holdout_courses],
        "holdout_seeds": list(holdout_seeds),
        "trials": trials,
        "workers": workers,
        "jobs": jobs,
        "sampler": sampler,
        "sampler_seed": sampler_seed,
        "storage": shown_url(setup.storage_url),
        "executor": executor.where,
    }
    _check_record(out, record)
    _write_record(out, record)
    study = _prepare_study(setup, base)
    _run_workers(setup, workers, progress)
    _, front, chosen = export(study, out, setup)
    states = _states()
    result_holdout = None
    if chosen is not None and holdout_courses and holdout_seeds:
        result_holdout = holdout(setup, chosen, holdout_courses, holdout_seeds, progress)
    return TuneResult(
        complete=_count(study, states.COMPLETE),
        failed=_count(study, states.FAIL),
        pareto=front,
        chosen=chosen,
        holdout=result_holdout,
    )


def _ray_for_workers(executor: ExecutorConfig) -> ExecutorConfig:
    """Connect to the executor's Ray cluster; the executor the worker processes connect to.

    Without an address the local Ray instance is started here, and the workers are given its
    address (each would start its own otherwise).
    """
    from slipwalk.ray_runs import connect

    ray = connect(executor)
    if executor.ray_address is not None:
        return executor
    address = ray.get_runtime_context().gcs_address
    return dataclasses.replace(executor, ray_address=address)


@contextlib.contextmanager
def quiet_optuna() -> Iterator[None]:
    """Optuna's own log lines off (the command shows a progress bar and the failures)."""
    optuna = _optuna()
    level = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(logging.ERROR)
    try:
        yield
    finally:
        optuna.logging.set_verbosity(level)
