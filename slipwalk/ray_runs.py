"""Walks as Ray tasks: the ``--executor ray`` path of :func:`slipwalk.parallel_runs.run_jobs`.

Ray is imported here only, when a command is given ``--executor ray`` (``pip install
slipwalk[cluster]``). Contracts:

* one task per walk (one CPU each), all submitted at once so that the cluster schedules the
  whole grid; each task is :func:`walk_task`: :func:`slipwalk.parallel_runs.run_one` into a
  temporary folder of the worker's machine, whose files come back with the walk's row and are
  unpacked into ``runs_dir/<job.name>/`` on the driver (the walks' outputs land on the
  driver's disk, whatever machine walked; nothing needs a shared file system);
* a task whose worker process dies (killed, out of memory, its node gone) is run again by Ray
  up to :data:`MAX_RETRIES` times from a fresh folder, then recorded as the walk's error row,
  as the local pool records a dead process: a walk gives one row, never two; the dead
  worker's temporary folder is removed by the next walk on its machine;
* Ctrl-C cancels every task not finished (a running walk is interrupted, a queued one never
  starts) and is re-raised: the rows recorded so far stay in the CSV, the rest run on resume;
* a cluster that fails as a whole (not one task) stops the command with a
  :class:`~slipwalk.core.errors.UserError` that says how many walks were recorded, except a head
  that goes away, after which Ray itself ends the process (exit status 1); either way the CSV
  holds the walks recorded and a second call resumes.

A walk's figures do not depend on the executor: the same settings give the same
``metrics.json``, timing fields apart (``tick_us_*``, ``physics_us_median``,
``ticks_over_1ms``, ``real_time_factor``).
"""

from __future__ import annotations

import io
import logging
import os
import re
import shutil
import socket
import tarfile
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from slipwalk.core.errors import UserError
from slipwalk.executor_config import ExecutorConfig
from slipwalk.parallel_runs import RunJob, result_row, run_one

__all__ = [
    "MAX_RETRIES",
    "connect",
    "pack_folder",
    "remove_orphan_folders",
    "run_on_ray",
    "unpack_folder",
    "walk_task",
]

logger = logging.getLogger(__name__)

MAX_RETRIES = 2
"""How many times Ray runs a walk again whose worker process died."""

_CONNECT_TIMEOUT_S = 5.0
_INSTALL = "pip install 'slipwalk[cluster]'"


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise UserError(f"--executor ray needs Ray, which is not installed: {_INSTALL}") from None
    return ray


def _check_reachable(address: str) -> None:
    """Raise :class:`UserError` unless something accepts a TCP connection at ``address``."""
    host, _, port = address.rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=_CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise UserError(
            f"--ray-address {address}: no Ray head answers there ({exc.strerror or exc}); "
            f"start one with `ray start --head --port {port}` on that machine, or give the "
            "address it prints"
        ) from None


def _check_grpc(address: str) -> None:
    """Raise :class:`UserError` unless ``address`` speaks gRPC, as a Ray head does.

    (Ray retries a server of another kind for minutes before it gives up.)
    """
    try:
        import grpc
    except ImportError:  # pragma: no cover - a dependency of Ray
        return
    channel = grpc.insecure_channel(address)
    try:
        grpc.channel_ready_future(channel).result(timeout=_CONNECT_TIMEOUT_S)
    except grpc.FutureTimeoutError:
        raise UserError(
            f"--ray-address {address}: something answers there, but not a Ray head (no gRPC "
            f"within {_CONNECT_TIMEOUT_S:g} s); give the address `ray start --head` prints"
        ) from None
    finally:
        channel.close()


def _check_token(address: str) -> None:
    """Raise :class:`UserError` if Ray asks for a cluster token and this machine has none.

    (Ray would abort the whole process on connecting without one.)
    """
    import importlib

    raylet = importlib.import_module("ray._raylet")
    mode = getattr(raylet, "get_authentication_mode", None)
    if mode is None:  # a Ray without token authentication
        return
    if mode() != raylet.AuthenticationMode.TOKEN:
        return
    if not raylet.AuthenticationTokenLoader.instance().has_token(ignore_auth_mode=True):
        raise UserError(
            f"--ray-address {address}: Ray's authentication token is not on this machine: "
            "copy the head's (`ray get-auth-token` there) to ~/.ray/auth_token here or into "
            "RAY_AUTH_TOKEN, or set RAY_AUTH_MODE=disabled if the cluster runs without tokens"
        )


def connect(executor: ExecutorConfig) -> Any:
    """Connect this process to the executor's Ray cluster; return the ``ray`` module.

    A process already connected to that cluster stays connected (the walks of each trial of
    a study reuse the connection).

    Without an address, a Ray instance is started on this machine for the command (it stops
    when the command ends).

    Raises:
        UserError: Ray is not installed; the address does not answer or is not a Ray head
            (or runs another version of Ray).
    """
    ray = _import_ray()
    address = executor.ray_address
    if address is not None:
        _check_reachable(address)
        _check_grpc(address)
        _check_token(address)
    if ray.is_initialized():
        if address is None or ray.get_runtime_context().gcs_address == address:
            return ray
        ray.shutdown()  # connected to another cluster (an earlier call in this process)
    options: dict[str, Any] = {"log_to_driver": False, "logging_level": logging.WARNING}
    if address is None:
        options["include_dashboard"] = False
    try:
        ray.init(address=address if address is not None else "local", **options)
    except Exception as exc:  # Ray raises ConnectionError, RuntimeError (versions), ...
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        where = f"--ray-address {address}" if address is not None else "--executor ray"
        raise UserError(
            f"{where}: cannot connect to a Ray cluster ({type(exc).__name__}: {first}); "
            f"the head must run Ray {ray.__version__} like this machine ({_INSTALL})"
        ) from None
    logger.info("walks on %s: %s CPUs", executor.where, ray.cluster_resources().get("CPU"))
    return ray


def pack_folder(folder: Path) -> bytes:
    """The files under ``folder`` as a gzip'd tar (paths relative to ``folder``)."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz", compresslevel=1) as tar:
        if folder.is_dir():
            for path in sorted(folder.rglob("*")):
                tar.add(path, arcname=str(path.relative_to(folder)), recursive=False)
    return buffer.getvalue()


def unpack_folder(data: bytes, folder: Path) -> None:
    """Replace ``folder`` by the files of :func:`pack_folder`'s ``data``.

    Unpacked beside it first, then renamed: an interrupted unpack leaves no half folder under
    the walk's name (a walk counts as finished by its ``metrics.json``).
    """
    folder.parent.mkdir(parents=True, exist_ok=True)
    part = folder.parent / f".{folder.name}.part-{os.getpid()}"
    if part.exists():
        shutil.rmtree(part)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        tar.extractall(part, filter="data")
    if folder.exists():
        shutil.rmtree(folder)
    part.rename(folder)


_TMP_PREFIX = "slipwalk-walk-"


def remove_orphan_folders(tmp_root: Path) -> list[Path]:
    """Remove the walk folders under ``tmp_root`` whose worker process is gone; return them.

    A worker killed outright (SIGKILL, out of memory) cannot remove its temporary folder;
    the next walk on that machine does (folders are named ``slipwalk-walk-<pid>-...``).
    """
    removed = []
    for path in tmp_root.glob(f"{_TMP_PREFIX}*"):
        pid_text = path.name.removeprefix(_TMP_PREFIX).split("-", 1)[0]
        if not pid_text.isdigit() or int(pid_text) == os.getpid():
            continue
        try:
            os.kill(int(pid_text), 0)
        except ProcessLookupError:
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
        except PermissionError:  # another user's live process
            continue
    return removed


def walk_task(job: RunJob) -> tuple[dict[str, Any], bytes]:
    """A Ray task: the walk of ``job`` in a temporary folder; its row and its files."""
    remove_orphan_folders(Path(tempfile.gettempdir()))
    prefix = f"{_TMP_PREFIX}{os.getpid()}-"
    with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
        out = Path(tmp) / "walk"
        row = run_one(job, str(out))
        return row, pack_folder(out)


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _one_line(exc: BaseException) -> str:
    """An exception in one line: its type and the last line of its message."""
    text = _ANSI.sub("", str(exc)).strip()
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return f"{type(exc).__name__}: {lines[-1] if lines else ''}"[:500]


def _walk_error(exc: BaseException) -> str:
    """The error of a walk's task: the worker's own exception when there is one."""
    cause = getattr(exc, "cause", None)
    return _one_line(cause if isinstance(cause, BaseException) else exc) + " (on a Ray worker)"


def run_on_ray(
    todo: Sequence[RunJob],
    runs: Path,
    executor: ExecutorConfig,
    record: Callable[[dict[str, Any]], None],
) -> None:
    """Run ``todo`` as Ray tasks; ``record`` each walk's row on the driver as it finishes."""
    ray = connect(executor)
    errors = ray.exceptions
    per_walk = (
        errors.RayTaskError,
        errors.WorkerCrashedError,
        errors.TaskCancelledError,
        errors.ObjectLostError,
        errors.OutOfMemoryError,
    )
    task = ray.remote(walk_task).options(
        num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False
    )
    pending: dict[Any, RunJob] = {task.remote(job): job for job in todo}
    recorded = 0
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                job = pending.pop(ref)
                try:
                    row, files = ray.get(ref)
                except per_walk as exc:  # its worker died MAX_RETRIES + 1 times, or cancelled
                    row = result_row(job.name, job.labels, None, _walk_error(exc))
                else:
                    unpack_folder(files, runs / job.name)
                record(row)
                recorded += 1
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref)
        raise
    except errors.RayError as exc:
        for ref in pending:
            ray.cancel(ref)
        raise UserError(
            f"{executor.where}: the cluster failed after {recorded} of {len(todo)} walks "
            f"({_one_line(exc)}); the walks done are recorded: run the command again to "
            "resume"
        ) from None
