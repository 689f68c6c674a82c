"""The generated SURALP-like URDF: Table I lengths, 114 kg, loads in pinocchio, placo and
PyBullet with the same frames; the TOML changes the robot."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from slipwalk.sim.config import BipedConfig, RobotConfig
from slipwalk.sim.robot import describe_robot
from slipwalk.sim.urdf import biped_urdf, write_urdf

# FK distances are exact up to float rounding of the printed URDF (9 significant digits).
LENGTH_TOL = 1e-9


def _model(tmp_path: Path, biped: BipedConfig) -> tuple[pin.Model, pin.Data]:
    d = describe_robot(RobotConfig(biped=biped), tmp_path)
    model = pin.buildModelFromUrdf(str(d.urdf_path), pin.JointModelFreeFlyer())
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    return model, data


def _pos(model: pin.Model, data: pin.Data, frame: str) -> np.ndarray:
    return data.oMf[model.getFrameId(frame)].translation.copy()


@pytest.mark.parametrize("side", ["left", "right"])
def test_lengths_match_table_one(tmp_path: Path, side: str) -> None:
    b = BipedConfig()
    model, data = _model(tmp_path, b)
    hip = _pos(model, data, f"{side}_hip_pitch")
    knee = _pos(model, data, f"{side}_knee")
    ankle = _pos(model, data, f"{side}_ankle_pitch")
    sole = _pos(model, data, f"{side}_foot")
    assert np.linalg.norm(knee - hip) == pytest.approx(0.280, abs=LENGTH_TOL)
    assert np.linalg.norm(ankle - knee) == pytest.approx(0.270, abs=LENGTH_TOL)
    assert np.linalg.norm(sole - ankle) == pytest.approx(0.124, abs=LENGTH_TOL)
    assert hip[1] == pytest.approx((0.5 if side == "left" else -0.5) * b.hip_width)
    # The roll axes pass through the pitch axes' intersection (hip and ankle points).
    assert np.allclose(_pos(model, data, f"{side}_hip_roll"), hip, atol=LENGTH_TOL)
    assert np.allclose(_pos(model, data, f"{side}_ankle_roll"), ankle, atol=LENGTH_TOL)


def test_mass_and_frames(tmp_path: Path) -> None:
    model, _ = _model(tmp_path, BipedConfig())
    assert sum(i.mass for i in model.inertias) == pytest.approx(114.0, abs=1e-9)
    for frame in ("left_foot", "right_foot", "trunk", "imu"):
        assert model.existFrame(frame), frame
    assert model.nv == 6 + 12


def test_changing_a_length_changes_the_robot(tmp_path: Path) -> None:
    b = dataclasses.replace(BipedConfig(), upper_leg_length=0.31, foot_length=0.26)
    model, data = _model(tmp_path, b)
    d = np.linalg.norm(_pos(model, data, "left_knee") - _pos(model, data, "left_hip_pitch"))
    assert d == pytest.approx(0.31, abs=LENGTH_TOL)
    default = describe_robot(RobotConfig(), tmp_path)
    changed = describe_robot(RobotConfig(biped=b), tmp_path)
    assert changed.urdf_path != default.urdf_path  # content-hashed names do not clash
    assert changed.sole_size == (0.26, 0.15)
    assert 'size="0.26 0.15 0.03"' in changed.urdf_path.read_text()


def test_write_is_content_addressed(tmp_path: Path) -> None:
    text = biped_urdf(BipedConfig())
    a = write_urdf(text, tmp_path, "x")
    b = write_urdf(text, tmp_path, "x")
    assert a == b and a.read_text() == text
    assert not list(tmp_path.glob(".*tmp"))


def test_placo_loads_the_same_urdf(tmp_path: Path) -> None:
    placo = pytest.importorskip("placo")
    d = describe_robot(RobotConfig(), tmp_path)
    robot = placo.HumanoidRobot(str(d.urdf_path))
    robot.update_kinematics()
    for frame in ("left_foot", "right_foot", "trunk"):
        robot.get_T_world_frame(frame)
    # Sole frames 0.124 m below the ankles at the zero configuration.
    t_left = robot.get_T_world_frame("left_foot")
    t_ankle = robot.get_T_world_frame("left_ankle_link")
    assert t_ankle[2, 3] - t_left[2, 3] == pytest.approx(0.124, abs=1e-9)
    assert robot.total_mass() == pytest.approx(114.0, abs=1e-9)


def test_pybullet_sees_every_inertial(tmp_path: Path) -> None:
    """No link falls back to PyBullet's 1 kg default: the masses add up to 114 kg."""
    d = describe_robot(RobotConfig(), tmp_path)
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(
            str(d.urdf_path), flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid
        )
        n = pb.getNumJoints(body, physicsClientId=cid)
        masses = [pb.getDynamicsInfo(body, i, physicsClientId=cid)[0] for i in range(-1, n)]
    finally:
        pb.disconnect(physicsClientId=cid)
    assert sum(masses) == pytest.approx(114.0, abs=1e-9)
    assert n == 15  # 12 joints + 3 fixed frames (imu, left_foot, right_foot)


def test_description(tmp_path: Path) -> None:
    d = describe_robot(RobotConfig(), tmp_path)
    assert d.joint_names[:6] == (
        "left_hip_yaw",
        "left_hip_roll",
        "left_hip_pitch",
        "left_knee",
        "left_ankle_pitch",
        "left_ankle_roll",
    )
    assert d.foot_frames == ("left_foot", "right_foot")
    assert d.ankle_in_foot[0] == pytest.approx((0.0, 0.0, 0.124))
    assert d.foot_masses[0] == pytest.approx(2.0 + 0.001)  # foot + sole frame link
    # Right leg mirrors the left: roll and yaw limits swapped and negated.
    assert d.position_limits[7] == (-0.6, 0.35)
    assert d.standing_joint_positions[6:] == d.standing_joint_positions[:6]
