"""``python -m slipwalk.bench.loop_compare``: alternation, medians and ratios (the loop suite
itself replaced by fixed figures, so no walk runs here)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import slipwalk.bench.loop_compare as lc
from slipwalk.bench.loop import STAGES


def _figures(scale: float) -> dict[str, Any]:
    p = {"median": 100.0 * scale, "p99": 200.0 * scale, "max": 900.0 * scale}
    return {
        "ratio_whole_to_physics_total": 10.0 * scale,
        "ratio_whole_to_physics_median": 11.0 * scale,
        "whole_step_us": p,
        "physics_step_us": p,
        "control_tick_us": p,
        "control_p99_over_median": 2.0,
        "control_ticks_over_5ms": 3,
        "real_time_factor": 0.5 / scale,
        "stage_share": {s: 1.0 / len(STAGES) for s in STAGES},
        "stage_us_median": {s: 10.0 * scale for s in STAGES},
    }


def test_runs_alternate_and_the_medians_compare(tmp_path: Path, monkeypatch) -> None:
    old, new = tmp_path / "old", tmp_path / "new"
    for tree in (old, new):
        (tree / "slipwalk").mkdir(parents=True)
        (tree / "slipwalk" / "__init__.py").write_text("")
    order: list[str] = []
    scales = {str(old): iter([1.0, 3.0, 2.0]), str(new): iter([0.5, 0.9, 0.8])}

    def fake(tree: Path, out: Path) -> dict[str, Any]:
        order.append(tree.name)
        return _figures(next(scales[str(tree)]))

    monkeypatch.setattr(lc, "_run_loop_suite", fake)
    monkeypatch.setattr(lc, "_check_imports_from", lambda tree: None)
    result = lc.compare_loops(old, new, 3, tmp_path / "out")
    assert order == ["old", "new"] * 3
    ratio = result["figures"]["whole step / stepSimulation (totals)"]
    assert ratio["old"] == 20.0 and ratio["new"] == 8.0
    assert ratio["new_over_old"] == pytest.approx(0.4)
    assert result["stage_us_median"]["log"]["new_over_old"] == pytest.approx(0.4)
    assert len(result["runs"]["old"]) == 3
    assert any("new/old" in line for line in lc._report(result))


def test_bad_arguments_name_the_problem(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="rounds"):
        lc.compare_loops(tmp_path, tmp_path, 0, tmp_path)
    with pytest.raises(ValueError, match="no slipwalk package"):
        lc.compare_loops(tmp_path, tmp_path, 1, tmp_path)


def test_a_python_of_a_tree_imports_that_tree(tmp_path: Path) -> None:
    """From any working folder (this repository's root included), the tree given wins."""
    tree = Path(lc.__file__).resolve().parent.parent.parent
    lc._check_imports_from(tree)
    fake = tmp_path / "fake"
    (fake / "slipwalk").mkdir(parents=True)
    (fake / "slipwalk" / "__init__.py").write_text("")
    lc._check_imports_from(fake)
