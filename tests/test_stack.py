"""The robot stack is a function of its sensor readings: the seam a real robot drives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slipwalk.closed_loop import ClosedLoop, robot_model_of, robot_stack_of
from slipwalk.core.config import load_config
from slipwalk.settings import Settings

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("scenario", ["default", "patch_course"])
def test_a_second_stack_fed_the_same_readings_gives_the_same_torques(
    tmp_path: Path, scenario: str
) -> None:
    """Replaying the closed loop's readings into a fresh stack, outside any simulator,
    reproduces its torques bit for bit (the patch course with slip reactions and the probe):
    nothing but the readings reaches the stack."""
    settings = load_config(
        Settings, ROOT / "configs" / "scenarios" / f"{scenario}.toml", ["reactions.mode=slip_aware"]
    )
    loop = ClosedLoop(settings, urdf_dir=tmp_path)
    stack = robot_stack_of(
        settings,
        robot_model_of(loop.description),
        loop.description,
        loop.reading,
        settings.reactions,
    )
    swung = 0
    try:
        for _ in range(1500):
            reading = loop.reading
            _, _, out = loop.tick()
            replayed = stack.step(reading)
            np.testing.assert_array_equal(replayed.torques, out.torques)
            swung += out.pattern.phase == "single_support"
        assert swung > 200  # it walked, not only stood
        assert stack.walker.reactions is not None
    finally:
        loop.close()


def test_observe_then_act_is_step(tmp_path: Path) -> None:
    """The two halves of a tick, with nothing between them, are :meth:`RobotStack.step`;
    an estimate written between them is what the reactions get."""
    settings = load_config(
        Settings,
        ROOT / "configs" / "scenarios" / "patch_course.toml",
        ["reactions.mode=slip_aware", "run.duration=1.0"],
    )
    loop = ClosedLoop(settings, urdf_dir=tmp_path)
    try:
        for _ in range(50):
            loop.tick()
        stack = loop.stack
        stack.observe(loop.reading)
        assert stack.estimates["left"].mu_c > 0.3
        stack.estimates["left"].mu_c = 0.3
        stack.estimates["left"].mu_suf = 0.3
        out = stack.act()
        assert out.mu["left"] <= 0.3 < out.mu["right"]
    finally:
        loop.close()
