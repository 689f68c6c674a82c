"""The ``slipwalk`` command line.

Every subcommand takes ``--config FILE`` and repeatable ``--set section.key=value``; the
resolved configuration is written next to its outputs. A user error (bad configuration,
unreadable input) prints one line, without a traceback, and exits with status 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from slipwalk.config import load_config
from slipwalk.errors import UserError
from slipwalk.settings import Settings

__all__ = ["main"]

logger = logging.getLogger("slipwalk")


def _common_parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--config", metavar="FILE", help="TOML configuration file")
    common.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one key (repeatable), e.g. --set estimator.axes=norm",
    )
    common.add_argument(
        "-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)"
    )
    common.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    return common


def build_parser() -> argparse.ArgumentParser:
    from slipwalk.commands import (
        bench,
        config_cmd,
        course,
        estimate,
        example_log,
        report,
        sweep,
        tune,
        view,
        walk,
    )

    parser = argparse.ArgumentParser(
        prog="slipwalk",
        description="Slip-aware walking: friction estimation, slip prediction, walking control.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    common = _common_parser()
    for module in (
        walk,
        course,
        estimate,
        example_log,
        config_cmd,
        bench,
        view,
        sweep,
        tune,
        report,
    ):
        module.add_parser(sub, common)
    return parser


def _setup_logging(verbose: int, quiet: bool) -> None:
    level = logging.WARNING if quiet else (logging.INFO if verbose <= 1 else logging.DEBUG)
    if not quiet and verbose == 0:
        level = logging.WARNING
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    _setup_logging(args.verbose, args.quiet)
    try:
        config = args.config or getattr(args, "default_config", None)
        if getattr(args, "config_from_name", False):
            from slipwalk.commands.course import resolve_scenario

            if args.config:
                raise UserError("course: give the scenario as NAME, not with --config")
            config = resolve_scenario(args.name)
        settings = load_config(Settings, config, args.overrides)
        status: int = args.run(args, settings)
    except UserError as exc:
        print(f"slipwalk: error: {exc}", file=sys.stderr)  # noqa: T201
        return 2
    except KeyboardInterrupt:
        print("slipwalk: interrupted; what was written so far is kept", file=sys.stderr)  # noqa: T201
        return 130
    return status


if __name__ == "__main__":
    sys.exit(main())
