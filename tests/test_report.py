"""``slipwalk report``: figures and one self-contained HTML page from walk, course and estimate
outputs; bad inputs are clear errors naming the file; re-running is harmless.

The walk and course folders are synthetic (a short log written with RunLogWriter, the metrics
computed from it, course.json from course_summary), so no simulation runs here; the estimate
folder is a real ``slipwalk estimate`` of the bundled example.
"""

from __future__ import annotations

import base64
import csv
import dataclasses
import json
import re
import shutil
import struct
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from slipwalk.cli import main
from slipwalk.core.config import dump_toml, to_mapping
from slipwalk.core.errors import InputFileError
from slipwalk.course import CSV_FIELDS, course_summary
from slipwalk.metrics import compute_metrics
from slipwalk.outputs import write_json
from slipwalk.report import Report, detect_output, write_report
from slipwalk.report.figures import FIGURE_SIZES_PX
from slipwalk.runlog import RunLogWriter
from slipwalk.settings import Settings
from slipwalk.sim.config import PatchConfig
from slipwalk.walk_run import log_columns

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "synthetic_foot.csv"
DT = 0.001  # s
DURATION = 2.5  # s
SLIP = (1.30, 1.36)  # s, the left foot's slip on the patch
FALL_T = 2.3  # s


# --------------------------------------------------------------------------------------------
# Synthetic outputs
# --------------------------------------------------------------------------------------------


def _walk_settings() -> Settings:
    s = Settings()
    estimator = dataclasses.replace(s.estimator, axes="norm", domain="coefficient")
    patch = PatchConfig(x_min=0.55, x_max=0.9, y_min=-2.0, y_max=2.0, mu=0.1)
    floor = dataclasses.replace(s.floor, patches=(patch,))
    return dataclasses.replace(s, estimator=estimator, floor=floor)


def _walk_arrays(settings: Settings) -> dict[str, np.ndarray]:
    """A 2.5 s walk: feet alternating every 0.6 s, the left foot slipping on the patch."""
    n = round(DURATION / DT)
    t = np.arange(n) * DT
    cols = {c.name: c for c in log_columns(n_axes=1, n_joints=12)}
    a: dict[str, np.ndarray] = {
        name: np.zeros((n, *c.shape), dtype=np.dtype(c.dtype)) for name, c in cols.items()
    }
    a["t"][:] = t
    a["fell"][:] = t >= FALL_T
    base_x = 0.3 * t
    a["base_position"][:, 0] = base_x
    a["base_position"][:, 1] = 0.03 * np.sin(2 * np.pi * t / 1.2)
    a["base_position"][:, 2] = 0.8
    yaw = 0.1 * t
    a["base_orientation"][:, 2] = np.sin(yaw / 2)
    a["base_orientation"][:, 3] = np.cos(yaw / 2)
    a["com_position"][:] = a["base_position"] + [0.01, 0.0, 0.05]
    slipping = (t >= SLIP[0]) & (t < SLIP[1])
    warned = (t >= SLIP[0] - 0.1) & (t < SLIP[0])
    for foot, phase, y in (("left", 0.0, 0.1), ("right", 0.6, -0.1)):
        stance = ((t + phase) % 1.2) < 0.75
        starts = np.flatnonzero(np.diff(np.concatenate(([0], stance.astype(int)))) == 1)
        sole_x = np.zeros(n)
        for k0 in starts:
            sole_x[k0:] = base_x[k0] + 0.1
        p = foot + "."
        a[p + "stance"][:] = stance
        a[p + "planned_stance"][:] = stance
        a[p + "true_contact"][:] = stance
        a[p + "est_contact"][:] = stance
        fz = np.where(stance, 600.0, -20.0)
        a[p + "wrench"][:, 2] = fz
        a[p + "wrench"][:, 0] = np.where(stance, -0.15 * 600.0 * np.sin(np.pi * (t % 0.6)), 0.0)
        a[p + "foot_accel"][:, 0] = np.where(stance, 0.0, 5.0 * np.sin(2 * np.pi * t / 0.45))
        a[p + "foot_accel"][:, 2] = 9.81
        a[p + "sole_position"][:, 0] = sole_x
        a[p + "sole_position"][:, 1] = y
        on_patch = (sole_x >= 0.55) & (sole_x <= 0.9)
        a[p + "patch"][:] = np.where(on_patch, 0, -1)
        true_mu = np.where(on_patch, 0.1, 0.8)
        a[p + "true_mu"][:] = np.where(stance, true_mu, np.nan)
        a[p + "true_mu_static"][:] = a[p + "true_mu"]
        a[p + "true_normal_force"][:] = np.where(stance, 600.0, 0.0)
        mu_c = np.full(n, 0.8)
        if foot == "left":
            a[p + "sliding_speed"][:] = np.where(slipping & stance, 0.1, 0.0)
            a[p + "foot_accel"][:, 0] += np.where(slipping, 2.0, 0.0)
            a[p + "slip_detected"][:] = slipping & stance
            a[p + "state"][:] = np.where(slipping, 2, np.where(warned, 1, 0))
            mu_c[t >= SLIP[0]] = 0.12
        a[p + "mu_estimate"][:] = mu_c
        a[p + "mu_qp"][:] = mu_c - 0.05
        a[p + "est_c"][:, 0] = mu_c
        a[p + "est_suf"][:, 0] = mu_c - 0.05
        a[p + "est_s"][:, 0] = 0.8
        a[p + "est_st"][:, 0] = np.where(t >= SLIP[0], 0.68, 0.0)
    return a


def make_walk_output(folder: Path) -> dict[str, np.ndarray]:
    """A walk output folder (log/, metrics.json, config.toml) without simulating."""
    settings = _walk_settings()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "config.toml").write_text(dump_toml(to_mapping(settings)))
    arrays = _walk_arrays(settings)
    columns = log_columns(n_axes=1, n_joints=12)
    chunk = 1000
    with RunLogWriter(folder / "log", columns, flush_every=chunk) as writer:
        for k0 in range(0, arrays["t"].shape[0], chunk):
            k1 = min(k0 + chunk, arrays["t"].shape[0])
            for name, buf in writer.buffers.items():
                buf[: k1 - k0] = arrays[name][k0:k1]
            for _ in range(k1 - k0):
                writer.commit()
    metrics = compute_metrics(arrays, settings.metrics)
    metrics.update(mode="slip_aware", qp_failures=0, interrupted=False)
    write_json(folder / "metrics.json", metrics)
    return arrays


def make_course_output(folder: Path) -> dict:
    """A course output folder (course.json, runs.csv) without running walks."""
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    modes = ["none", "slip_aware", "oracle"]
    grid = [0.05, 0.1, 0.8]
    for mode in modes:
        for mu in grid:
            for seed in (0, 1):
                crossed = mu >= {"none": 0.8, "slip_aware": 0.1, "oracle": 0.05}[mode]
                row = {k: "" for k in CSV_FIELDS}
                row.update(
                    run=f"{mode}_mu{mu:.3f}_s{seed}",
                    mode=mode,
                    mu=mu,
                    seed=seed,
                    status="ok",
                    fell=not crossed,
                    crossed=crossed,
                    walking_speed_mps=0.2 + 0.1 * mu,
                    time_to_goal_s=20.0 if crossed else None,
                    slip_events=3,
                    recall=0.5 if mode != "none" else 0.25,
                    precision=0.6,
                    false_alarms_per_step=0.1,
                    controller_utilization=0.2,
                    mu_error_mae=0.02,
                )
                rows.append(row)
    summary = course_summary(rows, modes, grid)
    summary["course"] = {"vary": "patch", "modes": modes, "mu_grid": grid, "seeds": [0, 1]}
    write_json(folder / "course.json", summary)
    with (folder / "runs.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, CSV_FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    return summary


@pytest.fixture(scope="module")
def walk_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("walk")
    make_walk_output(d)
    return d


@pytest.fixture(scope="module")
def walk_report(walk_dir: Path) -> Report:
    return write_report(walk_dir)


@pytest.fixture(scope="module")
def estimate_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("estimate")
    assert main(["estimate", str(EXAMPLE), "--out", str(d), "-q"]) == 0
    return d


@pytest.fixture(scope="module")
def estimate_report(estimate_dir: Path) -> Report:
    return write_report(estimate_dir)


@pytest.fixture()
def course_dir(tmp_path: Path) -> Path:
    d = tmp_path / "course"
    make_course_output(d)
    return d


# --------------------------------------------------------------------------------------------
# Checks of a report
# --------------------------------------------------------------------------------------------


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from the PNG header; fails unless the file is a PNG."""
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name}: not a PNG"
    assert head[12:16] == b"IHDR", f"{path.name}: no IHDR chunk"
    width, height = struct.unpack(">II", head[16:24])
    return width, height


def check_report(report: Report, expected_pngs: set[str]) -> str:
    """Every property a report must have; returns the page's text."""
    out = report.html.parent
    assert report.html.name == "index.html" and report.html.is_file()
    pngs = {p.name for p in out.glob("*.png")}
    assert pngs == expected_pngs
    assert {f.path.name for f in report.figures} == expected_pngs
    assert not list(out.glob(".*")), "temporary files left behind"
    page = report.html.read_text(encoding="utf-8")
    # Self-contained: no URL, every src= a data URI, no external stylesheet or script.
    assert "http://" not in page and "https://" not in page
    srcs = re.findall(r"""src\s*=\s*["']([^"']*)""", page)
    assert len(srcs) == len(expected_pngs)
    assert all(s.startswith("data:image/png;base64,") for s in srcs)
    assert "<link" not in page and "<script" not in page
    hrefs = re.findall(r"""href\s*=\s*["']([^"']*)""", page)
    assert all(h.startswith("#") for h in hrefs), hrefs
    for fig in report.figures:
        # Each figure embedded byte for byte, and a valid image of its kind's size.
        data = fig.path.read_bytes()
        assert base64.b64encode(data).decode("ascii") in page, fig.path.name
        size = png_size(fig.path)
        assert size == FIGURE_SIZES_PX[fig.kind], (fig.path.name, size)
        image = matplotlib.image.imread(fig.path)
        assert image.shape[:2] == (size[1], size[0]), fig.path.name
        assert float(np.std(image[..., :3])) > 0.01, f"{fig.path.name} looks blank"
        assert fig.caption and fig.path.name in page
    assert "<table" in page
    return page


# --------------------------------------------------------------------------------------------
# walk
# --------------------------------------------------------------------------------------------

WALK_PNGS = {
    *(f"fig{n}_{foot}_norm.png" for n in (9, 10, 11) for foot in ("left", "right")),
    "friction.png",
    "top_view.png",
}


def test_detects_each_kind_of_output(walk_dir: Path, estimate_dir: Path, tmp_path: Path) -> None:
    assert detect_output(walk_dir) == "walk"
    assert detect_output(estimate_dir) == "estimate"
    make_course_output(tmp_path / "c")
    assert detect_output(tmp_path / "c") == "course"
    with pytest.raises(InputFileError, match="not an output folder"):
        detect_output(tmp_path)


def test_walk_report_is_self_contained_with_every_figure(walk_report: Report) -> None:
    assert walk_report.kind == "walk"
    page = check_report(walk_report, WALK_PNGS)
    assert "Metrics (metrics.json)" in page
    for key in ("slip_events", "recall", "fall_time_s", "controller_utilization"):
        assert f"<td>{key}</td>" in page, key
    assert "Slip events (1)" in page  # the one slip of the synthetic log, from metrics.json


def test_walk_metrics_table_shows_the_values_of_metrics_json(
    walk_dir: Path, walk_report: Report
) -> None:
    metrics = json.loads((walk_dir / "metrics.json").read_text())
    assert metrics["fell"] and metrics["slip_events"] == 1
    page = walk_report.html.read_text()
    assert f"<td>fall_time_s</td><td>{metrics['fall_time_s']:.4g}</td><td>s</td>" in page
    assert "<td>slip_events</td><td>1</td><td>count</td>" in page


def test_walk_captions_name_the_data(walk_report: Report) -> None:
    captions = {f.path.name: f.caption for f in walk_report.figures}
    assert "Fig. 11" in captions["fig11_left_norm.png"]
    # The zoom is centred on the first true slip of the left foot.
    assert f"{SLIP[0]:.3f}" in captions["fig11_left_norm.png"]
    assert "Tr = 0.9" in captions["fig10_left_norm.png"]
    assert "<foot>.patch" in captions["friction.png"]
    assert "base yaw" in captions["top_view.png"]


# --------------------------------------------------------------------------------------------
# estimate
# --------------------------------------------------------------------------------------------

ESTIMATE_PNGS = {f"fig{n}_{axis}.png" for n in (9, 10, 11) for axis in ("x", "y")}


def test_estimate_report_is_self_contained_with_every_figure(estimate_report: Report) -> None:
    assert estimate_report.kind == "estimate"
    assert estimate_report.notes == []  # the source log was found again
    page = check_report(estimate_report, ESTIMATE_PNGS)
    assert "Summary (summary.json)" in page and "<td>controller_utilization</td>" in page
    assert "Confusion" in page  # the example has a label column
    # The zoom is centred on the first sample labelled slipping.
    labels = [row["label"] for row in csv.DictReader(EXAMPLE.open())]
    t = [float(row["t"]) for row in csv.DictReader(EXAMPLE.open())]
    first = t[labels.index("slipping")]
    caption = {f.path.name: f.caption for f in estimate_report.figures}["fig11_x.png"]
    assert f"{first:.3f}" in caption


def test_estimate_without_its_source_log_still_reports(estimate_dir: Path, tmp_path: Path) -> None:
    d = tmp_path / "moved"
    shutil.copytree(estimate_dir, d, ignore=shutil.ignore_patterns("report"))
    summary = json.loads((d / "summary.json").read_text())
    summary["log"] = str(tmp_path / "gone.csv")
    write_json(d / "summary.json", summary)
    report = write_report(d)
    assert any("gone.csv" in note for note in report.notes)
    check_report(report, ESTIMATE_PNGS)


# --------------------------------------------------------------------------------------------
# course
# --------------------------------------------------------------------------------------------


def test_course_report_has_mu_crit_table_and_bar_chart(course_dir: Path) -> None:
    report = write_report(course_dir)
    assert report.kind == "course"
    page = check_report(report, {"course.png", "course_metrics.png"})
    assert "mu_crit per mode" in page
    # mu_crit: the lowest grid mu crossed in every seed (and every higher one).
    for mode, crit in (("none", 0.8), ("slip_aware", 0.1), ("oracle", 0.05)):
        assert f"<tr><td>{mode}</td><td>{crit:g}</td></tr>" in page, mode
    assert "Runs (18, runs.csv)" in page


def test_rerun_is_harmless_and_removes_leftovers(course_dir: Path) -> None:
    out = course_dir / "report"
    out.mkdir()
    (out / ".course.tmp-123.png").write_bytes(b"half a png")  # an interrupted run
    (out / "fig9_left_x.png").write_bytes(b"from an older report")
    first = write_report(course_dir)
    page1 = first.html.read_text()
    second = write_report(course_dir)
    assert second.html.read_text() == page1
    check_report(second, {"course.png", "course_metrics.png"})


def test_cli_report_prints_the_page(course_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["report", str(course_dir), "-q", "--set", "run.seed=1"]) == 0
    out = capsys.readouterr().out
    assert str(course_dir / "report" / "index.html") in out


# --------------------------------------------------------------------------------------------
# Bad inputs: clear errors naming the file, exit status 2
# --------------------------------------------------------------------------------------------


def _copy_walk(walk_dir: Path, tmp_path: Path) -> Path:
    d = tmp_path / "w"
    shutil.copytree(walk_dir, d, ignore=shutil.ignore_patterns("report"))
    return d


def _cli_error(folder: Path, capsys: pytest.CaptureFixture[str]) -> str:
    assert main(["report", str(folder)]) == 2
    return capsys.readouterr().err


def test_truncated_log_chunk_is_an_error_naming_it(
    walk_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = _copy_walk(walk_dir, tmp_path)
    part = d / "log" / "part-000001.npz"
    data = part.read_bytes()
    part.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputFileError) as err:
        write_report(d)
    assert err.value.path == str(part)
    assert "truncated" in str(err.value)
    assert str(part) in _cli_error(d, capsys)


def test_missing_metrics_is_an_error_naming_it(
    walk_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    d = _copy_walk(walk_dir, tmp_path)
    (d / "metrics.json").unlink()
    with pytest.raises(InputFileError, match=r"metrics\.json: missing"):
        write_report(d)
    assert str(d / "metrics.json") in _cli_error(d, capsys)


def test_log_without_a_column_is_an_error_naming_the_schema(walk_dir: Path, tmp_path: Path) -> None:
    d = _copy_walk(walk_dir, tmp_path)
    schema_path = d / "log" / "schema.json"
    schema = json.loads(schema_path.read_text())
    schema["columns"] = [c for c in schema["columns"] if c["name"] != "left.est_c"]
    schema_path.write_text(json.dumps(schema))
    with pytest.raises(InputFileError, match=r"schema\.json: column 'left\.est_c' is missing"):
        write_report(d)


@pytest.mark.parametrize(
    "text",
    ['{"modes": {"none": {"mu_crit": 0.1, "gri', '{"modes": 3}', "[1, 2]"],
    ids=["truncated", "wrong-shape", "not-an-object"],
)
def test_corrupt_course_json_is_an_error_naming_it(
    course_dir: Path, text: str, capsys: pytest.CaptureFixture[str]
) -> None:
    (course_dir / "course.json").write_text(text)
    with pytest.raises(InputFileError) as err:
        write_report(course_dir)
    assert err.value.path == str(course_dir / "course.json")
    assert str(course_dir / "course.json") in _cli_error(course_dir, capsys)


def test_truncated_estimates_csv_is_an_error_naming_it(estimate_dir: Path, tmp_path: Path) -> None:
    d = tmp_path / "e"
    shutil.copytree(estimate_dir, d, ignore=shutil.ignore_patterns("report"))
    path = d / "estimates.csv"
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    cut = len(lines) // 2
    # Cut inside a row: fewer fields than the header.
    path.write_text("".join(lines[:cut]) + lines[cut][: len(lines[cut]) // 3])
    with pytest.raises(InputFileError, match=rf"estimates\.csv: line {cut + 1}: .* fields"):
        write_report(d)
    # Cut at the end of a row: fewer samples than summary.json counts.
    path.write_text("".join(lines[:cut]))
    with pytest.raises(InputFileError, match=r"estimates\.csv: .* summary\.json counts 3600"):
        write_report(d)


def test_not_an_output_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "not an output folder" in _cli_error(tmp_path, capsys)
    assert "no such output folder" in _cli_error(tmp_path / "nope", capsys)
