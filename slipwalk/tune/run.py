"""``tune()``: the entry point of ``slipwalk tune`` (the study run, then its exports)."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import re
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from slipwalk.core.errors import UserError
from slipwalk.executor_config import LOCAL, ExecutorConfig
from slipwalk.outputs import prepare_out_dir, write_json
from slipwalk.study_storage import (
    check_storage_url,
    shown_url,
)
from slipwalk.sweep import check_same_base, flat_config
from slipwalk.tune_config import TuneConfig

if TYPE_CHECKING:
    pass

from slipwalk.tune.exports import export, holdout
from slipwalk.tune.spec import SAMPLERS, SLIP_AWARE, CourseSpec, TuneResult, TuneSetup
from slipwalk.tune.study import _count, _optuna, _prepare_study, _run_workers, _states
from slipwalk.tune.trials import _check_space, _course_settings

__all__ = [
    "quiet_optuna",
    "tune",
]

logger = logging.getLogger(__name__)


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
