"""``slipwalk report`` on a sweep and on a tune folder: the tables per grid key with their
spreads over seeds, the study's Pareto front, history and parameter importances, the figures
at their sizes; numbers in every table rounded (no 17-digit CSV text).

The folders are made by ``slipwalk sweep`` and ``slipwalk tune`` on analytic stand-in walks
(in-process, as in ``test_sweep`` and ``test_tune``): no simulation runs here.
"""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.image
import pytest
from test_tune import Walks, _tune, walks  # noqa: F401 - the fixture

from slipwalk import parallel_runs
from slipwalk.report import detect_output, write_report
from slipwalk.report.figures import FIGURE_SIZES_PX
from slipwalk.report.spread import spread
from slipwalk.sweep import GridAxis, sweep

ROOT = Path(__file__).resolve().parents[1]
PATCH = ROOT / "configs" / "scenarios" / "patch_course.toml"
NUMBER_CELL = re.compile(r"<td>[-+]?([0-9.]+)(?:e[-+]?\d+)?</td>")


def _digits(mantissa: str) -> int:
    """Significant digits of a number's text."""
    return len(mantissa.replace(".", "").lstrip("0"))


def _check_figures(report) -> str:
    page = report.html.read_text()
    for fig in report.figures:
        image = matplotlib.image.imread(fig.path)
        assert image.shape[:2] == FIGURE_SIZES_PX[fig.kind][::-1], fig.path.name
        assert fig.path.name in page
    long = [m.group(0) for m in NUMBER_CELL.finditer(page) if _digits(m.group(1)) > 4]
    assert not long, long[:5]
    return page


def test_spread_over_seeds() -> None:
    s = spread(["1.0", "3.0", "", None, "nan", "True"])
    assert (s.n, s.mean) == (3, pytest.approx(5.0 / 3.0))
    assert s.text() == "1.67 ± 1.2"
    assert spread([]).text() == "n/a" and spread(["0.5"]).text() == "0.5"


def test_report_of_a_sweep(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def fake(settings, out_dir):
        from test_sweep import fake_walk

        return fake_walk(settings, out_dir)

    monkeypatch.setattr(parallel_runs, "run_settings", fake)
    out = tmp_path / "sweep"
    grid = [
        GridAxis("reactions.governor.attack_factor", (0.6, 0.8)),
        GridAxis("estimator.accel_threshold", (1.0 / 3.0, 2.0)),
    ]
    sweep(PATCH, out, grid=grid, seeds=[0, 1, 2], jobs=0, progress=False)
    assert detect_output(out) == "sweep"
    report = write_report(out)
    assert sorted(f.path.name for f in report.figures) == [
        "sweep_estimator_accel_threshold.png",
        "sweep_reactions_governor_attack_factor.png",
    ]
    page = _check_figures(report)
    assert "Per reactions.governor.attack_factor: mean ± sd" in page
    assert "0.3333" in page and "0.3333333" not in page  # the grid value, rounded
    # slip = 0.1 a + 0.01 seed: at a = 0.6 the mean over seeds 0-2 and both thresholds is
    # 0.07, sd 0.0089 (seeds 0, 1, 2 twice).
    assert "<td>0.07 ± 0.0089</td>" in page


def test_report_of_a_study(tmp_path: Path, walks: Walks, capsys) -> None:  # noqa: F811
    out = tmp_path / "tune"
    _tune(out, trials=4, holdout_courses=[])
    assert detect_output(out) == "tune"
    report = write_report(out)
    assert sorted(f.path.name for f in report.figures) == ["pareto.png", "tune_history.png"]
    page = _check_figures(report)
    assert "Pareto front of the feasible trials" in page and "Trials (4" in page
    assert "Parameter importances per objective" in page, report.notes
    assert "reactions.governor.sigma_min" in page


def test_tables_round_numbers_given_as_csv_text() -> None:
    from slipwalk.report.html import table

    text = table(["mu", "run", "seed"], [["0.30000000000000004", "none_mu0.300_s1", "12"]])
    assert "<td>0.3</td>" in text and "<td>none_mu0.300_s1</td>" in text
    assert "<td>12</td>" in text
