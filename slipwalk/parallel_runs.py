"""Many walks in parallel processes, a CSV row per walk as it finishes, resumable.

The machinery shared by ``slipwalk course``, ``slipwalk sweep`` and ``slipwalk tune``: a list
of :class:`RunJob` (a folder name, the identifying columns of its CSV row, its settings) is
run by :func:`run_jobs`

* with the local executor (the default), in ``workers`` processes of the ``spawn`` context
  (each walk in its own process: PyBullet and the QP solver keep native state), or, with
  ``workers = 0``, one after the other in the calling process (no isolation from a native
  crash; for debugging and tests); with ``--executor ray``, as Ray tasks on a cluster
  (:mod:`slipwalk.ray_runs`), the outputs coming back to this machine's ``runs_dir``;
* with a row per walk appended to a CSV file, and flushed, as each finishes;
* resumably: a walk whose ``metrics.json`` exists and is not ``interrupted`` is not run again,
  its row is rebuilt from that file;
* without losing the others when one crashes: the walk's row gets ``status = "error"`` and
  the error (its type, message and the last frames of its traceback); a worker process that
  dies (segfault, out of memory) is recorded the same way for the walks it takes down.

The walk itself is :func:`run_settings` (settings, folder -> metrics), looked up when each
walk starts, so that a test can monkeypatch it with an analytic stand-in (in-process mode,
``workers = 0``: a spawned process imports the real one).
"""

from __future__ import annotations

import contextlib
import csv
import json
import logging
import multiprocessing
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from slipwalk.executor_config import LOCAL, ExecutorConfig
from slipwalk.progress import ProgressBar

__all__ = [
    "METRIC_FIELDS",
    "RunJob",
    "finished_metrics",
    "result_row",
    "run_jobs",
    "run_one",
    "run_settings",
]

logger = logging.getLogger(__name__)

#: The metrics of a walk copied into its CSV row (after the identifying columns, ``status``
#: and ``error``); ``crossed`` is derived: the goal reached without a fall.
METRIC_FIELDS = (
    "fell",
    "fall_time_s",
    "crossed",
    "time_to_goal_s",
    "distance_m",
    "duration_s",
    "walking_speed_mps",
    "mean_speed_mps",
    "slip_events",
    "slip_distance_m",
    "peak_slip_speed_mps",
    "recall",
    "precision",
    "lead_time_s_median",
    "false_alarms_per_step",
    "controller_utilization",
    "mu_error_mae",
    "mu_error_mae_patches",
    "mu_error_mae_patches_one_floor",
    "lower_bound_ok_share",
    "qp_failures",
    "slip_reactions",
    "sigma_min_reached",
    "real_time_factor",
)


@dataclass(frozen=True)
class RunJob:
    """One walk to run.

    Attributes:
        name: Folder of the walk under the runs folder (stable: resume finds it by name).
        labels: The identifying columns of its CSV row, in order (``{"mode": ..., "mu": ...}``).
        settings: The walk's settings, or the settings ``prepare`` turns into them.
        prepare: Optional picklable function applied to ``settings`` in the worker (an error
            it raises is recorded as the walk's error).
    """

    name: str
    labels: Mapping[str, Any]
    settings: Any
    prepare: Callable[[Any], Any] | None = field(default=None)


def run_settings(settings: Any, out_dir: str) -> dict[str, Any]:
    """The walk of one job: :func:`slipwalk.walk_run.run_walk`, without a progress bar."""
    from slipwalk.walk_run import run_walk

    return run_walk(settings, out_dir, progress=False)


def result_row(
    name: str, labels: Mapping[str, Any], metrics: Mapping[str, Any] | None, error: str = ""
) -> dict[str, Any]:
    """The CSV row of a walk: ``run``, the labels, ``status``, ``error`` and the metrics.

    ``status`` is ``"ok"``, ``"interrupted"`` (metrics of a walk cut short) or ``"error"``
    (no metrics; ``error`` says why).
    """
    row: dict[str, Any] = {"run": name, **labels}
    if metrics is None:
        row.update(status="error", error=error)
        return row
    row["status"] = "interrupted" if metrics.get("interrupted") else "ok"
    row["error"] = ""
    for key in METRIC_FIELDS:
        if key == "crossed":
            continue
        row[key] = metrics.get(key)
    row["crossed"] = bool(not metrics.get("fell") and metrics.get("time_to_goal_s") is not None)
    return row


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc} | {traceback.format_exc(limit=3)}"


def run_one(job: RunJob, out: str, *, in_process: bool = False) -> dict[str, Any]:
    """Worker: one walk, its CSV row returned; never raises, except an interrupt in-process.

    In a worker process an interrupt (Ctrl-C reaches every process of the terminal) ends the
    walk, whose partial metrics are kept with ``"interrupted": true``, and is returned as an
    ``"interrupted"`` error row: the parent stops the pool. In-process the interrupt is
    re-raised after the row is built, so that Ctrl-C stops the whole batch.
    """
    if not in_process:
        logging.getLogger().setLevel(logging.ERROR)
    try:
        settings = job.prepare(job.settings) if job.prepare is not None else job.settings
        metrics = run_settings(settings, out)
        return result_row(job.name, job.labels, metrics)
    except KeyboardInterrupt:
        if in_process:
            raise
        return result_row(job.name, job.labels, None, "interrupted")
    except Exception as exc:  # a crashed run must not take the others down
        return result_row(job.name, job.labels, None, _describe(exc))


def finished_metrics(path: Path) -> dict[str, Any] | None:
    """The metrics of a finished walk in folder ``path``, or None (absent, unreadable, cut)."""
    try:
        metrics = json.loads((path / "metrics.json").read_text())
    except (OSError, json.JSONDecodeError):
        return None
    if not isinstance(metrics, dict) or metrics.get("interrupted"):
        return None
    return metrics


def run_jobs(
    jobs: Sequence[RunJob],
    runs_dir: str | Path,
    csv_path: str | Path,
    fields: Sequence[str],
    *,
    workers: int,
    progress: bool | None = None,
    label: str = "runs",
    executor: ExecutorConfig = LOCAL,
) -> list[dict[str, Any]]:
    """Run (or resume) ``jobs``; write a row per walk to ``csv_path``; return the rows.

    Args:
        jobs: The walks; their names must be unique.
        runs_dir: Folder of the walks' folders (``runs_dir/<job.name>/``), created if needed.
        csv_path: The CSV file, rewritten: header, the rows of the walks already finished (in
            the order of ``jobs``), then a row per walk as it finishes.
        fields: The CSV columns (``run``, the labels, ``status``, ``error``, metrics).
        workers: Parallel processes; 0 runs the walks one after the other in this process
            (the local executor; a Ray cluster runs as many walks as it has CPUs).
        progress: Show a progress bar (default: when stderr is a terminal).
        label: Text before the progress bar and in the log.
        executor: Where the walks run (:mod:`slipwalk.executor_config`); the rows, the CSV
            and the walks' folders are the same whichever runs them.

    Returns:
        The rows: those of finished walks first, then in the order the others finished.
    """
    names = [job.name for job in jobs]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"duplicate run names: {', '.join(dup)}")  # programming error
    runs = Path(runs_dir)
    runs.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    todo: list[RunJob] = []
    for job in jobs:
        done = finished_metrics(runs / job.name)
        if done is not None:
            rows.append(result_row(job.name, job.labels, done))
        else:
            todo.append(job)
    logger.info("%s: %d runs, %d already done", label, len(jobs), len(jobs) - len(todo))
    with Path(csv_path).open("w", newline="") as fh:
        writer = csv.DictWriter(fh, list(fields), extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow(row)
        fh.flush()
        bar = ProgressBar(len(jobs), label, "runs", enabled=progress)
        bar.update(len(rows))

        def record(row: dict[str, Any]) -> None:
            rows.append(row)
            writer.writerow(row)
            fh.flush()
            bar.update(len(rows), f"last: {row['run']} {row['status']}")

        try:
            if executor.kind == "ray" and todo:
                from slipwalk.ray_runs import run_on_ray

                run_on_ray(todo, runs, executor, record)
            elif workers <= 0:
                for job in todo:
                    record(run_one(job, str(runs / job.name), in_process=True))
            elif todo:
                _run_pool(todo, runs, workers, record)
        finally:
            bar.close()
    return rows


def _run_pool(
    todo: Sequence[RunJob],
    runs: Path,
    workers: int,
    record: Callable[[dict[str, Any]], None],
) -> None:
    """Run ``todo`` in a pool, at most ``workers`` walks submitted at a time.

    Submitting one walk per free process (not all at once: the executor would queue some
    ahead in its call queue, where they can no longer be cancelled) means that after Ctrl-C,
    which interrupts the running walks, no other walk starts while the pool shuts down.
    SIGTERM to this process does what Ctrl-C does (:func:`_interrupt_on_sigterm`): the
    walks are interrupted and keep what they wrote, and no worker process is left running.
    """
    ctx = multiprocessing.get_context("spawn")
    pending = iter(todo)
    with _interrupt_on_sigterm():
        pool = ProcessPoolExecutor(
            max_workers=max(1, workers), mp_context=ctx, initializer=_worker_signals
        )
        running: dict[Future[dict[str, Any]], RunJob] = {}

        def submit_next() -> None:
            job = next(pending, None)
            if job is not None:
                running[pool.submit(run_one, job, str(runs / job.name))] = job

        try:
            for _ in range(max(1, workers)):
                submit_next()
            while running:
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    job = running.pop(fut)
                    try:
                        row = fut.result()
                    except Exception as exc:  # the worker process died (BrokenProcessPool)
                        row = result_row(job.name, job.labels, None, f"{type(exc).__name__}: {exc}")
                    record(row)
                    submit_next()
        except KeyboardInterrupt:
            # Ctrl-C or SIGTERM: the workers were interrupted too (SIGINT); give their walks
            # time to write what they have, then end any worker that is still there (one
            # interrupted while it was starting up can leave the pool unable to shut down).
            pool.shutdown(wait=False, cancel_futures=True)
            _end_workers(_WORKER_GRACE_S)
            raise
        finally:
            pool.shutdown(wait=True)


def _worker_signals() -> None:
    """In each worker process: SIGINT interrupts the walk (KeyboardInterrupt), even where the
    pool was started with SIGINT ignored (a background job of a non-interactive shell, nohup,
    a test runner), a state that the workers would otherwise inherit; it is how an interrupted
    pool stops its walks (:func:`_interrupt_on_sigterm`)."""
    signal.signal(signal.SIGINT, signal.default_int_handler)


#: How long an interrupted pool's workers get to write their walks' outputs before they are
#: terminated (s).
_WORKER_GRACE_S = 60.0


def _end_workers(grace_s: float) -> None:
    """Wait up to ``grace_s`` in all for this process's worker processes to exit, then
    terminate those left."""
    deadline = time.monotonic() + grace_s
    for child in multiprocessing.active_children():
        child.join(max(0.0, deadline - time.monotonic()))
    for child in multiprocessing.active_children():
        child.terminate()
        child.join(5.0)


@contextlib.contextmanager
def _interrupt_on_sigterm() -> Iterator[None]:
    """While the pool runs, SIGTERM ends it as Ctrl-C does: the worker processes get SIGINT
    (a walk interrupted keeps its log and an ``interrupted`` metrics.json), and this process
    a KeyboardInterrupt (exit 130). Without it SIGTERM ends this process at once and the
    spawned workers, which do not get it, walk on to the end of their runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: object) -> None:
        for child in multiprocessing.active_children():
            if child.pid is not None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(child.pid, signal.SIGINT)
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
