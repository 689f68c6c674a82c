"""``slipwalk estimate``: header and headerless logs, outputs, and bad input as clear errors."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from slipwalk.cli import main
from slipwalk.commands.example_log import write_example_log

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "synthetic_foot.csv"


def run_cli(*args: str) -> int:
    return main(list(args))


def test_bundled_example_is_what_the_generator_writes(tmp_path: Path) -> None:
    regenerated = tmp_path / "ex.csv"
    write_example_log(regenerated)
    assert regenerated.read_bytes() == EXAMPLE.read_bytes()


def test_header_csv_writes_estimates_summary_and_config(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert run_cli("estimate", str(EXAMPLE), "--out", str(out)) == 0
    summary = json.loads((out / "summary.json").read_text())
    rows = list(csv.DictReader((out / "estimates.csv").open()))
    assert len(rows) == summary["samples"] == 3600
    assert set(rows[0]) >= {"t", "contact", "slip_detected", "state", "F_c_x", "F_suf_y"}
    # The example's floor: mu_s = 0.45, mu_c = 0.30 under 550 N -> F_s 247.5 N, F_c 165 N.
    est = summary["final_estimates"]["x"]
    assert abs(est["F_c"] - 165.0) < 6.0 and abs(est["F_s"] - 247.5) < 8.0
    assert summary["slip_events"] >= 2  # the two stances pushed beyond F_s slip
    assert "confusion" in summary and "slipping" in summary["confusion"]
    assert summary["confusion"]["slipping"]["slipping"] > 0
    resolved = tomllib.loads((out / "config.toml").read_text())
    assert resolved["estimator"]["axes"] == "xy"


def test_headerless_csv_with_columns_and_rate(tmp_path: Path) -> None:
    src = list(csv.reader(EXAMPLE.open()))
    headerless = tmp_path / "raw.csv"
    # Reorder, drop t, add a junk column: fz, fx, junk, fy, ax, ay
    with headerless.open("w", newline="") as fh:
        w = csv.writer(fh)
        for row in src[1:]:
            w.writerow([row[3], row[1], "123", row[2], row[4], row[5]])
    out = tmp_path / "o"
    assert (
        run_cli(
            "estimate",
            str(headerless),
            "--out",
            str(out),
            "--columns",
            "fz,fx,_,fy,ax,ay",
            "--rate",
            "500",
        )
        == 0
    )
    ref = tmp_path / "ref"
    assert run_cli("estimate", str(EXAMPLE), "--out", str(ref)) == 0
    a = json.loads((out / "summary.json").read_text())
    b = json.loads((ref / "summary.json").read_text())
    assert a["final_estimates"] == b["final_estimates"]
    assert a["duration_s"] == pytest.approx(3599 / 500)


def test_mapped_columns_units_and_signs(tmp_path: Path) -> None:
    """A robot's log in kN and g with its own names and a flipped x axis gives the same
    estimates once mapped in the configuration."""
    src = list(csv.DictReader(EXAMPLE.open()))
    log = tmp_path / "robot.csv"
    with log.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time", "Fx_R", "Fy_R", "Fz_R", "accX", "accY"])
        for r in src:
            w.writerow(
                [
                    r["t"],
                    -float(r["fx"]) / 1000,
                    float(r["fy"]) / 1000,
                    float(r["fz"]) / 1000,
                    -float(r["ax"]) / 9.80665,
                    float(r["ay"]) / 9.80665,
                ]
            )
    cfg = tmp_path / "map.toml"
    cfg.write_text(
        "[log]\nforce_scale = 1000.0\naccel_scale = 9.80665\n"
        "force_sign = [-1, 1, 1]\naccel_sign = [-1, 1, 1]\n"
        "[log.columns]\nt = 'time'\nfx = 'Fx_R'\nfy = 'Fy_R'\nfz = 'Fz_R'\nax = 'accX'\n"
        "ay = 'accY'\n"
    )
    out, ref = tmp_path / "o", tmp_path / "r"
    assert run_cli("estimate", str(log), "--out", str(out), "--config", str(cfg)) == 0
    assert run_cli("estimate", str(EXAMPLE), "--out", str(ref)) == 0
    a = json.loads((out / "summary.json").read_text())["final_estimates"]["x"]
    b = json.loads((ref / "summary.json").read_text())["final_estimates"]["x"]
    for k in a:
        assert a[k] == pytest.approx(b[k], abs=0.01)


def test_nan_samples_are_counted_with_their_lines(tmp_path: Path) -> None:
    lines = EXAMPLE.read_text().splitlines()
    parts = lines[100].split(",")
    parts[1] = "nan"
    lines[100] = ",".join(parts)
    parts = lines[200].split(",")
    parts[3] = ""  # an empty cell: a missing value
    lines[200] = ",".join(parts)
    bad = tmp_path / "nan.csv"
    bad.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o"
    assert run_cli("estimate", str(bad), "--out", str(out)) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["invalid_samples"] == 2
    assert summary["invalid_lines"] == [101, 201]
    est = np.genfromtxt(out / "estimates.csv", delimiter=",", names=True, dtype=None, encoding=None)
    assert np.all(np.isfinite(est["F_c_x"]))
    assert est["valid"][99] == 0 and est["valid"][199] == 0


@pytest.mark.parametrize(
    ("make", "args", "expect"),
    [
        (lambda p: None, [], "log file not found"),
        (
            lambda p: p.write_text("t,fx,fy,fz,ax,ay\n0,1,2,3,4,5\n0.001,1,zz,3,4,5\n"),
            [],
            "line 3 column 'fy': 'zz' is not a number",
        ),
        (
            lambda p: p.write_text("t,fx,fy,fz,ax\n0,1,2,3,4\n"),
            [],
            "required column 'ay' is missing",
        ),
        (lambda p: p.write_text("t,fx,fy,fz,ax,ayy\n0,1,2,3,4,5\n"), [], "did you mean 'ayy'"),
        (lambda p: p.write_text("0,1,2,3,4,5\n"), [], "no header row: name the columns"),
        (
            lambda p: p.write_text("t,fx,fy,fz,ax,ay\n0,1,2,3,4,5\n"),
            ["--columns", "t,fx"],
            "line 1: --columns was given but this line is not numeric",
        ),
        (
            lambda p: p.write_text("1,2,3,4,5\n"),
            ["--columns", "fx,fy,fz,ax,ay"],
            "no t column: give the sample rate",
        ),
        (
            lambda p: p.write_text("1,2,3,4,5\n"),
            ["--columns", "fx,fy,fz,ax,wat"],
            "unknown column 'wat'",
        ),
        (
            lambda p: p.write_text("t,fx,fy,fz,ax,ay\n0,1,2,3,4,5\n0,1,2,3,4,5\n"),
            [],
            "line 3 column 't': time does not increase",
        ),
        (
            lambda p: p.write_text("t,fx,fy,fz,ax,ay\n0,1,2,3,4,5\n1,2\n"),
            [],
            "line 3: 2 fields, expected 6",
        ),
        (lambda p: p.write_text(""), [], "the log is empty"),
        (lambda p: p.write_text("t,fx,fy,fz,ax,ay\n"), [], "header but no samples"),
    ],
)
def test_bad_logs_are_clear_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], make, args, expect: str
) -> None:
    log = tmp_path / "bad.csv"
    make(log)
    assert run_cli("estimate", str(log), "--out", str(tmp_path / "o"), *args) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"slipwalk: error: {log}"), err
    assert expect in err, err
    assert "Traceback" not in err


def test_bad_configuration_is_exit_2_without_traceback(tmp_path: Path) -> None:
    """Through the installed console script, as a user runs it."""
    exe = shutil.which("slipwalk", path=str(Path(sys.executable).parent))
    assert exe is not None
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[estimator]\nacel_threshold = 0.5\n")
    r = subprocess.run(
        [exe, "estimate", str(EXAMPLE), "--out", str(tmp_path / "o"), "--config", str(cfg)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert f"{cfg}: unknown key 'estimator.acel_threshold'" in r.stderr
    assert "did you mean 'estimator.accel_threshold'" in r.stderr
    r = subprocess.run(
        [
            exe,
            "estimate",
            str(EXAMPLE),
            "--out",
            str(tmp_path / "o"),
            "--set",
            "estimator.force.margin=100",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 2 and "--set: estimator.force.margin = 100" in r.stderr


def test_sole_force_detector_needs_its_columns(tmp_path: Path, capsys) -> None:
    log = tmp_path / "l.csv"
    log.write_text("t,fx,fy,fz,ax,ay\n0,1,2,3,4,5\n")
    code = run_cli(
        "estimate", str(log), "--out", str(tmp_path / "o"), "--set", "estimator.detector=sole_force"
    )
    assert code == 2
    assert "required column 'ffx' is missing" in capsys.readouterr().err
    out = tmp_path / "o2"
    assert (
        run_cli(
            "estimate", str(EXAMPLE), "--out", str(out), "--set", "estimator.detector=sole_force"
        )
        == 0
    )


def test_config_command_lists_keys(capsys) -> None:
    assert run_cli("config", "--keys") == 0
    out = capsys.readouterr().out
    assert "| `estimator.accel_threshold` | `0.9` | m/s^2 |" in out
