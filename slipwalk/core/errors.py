"""Exceptions of slipwalk.

Every error a user can cause (a bad configuration, an unreadable log, a missing file) is a
:class:`UserError`: the command line prints its message, without a traceback, and exits with
status 2. Each subclass carries the data that locates the problem (file, key, line, column)
and says what is allowed.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "ConfigError",
    "FieldError",
    "InputFileError",
    "LogFormatError",
    "OutputDirError",
    "SlipwalkError",
    "UserError",
]


class SlipwalkError(Exception):
    """Base class of every exception raised by slipwalk."""


class UserError(SlipwalkError):
    """An error in what the user gave us: reported as a one-line message, exit status 2."""


def _show(value: Any) -> str:
    if isinstance(value, str):
        return repr(value)
    return str(value)


class FieldError(UserError, ValueError):
    """A value of a configuration field is out of its allowed range or of the wrong type.

    Raised by the configuration dataclasses themselves (so that building one in Python is
    validated too); the loader re-raises it as :class:`ConfigError` with the file added.

    Attributes:
        key: Dotted key of the field, relative to its section (``"force.margin"``).
        value: The rejected value.
        allowed: What would have been accepted, in words, with the unit.
    """

    def __init__(self, key: str, value: Any, allowed: str) -> None:
        self.key = key
        self.value = value
        self.allowed = allowed
        super().__init__(f"{key} = {_show(value)}: {allowed}")


class ConfigError(UserError):
    """A configuration file or override is wrong.

    Attributes:
        source: The file the bad value came from, or ``"--set"`` for a command-line override.
        key: The full dotted key (``"estimator.force.margin"``), or None for file-level errors.
        value: The rejected value, if any.
        allowed: What is allowed instead.
    """

    def __init__(
        self,
        source: str,
        key: str | None,
        message: str,
        *,
        value: Any = None,
        allowed: str | None = None,
    ) -> None:
        self.source = source
        self.key = key
        self.value = value
        self.allowed = allowed
        super().__init__(f"{source}: {message}")


class InputFileError(UserError):
    """An input file is missing, unreadable, truncated or corrupt.

    Attributes:
        path: The file.
    """

    def __init__(self, path: str, message: str) -> None:
        self.path = path
        super().__init__(f"{path}: {message}")


class LogFormatError(InputFileError):
    """A recorded log cannot be parsed.

    Attributes:
        path: The log file.
        line: 1-based line number in the file, or None.
        column: Column name (or 1-based index) at fault, or None.
    """

    def __init__(
        self, path: str, message: str, *, line: int | None = None, column: str | None = None
    ) -> None:
        self.line = line
        self.column = column
        where = ""
        if line is not None:
            where += f" line {line}"
        if column is not None:
            where += f" column {column!r}"
        super().__init__(path + (":" + where if where else ""), message)
        self.path = path


class OutputDirError(UserError):
    """An output folder already holds the outputs of another run.

    Attributes:
        path: The folder.
        found: The command whose outputs are there (``"walk"``, ``"course"``, ...).
        command: The command that was refused the folder.
    """

    def __init__(self, path: str, found: str, command: str) -> None:
        self.path = path
        self.found = found
        self.command = command
        what = "an earlier" if found == command else "a"
        super().__init__(
            f"{path}: holds the outputs of {what} `slipwalk {found}` run; give a new or empty "
            f"--out folder, or --overwrite to delete that run's outputs first"
        )
