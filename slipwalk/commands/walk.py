"""``slipwalk walk --config SCENARIO.toml --out DIR``: one closed-loop walk in simulation."""

from __future__ import annotations

import argparse
import dataclasses

from slipwalk.settings import Settings

__all__ = ["add_parser", "print_summary", "run"]

DEFAULT_SCENARIO = "configs/scenarios/default.toml"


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
    print("\n".join(lines))  # noqa: T201 - the command's report


def run(args: argparse.Namespace, settings: Settings) -> int:
    from slipwalk.walk_run import run_walk

    run_cfg = settings.run
    if args.duration is not None:
        run_cfg = dataclasses.replace(run_cfg, duration=args.duration)
    if args.seed is not None:
        run_cfg = dataclasses.replace(run_cfg, seed=args.seed)
    settings = dataclasses.replace(settings, run=run_cfg)
    metrics = run_walk(settings, args.out, gui=args.gui)
    print_summary(metrics, args.out)
    return 0
