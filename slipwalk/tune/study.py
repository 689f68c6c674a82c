"""The Optuna study: its storage and sampler, the objective, and the worker processes that run
trials on it (with heartbeats, so that a dead worker's trial is retried)."""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from slipwalk.core.errors import UserError
from slipwalk.outputs import prepare_out_dir
from slipwalk.parallel_runs import run_jobs
from slipwalk.progress import ProgressBar
from slipwalk.settings import Settings
from slipwalk.study_storage import (
    open_storage,
    shown_url,
)

if TYPE_CHECKING:
    import optuna

from slipwalk.tune.objectives import aggregate, trial_constraints
from slipwalk.tune.spec import (
    DIRECTIONS,
    OBJECTIVES,
    TrialError,
    TuneSetup,
)
from slipwalk.tune.trials import (
    CSV_FIELDS,
    _course_settings,
    baseline_params,
    config_id,
    suggest,
    value_overrides,
    walk_jobs,
)

__all__ = []

logger = logging.getLogger(__name__)

_HEARTBEAT_S = 30  # s between a worker's heartbeats
_GRACE_S = 120  # s without a heartbeat before a trial counts as its worker's death
#: Retries of a trial whose worker died (its heartbeat stopped), by Optuna's callback.
_STALE_RETRIES = 1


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
