"""The ``slipwalk`` command line.

Every subcommand takes ``--config FILE`` and repeatable ``--set section.key=value``; the
resolved configuration is written next to its outputs. Exit statuses:

* 0: done; 1: done, but the command has a negative answer (``tune`` found no feasible trial);
* 2: a user error (bad argument, configuration, input file, output folder), reported as one
  line ``slipwalk: error: WHERE: WHAT ...``, without a traceback;
* 130: interrupted (Ctrl-C); what was written so far is kept;
* 141: the reader of the standard output went away (``slipwalk config --keys | head``):
  nothing more is printed, as for any command killed by SIGPIPE;
* 1 with ``slipwalk: internal error: ...``: a bug; ``-vv`` shows the traceback.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from slipwalk.core.config import load_config
from slipwalk.core.config_files import find_config
from slipwalk.core.errors import UserError
from slipwalk.settings import Settings

__all__ = ["main"]

logger = logging.getLogger("slipwalk")


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (the usage is in ``--help``)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {_one_line(message)} (see {self.prog} --help)\n")


def _one_line(text: str) -> str:
    return text.replace("\r", "\\r").replace("\n", "\\n")


def _common_parser() -> argparse.ArgumentParser:
    common = _Parser(add_help=False)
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

    parser = _Parser(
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


def _stdout_gone() -> int:
    """The reader of stdout closed it: print nothing more (not even at exit)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # stdout is not a file (in-process callers)
        pass
    return 141


def _error(text: str) -> int:
    print(f"slipwalk: error: {_one_line(text)}", file=sys.stderr)  # noqa: T201
    return 2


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
        elif config is not None:
            config = find_config(config, "scenarios")
        settings = load_config(Settings, config, args.overrides)
        status: int = args.run(args, settings)
        sys.stdout.flush()
    except UserError as exc:
        return _error(str(exc))
    except KeyboardInterrupt:
        print("slipwalk: interrupted; what was written so far is kept", file=sys.stderr)  # noqa: T201
        return 130
    except BrokenPipeError:
        return _stdout_gone()
    except OSError as exc:  # a file the command could not read or write (disk full, ...)
        where = exc.filename if exc.filename is not None else "an input or output file"
        return _error(f"{where}: {exc.strerror or exc}")
    except Exception as exc:
        logger.debug("internal error", exc_info=True)
        print(  # noqa: T201
            f"slipwalk: internal error: {type(exc).__name__}: {_one_line(str(exc))} (a bug in "
            "slipwalk; -vv shows the traceback)",
            file=sys.stderr,
        )
        return 1
    return status


if __name__ == "__main__":
    sys.exit(main())
