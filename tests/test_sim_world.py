"""The world: placement, frames and centre of mass against pinocchio, friction set-up, a foot
across two patches, torque limits, the fall flag, and bit-for-bit determinism."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from slipwalk.core.config import from_mapping
from slipwalk.sim.config import (
    ChannelConfig,
    FaultConfig,
    FloorConfig,
    PatchConfig,
    RobotConfig,
    SensorsConfig,
    SimConfig,
)
from slipwalk.sim.errors import TorqueInputError, UnknownLinkError, WorldClosedError
from slipwalk.sim.readings import GroundTruth, SensorReading
from slipwalk.sim.world import World

G = 9.81
IDEAL = SensorsConfig.ideal()


def _pd(world: World, r: SensorReading, kp: float = 1500.0, kd: float = 20.0) -> np.ndarray:
    q0 = np.array(world.description.standing_joint_positions)
    return kp * (q0 - r.joint_positions) - kd * r.joint_velocities


@pytest.fixture(scope="module")
def world() -> Iterator[World]:
    with World(RobotConfig(), FloorConfig(), IDEAL, SimConfig(), seed=0) as w:
        yield w


def test_reset_stands_the_robot_on_the_floor(world: World) -> None:
    reading, truth = world.reset()
    for foot in truth.feet:
        assert abs(foot.sole_position_in_world[2]) < 1e-9  # m: lowest point on z = 0
        assert np.all(foot.sole_velocity_in_world == 0.0)
    gap = min(
        p[8]
        for fb in world.floor.body_ids
        for p in pb.getClosestPoints(world.body, fb, 1.0, physicsClientId=world.client)
    )
    assert abs(gap) < 1e-6
    # At rest, level: accelerometers read +g on z (specific force), gyro zero.
    assert np.allclose(reading.foot_specific_force_in_foot, [[0.0, 0.0, G]] * 2, atol=1e-12)
    assert np.allclose(reading.imu_specific_force_in_imu, [0.0, 0.0, G], atol=1e-12)
    assert np.all(reading.imu_angular_velocity_in_imu == 0.0)
    assert np.allclose(reading.joint_positions, world.description.standing_joint_positions)
    assert truth.time == 0.0 and not truth.fallen


def test_links_have_friction_one_and_floor_boxes_their_mu(world: World) -> None:
    n = pb.getNumJoints(world.body, physicsClientId=world.client)
    for link in range(-1, n):
        assert pb.getDynamicsInfo(world.body, link, physicsClientId=world.client)[1] == 1.0
    for body, mu in world.floor.mu_by_body.items():
        assert pb.getDynamicsInfo(body, -1, physicsClientId=world.client)[1] == pytest.approx(mu)


def test_frames_and_com_match_pinocchio(world: World) -> None:
    """Differential test: base pose, sole frames and CoM (position and velocity) from PyBullet
    equal pinocchio's for the same state, to 1e-6 (float32 inside PyBullet's link states)."""
    reading, truth = world.reset()
    for _ in range(300):
        reading, truth = world.step(_pd(world, reading))
    d = world.description
    model = pin.buildModelFromUrdf(str(d.urdf_path), pin.JointModelFreeFlyer())
    data = model.createData()
    q = pin.neutral(model)
    v = np.zeros(model.nv)
    q[:3] = truth.base_position_in_world
    q[3:7] = truth.base_orientation_in_world
    rot = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    v[:3] = rot.T @ truth.base_linear_velocity_in_world  # pinocchio: local frame
    v[3:6] = rot.T @ truth.base_angular_velocity_in_world
    for k, name in enumerate(d.joint_names):
        joint = model.joints[model.getJointId(name)]
        q[joint.idx_q] = truth.joint_positions[k]
        v[joint.idx_v] = truth.joint_velocities[k]
    pin.forwardKinematics(model, data, q, v)
    pin.updateFramePlacements(model, data)
    for i, frame in enumerate(d.foot_frames):
        placement = data.oMf[model.getFrameId(frame)]
        assert np.allclose(placement.translation, truth.feet[i].sole_position_in_world, atol=1e-6)
        vel = pin.getFrameVelocity(model, data, model.getFrameId(frame), pin.LOCAL_WORLD_ALIGNED)
        assert np.allclose(vel.linear, truth.feet[i].sole_velocity_in_world, atol=1e-6)
    com = pin.centerOfMass(model, data, q, v)
    assert np.allclose(com, truth.com_position_in_world, atol=1e-6)
    assert np.allclose(data.vcom[0], truth.com_velocity_in_world, atol=1e-6)


def test_imu_reads_gravity_and_contact_sums_to_weight(world: World) -> None:
    reading, truth = world.reset()
    for _ in range(500):
        reading, truth = world.step(_pd(world, reading))
    tilt_gravity = np.linalg.norm(reading.imu_specific_force_in_imu)
    assert tilt_gravity == pytest.approx(G, abs=0.05)  # m/s^2: standing nearly still
    total = truth.feet[0].normal_force + truth.feet[1].normal_force
    assert total == pytest.approx(world.description.total_mass * G, rel=0.01)
    for foot in truth.feet:
        assert foot.in_contact and foot.n_contact_points == 4  # box on box: the corners
        assert foot.mu == pytest.approx(0.8)
        assert foot.friction_limit == pytest.approx(0.8 * foot.normal_force)
        cop = foot.cop_in_world
        assert abs(cop[0] - foot.sole_position_in_world[0]) < 0.12  # inside the sole
        assert abs(cop[1] - foot.sole_position_in_world[1]) < 0.075


def test_torques_are_clipped_and_checked(world: World) -> None:
    world.reset()
    limits = np.array(world.description.torque_limits)
    reading, _ = world.step(np.full(12, 1e4))
    assert np.array_equal(reading.joint_torques_applied, limits)
    assert reading.joint_torques_clipped.all()
    reading, _ = world.step(0.5 * limits)
    assert not reading.joint_torques_clipped.any()
    with pytest.raises(TorqueInputError, match="12 finite numbers"):
        world.step(np.zeros(11))
    with pytest.raises(TorqueInputError, match="NaN"):
        world.step(np.full(12, math.nan))
    mine = np.zeros(12)
    world.step(mine)
    mine[0] = 1.0  # the caller's array is not frozen into the reading
    with pytest.raises(UnknownLinkError, match="left_foot_link"):
        world.apply_force([1.0, 0.0, 0.0], link="left_toe")


def test_fall_is_flagged() -> None:
    with World(RobotConfig(), FloorConfig(), IDEAL, SimConfig(), seed=0) as w:
        w.reset()
        truth: GroundTruth | None = None
        for _ in range(3000):  # limp: zero torque, it collapses
            _, truth = w.step(np.zeros(12))
            if truth.fallen:
                break
        assert truth is not None and truth.fallen
        assert (
            truth.trunk_height < w.sim_config.fall_min_trunk_height
            or truth.trunk_tilt > w.sim_config.fall_max_tilt
        )
    with pytest.raises(WorldClosedError):
        w.step(np.zeros(12))


def test_foot_across_two_patches_gets_the_weighted_mu() -> None:
    """Two flush patches meet at x = 0.03 m, under both soles (which span x in [-0.12, 0.12]):
    the true mu is the normal-force-weighted mean over each foot's contact points."""
    floor = FloorConfig(
        patches=(
            PatchConfig(x_min=-1.0, x_max=0.03, y_min=-1.0, y_max=1.0, mu=0.2),
            PatchConfig(x_min=0.03, x_max=1.0, y_min=-1.0, y_max=1.0, mu=0.6),
        )
    )
    with World(RobotConfig(), floor, IDEAL, SimConfig(), seed=0) as w:
        reading, truth = w.reset()
        for _ in range(300):
            reading, truth = w.step(_pd(w, reading))
        assert w.floor.mu_at(0.0, 0.0) == 0.2 and w.floor.mu_at(0.05, 0.0) == 0.6
        feet_links = {w.link_index(n): i for i, n in enumerate(w.description.foot_links)}
        sums = np.zeros((2, 2))  # per foot: sum N, sum N mu
        bodies: list[set[int]] = [set(), set()]
        for cp in pb.getContactPoints(physicsClientId=w.client):
            robot_a = cp[1] == w.body
            link = cp[3] if robot_a else cp[4]
            other = cp[2] if robot_a else cp[1]
            point = cp[5] if robot_a else cp[6]
            i = feet_links[link]
            # Each contact point lies on the box it touches.
            assert (
                w.floor.mu_at(point[0], point[1]) == w.floor.mu_by_body[other]
                or abs(point[0] - 0.03) < 1e-6
            )
            sums[i] += [cp[9], cp[9] * w.floor.mu_by_body[other]]
            bodies[i].add(other)
    for i in (0, 1):
        foot = truth.feet[i]
        assert len(bodies[i]) == 2  # touches both patches
        assert foot.n_contact_points == 8
        assert foot.mu == pytest.approx(sums[i, 1] / sums[i, 0], rel=1e-12)
        assert 0.2 < foot.mu < 0.6
        # The sole centre sits 3.5 mm past the seam, the load is near even: mu near 0.4.
        assert foot.mu == pytest.approx(0.4, abs=0.1)


def _run(seed: int, n: int = 300) -> list[tuple[SensorReading, GroundTruth]]:
    with World(RobotConfig(), FloorConfig(), SensorsConfig(), SimConfig(), seed=seed) as w:
        out = [w.reset()]
        reading = out[0][0]
        for _ in range(n):
            out.append(w.step(_pd(w, reading)))
            reading = out[-1][0]
    return out


def _arrays(pair: tuple[SensorReading, GroundTruth]) -> list[np.ndarray]:
    r, t = pair
    fields = [getattr(r, f) for f in r.__slots__]
    fields += [getattr(t, f) for f in t.__slots__ if f != "feet"]
    for foot in t.feet:
        fields += [getattr(foot, f) for f in foot.__slots__]
    return [np.asarray(v) for v in fields]


def test_same_seed_same_run_bit_for_bit() -> None:
    a, b = _run(3), _run(3)
    for x, y in zip(a, b, strict=True):
        for u, v in zip(_arrays(x), _arrays(y), strict=True):
            assert np.array_equal(u, v, equal_nan=True)


def test_different_seeds_differ_in_sensor_noise() -> None:
    a, b = _run(3, 5), _run(4, 5)
    assert not np.array_equal(a[1][0].ankle_wrench_in_foot, b[1][0].ankle_wrench_in_foot)
    # Same physics at the reset (the noise has not acted yet): the truth is identical.
    assert np.array_equal(a[0][1].com_position_in_world, b[0][1].com_position_in_world)


def test_emulation_reports_static_and_applied_mu() -> None:
    from slipwalk.sim.config import StaticFrictionConfig

    floor = FloorConfig(
        mu=0.4, static_friction=StaticFrictionConfig(enabled=True, static_ratio=1.5)
    )
    with World(RobotConfig(), floor, IDEAL, SimConfig(), seed=0) as w:
        reading, truth = w.reset()
        for _ in range(200):
            reading, truth = w.step(_pd(w, reading))
        foot_link = w.link_index(w.description.foot_links[0])
        for foot in truth.feet:
            assert foot.mu == pytest.approx(0.4)
            assert foot.mu_static == pytest.approx(0.6)
            # Standing still: the applied coefficient is (nearly) the static one.
            assert foot.mu_applied == pytest.approx(0.6, rel=1e-3)
        multiplier = pb.getDynamicsInfo(w.body, foot_link, physicsClientId=w.client)[1]
        assert multiplier == pytest.approx(1.5, rel=1e-3)


def test_sensor_faults_in_the_world() -> None:
    """Faults configured in [sensors] reach the readings: F/T dropouts at their rate, a stuck
    IMU accelerometer, a saturated foot accelerometer, a 250 Hz sole-force rate."""
    sensors = dataclasses.replace(
        SensorsConfig.ideal(),
        ankle_ft=ChannelConfig(faults=FaultConfig(dropout_probability=0.1)),
        imu_accelerometer=ChannelConfig(
            noise_std=(0.01,), faults=FaultConfig(stuck_start=0.1, stuck_duration=0.1)
        ),
        foot_accelerometer=ChannelConfig(faults=FaultConfig(saturation=(5.0,))),
        sole_force=ChannelConfig(rate=250.0),
    )
    with World(RobotConfig(), FloorConfig(), sensors, SimConfig(), seed=9) as w:
        reading, _ = w.reset()
        readings = [reading]
        for _ in range(1000):
            reading, _ = w.step(_pd(w, reading))
            readings.append(reading)
    ft = np.array([r.ankle_wrench_in_foot for r in readings])
    lost = np.isnan(ft).all(axis=2)
    assert np.array_equal(np.isnan(ft).any(axis=2), lost)
    # Binomial(2002, 0.1): sigma = 13.4; 5 sigma.
    assert abs(lost.sum() - 0.1 * lost.size) < 5 * math.sqrt(lost.size * 0.09)
    imu = np.array([r.imu_specific_force_in_imu for r in readings])
    assert np.all(imu[100:200] == imu[99])  # frozen from t = 0.1 s to 0.2 s
    assert not np.array_equal(imu[200], imu[99])
    foot = np.array([r.foot_specific_force_in_foot for r in readings])
    assert np.nanmax(np.abs(foot)) == 5.0  # +9.81 on z clipped at 5
    sole = np.array([r.sole_forces_in_foot for r in readings])
    for k in range(1, 1001):
        if k % 4:
            assert np.array_equal(sole[k], sole[k - k % 4])


def test_checkerboard_feet_on_different_cells() -> None:
    """The shipped checkerboard (0.4 m cells from x = 0.5 m, y = -1.2 m): standing at x = 0.7 m
    puts the left sole on a mu = 0.8 cell and the right sole on a mu = 0.2 cell."""
    path = Path(__file__).resolve().parents[1] / "configs" / "floors" / "checkerboard.toml"
    floor = from_mapping(
        FloorConfig, tomllib.loads(path.read_text())["floor"], prefix="floor.", fallback_source=""
    )
    with World(RobotConfig(), floor, IDEAL, SimConfig(), seed=0) as w:
        reading, truth = w.reset(base_xy=(0.7, 0.0))
        for _ in range(100):
            reading, truth = w.step(_pd(w, reading))
        left, right = truth.feet
        assert w.floor.mu_at(*left.cop_in_world[:2]) == 0.8
        assert w.floor.mu_at(*right.cop_in_world[:2]) == 0.2
        # Normal-force-weighted means of equal values: exact to rounding.
        assert left.mu == pytest.approx(0.8, rel=1e-12)
        assert right.mu == pytest.approx(0.2, rel=1e-12)
        assert left.friction_limit == pytest.approx(0.8 * left.normal_force)


def test_reset_at_a_position_and_heading(world: World) -> None:
    _, truth = world.reset(base_xy=(1.0, -0.5), yaw=0.6)
    x, y, z, w_ = truth.base_orientation_in_world
    assert 2.0 * math.atan2(z, w_) == pytest.approx(0.6, abs=1e-9) and abs(x) + abs(y) < 1e-12
    assert truth.base_position_in_world[:2] == pytest.approx([1.0, -0.5], abs=1e-12)
    for foot in truth.feet:
        assert abs(foot.sole_position_in_world[2]) < 1e-9
    world.reset()


@pytest.mark.parametrize("reuse_buffers", [False, True])
def test_readings_at_rest_leave_the_world_as_it_was(reuse_buffers: bool) -> None:
    """More readings of the reset state, from their own stream, change no later reading (nor
    the first, even when its arrays are the buffers the world reuses), and are new samples of
    the same state: the same truth, other noise."""
    sensors = dataclasses.replace(
        SensorsConfig(),
        joint_position=ChannelConfig(
            noise_std=(1e-3,), faults=FaultConfig(spike_probability=0.05, spike_magnitude=(0.5,))
        ),
    )

    def run(extra: int) -> tuple[list[list[np.ndarray]], list[SensorReading]]:
        with World(
            RobotConfig(), FloorConfig(), sensors, SimConfig(), seed=5, reuse_buffers=reuse_buffers
        ) as w:
            pair = w.reset()
            first = [np.array(a) for a in _arrays(pair)]
            at_rest = w.readings_at_rest(extra, seed=5) if extra else []
            arrays = [first, [np.array(a) for a in _arrays(pair)]]
            reading = pair[0]
            for _ in range(20):
                pair = w.step(_pd(w, reading))
                reading = pair[0]
                arrays.append([np.array(a) for a in _arrays(pair)])
            return arrays, at_rest

    plain, _ = run(0)
    confirmed, at_rest = run(3)
    for x, y in zip([plain[0], *plain[2:]], [confirmed[0], *confirmed[2:]], strict=True):
        for u, v in zip(x, y, strict=True):
            assert np.array_equal(u, v, equal_nan=True)
    for u, v in zip(confirmed[0], confirmed[1], strict=True):  # the first reading kept
        assert np.array_equal(u, v, equal_nan=True)
    first_q = confirmed[0][1]  # joint_positions: the second slot of SensorReading
    assert len(at_rest) == 3
    for r in at_rest:
        assert r.time == 0.0
        assert not np.array_equal(r.joint_positions, first_q)
        # The same state: every joint within a spike (0.5 rad) + 6 sigma of the first's.
        assert np.all(np.abs(r.joint_positions - first_q) < 1.0 + 6e-3)
    with World(RobotConfig(), FloorConfig(), IDEAL, SimConfig(), seed=0) as w:
        reading, _ = w.reset()
        w.step(_pd(w, reading))
        with pytest.raises(RuntimeError, match="before any step"):
            w.readings_at_rest(1, seed=0)
