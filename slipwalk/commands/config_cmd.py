"""``slipwalk config``: the resolved configuration, every key with unit and default, or the
shipped configurations."""

from __future__ import annotations

import argparse

from slipwalk.core.config import describe_keys, dump_toml, to_mapping
from slipwalk.core.config_files import shipped_config_dir, shipped_configs
from slipwalk.settings import Settings

__all__ = ["add_parser", "keys_markdown", "run", "shipped_text"]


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


def shipped_text() -> str:
    """The shipped configurations, a line per folder: what ``--config NAME`` and ``course NAME``
    (scenarios) and ``--space NAME`` (tune) find from any working folder."""
    lines = [f"shipped configurations ({shipped_config_dir()}):"]
    for folder, names in shipped_configs().items():
        lines.append(f"  {folder}: {', '.join(names)}")
    return "\n".join(lines)


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "config",
        parents=[common],
        help=(
            "print the resolved configuration (--keys: every key with unit and default; "
            "--list: the shipped configurations)"
        ),
    )
    show = p.add_mutually_exclusive_group()
    show.add_argument("--keys", action="store_true", help="list every key as a Markdown table")
    show.add_argument(
        "--list",
        action="store_true",
        help="list the shipped configurations (scenarios by name: --config NAME, course NAME)",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace, settings: Settings) -> int:
    if args.keys:
        print(keys_markdown())  # noqa: T201
    elif args.list:
        print(shipped_text())  # noqa: T201
    else:
        print(dump_toml(to_mapping(settings)), end="")  # noqa: T201
    return 0
