"""``slipwalk bench``: the QP export and its one-sided form, every qpsolvers backend against
our ProxQP solution, failures reported rather than raised, and the JSON layout.

Timings are machine dependent and not checked; agreement and structure are. The two CLI runs
take 3-4 s each (a 2 s walk; the full --quick bench adds placo's solvers).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from slipwalk.bench.suites import ExportedQp, bench_qp_backends, export_qp, split_inequalities
from slipwalk.cli import main
from slipwalk.closed_loop import robot_model_of
from slipwalk.commands.bench import format_report
from slipwalk.controller.config import ControllerConfig
from slipwalk.controller.wbc import QpTasks, WholeBodyQP
from slipwalk.sim.robot import RobotDescription

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "configs" / "scenarios" / "default.toml"
AGREEMENT = 1e-6  # max |x - x_ours| of proxqp through qpsolvers (mixed units, see export_qp)


def test_split_inequalities_keeps_the_feasible_set() -> None:
    rng = np.random.default_rng(7)
    C = rng.standard_normal((20, 5))
    lo = rng.uniform(-2.0, -0.5, 20)
    hi = rng.uniform(0.5, 2.0, 20)
    lo[::3] = -np.inf
    hi[1::4] = np.inf
    G, h = split_inequalities(C, lo, hi)
    assert G.shape == (int(np.isfinite(lo).sum() + np.isfinite(hi).sum()), 5)
    for x in rng.standard_normal((500, 5)) * 0.5:
        cx = C @ x
        assert bool(np.all((lo <= cx) & (cx <= hi))) == bool(np.all(G @ x <= h))


@pytest.fixture(scope="module")
def standing_qp(biped: RobotDescription) -> ExportedQp:
    """The double-support QP of the biped standing with its soles on z = 0."""
    d = biped
    m = robot_model_of(d)
    zeros = np.zeros(3)
    quat = np.array([0.0, 0.0, 0.0, 1.0])
    q, v = m.pack_state(
        zeros, quat, zeros, zeros, np.array(d.standing_joint_positions), np.zeros(m.n_joints)
    )
    m.update(q, v)
    q[2] -= m.frames["left"].position_in_world[2]
    m.update(q, v)
    qp = WholeBodyQP(m, ControllerConfig())
    tasks = QpTasks(
        stance=("left", "right"),
        mu={"left": 0.8, "right": 0.8},
        com_acceleration=np.array([0.3, -0.2, 0.0]),
        trunk_angular_acceleration=np.zeros(3),
        posture_acceleration=np.zeros(m.n_joints),
    )
    assert qp.solve(tasks).ok
    return export_qp(qp, ("left", "right"))


def test_every_backend_agrees_with_our_solution_or_reports_why(standing_qp: ExportedQp) -> None:
    import qpsolvers

    out = bench_qp_backends({"standing": standing_qp}, repeats=2)
    entry = out["standing"]
    assert entry["n_variables"] == standing_qp.H.shape[0]
    assert set(entry["solvers"]) == set(qpsolvers.available_solvers)
    proxqp = entry["solvers"]["proxqp"]
    assert proxqp["x_max_abs_difference"] < AGREEMENT, proxqp
    for name, r in entry["solvers"].items():
        if "error" in r:
            continue  # e.g. quadprog on a semi-definite H: reported, not raised
        assert r["constraint_violation"] < 1e-5, (name, r)
        assert r["x_max_abs_difference"] < 1e-4, (name, r)


def test_an_unknown_backend_is_an_error_entry(standing_qp: ExportedQp) -> None:
    out = bench_qp_backends({"standing": standing_qp}, repeats=1, solvers=["no_such_solver"])
    assert "error" in out["standing"]["solvers"]["no_such_solver"]


def test_command_and_library_know_the_same_suites() -> None:
    from slipwalk.bench import suites as benchmarks
    from slipwalk.commands import bench

    assert bench.SUITES == benchmarks.SUITES


def test_report_shows_failed_sections() -> None:
    text = format_report(
        {
            "machine": {"python": "3.11", "load_average_1_5_15min": [1.0, 1.0, 1.0]},
            "controller": {"error": "BenchError: no walk"},
            "qp": {"error": "BenchError: no qp"},
            "placo": {
                "dynamics": {"error": "ImportError: no placo"},
                "walk_pattern": {"error": "ImportError: no placo"},
            },
        }
    )
    for msg in ("no walk", "no qp", "no placo"):
        assert msg in text


def test_quick_qp_suite_writes_the_json(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    status = main(
        ["bench", "--config", str(SCENARIO), "--only", "qp", "--quick", "--out", str(out)]
    )
    assert status == 0
    data = json.loads((out / "bench.json").read_text())
    assert {"machine", "bench", "qp"} <= set(data)
    assert data["bench"] == {"suites": ["qp"], "quick": True}
    assert "controller" not in data and "placo" not in data
    qp = data["qp"]
    assert "proxqp" in qp["available_solvers"]
    for key in ("single_support", "double_support"):
        entry = qp[key]
        assert "error" not in entry, entry
        assert entry["stance"] == (["left", "right"] if key == "double_support" else ["left"])
        assert entry["n_one_sided_rows"] > entry["n_equalities"] > 0
        solvers = entry["solvers"]
        assert set(solvers) == set(qp["available_solvers"])
        for r in solvers.values():
            assert "error" in r or {
                "solve_us_median",
                "x_max_abs_difference",
                "constraint_violation",
            } <= set(r)
        assert solvers["proxqp"]["x_max_abs_difference"] < AGREEMENT, solvers["proxqp"]
    assert (out / "config.toml").is_file()


def test_quick_full_bench_reports_every_suite(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    assert main(["bench", "--config", str(SCENARIO), "--quick", "--out", str(out)]) == 0
    data = json.loads((out / "bench.json").read_text())
    c = data["controller"]
    assert c["ticks"] == 2000 and c["qp_fallback_ticks"] == 0
    assert 0.0 < c["control_tick_us"]["median"] <= c["control_tick_us"]["p99"]
    assert math.isfinite(c["real_time_factor"]) and c["real_time_factor"] > 0.0
    dyn = data["placo"]["dynamics"]
    # The torques of the same recorded state: in single support the two formulations have
    # one solution (they agree to 0.0012 N m); in double support the load split between the
    # feet depends on each one's regularization and friction model (placo's box on the net
    # force, our cones at the corners; 0.73 N m). A wrong frame, sign or term of either
    # dynamics would be several N m in single support.
    bounds = {"single_support": 0.01, "double_support": 2.0}
    for key, bound in bounds.items():
        e = dyn[key]
        assert "error" not in e, e
        assert e["placo_success"] and e["ours_ok"]
        assert e["torque_max_abs_difference_nm"] < bound, e
    assert set(dyn["ratio_ours_over_placo"]) >= {"single_support", "double_support", "target"}
    wpg = data["placo"]["walk_pattern"]
    assert "error" not in wpg, wpg
    assert wpg["com_max_difference_m"] < 0.1


def test_quick_contact_force_suite_reports_the_errors(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    status = main(
        [
            "bench",
            "--config",
            str(SCENARIO),
            "--only",
            "contact_force",
            "--quick",
            "--out",
            str(out),
        ]
    )
    assert status == 0
    c = json.loads((out / "bench.json").read_text())["contact_force"]
    assert "error" not in c, c
    # On the true state the method is the model's own: a small share of the weight.
    assert max(c["net_force_error_true_state"]["median_xyz_n"]) < 0.02 * c["weight_n"]
    assert c["update_us_median_from_controller_terms"] > 0.0


def test_quick_loop_suite_splits_the_whole_step_into_its_stages(tmp_path: Path) -> None:
    """The stages are disjoint (none negative) and cover the whole step, whose ratio to the
    physics step is the inverse of the physics share; the log is written as in a walk."""
    out = tmp_path / "bench"
    args = ["bench", "--config", str(SCENARIO), "--only", "loop", "--quick", "--out", str(out)]
    assert main(args) == 0
    c = json.loads((out / "bench.json").read_text())["loop"]
    assert "error" not in c, c
    assert c["ticks"] == 2000
    share = c["stage_share"]
    assert min(share.values()) >= 0.0, share
    assert sum(share.values()) == pytest.approx(1.0, abs=1e-9)
    assert c["ratio_whole_to_physics_total"] == pytest.approx(1.0 / share["physics"])
    assert share["log"] > 0.0 and share["qp_solve"] > 0.0 and share["sensor_read"] > 0.0
    assert c["metrics_us_per_tick"] > 0.0  # the walk's metrics were computed and timed
    w = c["whole_step_us"]
    assert c["physics_step_us"]["median"] < w["median"] <= w["p99"] <= w["max"]
