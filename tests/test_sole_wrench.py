"""The ankle wrench from the sole sensors: the stand-in for a failed ankle F/T sensor.

Against the sum written out point by point, and in the simulator against the ankle sensor
itself on a robot standing still (exact sensors): the two differ by the foot's weight, no
more.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from slipwalk.closed_loop import ClosedLoop
from slipwalk.controller.sole_wrench import ankle_wrench_from_soles, sole_lever_arms
from slipwalk.core.config import load_config
from slipwalk.settings import Settings

ROOT = Path(__file__).resolve().parent.parent


def test_the_wrench_is_the_sum_of_the_point_forces_and_their_moments() -> None:
    rng = np.random.default_rng(4)
    points = [(0.12, 0.07), (0.12, -0.07), (-0.1, 0.07), (-0.1, -0.07)]
    ankle = (0.02, -0.01, 0.08)
    arms = sole_lever_arms(points, ankle)
    for _ in range(20):
        forces = rng.normal(0.0, 50.0, (4, 3))
        expected = np.zeros(6)
        for (x, y), f in zip(points, forces, strict=True):
            r = np.array([x - ankle[0], y - ankle[1], -ankle[2]])
            expected[:3] += f
            expected[3] += r[1] * f[2] - r[2] * f[1]
            expected[4] += r[2] * f[0] - r[0] * f[2]
            expected[5] += r[0] * f[1] - r[1] * f[0]
        np.testing.assert_allclose(ankle_wrench_from_soles(forces, arms), expected, atol=1e-9)


def test_standing_the_soles_give_the_ankle_sensor_plus_the_foot_weight(tmp_path: Path) -> None:
    config = tmp_path / "standing.toml"
    scenario = ROOT / "configs" / "scenarios" / "default.toml"
    ideal = ROOT / "configs" / "sensors" / "ideal.toml"
    config.write_text(f'include = ["{scenario.as_posix()}", "{ideal.as_posix()}"]\n')
    settings = load_config(Settings, config, ["run.progress=false"])
    loop = ClosedLoop(settings, urdf_dir=tmp_path)
    try:
        for _ in range(600):  # 0.6 s of the 1 s settle time: standing still
            reading, _, _ = loop.tick()
        robot = loop.world.description
        g = settings.sim.gravity
        half = (0.5 * loop.model.sole_length, 0.5 * loop.model.sole_width)
        points = [(fx * half[0], fy * half[1]) for fx, fy in settings.sensors.sole_points]
        for i in range(2):
            arms = sole_lever_arms(points, robot.ankle_in_foot[i])
            stand_in = ankle_wrench_from_soles(reading.sole_forces_in_foot[i], arms)
            ankle = np.asarray(reading.ankle_wrench_in_foot[i])
            weight = robot.foot_masses[i] * g
            assert stand_in[2] > 100.0  # the foot carries the robot
            # The foot's weight is the difference: in the normal force, and in the moments
            # at most that weight times the half sole length (where the foot's CoM can be).
            assert abs(stand_in[2] - ankle[2] - weight) < 0.5
            np.testing.assert_allclose(stand_in[:2], ankle[:2], atol=0.5)
            assert np.all(np.abs(stand_in[3:5] - ankle[3:5]) <= weight * half[0])
    finally:
        loop.close()
