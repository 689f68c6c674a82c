"""Closed-loop tests in torque control: the biped stands 5 s, its ankle sensors agree with the
ground-truth contact wrench; pushed sideways on a mu = 0.1 patch its feet slide at
|F_t| / F_N = 0.1; Talos stands in the same world through the same interfaces.

The controller is written here, on purpose outside ``sim``: joint PD around the standing
pose plus gravity compensation from pinocchio, with the robot's weight shared equally by the
two soles (tau = g(q) - J_L^T f - J_R^T f, f = (0, 0, m g / 2), base assumed level). It reads
only the :class:`~slipwalk.sim.readings.SensorReading`.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from slipwalk.core.errors import InputFileError
from slipwalk.sim.config import (
    FloorConfig,
    PatchConfig,
    RobotConfig,
    SensorsConfig,
    SimConfig,
)
from slipwalk.sim.readings import SensorReading
from slipwalk.sim.robot import RobotDescription
from slipwalk.sim.world import World

G = 9.81
# The biped's joint PD, per leg joint (hip yaw, roll, pitch, knee, ankle pitch, roll). The
# damping is what the explicit torque update allows (kd dt / I < 2 with I the inertia a joint
# moves when its foot slides: ~0.035 kg m^2 for the leg about the hip yaw axis), and enough to
# damp the ankle sway that the sensor noise excites.
KP = 1500.0  # N m / rad
KD = np.tile([20.0, 100.0, 100.0, 100.0, 60.0, 30.0], 2)  # N m s / rad


class StandController:
    """Joint PD plus gravity compensation with the weight shared by the two soles."""

    def __init__(self, d: RobotDescription, kp: np.ndarray | float, kd: np.ndarray | float) -> None:
        self.model = pin.buildModelFromUrdf(str(d.urdf_path), pin.JointModelFreeFlyer())
        self.data = self.model.createData()
        m = self.model
        self.iq = np.array([m.joints[m.getJointId(n)].idx_q for n in d.joint_names])
        self.iv = np.array([m.joints[m.getJointId(n)].idx_v for n in d.joint_names])
        self.feet = [m.getFrameId(f) for f in d.foot_frames]
        self.q0 = np.array(d.standing_joint_positions)
        self.kp, self.kd = kp, kd
        self.half_weight = np.array([0.0, 0.0, 0.5 * d.total_mass * G])

    def __call__(self, r: SensorReading) -> np.ndarray:
        m, data = self.model, self.data
        q = pin.neutral(m)
        q[self.iq] = r.joint_positions
        pin.computeJointJacobians(m, data, q)
        pin.updateFramePlacements(m, data)
        tau = pin.computeGeneralizedGravity(m, data, q).copy()
        for fid in self.feet:
            jac = pin.getFrameJacobian(m, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3]
            tau -= jac.T @ self.half_weight
        return tau[self.iv] + self.kp * (self.q0 - r.joint_positions) - self.kd * r.joint_velocities


def _expected_ankle_wrench(world: World, truth_foot: object, i: int) -> np.ndarray:
    """What a still foot's ankle sensor should read: contact wrench minus the foot's weight,
    moved to the ankle and expressed in the foot frame (slipwalk.sim.readings sign convention)."""
    import pybullet as pb

    d = world.description
    f = truth_foot
    sole = pb.getLinkState(
        world.body, world.link_index(d.foot_frames[i]), physicsClientId=world.client
    )
    foot = pb.getLinkState(
        world.body, world.link_index(d.foot_links[i]), physicsClientId=world.client
    )
    r_sole = np.array(pb.getMatrixFromQuaternion(sole[5])).reshape(3, 3)
    p_sole = np.asarray(sole[4])
    p_ankle = np.asarray(foot[4])
    p_com = np.asarray(foot[0])
    weight = np.array([0.0, 0.0, -d.foot_masses[i] * G])
    force = f.force_in_world + weight  # type: ignore[attr-defined]
    moment = (
        f.moment_in_world  # type: ignore[attr-defined]
        + np.cross(p_sole - p_ankle, f.force_in_world)  # type: ignore[attr-defined]
        + np.cross(p_com - p_ankle, weight)
    )
    return np.concatenate([r_sole.T @ force, r_sole.T @ moment])


def test_biped_stands_five_seconds_and_ankle_sensor_matches_truth() -> None:
    sensors = SensorsConfig()  # realistic noise: F/T std 1, 1, 1.5 N and 0.05, 0.05, 0.02 N m
    with World(RobotConfig(), FloorConfig(), sensors, SimConfig(), seed=11) as world:
        ctl = StandController(world.description, KP, KD)
        reading, truth = world.reset()
        h0 = truth.trunk_height
        errors = []
        com = []
        for k in range(5000):
            reading, truth = world.step(ctl(reading))
            assert not truth.fallen, f"fell at t = {truth.time:.3f} s"
            assert not truth.other_contact
            com.append(truth.com_position_in_world)
            if k >= 500 and k % 10 == 0:  # after 0.5 s of settling, every 10 ms
                for i in (0, 1):
                    assert truth.feet[i].in_contact
                    expected = _expected_ankle_wrench(world, truth.feet[i], i)
                    errors.append(reading.ankle_wrench_in_foot[i] - expected)
        assert abs(truth.trunk_height - h0) < 0.02  # m: it does not sink
        # At rest: the CoM moves < 1 cm after settling and < 1 mm over the last second
        # (the sensor noise fed back through the PD keeps a sub-millimetre sway).
        com_arr = np.array(com)
        assert np.abs(com_arr[500:] - com_arr[500]).max() < 0.01
        assert np.ptp(com_arr[4000:], axis=0).max() < 1e-3
    err = np.array(errors)
    std = np.array(sensors.ankle_ft.noise_std)
    # Per sample: the sensor noise (6 sigma) plus what a still foot's inertia and the
    # solver leave, measured below 0.3 N and 0.02 N m with ideal sensors.
    assert np.all(np.abs(err) < 6 * std + np.array([0.5] * 3 + [0.05] * 3)), np.abs(err).max(0)
    # On average over 450 samples per foot: noise / sqrt(n) ~ 0.07 N; bound 0.3 N, 0.02 N m.
    assert np.all(np.abs(err.mean(axis=0)) < np.array([0.3] * 3 + [0.02] * 3)), err.mean(0)


def test_ankle_sensor_is_exact_with_ideal_sensors() -> None:
    ideal = SensorsConfig.ideal()
    with World(RobotConfig(), FloorConfig(), ideal, SimConfig(), seed=0) as world:
        ctl = StandController(world.description, KP, KD)
        reading, truth = world.reset()
        worst = np.zeros(6)
        for k in range(1500):
            reading, truth = world.step(ctl(reading))
            if k >= 500:
                for i in (0, 1):
                    e = reading.ankle_wrench_in_foot[i] - _expected_ankle_wrench(
                        world, truth.feet[i], i
                    )
                    worst = np.maximum(worst, np.abs(e))
                    # Sole points add up to the contact force (foot frame = world at rest).
                    total = reading.sole_forces_in_foot[i].sum(axis=0)
                    assert np.allclose(total[2], truth.feet[i].normal_force, rtol=1e-3)
    # A standing foot is still up to the PD's residual motion: 0.3 N, 0.02 N m (PyBullet's
    # joint reaction and contact forces come from the same solver pass).
    assert np.all(worst < np.array([0.3] * 3 + [0.02] * 3)), worst


def test_feet_slide_at_the_patch_coefficient_when_pushed_sideways() -> None:
    """Robot on a mu = 0.1 patch, pushed along +y at the trunk's CoM by a force rising at
    0.05 m g per second: each foot starts sliding (sole speed > 5 mm/s) when its true
    |F_t| / F_N is 0.10 +- 0.01; the ankle sensor shows the same ratio and the foot
    accelerometer's lateral signal grows once the foot slides."""
    floor = FloorConfig(
        patches=(PatchConfig(x_min=-1.0, x_max=1.0, y_min=-1.0, y_max=1.0, mu=0.1),)
    )
    with World(RobotConfig(), floor, SensorsConfig(), SimConfig(), seed=5) as world:
        d = world.description
        ctl = StandController(d, KP, KD)
        reading, truth = world.reset()
        for _ in range(300):
            reading, truth = world.step(ctl(reading))
        mg = d.total_mass * G
        n = 3000
        ratio_true = np.zeros((n, 2))
        ratio_sensor = np.zeros((n, 2))
        speed = np.zeros((n, 2))
        acc_y = np.zeros((n, 2))
        for k in range(n):
            world.apply_force([0.0, 0.05 * mg * k * 1e-3, 0.0])
            reading, truth = world.step(ctl(reading))
            assert not truth.fallen
            for i in (0, 1):
                foot = truth.feet[i]
                assert foot.mu == pytest.approx(0.1, abs=1e-12)
                ratio_true[k, i] = foot.friction_ratio
                speed[k, i] = foot.sliding_speed
                w = reading.ankle_wrench_in_foot[i]
                ratio_sensor[k, i] = math.hypot(w[0], w[1]) / (w[2] + d.foot_masses[i] * G)
                acc_y[k, i] = reading.foot_specific_force_in_foot[i, 1]
    for i in (0, 1):
        onset = int(np.argmax(speed[:, i] > 0.005))
        assert onset > 0, "the foot never slid"
        # Coulomb: the foot slides at mu; PyBullet's solver keeps the cone within 1e-3.
        assert ratio_true[onset, i] == pytest.approx(0.10, abs=0.01)
        assert np.nanmax(ratio_true[:, i]) < 0.101
        assert np.all(speed[: max(0, onset - 200), i] < 0.005)
        # The ankle sensor (foot weight added back): 0.10 +- 0.015 (noise ~1 N on 250-900 N,
        # plus the foot's inertia m_f a, a < 1 m/s^2).
        assert ratio_sensor[onset, i] == pytest.approx(0.10, abs=0.015)
        # The foot accelerometer: its lateral rms grows from the noise floor (0.05 m/s^2)
        # to several times it in the 300 ms after the onset (the sliding contact chatters).
        before = acc_y[max(0, onset - 600) : onset - 300, i]
        after = acc_y[onset : onset + 300, i]
        rms = float(np.sqrt(np.mean((after - before.mean()) ** 2)))
        assert rms > 3 * before.std(), (rms, before.std())


def _talos_config() -> RobotConfig:
    from slipwalk.sim.bench import robot_config

    return robot_config("talos")  # configs/robots/talos.toml


def test_talos_stands() -> None:
    """Talos (32 joints, feet whose principal axes are not the link axes) through the same
    World, description and sensor conventions; ideal sensors, to check the F/T conversion."""
    try:
        config = _talos_config()
        world = World(config, FloorConfig(), SensorsConfig.ideal(), SimConfig(), seed=2)
    except InputFileError as exc:
        pytest.skip(f"example-robot-data not installed ({exc})")
    with world:
        d = world.description
        assert d.n_joints == 32 and d.foot_frames == ("left_foot", "right_foot")
        assert d.ankle_joints == ("leg_left_6_joint", "leg_right_6_joint")
        limits = np.array(d.torque_limits)
        kp = np.clip(10.0 * limits, 50.0, 3000.0)  # N m / rad, stiffer on the strong joints
        ctl = StandController(d, kp, kp / 40.0)
        reading, truth = world.reset()
        fn_true = []
        com = []
        worst = np.zeros(6)
        for k in range(2000):
            reading, truth = world.step(ctl(reading))
            assert not truth.fallen
            assert not reading.joint_torques_clipped.any()
            com.append(truth.com_position_in_world)
            if k >= 1500:
                assert truth.feet[0].in_contact and truth.feet[1].in_contact
                assert not truth.other_contact
                fn_true.append([f.normal_force for f in truth.feet])
                for i in (0, 1):
                    e = reading.ankle_wrench_in_foot[i] - _expected_ankle_wrench(
                        world, truth.feet[i], i
                    )
                    worst = np.maximum(worst, np.abs(e))
    # The PD leaves a vertical vibration of +-15 N on 886 N: the 0.5 s average carries it.
    assert np.mean(fn_true, axis=0).sum() == pytest.approx(d.total_mass * G, rel=0.005)
    # Ankle sensor vs contact wrench: measured 0.1 N and 0.006 N m (foot inertia while the
    # PD vibrates; the weight of the 11 g sole frames is counted at the foot's CoM).
    assert np.all(worst < np.array([0.5] * 3 + [0.03] * 3)), worst
    com_arr = np.array(com)
    assert np.abs(com_arr[500:] - com_arr[500]).max() < 0.01  # m: it stays put
