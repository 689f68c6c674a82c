"""``slipwalk estimate LOG.csv --out DIR``: replay a recorded foot log through the predictor."""

from __future__ import annotations

import argparse
import logging
import math

from slipwalk.core.errors import UserError
from slipwalk.estimation.replay import read_log, summarize, write_estimates_csv
from slipwalk.estimation.slip_predictor import predict_batch
from slipwalk.outputs import OVERWRITE_HELP, claim_out_dir, write_json, write_resolved_config
from slipwalk.settings import Settings

__all__ = ["add_parser", "run"]

logger = logging.getLogger(__name__)


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "estimate",
        parents=[common],
        help="replay a recorded foot log (CSV) through the slip predictor",
        description=(
            "Replay a foot log through the friction estimator and slip predictor (Eqs. 51-62). "
            "Writes DIR/estimates.csv, DIR/summary.json and DIR/config.toml."
        ),
    )
    p.add_argument("log", help="CSV log: header row, or headerless with --columns")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--columns",
        help="names of the columns of a headerless log, in order, comma-separated; _ skips one "
        "(known: t fx fy fz ax ay az ffx ffy label)",
    )
    p.add_argument("--rate", type=float, help="sample rate in Hz of a log without a t column")
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    p.set_defaults(run=run)


def run(args: argparse.Namespace, settings: Settings) -> int:
    if settings.estimator.force_source != "ankle":
        raise UserError(
            f'estimator.force_source = "{settings.estimator.force_source}" computes the forces '
            "from the robot's state during a walk; a log replay reads fx, fy, fz from the log: "
            'allowed here is "ankle"'
        )
    if args.rate is not None and not (math.isfinite(args.rate) and args.rate > 0.0):
        raise UserError(f"--rate {args.rate}: must be a finite sample rate > 0, in Hz")
    columns = None
    if args.columns:
        columns = [c for c in args.columns.replace(" ", ",").split(",") if c]
    log = read_log(
        args.log,
        settings.log,
        columns=columns,
        rate=args.rate,
        needs_sole_force=settings.estimator.detector == "sole_force",
    )
    out = claim_out_dir(args.out, "estimate", overwrite=args.overwrite)
    write_resolved_config(out, settings, "estimate")
    pred = predict_batch(settings.estimator, log.signals)
    write_estimates_csv(out / "estimates.csv", log.t, pred)
    summary = summarize(log, pred, settings.estimator)
    write_json(out / "summary.json", summary)
    unit = summary["estimate_unit"]
    lines = [
        f"{summary['samples']} samples ({summary['duration_s']:.2f} s), "
        f"{summary['contact_samples']} in contact, {summary['invalid_samples']} invalid",
        f"slip events detected: {summary['slip_events']}; controller utilization "
        f"{100 * summary['controller_utilization']:.1f} % of contact time",
    ]
    for axis, est in summary["final_estimates"].items():
        shown = ", ".join(f"{k} = {v:.4g}" for k, v in est.items())
        lines.append(f"final estimates [{axis}] ({unit}): {shown}")
    lines.append(f"wrote {out / 'estimates.csv'}, {out / 'summary.json'}, {out / 'config.toml'}")
    print("\n".join(lines))  # noqa: T201 - the command's report to the user
    return 0
