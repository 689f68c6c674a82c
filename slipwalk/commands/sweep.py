"""``slipwalk sweep --config FILE --grid key=v1,v2 [--grid ...] --seeds 0-9 --jobs N --out DIR``."""

from __future__ import annotations

import argparse
from typing import Any

from slipwalk.commands.executor_options import add_executor_options, executor_from_args
from slipwalk.core.errors import UserError
from slipwalk.outputs import OVERWRITE_HELP, claim_out_dir
from slipwalk.settings import Settings

__all__ = ["add_parser", "run"]

DEFAULT_SCENARIO = "default"  # the shipped configs/scenarios/default.toml


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "sweep",
        parents=[common],
        help="run every combination of --grid values times --seeds in parallel; DIR/sweep.csv",
        description=(
            "Run the --config scenario for every combination of the --grid axes (cartesian "
            "product) and every seed, in parallel processes. Writes DIR/runs/<run>/ (each a "
            "walk output, named from the grid values and the seed), DIR/sweep.csv (a row per "
            "run as each finishes: grid values, seed, status, error, main metrics), "
            "DIR/summary.csv (per grid point, the means over the seeds) and DIR/sweep.json "
            "(the arguments). Runs already finished are not run again; a run that crashes "
            "is recorded with its error. The pseudo-key course.mu sets the course's mu as "
            f"`slipwalk course` does. Without --config: {DEFAULT_SCENARIO}."
        ),
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="a grid axis (repeatable); the values are TOML like --set, e.g. "
        "--grid reactions.governor.attack_factor=0.6,0.8",
    )
    p.add_argument("--seeds", default="0", help="seeds, e.g. 0-9 or 1,3,5 (default 0)")
    p.add_argument(
        "--jobs", type=int, default=2, help="parallel processes (default 2; 0: in this process)"
    )
    add_executor_options(p)
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    p.set_defaults(run=run, default_config=DEFAULT_SCENARIO)


def _fmt(value: Any) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def run(args: argparse.Namespace, settings: Settings) -> int:
    from slipwalk.course import parse_seeds
    from slipwalk.sweep import parse_grid, sweep

    if args.jobs < 0:
        raise UserError(f"--jobs {args.jobs}: 0 (in this process) or more processes")
    grid = [parse_grid(text) for text in args.grid]
    seeds = parse_seeds(args.seeds)
    executor = executor_from_args(args)
    claim_out_dir(args.out, "sweep", overwrite=args.overwrite)
    result = sweep(
        args.config or args.default_config,
        args.out,
        grid=grid,
        seeds=seeds,
        overrides=args.overrides,
        jobs=args.jobs,
        executor=executor,
    )
    keys = [axis.key for axis in grid]
    shown = ("fell", "crossed", "slip_distance_m", "walking_speed_mps", "false_alarms_per_step")
    header = [k.rsplit(".", 1)[-1] for k in keys] + ["runs", "errors", *shown]
    table = [header]
    for entry in result.summary:
        table.append([_fmt(entry[k]) for k in [*keys, "runs", "errors", *shown]])
    widths = [max(len(row[i]) for row in table) for i in range(len(header))]
    lines = ["  ".join(cell.rjust(w) for cell, w in zip(row, widths, strict=True)) for row in table]
    errors = sum(r["status"] != "ok" for r in result.rows)
    lines.append(
        f"{len(result.rows)} runs, {errors} not ok (status and error in sweep.csv); "
        "fell and crossed are shares of the seeds"
    )
    lines.append(f"wrote {args.out}/sweep.csv, summary.csv, sweep.json, runs/")
    print("\n".join(lines))  # noqa: T201
    return 0
