"""The physics-step benchmark runs and reports sane figures (timings themselves are machine
dependent: see sim/README.md for measured values)."""

from __future__ import annotations

import pytest

from slipwalk.core.errors import InputFileError
from slipwalk.sim.bench import bench_physics_step, robot_config


def test_bench_biped() -> None:
    out = bench_physics_step("suralp", 200)
    assert out["robot"] == "suralp" and out["n_joints"] == 12 and not out["fallen"]
    assert 0.0 < out["physics_median_us"] < out["step_median_us"] <= out["step_p99_us"]
    assert out["rest_median_us"] > 0.0


def test_unknown_robot_is_a_clear_error() -> None:
    with pytest.raises(InputFileError, match=r"shipped: .*suralp"):
        robot_config("nao")
