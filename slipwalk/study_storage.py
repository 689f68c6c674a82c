"""Where a ``slipwalk tune`` study lives: the ``--storage`` URL and Optuna's RDB storage on it.

* ``sqlite:///PATH`` (the default is ``DIR/study.db``): one machine; several ``slipwalk tune``
  processes of that machine may share the file;
* ``postgresql://USER[:PASSWORD]@HOST[:PORT]/DATABASE``: a study that ``slipwalk tune``
  processes on several machines share (``pip install slipwalk[cluster]`` brings the driver,
  psycopg2, which ``postgresql://`` means here: for SQLAlchemy and Optuna's own command line
  the same URL is ``postgresql+psycopg2://...``).

Either way the storage has Optuna's heartbeats: a running trial records a heartbeat every
``heartbeat_interval_s``; one whose heartbeat is older than ``grace_period_s`` (its process
was killed, its machine lost) is marked failed by the next worker that starts a trial, and
``stale_trial_callback`` (Optuna's ``RetryHeartbeatStaleTrialCallback``) enqueues its
parameters again, once: the trial is retried, not lost, and never counted twice (a failed
trial is not complete). A password in a URL is never written to a file or a message
(:func:`shown_url`).
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from slipwalk.core.errors import UserError

__all__ = [
    "SCHEMES",
    "check_storage_url",
    "default_storage_url",
    "open_storage",
    "shown_url",
    "sqlalchemy_url",
]

SCHEMES = ("sqlite", "postgresql", "postgresql+psycopg2")
"""The URL schemes ``--storage`` accepts."""

_EXPECTED = (
    "expected sqlite:///PATH (the default is DIR/study.db) or "
    "postgresql://USER[:PASSWORD]@HOST[:PORT]/DATABASE"
)
_SQLITE_TIMEOUT_S = 120
_POSTGRES_CONNECT_TIMEOUT_S = 10


def default_storage_url(out: str | Path) -> str:
    """The SQLite URL of ``out/study.db`` (absolute)."""
    return f"sqlite:///{(Path(out) / 'study.db').resolve()}"


def shown_url(url: str) -> str:
    """``url`` with its password replaced by ``***`` (for messages and ``tune.json``)."""
    return re.sub(r"^([A-Za-z0-9+]+://[^:/@]*):[^@/]*@", r"\1:***@", url)


def sqlalchemy_url(url: str) -> str:
    """``url`` as SQLAlchemy (and Optuna) read it: ``postgresql://`` with the psycopg2 driver.

    (SQLAlchemy's default driver for ``postgresql://`` is psycopg 3, not installed.)
    """
    scheme, sep, rest = url.partition("://")
    if scheme.lower() == "postgresql":
        return f"postgresql+psycopg2{sep}{rest}"
    return url


def check_storage_url(url: str) -> str:
    """``url`` if it is a storage ``--storage`` accepts (see the module), else a UserError."""
    parts = urlsplit(url)
    scheme = parts.scheme.lower()
    if scheme not in SCHEMES:
        raise UserError(f"--storage {shown_url(url)!r}: {_EXPECTED}")
    if scheme == "sqlite":
        if parts.netloc or not parts.path.strip("/"):
            raise UserError(f"--storage {shown_url(url)!r}: {_EXPECTED}")
        return url
    try:
        port = parts.port
    except ValueError:
        port = -1
    if not parts.hostname or not parts.path.strip("/") or port == -1:
        raise UserError(f"--storage {shown_url(url)!r}: {_EXPECTED}")
    return url


def open_storage(
    url: str,
    *,
    heartbeat_interval_s: int,
    grace_period_s: int,
    stale_trial_callback: Any = None,
) -> Any:
    """Optuna's ``RDBStorage`` on ``url`` (tables created if needed), with heartbeats.

    Raises:
        UserError: the URL is malformed, the database driver is missing, or the database
            cannot be reached (the message names the URL without its password).
    """
    import optuna
    import sqlalchemy.exc

    check_storage_url(url)
    url = sqlalchemy_url(url)
    if url.startswith("sqlite"):
        engine: dict[str, Any] = {"connect_args": {"timeout": _SQLITE_TIMEOUT_S}}
    else:
        engine = {
            "connect_args": {"connect_timeout": _POSTGRES_CONNECT_TIMEOUT_S},
            "pool_pre_ping": True,
        }
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.storages.RDBStorage(
                url,
                heartbeat_interval=heartbeat_interval_s,
                grace_period=grace_period_s,
                heartbeat_stale_trial_callback=stale_trial_callback,
                engine_kwargs=engine,
            )
    except ImportError as exc:
        raise UserError(
            f"--storage {shown_url(url)}: the database driver is not installed ({exc}): "
            "pip install 'slipwalk[cluster]'"
        ) from None
    except sqlalchemy.exc.SQLAlchemyError as exc:
        text = str(getattr(exc, "orig", None) or exc).strip()
        first = text.splitlines()[0] if text else type(exc).__name__
        raise UserError(
            f"--storage {shown_url(url)}: cannot open the study's database: {first}"
        ) from None
