"""``slipwalk course NAME --modes ... --mu-grid ... --seeds 0-9 --jobs N --out DIR``."""

from __future__ import annotations

import argparse
from pathlib import Path

from slipwalk.commands.executor_options import add_executor_options, executor_from_args
from slipwalk.core.config_files import find_config
from slipwalk.core.errors import UserError
from slipwalk.outputs import OVERWRITE_HELP, claim_out_dir
from slipwalk.settings import Settings

__all__ = ["add_parser", "resolve_scenario", "run"]


def resolve_scenario(name: str) -> Path:
    """A scenario: a path to a TOML file, or the name of a shipped one (``patch_course``)."""
    return find_config(name, "scenarios")


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "course",
        parents=[common],
        help="run a course for every mode, mu and seed in parallel; DIR/runs.csv, course.json",
        description=(
            "Run NAME (configs/scenarios/NAME.toml) for every combination of --modes, "
            "--mu-grid and --seeds in parallel processes. Writes DIR/runs/<run>/ (each a walk "
            "output), DIR/runs.csv (a row per run, as each finishes), DIR/course.json (mu_crit "
            "per mode and the figures per mode and mu) and DIR/course.png. Runs already done "
            "are not run again."
        ),
    )
    p.add_argument("name", help="scenario name in configs/scenarios/ or a TOML path")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--modes", default="none,slip_aware,oracle", help="reactions.mode values")
    p.add_argument(
        "--mu-grid", default="0.05,0.1,0.2,0.8", help="comma-separated mu values (course.vary)"
    )
    p.add_argument("--seeds", default="0-9", help="seeds, e.g. 0-9 or 1,3,5")
    p.add_argument("--jobs", type=int, default=2, help="parallel processes (default 2)")
    add_executor_options(p)
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    p.set_defaults(run=run, config_from_name=True)


def run(args: argparse.Namespace, settings: Settings) -> int:
    from slipwalk.course import parse_seeds, run_course

    try:
        grid = [float(v) for v in args.mu_grid.split(",") if v.strip()]
    except ValueError:
        raise UserError(f"--mu-grid {args.mu_grid!r}: expected numbers like 0.05,0.1") from None
    if any(not (0.0 <= v <= 2.0) for v in grid):
        raise UserError(f"--mu-grid {args.mu_grid!r}: each mu must be in [0, 2]")
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    seeds = parse_seeds(args.seeds)
    executor = executor_from_args(args)
    claim_out_dir(args.out, "course", overwrite=args.overwrite)
    summary = run_course(
        settings,
        args.out,
        modes=modes,
        mu_grid=grid,
        seeds=seeds,
        jobs=args.jobs,
        executor=executor,
    )
    lines = []
    for mode, data in summary["modes"].items():
        crit = data["mu_crit"]
        lines.append(f"{mode:>10}: mu_crit = {'above the grid' if crit is None else crit}")
    for key, value in summary["headline"].items():
        lines.append(f"{key}: {'n/a' if value is None else f'{value:.3g}'}")
    lines.append(f"wrote {args.out}/runs.csv, course.json, course.png")
    print("\n".join(lines))  # noqa: T201
    return 0
