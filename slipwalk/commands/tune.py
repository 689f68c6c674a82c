"""``slipwalk tune --out DIR [--trials N] [--workers N] [--courses ...] [--seeds ...]``."""

from __future__ import annotations

import argparse
from typing import Any

from slipwalk.commands.executor_options import add_executor_options, executor_from_args
from slipwalk.core.config_files import find_config
from slipwalk.core.errors import UserError
from slipwalk.outputs import OVERWRITE_HELP, claim_out_dir
from slipwalk.settings import Settings

__all__ = ["add_parser", "parse_courses", "run"]


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "tune",
        parents=[common],
        help="tune the predictor's margins and the reactions with Optuna; DIR/tuned.toml",
        description=(
            "Tune the keys of the search space (--space, default configs/tune/default.toml's "
            "values) in slip_aware mode with Optuna: objectives falls and slip distance down, "
            "course speed up, under false_alarms_per_step <= --false-alarms-limit. Every trial "
            "walks each --courses scenario for each --seeds seed. The study is DIR/study.db "
            "(SQLite) or the database of --storage (PostgreSQL): run the command again to "
            "resume it, or several at once on the same study (or --workers N) to share it. "
            "Writes DIR/trials.csv, pareto.csv, pareto.png, "
            "tuned.toml (slipwalk walk --config DIR/tuned.toml) and, on --holdout-courses and "
            "--holdout-seeds the tuning did not see, DIR/holdout.json comparing the default "
            "and the tuned configuration. --trials is the number of complete trials the study "
            "should have, not a number to add. --set applies to every walk."
        ),
    )
    p.add_argument("--out", required=True, help="output folder (the study lives in it)")
    p.add_argument(
        "--trials", type=int, default=12, help="complete trials the study should have (12)"
    )
    p.add_argument(
        "--workers", type=int, default=1, help="processes running trials at once (default 1)"
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=2,
        help="processes running one trial's walks (default 2; 0: in the trial's process); "
        "keep workers x jobs <= cores",
    )
    p.add_argument(
        "--courses",
        default="patch_course",
        help="tuning scenarios, NAME or NAME:MU, comma-separated (default patch_course)",
    )
    p.add_argument("--seeds", default="0,1", help="tuning seeds, e.g. 0-4 (default 0,1)")
    p.add_argument(
        "--holdout-courses",
        default="low_to_high,patchwork_course",
        help="held-out scenarios (default low_to_high,patchwork_course)",
    )
    p.add_argument("--holdout-seeds", default="10,11", help="held-out seeds (default 10,11)")
    p.add_argument("--no-holdout", action="store_true", help="skip the holdout evaluation")
    p.add_argument("--study", default="slipwalk", help="study name in its storage")
    p.add_argument(
        "--storage",
        metavar="URL",
        help="the study's storage: sqlite:///PATH (default DIR/study.db) or "
        "postgresql://USER[:PASSWORD]@HOST[:PORT]/DATABASE, shared by tune processes on "
        "several machines",
    )
    add_executor_options(p)
    p.add_argument(
        "--space",
        metavar="FILE",
        help="search space: a [tune] TOML file, or a shipped one's name (configs/tune/)",
    )
    p.add_argument(
        "--false-alarms-limit",
        type=float,
        help="constraint: mean false alarms per step <= this (default: the space's, 0.5)",
    )
    p.add_argument(
        "--sampler", default="tpe", choices=("tpe", "nsga2", "random"), help="Optuna sampler"
    )
    p.add_argument("--sampler-seed", type=int, default=0, help="seed of the sampler (0)")
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    p.set_defaults(run=run)


def parse_courses(text: str, option: str) -> list[Any]:
    """``patch_course,low_to_high:0.2`` to course specs (scenario files resolved)."""
    from slipwalk.commands.course import resolve_scenario
    from slipwalk.tune import CourseSpec

    specs = []
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        name, mu = item, None
        head, sep, tail = item.rpartition(":")
        if sep:
            try:
                name, mu = head, float(tail)
            except ValueError:
                raise UserError(f"{option} {item!r}: expected NAME or NAME:MU") from None
            if not 0.0 <= mu <= 2.0:
                raise UserError(f"{option} {item!r}: the mu must be in [0, 2]")
        specs.append(CourseSpec(item, str(resolve_scenario(name)), mu))
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise UserError(f"{option} {text!r}: a course is given twice")
    return specs


def _fmt(value: Any) -> str:
    return "n/a" if value is None else f"{value:.3g}"


def _table(rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]


def run(args: argparse.Namespace, settings: Settings) -> int:
    import dataclasses

    from slipwalk.course import parse_seeds
    from slipwalk.study_storage import default_storage_url, shown_url
    from slipwalk.tune import OBJECTIVES, quiet_optuna, tune
    from slipwalk.tune_config import load_tune_config

    if args.config:
        raise UserError(
            "tune: give the scenarios with --courses and --holdout-courses, not --config"
        )
    if args.jobs < 0:
        raise UserError(f"--jobs {args.jobs}: 0 (in the trial's process) or more processes")
    space = load_tune_config(None if args.space is None else find_config(args.space, "tune"))
    if args.false_alarms_limit is not None:
        if not args.false_alarms_limit >= 0.0:
            raise UserError(f"--false-alarms-limit {args.false_alarms_limit}: a number >= 0")
        space = dataclasses.replace(space, false_alarms_limit=args.false_alarms_limit)
    holdout = not args.no_holdout
    executor = executor_from_args(args)
    if args.storage is not None:
        from slipwalk.study_storage import check_storage_url

        check_storage_url(args.storage)
    claim_out_dir(args.out, "tune", overwrite=args.overwrite)
    with quiet_optuna():
        result = tune(
            args.out,
            courses=parse_courses(args.courses, "--courses"),
            seeds=parse_seeds(args.seeds),
            holdout_courses=parse_courses(args.holdout_courses, "--holdout-courses")
            if holdout
            else [],
            holdout_seeds=parse_seeds(args.holdout_seeds) if holdout else [],
            overrides=args.overrides,
            space=space,
            trials=args.trials,
            workers=args.workers,
            jobs=args.jobs,
            study_name=args.study,
            sampler=args.sampler,
            sampler_seed=args.sampler_seed,
            storage=args.storage,
            executor=executor,
        )
    study_url = args.storage or default_storage_url(args.out)
    lines = [f"study {args.study}: {result.complete} complete trials, {result.failed} failed"]
    if result.pareto:
        lines.append("Pareto front (feasible trials):")
        rows = [["trial", *OBJECTIVES, "false_alarms_per_step", "chosen"]]
        for e in result.pareto:
            rows.append(
                [str(e["trial"])]
                + [_fmt(e[k]) for k in (*OBJECTIVES, "false_alarms_per_step")]
                + ["*" if e.get("chosen") else ""]
            )
        lines += _table(rows)
    if result.chosen is None:
        lines.append(
            f"no feasible complete trial (false alarms per step <= "
            f"{space.false_alarms_limit:g}): no tuned.toml; run more trials or raise "
            "--false-alarms-limit"
        )
    else:
        lines.append(f"chosen: trial {result.chosen['trial']} -> {args.out}/tuned.toml")
        for key, value in sorted(result.chosen["values"].items()):
            lines.append(f"  {key} = {value:.4g}")
    if result.holdout is not None:
        h = result.holdout
        lines.append(
            f"holdout ({', '.join(h['courses'])}; seeds {', '.join(map(str, h['seeds']))}):"
        )
        rows = [["", "default", "tuned"]]
        for key in ("runs", "errors", *OBJECTIVES, "false_alarms_per_step", "crossed"):
            rows.append(
                [key, _fmt(h["default"][key]), _fmt(h["tuned"][key])]
                if key not in ("runs", "errors")
                else [key, str(h["default"][key]), str(h["tuned"][key])]
            )
        lines += _table(rows)
        lines.append(f"wrote {args.out}/holdout.json")
    lines.append(
        f"wrote {args.out}/trials.csv, pareto.csv, pareto.png (study: {shown_url(study_url)})"
    )
    print("\n".join(lines))  # noqa: T201
    return 0 if result.chosen is not None else 1
