"""``slipwalk course``: one short course per mode in closed loop (the baseline slips more than
the slip-aware walker on the same seed), resume, crash recording, and the headline maths."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
from pathlib import Path

import pytest

from slipwalk.core.config import load_config
from slipwalk.core.errors import UserError
from slipwalk.course import course_summary, mu_crit, parse_seeds, run_course
from slipwalk.settings import Settings

SCENARIOS = Path(__file__).resolve().parent.parent / "configs" / "scenarios"


@pytest.fixture(scope="module")
def short_course(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """The patch course cut short: 7 s of walking, 4 s of it on a mu = 0.08 patch."""
    out = tmp_path_factory.mktemp("course")
    return out, _run_short_course(out)


def _run_short_course(out: Path) -> dict:
    settings = load_config(
        Settings, SCENARIOS / "patch_course.toml", ["run.duration=7.0", "run.goal_distance=2.6"]
    )
    return run_course(
        settings,
        out,
        modes=["none", "slip_aware", "oracle"],
        mu_grid=[0.08],
        seeds=[1],
        jobs=2,
        progress=False,
    )


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "runs.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_one_short_course_per_mode(short_course) -> None:
    out, summary = short_course
    rows = _rows(out)
    assert sorted(r["mode"] for r in rows) == ["none", "oracle", "slip_aware"]
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    assert set(summary["modes"]) == {"none", "slip_aware", "oracle"}
    for mode in ("none", "slip_aware", "oracle"):
        metrics = json.loads((out / "runs" / f"{mode}_mu0.080_s1" / "metrics.json").read_text())
        assert metrics["mode"] == mode
    assert (out / "course.json").is_file() and (out / "course.png").stat().st_size > 1000


def test_the_baseline_slips_more_than_the_slip_aware_walker(short_course) -> None:
    out, _ = short_course
    by_mode = {r["mode"]: r for r in _rows(out)}
    slip_none = float(by_mode["none"]["slip_distance_m"])
    slip_aware = float(by_mode["slip_aware"]["slip_distance_m"])
    assert slip_none > slip_aware, (slip_none, slip_aware)


def test_a_second_call_runs_only_what_is_missing(short_course, tmp_path: Path) -> None:
    out, _ = short_course
    stamps = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/metrics.json")}
    _run_short_course(out)
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    assert len(_rows(out)) == 3  # nothing counted twice


def test_a_crashing_run_is_recorded_and_the_others_go_on(tmp_path: Path) -> None:
    settings = load_config(Settings, SCENARIOS / "patch_course.toml", ["run.duration=0.05"])
    # patch_index 3 does not exist: every run fails inside its worker, none takes the
    # course down.
    bad = dataclasses.replace(settings, course=dataclasses.replace(settings.course, patch_index=3))
    run_course(bad, tmp_path, modes=["none"], mu_grid=[0.1, 0.2], seeds=[0], jobs=1, progress=False)
    rows = _rows(tmp_path)
    assert len(rows) == 2
    assert all(r["status"] == "error" and "patch_index" in r["error"] for r in rows)
    assert json.loads((tmp_path / "course.json").read_text())["modes"]["none"]["mu_crit"] is None


def test_mu_crit_is_monotone() -> None:
    assert mu_crit({0.05: False, 0.1: True, 0.2: True}) == 0.1
    # one lucky low mu below a failing one does not count
    assert mu_crit({0.05: True, 0.1: False, 0.2: True}) == 0.2
    assert mu_crit({0.05: False, 0.1: False}) is None
    assert mu_crit({0.05: True, 0.1: True}) == 0.05


def _row(mode: str, mu: float, seed: int, crossed: bool, **metrics: float) -> dict:
    """A finished run's row of runs.csv, as course_summary reads it."""
    return {
        "mode": mode,
        "mu": mu,
        "seed": seed,
        "status": "ok",
        "fell": not crossed,
        "crossed": crossed,
        **metrics,
    }


def test_headline_ratios() -> None:
    def row(mode, mu, seed, crossed, speed=0.4):
        return _row(mode, mu, seed, crossed, walking_speed_mps=speed, false_alarms_per_step=0.1)

    rows = [row("none", mu, s, mu >= 0.2) for mu in (0.05, 0.1, 0.2, 0.8) for s in (0, 1)]
    rows += [
        row("slip_aware", mu, s, mu >= 0.1, 0.38) for mu in (0.05, 0.1, 0.2, 0.8) for s in (0, 1)
    ]
    summary = course_summary(rows, ["none", "slip_aware"], [0.05, 0.1, 0.2, 0.8])
    assert summary["modes"]["none"]["mu_crit"] == 0.2
    assert summary["modes"]["slip_aware"]["mu_crit"] == 0.1
    head = summary["headline"]
    assert head["mu_crit_slip_aware_over_none"] == pytest.approx(0.5)
    assert head["speed_slip_aware_over_none_at_mu_0.8"] == pytest.approx(0.38 / 0.4)


def test_parse_seeds() -> None:
    assert parse_seeds("0-3") == [0, 1, 2, 3]
    assert parse_seeds("1,3,5") == [1, 3, 5]
    assert parse_seeds("0-1,7") == [0, 1, 7]
    for bad in ("x", "", "-2", "3-a"):
        with pytest.raises(UserError):
            parse_seeds(bad)


def test_unknown_mode_is_a_user_error(tmp_path: Path) -> None:
    settings = load_config(Settings, SCENARIOS / "patch_course.toml")
    with pytest.raises(UserError, match="unknown mode 'fast'"):
        run_course(
            settings, tmp_path, modes=["fast"], mu_grid=[0.1], seeds=[0], jobs=1, progress=False
        )
    assert os.path.isdir(tmp_path)


def test_mu_safe_counts_only_crossings_without_a_long_slide() -> None:
    """A crossing that slid past course.max_slip_distance is a crossing, not a safe one: the
    plain walker that slides through a low patch has a low mu_crit and a higher mu_safe."""

    def row(mode, mu, seed, crossed, slip):
        return _row(mode, mu, seed, crossed, slip_distance_m=slip)

    grid = [0.05, 0.1, 0.2, 0.8]
    # none crosses from 0.1 up but slides 0.5 m at 0.1 and 0.2; slip_aware crosses from 0.1
    # sliding 0.1 m (and 0.3 m in one seed at 0.1).
    rows = [row("none", mu, s, mu >= 0.1, 0.5 if mu < 0.8 else 0.0) for mu in grid for s in (0, 1)]
    rows += [row("slip_aware", mu, s, mu >= 0.1, 0.1) for mu in grid for s in (0, 1)]
    rows[-5]["slip_distance_m"] = 0.3  # slip_aware, mu 0.1, seed 1
    summary = course_summary(rows, ["none", "slip_aware"], grid, max_slip_distance=0.25)
    none, aware = summary["modes"]["none"], summary["modes"]["slip_aware"]
    assert none["mu_crit"] == 0.1 and none["mu_safe"] == 0.8
    assert aware["mu_crit"] == 0.1 and aware["mu_safe"] == 0.2
    assert [c["crossed_safely"] for c in aware["grid"]] == [0, 1, 2, 2]
    head = summary["headline"]
    assert head["mu_safe_slip_aware_over_none"] == pytest.approx(0.25)
