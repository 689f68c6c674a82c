"""Sensor faults in the closed loop (PyBullet): what the robot stack makes of a dead sensor.

The right foot's ankle F/T sensor dead: its sole sensors stand in, the slip predictor keeps
reading that foot, and the stand-in carries the foot's load. Its sole sensors dead too: no
sensor gives that foot's force, and the predictor's view of it is "tends to slip", not
"sticking".
"""

from __future__ import annotations

from pathlib import Path

from slipwalk.closed_loop import ClosedLoop
from slipwalk.core.config import load_config
from slipwalk.settings import Settings

DEFAULT = Path(__file__).resolve().parent.parent / "configs" / "scenarios" / "default.toml"


def _stand(tmp_path: Path, overrides: list[str], seconds: float = 0.8) -> ClosedLoop:
    settings = load_config(Settings, DEFAULT, ["run.progress=false", *overrides])
    loop = ClosedLoop(settings, urdf_dir=tmp_path)
    for _ in range(round(seconds / settings.sim.dt_physics)):
        loop.tick()
    return loop


def test_a_dead_ankle_sensor_is_replaced_by_its_sole_sensors(tmp_path: Path) -> None:
    loop = _stand(tmp_path, ["sensors.ankle_ft.faults.dead_sensors=[1]"])
    try:
        stack = loop.stack
        faults = stack.sensor_faults()
        ticks = round(0.8 / loop.settings.sim.dt_physics)
        assert faults["ankle_ft"]["invalid"] >= ticks
        # Invalid once bridged beyond bridge_time (0.05 s), then carried by the soles.
        bridge = round(loop.settings.sensor_checks.bridge_time / loop.settings.sim.dt_physics)
        assert faults["stand_ins"]["ankle_ft_from_soles"] >= ticks - bridge - 2
        # Standing on both feet: the stand-in carries a share of the robot's weight.
        weight = loop.description.total_mass * loop.settings.sim.gravity
        right_load = float(stack.inputs.ankle_wrench_in_foot[1, 2])
        assert 0.2 * weight < right_load < 0.8 * weight
        assert stack.estimates["right"].state == 0
        assert stack.predictors[1].valid
    finally:
        loop.close()


def test_a_foot_without_any_force_sensor_is_unknown(tmp_path: Path) -> None:
    loop = _stand(
        tmp_path,
        ["sensors.ankle_ft.faults.dead_sensors=[1]", "sensors.sole_force.faults.dead_sensors=[1]"],
    )
    try:
        stack = loop.stack
        assert stack.sensor_faults()["stand_ins"]["ankle_ft_from_soles"] == 0
        assert stack.estimates["right"].state == 1  # tends to slip: unknown
        assert stack.estimates["left"].state == 0
    finally:
        loop.close()


def test_stuck_joint_velocities_are_replaced_by_the_encoders_difference(tmp_path: Path) -> None:
    """The joint velocities freeze from 1.2 to 1.5 s, while the robot walks. Found stuck after
    ``stuck_time`` (0.05 s), they are replaced by the encoders' difference over the tick,
    whose noise (1e-4 rad, so 0.14 rad/s) the odometry's 10 ms velocity filter averages: the
    base velocity stays within 0.1 m/s of the truth, where the frozen rates of a swinging leg
    are off by rad/s."""
    settings = load_config(
        Settings,
        DEFAULT,
        [
            "run.progress=false",
            "sensors.joint_velocity.faults.stuck_start=1.2",
            "sensors.joint_velocity.faults.stuck_duration=0.3",
        ],
    )
    loop = ClosedLoop(settings, urdf_dir=tmp_path)
    try:
        dt = settings.sim.dt_physics
        worst = 0.0
        for k in range(round(1.5 / dt)):
            _, truth, _ = loop.tick()
            if k * dt > 1.26:
                error = (
                    loop.stack.base.linear_velocity_in_world - truth.base_linear_velocity_in_world
                )
                worst = max(worst, float(abs(error[:2]).max()))
        stand_ins = loop.stack.sensor_faults()["stand_ins"]["joint_velocity_from_encoders"]
        assert stand_ins >= round((0.3 - 0.05) / dt) - 2
        assert worst < 0.1
    finally:
        loop.close()
