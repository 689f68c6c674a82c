"""``slipwalk report DIR``: PNG figures and one self-contained HTML page from an output folder."""

from __future__ import annotations

import argparse

from slipwalk.settings import Settings

__all__ = ["add_parser", "run"]


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    """Register ``slipwalk report``."""
    p = sub.add_parser(
        "report",
        parents=[common],
        help="figures and an offline HTML page from a walk, course, sweep, tune or estimate "
        "output folder",
        description=(
            "Read the output folder of slipwalk walk (metrics.json + log/), course (course.json "
            "+ runs.csv), sweep (sweep.json + sweep.csv), tune (tune.json + trials.csv) or "
            "estimate (summary.json + estimates.csv) and write DIR/report/: the paper's Figs. "
            "9-11 per foot and axis, the friction estimate against the true coefficient, a top "
            "view of the course, a course's mu_crit and figures per mode, a sweep's metrics per "
            "grid key (mean and spread over the seeds), or a study's Pareto front, trial "
            "history and parameter importances, as PNGs, and index.html with every figure "
            "embedded and the metrics as tables. "
            "The configuration is the folder's config.toml (--config FILE reads another; --set "
            "overrides keys of it, e.g. --set metrics.slip_speed=0.05)."
        ),
    )
    p.add_argument(
        "dir", metavar="DIR", help="output folder of walk, course, sweep, tune or estimate"
    )
    p.add_argument(
        "--zoom",
        type=float,
        default=2.0,
        metavar="SECONDS",
        help="length of the Fig. 11 window around the first true slip (default 2 s)",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace, settings: Settings) -> int:
    """Write the report of ``args.dir`` and print where it is."""
    from slipwalk.report import write_report

    report = write_report(args.dir, config=args.config, overrides=args.overrides, zoom_s=args.zoom)
    for note in report.notes:
        print(f"note: {note}")  # noqa: T201 - the command's report
    print(f"{len(report.figures)} figures; wrote {report.html}")  # noqa: T201
    return 0
