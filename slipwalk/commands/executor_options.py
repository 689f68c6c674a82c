"""The ``--executor`` and ``--ray-address`` options of ``course``, ``sweep`` and ``tune``."""

from __future__ import annotations

import argparse

from slipwalk.executor_config import EXECUTORS, ExecutorConfig

__all__ = ["add_executor_options", "executor_from_args"]


def add_executor_options(p: argparse.ArgumentParser) -> None:
    """Add ``--executor {local,ray}`` and ``--ray-address HOST:PORT`` to ``p``."""
    p.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="local",
        help="where the walks run: local processes (default) or Ray tasks "
        "(pip install 'slipwalk[cluster]'); the outputs land in --out either way",
    )
    p.add_argument(
        "--ray-address",
        metavar="HOST:PORT",
        help="with --executor ray: the head of a running Ray cluster (what `ray start --head` "
        "prints); without it a local Ray instance is started for the command",
    )


def executor_from_args(args: argparse.Namespace) -> ExecutorConfig:
    """The executor the options name (checked: a bad address is a UserError)."""
    return ExecutorConfig(kind=args.executor, ray_address=args.ray_address)
