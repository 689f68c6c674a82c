"""``slipwalk walk --config SCENARIO.toml --out DIR``: one closed-loop walk in simulation."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

from slipwalk.core.errors import FieldError, UserError
from slipwalk.outputs import OVERWRITE_HELP, claim_out_dir
from slipwalk.settings import Settings

__all__ = ["add_parser", "check_display", "print_summary", "run"]

DEFAULT_SCENARIO = "default"  # the shipped configs/scenarios/default.toml


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "walk",
        parents=[common],
        help="run one walk in simulation (headless); writes DIR/log/, metrics.json, config.toml",
        description=(
            "Run one closed-loop walk: PyBullet, the robot's sensors, the slip predictor and "
            "the walking controller at 1 kHz. Without --config, runs "
            f"{DEFAULT_SCENARIO}."
        ),
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--duration", type=float, help="simulated seconds (default: the whole walk)")
    p.add_argument("--seed", type=int, help="seed of the noise and the model error")
    p.add_argument("--gui", action="store_true", help="open PyBullet's viewer")
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    p.set_defaults(run=run, default_config=DEFAULT_SCENARIO)


def print_summary(metrics: dict[str, object], out: str) -> None:
    """The few figures a user looks at first."""

    def f(key: str, fmt: str = "{:.3g}") -> str:
        v = metrics.get(key)
        return "n/a" if v is None else fmt.format(v)

    fell = metrics.get("fell")
    lines = [
        f"fell: {'yes at ' + f('fall_time_s') + ' s' if fell else 'no'}; "
        f"distance {f('distance_m')} m in {f('duration_s')} s "
        f"(walking speed {f('walking_speed_mps')} m/s, mean over the run "
        f"{f('mean_speed_mps')} m/s)",
        f"slip events {f('slip_events', '{}')}, slip distance {f('slip_distance_m')} m; "
        f"QP failures {f('qp_failures', '{}')}, ticks solved without ProxQP "
        f"{f('qp_equality_path_share', '{:.0%}')}",
        f"control tick {f('tick_us_median', '{:.0f}')} us median, "
        f"{f('tick_us_p99', '{:.0f}')} us p99; real-time factor {f('real_time_factor', '{:.2f}')}",
        f"wrote {out}/log/, {out}/metrics.json, {out}/config.toml",
    ]
    invalid = metrics.get("invalid_samples")
    if isinstance(invalid, dict) and any(invalid.values()):
        faulty = ", ".join(f"{name} {n}" for name, n in invalid.items() if n)
        lines.insert(-1, f"invalid sensor samples (held or skipped): {faulty}")
    faults = metrics.get("sensor_faults")
    if isinstance(faults, dict):
        per_channel = [
            f"{name} " + " ".join(f"{kind} {n}" for kind, n in c.items() if n)
            for name, c in faults.items()
            if isinstance(c, dict) and any(c.values())
        ]
        if per_channel:
            lines.insert(-1, "sensor faults (ticks): " + "; ".join(per_channel))
    print("\n".join(lines))  # noqa: T201 - the command's report


def check_display() -> None:
    """PyBullet's viewer needs a display: say so before PyBullet fails with its own noise."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise UserError(
            "--gui: no display (DISPLAY is not set); run without --gui and replay the walk with "
            "`slipwalk view DIR`, or forward a display (ssh -X)"
        )


def run(args: argparse.Namespace, settings: Settings) -> int:
    flags = {"duration": args.duration, "seed": args.seed}
    run_cfg = settings.run
    for key, value in flags.items():
        if value is None:
            continue
        try:
            run_cfg = dataclasses.replace(run_cfg, **{key: value})
        except FieldError as exc:
            raise UserError(f"--{key} {value}: must be {exc.allowed}") from None
    settings = dataclasses.replace(settings, run=run_cfg)
    if args.gui:
        check_display()
    claim_out_dir(args.out, "walk", overwrite=args.overwrite)
    from slipwalk.walk_run import run_walk  # loads the simulator: after the checks

    metrics = run_walk(settings, args.out, gui=args.gui)
    print_summary(metrics, args.out)
    return 0
