"""Fixtures shared by the test modules: the generated SURALP-like biped."""

from __future__ import annotations

import pytest

from slipwalk.sim.config import RobotConfig
from slipwalk.sim.robot import RobotDescription, describe_robot


@pytest.fixture(scope="session")
def biped(tmp_path_factory: pytest.TempPathFactory) -> RobotDescription:
    """The default robot (``[robot]`` defaults), its URDF written once per test session."""
    return describe_robot(RobotConfig(), tmp_path_factory.mktemp("biped_urdf"))
