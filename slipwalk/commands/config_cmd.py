"""``slipwalk config``: show the resolved configuration, or every key with unit and default."""

from __future__ import annotations

import argparse

from slipwalk.config import describe_keys, dump_toml, to_mapping
from slipwalk.settings import Settings

__all__ = ["add_parser", "keys_markdown", "run"]


def keys_markdown() -> str:
    """All configuration keys as a Markdown table (docs/configuration.md)."""
    lines = [
        "# Configuration keys",
        "",
        "Every key of every section, with its default, unit and meaning, as printed by",
        "`slipwalk config --keys` (a test checks that this file is up to date; regenerate it",
        "with `slipwalk config --keys > docs/configuration.md`). Keys under `[]` are those of",
        "each table of an array of tables (for example each `[[floor.patches]]`).",
        "",
        "| key | default | unit | meaning |",
        "| --- | --- | --- | --- |",
    ]
    for key, default, unit, doc in describe_keys(Settings):
        lines.append(f"| `{key}` | `{default}` | {unit} | {doc.replace('|', '/')} |")
    return "\n".join(lines)


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "config",
        parents=[common],
        help="print the resolved configuration (or --keys: every key with unit and default)",
    )
    p.add_argument("--keys", action="store_true", help="list every key as a Markdown table")
    p.set_defaults(run=run)


def run(args: argparse.Namespace, settings: Settings) -> int:
    if args.keys:
        print(keys_markdown())  # noqa: T201
    else:
        print(dump_toml(to_mapping(settings)), end="")  # noqa: T201
    return 0
