r"""What re-planning the CoM within the step buys, offline: the CoM MPC
(:class:`~slipwalk.controller.com_mpc.ComMpc`) against the preview controller on a gait's ZMP
reference (no robot, no simulator).

The friction limit drops from ``mu_before`` to ``mu_after`` at one MPC tick: in the middle of
the single support of step ``drop_step``, and, as a second case, at the tick of the largest
demand of the step that follows (near the touch-down). Two ways to answer it:

* the current rule: the preview controller (Kajita 2003) at the control period keeps its plan
  for ``gait.replan_lead_time`` (plan edits never change the ZMP reference sooner); its CoM
  is what :class:`~slipwalk.controller.walk_pattern.WalkPattern` walks;
* the MPC at ``dt_mpc``, re-solved every MPC tick with the new limit from the drop on (before
  it with ``mu_before``, inactive), each plan's first tick executed (receding horizon), on the
  same, unchanged, ZMP reference; and the same with the ZMP kept in the planned support
  polygon of every horizon tick.

Reported (:func:`bench_mpc`), per drop, rows from the drop tick on (row 0 is the state at the
drop, before anything can act):

* ``latency_s``: from the drop to the first tick from which the CoM's
  :math:`\|\ddot c_{xy}\| / g` stays below ``mu_after`` to the end of the replan lead time
  (``None``: not within it; the current rule cannot do better than the lead time); beside it
  the first tick below and the first tick above the limit, the peak ratio after the drop tick,
  the share of ticks above the limit and the largest mean jerk over one MPC period in that
  time (the MPC's jerk is not bounded: the price of its one-period latency);
* ``zmp_error_m``: RMS and max of :math:`\|p - p^{ref}\|` over the window, for both (the
  preview's is its ordinary tracking error), and the ZMP's margin inside the planned support
  polygon (negative: outside the feet);
* ``solve_us``: median and p99 of one MPC update (assembly and ProxQP), before and after the
  drop, and their ratio to one step of the preview controller at the control period timed in
  the same run (:meth:`PreviewController.step`);
* ``unconstrained_com_difference_m``: how far the MPC's CoM (inactive constraints, coarser
  period) is from the control-period preview's before the drop.

Run: ``python -m slipwalk.bench.mpc --out DIR`` (writes ``DIR/mpc.json`` and prints a summary).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

import slipwalk
from slipwalk.controller.com_mpc import (
    ComMpc,
    ComMpcInfeasibleError,
    ComMpcSettings,
    HalfPlanes,
    half_planes_of_polygon,
    preview_gains_at_period,
)
from slipwalk.controller.footsteps import Footstep, FootstepPlan, support_polygon_in_world
from slipwalk.controller.gait_config import GaitConfig, load_gait_config
from slipwalk.controller.polygon import signed_distance_inside_polygon
from slipwalk.controller.preview import ComState, PreviewController, PreviewGains
from slipwalk.controller.zmp_reference import ZmpReference

__all__ = ["DEFAULT_GAIT", "MpcBenchSetup", "bench_mpc", "main"]

logger = logging.getLogger(__name__)
FloatArray = npt.NDArray[np.float64]

#: Relative slack on the friction limit in the latency test: the plan sits on the polygon's
#: vertices (on the circle) to ProxQP's tolerance.
_RATIO_TOLERANCE = 1e-6
DEFAULT_GAIT = Path(slipwalk.__file__).resolve().parent / "configs" / "gaits" / "brisk.toml"


@dataclass(frozen=True)
class MpcBenchSetup:
    """The experiment of :func:`bench_mpc`.

    Attributes:
        dt_mpc: MPC period (s).
        n_horizon: MPC horizon in MPC ticks.
        n_friction_facets: Facets of the friction polygon.
        mu_before: Friction limit before the drop (1).
        mu_after: Friction limit from the drop on (1).
        drop_step: The step in whose mid single support the limit drops.
        window: Evaluation window after the drop (s).
        foot_length, foot_width: Sole size (m) for the support polygons (the SURALP-like
            sole of ``configs/robots/suralp.toml``).
        zmp_margin: Inward margin (m) of the support polygons given to the MPC.
    """

    dt_mpc: float = 0.01
    n_horizon: int = 40
    n_friction_facets: int = 16
    mu_before: float = 0.8
    mu_after: float = 0.08
    drop_step: int = 3
    window: float = 1.2
    foot_length: float = 0.24
    foot_width: float = 0.15
    zmp_margin: float = 0.0


def _reference(config: GaitConfig, plan: FootstepPlan, dt: float, n_preview: int) -> ZmpReference:
    return ZmpReference(
        plan,
        dt,
        n_preview,
        zmp_offset_in_foot=config.zmp_offset_in_foot,
        roll_in_foot=config.zmp_roll_in_foot,
        transition=config.zmp_transition,
        initial_shift_duration=config.initial_zmp_shift_duration,
        final_shift_duration=config.final_zmp_shift_duration,
    )


def _latency(ratio: FloatArray, limit: float, dt: float) -> float | None:
    """Time from row 0 to the first row from which every later row of ``ratio`` is below
    ``limit`` (None if the last row is not)."""
    above = np.flatnonzero(ratio > limit * (1.0 + _RATIO_TOLERANCE))
    if above.size == 0:
        return 0.0
    if above[-1] == len(ratio) - 1:
        return None
    return float((above[-1] + 1) * dt)


def _summary(
    acceleration: FloatArray,
    zmp: FloatArray,
    zmp_ref: FloatArray,
    polygons: list[FloatArray],
    limit: float,
    gravity: float,
    dt: float,
    n_lead: int,
) -> dict[str, Any]:
    """Rows from the drop tick on: the friction figures over the first ``n_lead`` periods
    (the replan lead time), the ZMP figures over all rows."""
    ratio = np.hypot(acceleration[:, 0], acceleration[:, 1]) / gravity
    lead = ratio[: n_lead + 1]
    above = lead > limit * (1.0 + _RATIO_TOLERANCE)
    error = np.hypot(*(zmp - zmp_ref).T)
    margin = np.array(
        [signed_distance_inside_polygon(p, poly) for p, poly in zip(zmp, polygons, strict=True)]
    )
    return {
        "latency_s": _latency(lead, limit, dt),
        "first_tick_below_limit_s": float(np.argmin(above) * dt) if not above.all() else None,
        "first_tick_above_limit_s": float(np.argmax(above) * dt) if above.any() else None,
        "peak_tangential_ratio_after_drop_tick": float(lead[1:].max()),
        "share_of_ticks_above_limit": float(np.mean(above)),
        "peak_jerk_m_s3": float(np.max(np.hypot(*np.diff(acceleration[: n_lead + 1], axis=0).T)))
        / dt,
        "zmp_error_m": {"rms": float(np.sqrt(np.mean(error**2))), "max": float(error.max())},
        "zmp_support_margin_m_min": float(margin.min()),
        "share_of_ticks_zmp_outside_feet": float(np.mean(margin < 0.0)),
    }


def _median_p99_us(seconds: list[float]) -> dict[str, float]:
    a = np.asarray(seconds) * 1e6
    if a.size == 0:
        return {"median": math.nan, "p99": math.nan}
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99))}


def _run_preview(
    gains: PreviewGains, reference: ZmpReference, n_ticks: int
) -> tuple[FloatArray, FloatArray, list[float]]:
    """The preview controller over ticks 0..n_ticks: states (n + 1, 3, 2), ZMPs (n + 1, 2) and
    the wall time of each step (s)."""
    n_l = gains.n_preview
    table = reference.sample(np.arange(n_ticks + n_l + 1) * gains.dt)
    controller = PreviewController(gains, table[0])
    states = np.empty((n_ticks + 1, 3, 2))
    zmp = np.empty((n_ticks + 1, 2))
    step_s: list[float] = []

    def record(k: int, s: ComState) -> None:
        states[k] = (s.position_in_world, s.velocity_in_world, s.acceleration_in_world)
        zmp[k] = s.zmp_in_world

    record(0, controller.state)
    for k in range(n_ticks):
        window = table[k : k + n_l + 1]
        t0 = time.perf_counter()
        state = controller.step(window)
        step_s.append(time.perf_counter() - t0)
        record(k + 1, state)
    return states, zmp, step_s


def _support_regions(
    plan: FootstepPlan, setup: MpcBenchSetup, k: int, n: int, dt: float
) -> list[HalfPlanes | None]:
    regions: list[HalfPlanes | None] = []
    for i in range(1, n + 1):
        polygon = support_polygon_in_world(
            plan.stance_feet_at((k + i) * dt), setup.foot_length, setup.foot_width
        )
        regions.append(half_planes_of_polygon(polygon, setup.zmp_margin))
    return regions


def _run_mpc(
    mpc: ComMpc,
    reference_table: FloatArray,
    plan: FootstepPlan,
    setup: MpcBenchSetup,
    k_drop: int,
    n_ticks: int,
    *,
    with_support: bool,
) -> dict[str, Any]:
    """The MPC in receding horizon over MPC ticks 0..n_ticks (the limit drops at k_drop)."""
    n_l = mpc.gains.n_preview
    state = ComState.at_rest(reference_table[0])
    states = np.full((n_ticks + 1, 3, 2), math.nan)
    zmp = np.full((n_ticks + 1, 2), math.nan)
    states[0] = (state.position_in_world, state.velocity_in_world, state.acceleration_in_world)
    zmp[0] = state.zmp_in_world
    solve_before: list[float] = []
    solve_after: list[float] = []
    iterations_after: list[int] = []
    first_plan_ratio: list[float] = []
    failure = ""
    for k in range(n_ticks):
        mu = setup.mu_before if k < k_drop else setup.mu_after
        regions = (
            _support_regions(plan, setup, k, mpc.n_horizon, mpc.dt_mpc) if with_support else None
        )
        try:
            result = mpc.solve(
                state, reference_table[k : k + n_l + 1], mu_limit=mu, support_half_planes=regions
            )
        except ComMpcInfeasibleError as exc:
            failure = f"t = {k * mpc.dt_mpc:.2f} s: {exc}"
            break
        (solve_before if k < k_drop else solve_after).append(result.solve_time)
        if k >= k_drop:
            iterations_after.append(result.iterations)
        if k == k_drop:
            first_plan_ratio = result.tangential_ratio[1:].tolist()
        state = result.state_at(1)
        states[k + 1] = (
            state.position_in_world,
            state.velocity_in_world,
            state.acceleration_in_world,
        )
        zmp[k + 1] = state.zmp_in_world
    return {
        "states": states,
        "zmp": zmp,
        "solve_before": solve_before,
        "solve_after": solve_after,
        "iterations_after": iterations_after,
        "first_plan_peak_ratio": max(first_plan_ratio) if first_plan_ratio else math.nan,
        "failure": failure,
    }


def _plan_and_gains(
    config: GaitConfig, dt_mpc: float
) -> tuple[FootstepPlan, PreviewGains, PreviewGains]:
    width = config.step_width
    plan = FootstepPlan.from_gait(
        config,
        Footstep("left", 0.0, 0.5 * width, 0.0),
        Footstep("right", 0.0, -0.5 * width, 0.0),
    )
    gains_c = PreviewGains.compute(
        config.dt_control,
        config.com_height,
        config.gravity,
        config.preview_horizon,
        config.preview_weight_error,
        config.preview_weight_input,
    )
    return plan, gains_c, preview_gains_at_period(gains_c, dt_mpc)


def bench_mpc(config: GaitConfig, setup: MpcBenchSetup | None = None) -> dict[str, Any]:
    """The friction drop of the module docstring on ``config``'s walk; a JSON-ready dict.

    Two drop ticks: ``mid_single_support`` (the middle of the single support of
    ``setup.drop_step``, where the CoM passes over the stance foot and needs little friction)
    and ``peak_demand`` (the tick of the preview's largest demand in the step that follows it,
    near the touch-down: the worst moment to learn of a lower limit).

    Raises:
        ValueError: ``dt_mpc`` not a multiple of the control period.
    """
    setup = MpcBenchSetup() if setup is None else setup
    dt_c, dt_m = config.dt_control, setup.dt_mpc
    ratio = round(dt_m / dt_c)
    if ratio < 1 or not math.isclose(ratio * dt_c, dt_m, rel_tol=1e-9):
        raise ValueError(f"dt_mpc = {dt_m} s: must be a multiple of dt_control {dt_c} s")
    plan, gains_c, gains_m = _plan_and_gains(config, dt_m)
    step = plan.steps[setup.drop_step]
    k_mid = round(0.5 * (step.t_liftoff + step.t_touchdown) / dt_m)
    n_window = round(setup.window / dt_m)
    n_lead = min(n_window, round(config.replan_lead_time / dt_m))
    n_step = round(config.step_duration / dt_m)
    n_mpc = k_mid + n_step + n_window
    # the current rule: the preview controller at the control period, plan unchanged
    reference_c = _reference(config, plan, dt_c, gains_c.n_preview)
    states_c, zmp_c, step_s = _run_preview(gains_c, reference_c, n_mpc * ratio)
    sub = slice(0, n_mpc * ratio + 1, ratio)  # the control ticks on the MPC grid
    states_c, zmp_c = states_c[sub], zmp_c[sub]
    demand = np.hypot(states_c[:, 2, 0], states_c[:, 2, 1]) / config.gravity
    k_peak = k_mid + int(np.argmax(demand[k_mid : k_mid + n_step]))
    table_m = _reference(config, plan, dt_m, gains_m.n_preview).sample(
        np.arange(n_mpc + gains_m.n_preview + 1) * dt_m
    )
    polygons = [
        support_polygon_in_world(plan.stance_feet_at(t), setup.foot_length, setup.foot_width)
        for t in np.arange(n_mpc + 1) * dt_m
    ]
    preview_step = _median_p99_us(step_s)
    out: dict[str, Any] = {
        "machine": {"cpu_count": os.cpu_count(), "load_average_1_5_15min": os.getloadavg()},
        "setup": {
            **setup.__dict__,
            "replan_lead_time_s": config.replan_lead_time,
            "dt_control_s": dt_c,
            "friction_conservatism": ComMpcSettings(
                n_friction_facets=setup.n_friction_facets
            ).friction_conservatism,
        },
        "preview_step_us": preview_step,
    }
    for drop_name, k_drop in (("mid_single_support", k_mid), ("peak_demand", k_peak)):
        window = slice(k_drop, k_drop + n_window + 1)

        def summary(states: FloatArray, zmp: FloatArray, window: slice = window) -> dict[str, Any]:
            return _summary(
                states[window, 2],
                zmp[window],
                table_m[window],
                polygons[window],
                setup.mu_after,
                config.gravity,
                dt_m,
                n_lead,
            )

        current = summary(states_c, zmp_c)
        entry: dict[str, Any] = {
            "t_drop_s": k_drop * dt_m,
            "demand_at_drop": float(demand[k_drop]),
            "current_rule": current,
        }
        for name, with_support in (("mpc_friction", False), ("mpc_friction_and_support", True)):
            entry[name] = _mpc_entry(
                gains_m, table_m, plan, setup, k_drop, k_drop + n_window, with_support,
                summary, preview_step["median"], states_c,
            )  # fmt: skip
        out[drop_name] = entry
    return out


def _mpc_entry(
    gains: PreviewGains,
    table: FloatArray,
    plan: FootstepPlan,
    setup: MpcBenchSetup,
    k_drop: int,
    n_ticks: int,
    with_support: bool,
    summary: Any,
    preview_step_us: float,
    states_preview: FloatArray,
) -> dict[str, Any]:
    settings = ComMpcSettings(n_horizon=setup.n_horizon, n_friction_facets=setup.n_friction_facets)
    run = _run_mpc(
        ComMpc(gains, settings), table, plan, setup, k_drop, n_ticks, with_support=with_support
    )
    entry: dict[str, Any] = {"failure": run["failure"]}
    if not run["failure"]:
        entry.update(summary(run["states"], run["zmp"]))
    entry["first_plan_peak_ratio"] = run["first_plan_peak_ratio"]
    before, after = _median_p99_us(run["solve_before"]), _median_p99_us(run["solve_after"])
    entry["solve_us"] = {"before_drop": before, "after_drop": after}
    entry["solve_over_preview_step"] = {
        "before_drop_median": before["median"] / preview_step_us,
        "after_drop_median": after["median"] / preview_step_us,
        "after_drop_p99": after["p99"] / preview_step_us,
    }
    entry["iterations_after_drop_median"] = (
        float(np.median(run["iterations_after"])) if run["iterations_after"] else math.nan
    )
    pre = slice(0, k_drop + 1)
    entry["unconstrained_com_difference_m"] = float(
        np.abs(run["states"][pre, 0] - states_preview[pre, 0]).max()
    )
    return entry


def format_mpc(results: dict[str, Any]) -> str:
    """The report lines of :func:`bench_mpc`'s results (``slipwalk bench --only mpc``)."""
    s = results["setup"]
    lines = [
        f"friction limit {s['mu_before']:g} -> {s['mu_after']:g}, window {s['window']:g} s, "
        f"replan_lead_time {s['replan_lead_time_s']:g} s; MPC every {1e3 * s['dt_mpc']:g} ms, "
        f"N = {s['n_horizon']}, {s['n_friction_facets']} facets; preview step (control "
        f"period) median {results['preview_step_us']['median']:.1f} us",
    ]
    for drop in ("mid_single_support", "peak_demand"):
        d = results[drop]
        lines.append(
            f"drop at t = {d['t_drop_s']:.2f} s ({drop}, demand then {d['demand_at_drop']:.3f})"
        )
        for name in ("current_rule", "mpc_friction", "mpc_friction_and_support"):
            e = d[name]
            if e.get("failure"):
                lines.append(f"  {name}: {e['failure']}")
                continue
            latency = (
                f">= {s['replan_lead_time_s']:g} s (not within the lead time)"
                if e["latency_s"] is None
                else f"{e['latency_s']:.3f} s"
            )
            line = (
                f"  {name}: latency {latency}, then peak |c''|/g "
                f"{e['peak_tangential_ratio_after_drop_tick']:.3f}, "
                f"ZMP error RMS {1e3 * e['zmp_error_m']['rms']:.1f} mm max "
                f"{1e3 * e['zmp_error_m']['max']:.1f} mm, ZMP margin in the feet min "
                f"{1e3 * e['zmp_support_margin_m_min']:.1f} mm"
            )
            if "solve_us" in e:
                a = e["solve_us"]["after_drop"]
                r = e["solve_over_preview_step"]
                line += (
                    f"; solve median {a['median']:.0f} us p99 {a['p99']:.0f} us "
                    f"({r['after_drop_median']:.0f} x / {r['after_drop_p99']:.0f} x a preview "
                    "step)"
                )
            lines.append(line)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m slipwalk.bench.mpc [--gait FILE] [--out DIR]``."""
    parser = argparse.ArgumentParser(prog="python -m slipwalk.bench.mpc", description=__doc__)
    parser.add_argument("--gait", default=str(DEFAULT_GAIT), help="gait TOML (default brisk)")
    parser.add_argument("--out", default="runs/bench-mpc", help="folder of mpc.json")
    parser.add_argument("--dt-mpc", type=float, default=MpcBenchSetup.dt_mpc, help="s")
    parser.add_argument("--horizon", type=int, default=MpcBenchSetup.n_horizon, help="ticks")
    parser.add_argument("--facets", type=int, default=MpcBenchSetup.n_friction_facets)
    args = parser.parse_args(argv)
    setup = MpcBenchSetup(dt_mpc=args.dt_mpc, n_horizon=args.horizon, n_friction_facets=args.facets)
    results = bench_mpc(load_gait_config(args.gait), setup)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "mpc.json").write_text(json.dumps(results, indent=2) + "\n")
    print(format_mpc(results))  # noqa: T201 - the command's report
    print(f"wrote {out / 'mpc.json'}")  # noqa: T201
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
