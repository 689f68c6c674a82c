"""``slipwalk bench --out DIR``: per-tick timings, written to DIR/bench.json and printed."""

from __future__ import annotations

import argparse
import platform
from typing import Any

from slipwalk.outputs import prepare_out_dir, write_json, write_resolved_config
from slipwalk.settings import Settings

__all__ = ["add_parser", "run"]

SUITES = ("estimator",)


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "bench", parents=[common], help="benchmark the per-tick code; writes DIR/bench.json"
    )
    p.add_argument("--out", default="runs/bench", help="output folder (default runs/bench)")
    p.add_argument(
        "--only",
        default=",".join(SUITES),
        help=f"comma-separated suites to run (default all: {','.join(SUITES)})",
    )
    p.set_defaults(run=run)


def _flatten(prefix: str, data: dict[str, Any], rows: list[tuple[str, str]]) -> None:
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            _flatten(name, value, rows)
        elif isinstance(value, float):
            rows.append((name, f"{value:.4g}"))
        else:
            rows.append((name, str(value)))


def run(args: argparse.Namespace, settings: Settings) -> int:
    from slipwalk import benchmarks

    suites = [s.strip() for s in args.only.split(",") if s.strip()]
    for s in suites:
        if s not in SUITES:
            from slipwalk.errors import UserError

            raise UserError(f"--only: unknown suite {s!r} (known: {', '.join(SUITES)})")
    out = prepare_out_dir(args.out)
    write_resolved_config(out, settings, "bench")
    results: dict[str, Any] = {
        "machine": {"python": platform.python_version(), "processor": platform.machine()}
    }
    if "estimator" in suites:
        results["estimator"] = benchmarks.bench_estimator()
    write_json(out / "bench.json", results)
    rows: list[tuple[str, str]] = []
    _flatten("", results, rows)
    width = max(len(r[0]) for r in rows)
    print("\n".join(f"{k.ljust(width)}  {v}" for k, v in rows))  # noqa: T201
    print(f"wrote {out / 'bench.json'}")  # noqa: T201
    return 0
