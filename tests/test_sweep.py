"""slipwalk sweep: grids, run names, resume, crash rows, CSV rows, the CLI; one real short walk.

The walks are an analytic stand-in (monkeypatched ``slipwalk.parallel_runs.run_settings``,
in-process with ``jobs=0``) except in :func:`test_real_short_walk_through_the_process_pool`,
which runs one real 1.5 s walk (and one that fails at start-up) through spawned processes.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from slipwalk import parallel_runs
from slipwalk.cli import main
from slipwalk.core.errors import UserError
from slipwalk.outputs import prepare_out_dir, write_json
from slipwalk.sweep import GridAxis, parse_grid, run_name, sweep

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "configs" / "scenarios" / "default.toml"
PATCH = ROOT / "configs" / "scenarios" / "patch_course.toml"


def fake_walk(settings: Any, out_dir: str) -> dict[str, Any]:
    """Deterministic metrics from the settings; crashes when accel_threshold > 4 (1/s^2)."""
    tr = settings.estimator.accel_threshold
    if tr > 4.0:
        raise RuntimeError("boom: accel_threshold too high")
    a = settings.reactions.governor.attack_factor
    seed = settings.run.seed
    mu = settings.floor.patches[0].mu if settings.floor.patches else settings.floor.mu
    slip = 0.1 * a + 0.01 * seed
    metrics = {
        "fell": seed % 2 == 1,
        "fall_time_s": 3.0 if seed % 2 else None,
        "time_to_goal_s": None if seed % 2 else 10.0,
        "distance_m": 2.0,
        "duration_s": 10.0,
        "walking_speed_mps": 0.2 + 0.1 * a,
        "slip_events": 3,
        "slip_distance_m": slip,
        "false_alarms_per_step": 0.3 / tr,
        "recall": mu,
        "interrupted": False,
    }
    write_json(prepare_out_dir(out_dir) / "metrics.json", metrics)
    return metrics


@pytest.fixture
def walks(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The stand-in walk; the list collects the folder of every walk actually run."""
    ran: list[str] = []

    def walk(settings: Any, out_dir: str) -> dict[str, Any]:
        ran.append(Path(out_dir).name)
        return fake_walk(settings, out_dir)

    monkeypatch.setattr(parallel_runs, "run_settings", walk)
    return ran


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_grid_values_are_read_as_toml() -> None:
    assert parse_grid("estimator.accel_threshold=0.5,1,2.5").values == (0.5, 1, 2.5)
    assert parse_grid("reactions.mode=none,slip_aware").values == ("none", "slip_aware")
    assert parse_grid('reactions.mode="none","oracle"').values == ("none", "oracle")
    assert parse_grid("reactions.slip.reanchor=true,false").values == (True, False)
    axis = parse_grid("run.path_direction=[1.0, 0.0],[0.0, 1.0]")
    assert axis.values == ([1.0, 0.0], [0.0, 1.0])


def test_unknown_grid_key_names_it_and_the_closest() -> None:
    with pytest.raises(UserError, match=r"'estimator.accel_treshold'.*estimator.accel_threshold"):
        parse_grid("estimator.accel_treshold=1,2")
    with pytest.raises(UserError, match=r"'attack_factor'.*reactions.governor.attack_factor"):
        parse_grid("attack_factor=0.5")
    with pytest.raises(UserError, match="expected key=v1,v2"):
        parse_grid("estimator.accel_threshold")
    with pytest.raises(UserError, match="appears twice"):
        parse_grid("estimator.accel_threshold=1,1.0")


def test_run_names_are_stable_short_and_safe() -> None:
    point = [("reactions.governor.attack_factor", 0.6), ("estimator.accel_threshold", 1.5)]
    assert run_name(point, 3) == "attack_factor=0.6_accel_threshold=1.5_s3"
    assert run_name(point, 3) == run_name(list(point), 3)
    clash = [("estimator.coefficient.margin", 0.1), ("reactions.plan_check.margin", 0.1)]
    assert run_name(clash, 0) == (
        "estimator.coefficient.margin=0.1_reactions.plan_check.margin=0.1_s0"
    )
    odd = run_name([("run.path_direction", [1.0, 0.0])], 0)
    assert "/" not in odd and " " not in odd and "-h" in odd
    assert odd != run_name([("run.path_direction", [0.0, 1.0])], 0)
    long = run_name([("reactions.mode", "x" * 300)], 0)
    assert len(long) <= 120


def test_sweep_rows_crashes_and_resume(tmp_path: Path, walks: list[str]) -> None:
    out = tmp_path / "sw"
    grid = [
        GridAxis("reactions.governor.attack_factor", (0.6, 0.8)),
        GridAxis("estimator.accel_threshold", (1.0, 5.0)),
    ]
    result = sweep(DEFAULT, out, grid=grid, seeds=[0, 1], jobs=0)
    assert len(walks) == 8
    rows = _csv(out / "sweep.csv")
    assert len(rows) == 8 == len(result.rows)
    assert list(rows[0])[:6] == [
        "run",
        "reactions.governor.attack_factor",
        "estimator.accel_threshold",
        "seed",
        "status",
        "error",
    ]
    crashed = [r for r in rows if r["status"] == "error"]
    assert {r["estimator.accel_threshold"] for r in crashed} == {"5.0"}
    assert len(crashed) == 4 and all("RuntimeError: boom" in r["error"] for r in crashed)
    ok = [r for r in rows if r["status"] == "ok"]
    for r in ok:
        a, seed = float(r["reactions.governor.attack_factor"]), int(r["seed"])
        assert float(r["slip_distance_m"]) == pytest.approx(0.1 * a + 0.01 * seed)
        assert r["fell"] == str(seed % 2 == 1)
        assert r["crossed"] == str(seed % 2 == 0)
    assert (out / "runs" / "attack_factor=0.6_accel_threshold=1.0_s1" / "metrics.json").is_file()
    args = json.loads((out / "sweep.json").read_text())
    assert args["grid"] == {
        "reactions.governor.attack_factor": [0.6, 0.8],
        "estimator.accel_threshold": [1.0, 5.0],
    }
    assert args["seeds"] == [0, 1] and args["runs"] == 8
    summary = _csv(out / "summary.csv")
    assert len(summary) == 4
    point = next(s for s in summary if s["estimator.accel_threshold"] == "1.0")
    assert point["runs"] == "2" and point["errors"] == "0" and float(point["fell"]) == 0.5

    # Again: only the crashed runs run (and crash again); the CSV has each run once.
    walks.clear()
    sweep(DEFAULT, out, grid=grid, seeds=[0, 1], jobs=0)
    assert sorted(walks) == sorted(r["run"] for r in crashed)
    assert sorted(r["run"] for r in _csv(out / "sweep.csv")) == sorted(r["run"] for r in rows)

    # A cut walk (interrupted) is not finished: it runs again; a new seed adds its runs only.
    cut = out / "runs" / ok[0]["run"] / "metrics.json"
    cut.write_text(json.dumps({**json.loads(cut.read_text()), "interrupted": True}))
    walks.clear()
    sweep(DEFAULT, out, grid=grid, seeds=[0, 1, 2], jobs=0)
    new = {f"attack_factor={a}_accel_threshold={t}_s2" for a in (0.6, 0.8) for t in (1.0, 5.0)}
    assert sorted(walks) == sorted({ok[0]["run"]} | {r["run"] for r in crashed} | new)
    assert len(_csv(out / "sweep.csv")) == 12


def test_sweep_refuses_another_base_configuration(tmp_path: Path, walks: list[str]) -> None:
    grid = [GridAxis("estimator.accel_threshold", (1.0,))]
    sweep(DEFAULT, tmp_path, grid=grid, seeds=[0], jobs=0)
    with pytest.raises(UserError, match="another base configuration"):
        sweep(DEFAULT, tmp_path, grid=grid, seeds=[0], jobs=0, overrides=["run.duration=2"])


def test_sweep_rejected_value_names_the_point(tmp_path: Path, walks: list[str]) -> None:
    grid = [GridAxis("reactions.governor.attack_factor", (0.8, 1.5))]
    with pytest.raises(UserError, match=r"attack_factor = 1.5.*must be"):
        sweep(DEFAULT, tmp_path, grid=grid, seeds=[0], jobs=0)
    assert walks == []


def test_course_mu_pseudo_key_sets_the_patch(tmp_path: Path, walks: list[str]) -> None:
    grid = [GridAxis("course.mu", (0.05, 0.3))]
    result = sweep(PATCH, tmp_path, grid=grid, seeds=[0], jobs=0)
    assert sorted(float(r["recall"]) for r in result.rows) == [0.05, 0.3]
    assert sorted(walks) == ["mu=0.05_s0", "mu=0.3_s0"]
    with pytest.raises(UserError, match="no mu"):
        sweep(
            DEFAULT,
            tmp_path / "b",
            grid=grid,
            seeds=[0],
            jobs=0,
            overrides=['course.vary="none"'],
        )


def test_cli_sweep(tmp_path: Path, walks: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    argv = ["sweep", "--config", str(DEFAULT), "--out", str(out), "--jobs", "0"]
    argv += ["--grid", "reactions.governor.attack_factor=0.6,0.8", "--seeds", "0-2"]
    assert main([*argv, "--set", "run.duration=3"]) == 0
    text = capsys.readouterr().out
    assert "attack_factor" in text and "6 runs, 0 not ok" in text
    assert len(_csv(out / "sweep.csv")) == 6
    assert json.loads((out / "sweep.json").read_text())["overrides"] == ["run.duration=3"]
    assert main([*argv[:-4], "--grid", "reactions.governor.atack_factor=0.5"]) == 2
    assert "did you mean 'reactions.governor.attack_factor'" in capsys.readouterr().err


def test_real_short_walk_through_the_process_pool(tmp_path: Path) -> None:
    """The wiring: one real 1.5 s walk in a spawned process, and one that fails at start-up."""
    out = tmp_path / "real"
    result = sweep(
        DEFAULT,
        out,
        grid=[GridAxis("robot.kind", ("generated", "urdf"))],
        seeds=[0],
        overrides=["run.duration=1.5", 'robot.urdf.path="/nonexistent/robot.urdf"'],
        jobs=2,
        progress=False,
    )
    rows = {r["robot.kind"]: r for r in _csv(out / "sweep.csv")}
    assert len(result.rows) == 2
    assert rows["generated"]["status"] == "ok", rows["generated"]["error"]
    assert rows["generated"]["fell"] == "False"
    assert float(rows["generated"]["duration_s"]) == pytest.approx(1.5, abs=0.01)
    assert rows["urdf"]["status"] == "error" and "nonexistent" in rows["urdf"]["error"]
    assert (out / "runs" / "kind=generated_s0" / "log").is_dir()


def _children(pid: int) -> set[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.parent.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_sigterm_ends_a_sweep_like_ctrl_c_and_leaves_no_walk_running(tmp_path: Path) -> None:
    """SIGTERM to `slipwalk sweep` (two walks in two processes), started with SIGINT ignored:
    exit 130, the walks interrupted with what they wrote kept, no worker process left running,
    well before the pool's grace period."""
    out = tmp_path / "cut"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    argv = [sys.executable, "-m", "slipwalk.cli", "sweep", "--config", str(DEFAULT)]
    argv += ["--seeds", "0-1", "--set", "run.duration=30", "--jobs", "2", "-q", "--out", str(out)]
    # Started with SIGINT ignored, as a background job of a non-interactive shell is (and as
    # its workers would be too, by inheritance).
    driver = subprocess.Popen(
        argv,
        cwd=ROOT,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    workers: set[int] = set()
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline and not list(out.glob("runs/*/log/schema.json")):
        workers |= _children(driver.pid)
        time.sleep(0.2)
    workers |= _children(driver.pid)
    time.sleep(1.0)
    driver.send_signal(signal.SIGTERM)
    t0 = time.monotonic()
    _, err = driver.communicate(timeout=120)
    assert time.monotonic() - t0 < parallel_runs._WORKER_GRACE_S, "the workers walked on"
    assert driver.returncode == 130, err
    assert "Traceback" not in err, err
    assert workers, "no worker process was seen"
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and any(Path(f"/proc/{p}").exists() for p in workers):
        time.sleep(0.2)
    left = [p for p in workers if Path(f"/proc/{p}").exists()]
    assert not left, f"worker processes {left} still run"
    metrics = [json.loads(p.read_text()) for p in out.glob("runs/*/metrics.json")]
    assert metrics and all(m["interrupted"] for m in metrics)
