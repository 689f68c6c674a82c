"""``slipwalk bench --out DIR``: per-tick timings and cross-checks, written to DIR/bench.json
and printed as a table.

Suites (``--only``, comma-separated): ``estimator`` (slip predictor), ``controller`` (a walk
of the scenario: control tick, physics step, QP, real-time factor), ``qp`` (our QP through
every installed qpsolvers backend), ``placo`` (placo's DynamicsSolver and
WalkPatternGenerator on the same robot, states and footsteps), ``contact_force`` (the
paper's contact forces from the dynamic model, section 4.3, against the simulator's). See
:mod:`slipwalk.bench.suites`. ``--quick`` runs a shorter walk and fewer repeats.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from slipwalk.commands.walk import DEFAULT_SCENARIO
from slipwalk.outputs import OVERWRITE_HELP, claim_out_dir, write_json, write_resolved_config
from slipwalk.settings import Settings

__all__ = ["add_parser", "format_report", "run"]

# The same names as slipwalk.bench.suites.SUITES (not imported here: that module loads the
# simulator and the solvers, which the parser must not).
SUITES = ("estimator", "controller", "qp", "placo", "contact_force", "loop", "mpc")
SNAPSHOTS = (("single_support", "SS"), ("double_support", "DS"))


def add_parser(sub: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    p = sub.add_parser(
        "bench",
        parents=[common],
        help="benchmark the per-tick code and cross-check against placo; writes DIR/bench.json",
        description=(
            "Time the slip predictor, a headless walk (control tick, physics step, QP, "
            "real-time factor), our whole-body QP through every installed qpsolvers backend, "
            "compare with placo's DynamicsSolver and WalkPatternGenerator, and check the "
            "paper's contact forces from the dynamic model (section 4.3) against the "
            "simulator's, time every stage of a logged walk against the physics step "
            "(loop), and re-plan the CoM with the MPC when the friction limit drops (mpc). "
            f"Without --config, walks {DEFAULT_SCENARIO}. About a minute on 2 cores; "
            "--quick about 20 s."
        ),
    )
    p.add_argument("--out", default="runs/bench", help="output folder (default runs/bench)")
    p.add_argument(
        "--only",
        default=",".join(SUITES),
        help=f"comma-separated suites to run (default all: {','.join(SUITES)})",
    )
    p.add_argument(
        "--quick", action="store_true", help="a 2 s walk, fewer repeats, a 4-step placo plan"
    )
    p.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    p.set_defaults(run=run, default_config=DEFAULT_SCENARIO)


def _num(value: Any, fmt: str = "{:.3g}") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int | float):
        return fmt.format(value)
    return str(value)


def _flatten(prefix: str, data: dict[str, Any], rows: list[str]) -> None:
    for key, value in data.items():
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            _flatten(name, value, rows)
        else:
            rows.append(f"  {name:<44} {_num(value)}")


def _error_line(section: Any) -> str | None:
    if isinstance(section, dict) and "error" in section:
        return f"  error: {section['error']}"
    return None


def _controller(c: dict[str, Any]) -> list[str]:
    lines = [f"controller: {c['walk_s']:g} s walk, {c['ticks']} ticks{'':14} median       p99"]
    for label, key in (
        ("control tick without physics (us)", "control_tick_us"),
        ("physics step (us)", "physics_step_us"),
        ("QP assemble (us)", "qp_assemble_us"),
        ("QP solve (us)", "qp_solve_us"),
    ):
        lines.append(f"  {label:<40} {_num(c[key]['median'], '{:8.0f}')}  {_num(c[key]['p99'])}")
    lines.append(
        f"  QP solve median SS / DS (us)             {_num(c['qp_solve_us_median_single_support'])}"
        f" / {_num(c['qp_solve_us_median_double_support'])}; iterations "
        f"{_num(c['qp_iterations_median'])}; fallback ticks {c['qp_fallback_ticks']}"
    )
    lines.append(
        f"  equality path {_num(100 * c['qp_equality_path_share'], '{:.0f}')} % of the ticks,"
        f" median {_num(c['qp_solve_us_median_equality_path'])} us;"
        f" ProxQP ticks median {_num(c['qp_solve_us_median_proxqp'])} us"
    )
    lines.append(
        f"  real-time factor {_num(c['real_time_factor'], '{:.2f}')} "
        f"({c['walk_s']:g} s simulated in {_num(c['wall_s'], '{:.2f}')} s); "
        f"{_num(100 * c['share_of_1khz_budget'], '{:.0f}')} % of the 1 kHz budget"
    )
    return lines


def _loop(c: dict[str, Any]) -> list[str]:
    w, ph, ct = c["whole_step_us"], c["physics_step_us"], c["control_tick_us"]
    lines = [
        f"loop: {c['walk_s']:g} s walk with its log, {c['ticks']} ticks{'':7} median       p99"
        "       max",
        f"  whole step (us){'':25} {_num(w['median'], '{:8.0f}')}  {_num(w['p99'], '{:8.0f}')}"
        f"  {_num(w['max'], '{:8.0f}')}",
        f"  stepSimulation (us){'':21} {_num(ph['median'], '{:8.0f}')}  "
        f"{_num(ph['p99'], '{:8.0f}')}  {_num(ph['max'], '{:8.0f}')}",
        f"  control tick (us){'':23} {_num(ct['median'], '{:8.0f}')}  "
        f"{_num(ct['p99'], '{:8.0f}')}  {_num(ct['max'], '{:8.0f}')}",
        f"  whole step / stepSimulation: {_num(c['ratio_whole_to_physics_total'], '{:.1f}')} "
        f"(totals), {_num(c['ratio_whole_to_physics_median'], '{:.1f}')} (medians); control "
        f"p99 / median {_num(c['control_p99_over_median'], '{:.2f}')}; "
        f"{c['control_ticks_over_5ms']} control ticks over 5 ms; real-time factor "
        f"{_num(c['real_time_factor'], '{:.2f}')}",
        "  share of the whole step: "
        + ", ".join(
            f"{name} {_num(100 * share, '{:.0f}')} %"
            for name, share in sorted(c["stage_share"].items(), key=lambda kv: -kv[1])
        ),
        f"  the walk's metrics after it: {_num(c['metrics_us_per_tick'], '{:.1f}')} us per tick "
        "of its log",
    ]
    return lines


def _qp(q: dict[str, Any]) -> list[str]:
    lines = ["qp: our QP through qpsolvers (cold calls; |dx| vs our solution)"]
    header = f"  {'solver':<10}"
    for key, short in SNAPSHOTS:
        entry = q.get(key, {})
        size = f"{entry.get('n_variables', '?')}x{entry.get('n_one_sided_rows', '?')}"
        header += f" | {short} {size:<8}{'us':>5} {'|dx|':>8} {'viol':>8}"
    lines.append(header)
    names = list(q.get("available_solvers", []))
    for name in names:
        row = f"  {name:<10}"
        for key, _ in SNAPSHOTS:
            r = q.get(key, {}).get("solvers", {}).get(name)
            if r is None:
                row += f" | {'n/a':<34}"
            elif "error" in r:
                row += f" | {r['error'][:34]:<34}"
            else:
                row += (
                    f" | {'':11}{_num(r['solve_us_median'], '{:5.0f}')} "
                    f"{_num(r['x_max_abs_difference'], '{:8.1e}')} "
                    f"{_num(r['constraint_violation'], '{:8.1e}')}"
                )
        lines.append(row)
    for key, short in SNAPSHOTS:
        entry = q.get(key, {})
        if "error" in entry:
            lines.append(f"  {short}: error: {entry['error']}")
        elif entry:
            lines.append(
                f"  {short}: min eigenvalue of H {_num(entry['hessian_min_eigenvalue'])}, "
                f"our solution's violation {_num(entry['ours_constraint_violation'])}"
            )
    return lines


def _placo(p: dict[str, Any]) -> list[str]:
    lines = [f"placo DynamicsSolver vs our QP (same state and tasks){'SS':>22}{'DS':>16}"]
    dyn = p.get("dynamics", {})
    err = _error_line(dyn)
    if err:
        return [*lines, err, *_wpg(p.get("walk_pattern", {}))]
    rows = (
        ("torque difference max (N m)", "torque_max_abs_difference_nm"),
        ("torque difference RMS (N m)", "torque_rms_difference_nm"),
        ("net force difference max (N)", "force_max_abs_difference_n"),
        ("moment difference max (N m)", "moment_max_abs_difference_nm"),
        ("acceleration difference max", "acceleration_max_abs_difference"),
        ("CoM acc. error ours / placo (m/s^2)", ("com_acceleration_error_ours_mps2",
                                                  "com_acceleration_error_placo_mps2")),
        ("our Hessian holds the posture weight", "ours_hessian_has_posture_weight"),
        ("placo solve (us)", "placo_solve_us_median"),
        ("ours cold assemble + solve (us)", ("ours_cold_assemble_us_median",
                                              "ours_cold_solve_us_median")),
        ("ours in loop assemble + solve (us)", ("ours_in_loop_assemble_us_median",
                                                 "ours_in_loop_solve_us_median")),
    )  # fmt: skip
    for label, key in rows:
        line = f"  {label:<60}"
        for snap, _ in SNAPSHOTS:
            e = dyn.get(snap, {})
            if "error" in e:
                line += f" {'error':>15}"
            elif isinstance(key, tuple):
                a, b = e.get(key[0]), e.get(key[1])
                sep = " / " if "error" in key[0] else " + "
                line += f" {_num(a, '{:.3g}') + sep + _num(b, '{:.3g}'):>15}"
            else:
                line += f" {_num(e.get(key)):>15}"
        lines.append(line)
    ratios = dyn.get("ratio_ours_over_placo", {})
    for label, key in (
        ("ratio ours/placo, in loop, assemble + solve", "in_loop_assemble_plus_solve"),
        ("ratio ours/placo, in loop, solve only", "in_loop_solve_only"),
        ("ratio ours/placo, cold, assemble + solve", "cold_assemble_plus_solve"),
        ("ratio ours/placo, cold, solve only", "cold_solve_only"),
        ("ratio with pinocchio terms (both sides)", "cold_with_model_update_vs_placo_with_update"),
    ):
        line = f"  {label:<60}"
        for snap, _ in SNAPSHOTS:
            line += f" {_num(ratios.get(snap, {}).get(key), '{:.2f}'):>15}"
        lines.append(line)
    if "target_met_in_loop" in ratios:
        lines.append(
            f"  target ours <= {ratios['target']:g} x placo (in loop, assemble + solve): "
            f"{_num(ratios['target_met_in_loop'])}"
        )
    for snap, short in SNAPSHOTS:
        e = dyn.get(snap, {})
        if "error" in e:
            lines.append(f"  {short}: error: {e['error']}")
    return [*lines, *_wpg(p.get("walk_pattern", {}))]


def _wpg(w: dict[str, Any]) -> list[str]:
    lines = ["placo WalkPatternGenerator vs our preview control (same footsteps)"]
    err = _error_line(w)
    if err:
        return [*lines, err]
    lines.append(
        f"  {w['n_steps']} steps: CoM difference RMS {_num(1e3 * w['com_rms_difference_m'])} mm, "
        f"max {_num(1e3 * w['com_max_difference_m'])} mm; ZMP RMS "
        f"{_num(1e3 * w['zmp_rms_difference_m'])} mm, max {_num(1e3 * w['zmp_max_difference_m'])}"
        " mm"
    )
    lines.append(
        f"  planning: placo {_num(w['placo_planning_ms'])} ms (one QP over the whole walk), "
        f"ours {_num(w['ours_planning_ms'])} ms (gains {_num(w['ours_gains_ms'])} ms + every "
        "tick of the walk)"
    )
    return lines


def _contact_force(c: dict[str, Any]) -> list[str]:
    def xyz(v: list[float]) -> str:
        return " / ".join(_num(x, "{:.2f}") for x in v)

    lines = [
        f"contact_force: section 4.3 on a {c['walk_s']:g} s walk, filter lambda "
        f"{c['cutoff_rad_s']:g} rad/s, robot weight {_num(c['weight_n'], '{:.0f}')} N",
        f"  |error| x / y / z (N){'':26}median                     p99",
    ]
    for label, key in (
        ("net force, true state", "net_force_error_true_state"),
        ("net force, estimated state", "net_force_error_estimated_state"),
        ("net force, estimated state + IMU", "net_force_error_estimated_state_imu"),
        ("single-support foot, true state", "single_support_foot_error_true_state"),
        ("single-support foot, estimated state", "single_support_foot_error_estimated_state"),
        ("single-support foot, est. state + IMU", "single_support_foot_error_estimated_state_imu"),
    ):
        lines.append(
            f"  {label:<38} {xyz(c[key]['median_xyz_n']):>22}  {xyz(c[key]['p99_xyz_n']):>22}"
        )
    lines.append(
        "  single-support true tangential force median "
        f"{_num(c['single_support_true_tangential_force_median_n'], '{:.1f}')} N; update "
        f"{_num(c['update_us_median_from_q_v'], '{:.0f}')} us from (q, v), "
        f"{_num(c['update_us_median_from_controller_terms'], '{:.0f}')} us from the "
        "controller's terms"
    )
    return lines


def _mpc(c: dict[str, Any]) -> list[str]:
    from slipwalk.bench.mpc import format_mpc  # (ProxQP and the preview: loaded only here)

    return ["mpc:"] + ["  " + line for line in format_mpc(c).splitlines()]


def format_report(results: dict[str, Any]) -> str:
    """The table that ``slipwalk bench`` prints for ``results`` (see :func:`run_bench`)."""
    m = results.get("machine", {})
    load = " ".join(str(x) for x in m.get("load_average_1_5_15min", []))
    end = " ".join(str(x) for x in m.get("load_average_1_5_15min_at_end", []))
    lines = [
        f"machine: Python {m.get('python')}, {m.get('processor')}, {m.get('cpu_count')} CPUs; "
        f"load average {load or 'n/a'}" + (f" (at the end {end})" if end else "")
    ]
    for suite, fmt in (
        ("estimator", None),
        ("controller", _controller),
        ("qp", _qp),
        ("placo", _placo),
        ("contact_force", _contact_force),
        ("loop", _loop),
        ("mpc", _mpc),
    ):
        if suite not in results:
            continue
        section = results[suite]
        err = _error_line(section) if suite != "qp" or "available_solvers" not in section else None
        if err:
            lines += [f"{suite}:", err]
        elif fmt is None:
            lines.append(f"{suite}:")
            rows: list[str] = []
            _flatten("", section, rows)
            lines += rows
        else:
            try:
                lines += fmt(section)
            except (KeyError, TypeError) as exc:  # a partial section: JSON has all of it
                lines += [f"{suite}: (see bench.json; incomplete section: {exc!r})"]
    return "\n".join(lines)


def run(args: argparse.Namespace, settings: Settings) -> int:
    from slipwalk.bench import suites as benchmarks
    from slipwalk.core.errors import UserError

    suites = [s.strip() for s in args.only.split(",") if s.strip()]
    for s in suites:
        if s not in SUITES:
            raise UserError(f"--only: unknown suite {s!r} (known: {', '.join(SUITES)})")
    out = claim_out_dir(args.out, "bench", overwrite=args.overwrite)
    write_resolved_config(out, settings, "bench")
    results = benchmarks.run_bench(settings, suites, quick=args.quick)
    write_json(out / "bench.json", results)
    print(format_report(results))  # noqa: T201 - the command's report
    print(f"wrote {out / 'bench.json'}")  # noqa: T201
    return 0
