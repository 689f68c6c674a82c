"""Where the walks of ``course``, ``sweep`` and ``tune`` run: the executor's configuration.

* ``local`` (the default): processes of this machine (:func:`slipwalk.parallel_runs.run_jobs`
  with ``workers`` processes), nothing to install;
* ``ray``: one Ray task per walk (:mod:`slipwalk.ray_runs`) on the cluster whose head is at
  ``ray_address`` (``HOST:PORT``, what ``ray start --head`` prints), or, without an address,
  on a Ray instance started on this machine for the command. Needs ``pip install
  slipwalk[cluster]``.

Either way the walks' folders, the CSV and the summaries land on the driver's disk (the
machine that runs the ``slipwalk`` command): a Ray worker walks into a temporary folder of
its own machine and returns the folder's files with the walk's row.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from slipwalk.core.errors import UserError

__all__ = ["EXECUTORS", "LOCAL", "ExecutorConfig", "parse_ray_address"]

EXECUTORS = ("local", "ray")
"""The executors a command accepts (``--executor``)."""

_HOST_PORT = re.compile(r"^(?P<host>[A-Za-z0-9._-]+|\[[0-9A-Fa-f:]+\]):(?P<port>[0-9]{1,5})$")


def parse_ray_address(text: str) -> str:
    """``HOST:PORT`` of a Ray head, checked (host name or IP address, port 1-65535).

    Raises:
        UserError: anything else; the message says what is expected.
    """
    match = _HOST_PORT.match(text.strip())
    if match is None or not 1 <= int(match["port"]) <= 65535:
        raise UserError(
            f"--ray-address {text!r}: expected HOST:PORT of a running Ray head (the address "
            "`ray start --head` prints, e.g. 10.0.0.5:6379), or no --ray-address to start a "
            "local Ray instance"
        )
    return text.strip()


@dataclass(frozen=True)
class ExecutorConfig:
    """The executor of a command's walks.

    Attributes:
        kind: ``"local"`` (processes of this machine) or ``"ray"`` (Ray tasks).
        ray_address: ``HOST:PORT`` of the Ray head to connect to; None with ``kind = "ray"``
            starts a local Ray instance for the command (all of this machine's CPUs).
    """

    kind: str = "local"
    ray_address: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise UserError(f"--executor {self.kind!r}: one of {', '.join(EXECUTORS)}")
        if self.ray_address is not None:
            if self.kind != "ray":
                raise UserError(
                    f"--ray-address {self.ray_address}: only with --executor ray "
                    f"(the executor is {self.kind!r})"
                )
            parse_ray_address(self.ray_address)

    @property
    def where(self) -> str:
        """Where the walks run, in words (for the log and error messages)."""
        if self.kind == "local":
            return "local processes"
        if self.ray_address is None:
            return "a local Ray instance"
        return f"the Ray cluster at {self.ray_address}"


LOCAL = ExecutorConfig()
"""The default executor: processes of this machine."""
