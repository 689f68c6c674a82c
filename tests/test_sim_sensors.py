"""Sensor models: rate, noise, bias and faults appear as configured; fast paths agree with the
reference implementations."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from slipwalk.core.errors import FieldError
from slipwalk.sim import vec3
from slipwalk.sim.config import ChannelConfig, FaultConfig, SensorsConfig
from slipwalk.sim.sensor_bank import ChannelSpec, SensorBank
from slipwalk.sim.sensors import SensorSuite, ankle_wrench_from_reaction, sole_point_weights

DT = 0.001


def _bank(config: ChannelConfig, groups: int = 2, dim: int = 3, seed: int = 0) -> SensorBank:
    return SensorBank([ChannelSpec("c", config, groups, dim)], DT, np.random.default_rng(seed))


def _run(bank: SensorBank, true: npt.NDArray[np.float64], n: int) -> np.ndarray:
    return np.array([bank.measure(k, k * DT, [true])[0] for k in range(n)])


def test_ideal_channel_is_exact() -> None:
    true = np.array([[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]])
    out = _run(_bank(ChannelConfig()), true, 10)
    assert np.array_equal(out, np.broadcast_to(true, out.shape))
    reading = _bank(ChannelConfig()).measure(0, 0.0, [true])[0]
    with pytest.raises(ValueError):
        reading[0, 0] = 1.0


def test_noise_and_bias_statistics() -> None:
    cfg = ChannelConfig(noise_std=(0.5, 1.0, 2.0), bias=(1.0, -1.0, 0.0))
    n = 20000
    out = _run(_bank(cfg), np.zeros((2, 3)), n).reshape(n, 2, 3)
    # With n = 20000 samples per axis the mean is within 5 sigma / sqrt(n), the std within 3 %.
    for axis, (std, bias) in enumerate(zip(cfg.noise_std, cfg.bias, strict=True)):
        values = out[:, :, axis]
        assert abs(values.mean() - bias) < 5 * std / math.sqrt(2 * n)
        assert values.std() == pytest.approx(std, rel=0.03)


def test_rate_holds_between_samples() -> None:
    cfg = ChannelConfig(rate=250.0, noise_std=(1.0,))
    out = _run(_bank(cfg), np.zeros((2, 3)), 40)
    for k in range(40):
        assert np.array_equal(out[k], out[k - k % 4])  # a new sample every 4 ms
    assert not np.array_equal(out[0], out[4])


def test_dropout_rate() -> None:
    cfg = ChannelConfig(faults=FaultConfig(dropout_probability=0.05))
    n = 20000
    out = _run(_bank(cfg), np.ones((2, 3)), n)
    lost = np.isnan(out).all(axis=2)  # a dropout loses every axis of its group
    assert np.array_equal(np.isnan(out).any(axis=2), lost)
    # Binomial(40000, 0.05): sigma = 44 losses; 5 sigma.
    assert abs(lost.sum() - 0.05 * 2 * n) < 5 * math.sqrt(2 * n * 0.05 * 0.95)
    assert np.all(out[~lost] == 1.0)


def test_spikes_rate_and_size() -> None:
    cfg = ChannelConfig(faults=FaultConfig(spike_probability=0.01, spike_magnitude=(50.0,)))
    n = 20000
    out = _run(_bank(cfg), np.zeros((2, 3)), n)
    spikes = out[out != 0.0]
    assert set(np.abs(spikes)) == {50.0}
    expected = 0.01 * out.size
    assert abs(spikes.size - expected) < 5 * math.sqrt(expected)
    assert abs((spikes > 0).mean() - 0.5) < 0.05  # random signs


def test_saturation() -> None:
    cfg = ChannelConfig(faults=FaultConfig(saturation=(10.0, 0.0, 5.0)))
    true = np.array([[20.0, 1e6, -30.0], [3.0, -1e6, 4.0]])
    out = _bank(cfg).measure(0, 0.0, [true])[0]
    assert np.array_equal(out, [[10.0, 1e6, -5.0], [3.0, -1e6, 4.0]])


def test_stuck_value() -> None:
    cfg = ChannelConfig(
        noise_std=(1.0,), faults=FaultConfig(stuck_start=0.01, stuck_duration=0.005)
    )
    bank = _bank(cfg)
    out = np.array([bank.measure(k, k * DT, [np.full((2, 3), float(k))])[0] for k in range(30)])
    frozen = out[9]  # the last sample before t = 10 ms
    for k in range(10, 15):
        assert np.array_equal(out[k], frozen)
    assert not np.array_equal(out[15], frozen)
    assert abs(out[20] - 20.0).max() < 6.0  # live again (noise std 1)


def test_a_dead_sensor_reads_nan_and_leaves_the_rest_as_it_was() -> None:
    """The right sensor (row 1) dead: NaN at every sample; the left one reads what it reads
    without the fault, bit for bit (a dead sensor draws no random number)."""
    live = ChannelConfig(noise_std=(1.0,), faults=FaultConfig(dropout_probability=0.1))
    dead = ChannelConfig(
        noise_std=(1.0,), faults=FaultConfig(dropout_probability=0.1, dead_sensors=(1,))
    )
    true = np.ones((2, 3))
    a, b = _run(_bank(live, seed=3), true, 500), _run(_bank(dead, seed=3), true, 500)
    assert np.isnan(b[:, 1]).all()
    assert np.array_equal(a[:, 0], b[:, 0], equal_nan=True)


def test_dead_sensors_name_existing_sensors() -> None:
    with pytest.raises(FieldError, match="dead_sensors"):
        SensorsConfig(ankle_ft=ChannelConfig(faults=FaultConfig(dead_sensors=(2,))))
    with pytest.raises(FieldError, match="dead_sensors"):
        SensorsConfig(imu_gyro=ChannelConfig(faults=FaultConfig(dead_sensors=(1,))))


def test_same_seed_same_readings() -> None:
    cfg = ChannelConfig(noise_std=(1.0,), faults=FaultConfig(dropout_probability=0.1))
    a = _run(_bank(cfg, seed=3), np.zeros((2, 3)), 200)
    b = _run(_bank(cfg, seed=3), np.zeros((2, 3)), 200)
    c = _run(_bank(cfg, seed=4), np.zeros((2, 3)), 200)
    assert np.array_equal(a, b, equal_nan=True)
    assert not np.array_equal(a, c, equal_nan=True)


def test_suite_channel_shapes() -> None:
    suite = SensorSuite(SensorsConfig(), 12, (0.24, 0.15), DT, np.random.default_rng(0))
    z = np.zeros
    r = suite.read(
        0,
        0.0,
        z(12),
        z(12),
        z(3),
        z(3),
        z((2, 6)),
        z((2, 3)),
        z((2, 4, 3)),
        z(12),
        z(12, dtype=bool),
    )
    assert r.joint_positions.shape == (12,)
    assert r.ankle_wrench_in_foot.shape == (2, 6)
    assert r.sole_forces_in_foot.shape == (2, 4, 3)
    assert np.allclose(
        suite.sole_points_in_foot, [[0.12, 0.075], [0.12, -0.075], [-0.12, 0.075], [-0.12, -0.075]]
    )


# ---- physical models --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "points",
    [
        [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)],
        [(-1.0, -1.0), (1.0, 1.0), (-1.0, 1.0), (1.0, -1.0)],
        [(0.5, 0.0), (-0.5, 0.5), (-0.5, -0.5)],
    ],
    ids=["corners", "corners-shuffled", "three-points"],
)
def test_sole_forces_fast_path_matches_reference(points: list[tuple[float, float]]) -> None:
    cfg = SensorsConfig(sole_points=tuple(points))
    suite = SensorSuite(cfg, 12, (0.24, 0.15), DT, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for k in range(1, 7):
        xy = np.column_stack([rng.uniform(-0.15, 0.15, k), rng.uniform(-0.1, 0.1, k)])
        f = rng.normal(size=(k, 3))
        ref = suite.sole_forces(xy, f)
        fast = np.array(
            suite.sole_forces_from_contacts([(*p, *q) for p, q in zip(xy, f, strict=True)])
        ).reshape(-1, 3)
        assert np.allclose(fast, ref, atol=1e-12)
        assert np.allclose(ref.sum(axis=0), f.sum(axis=0), atol=1e-12)  # force kept


def test_bilinear_weights_keep_the_moment() -> None:
    pts = np.array([[0.12, 0.075], [0.12, -0.075], [-0.12, 0.075], [-0.12, -0.075]])
    c = np.array([[0.05, -0.02], [-0.1, 0.07]])
    w = sole_point_weights(pts, c)
    assert np.allclose(w.sum(axis=1), 1.0)
    assert np.allclose(w @ pts, c)  # inside the rectangle the centre of load is kept


def test_ankle_wrench_conversion() -> None:
    """A foot at rest, rotated: the reading is the contact wrench minus the weight at the ankle."""
    rng = np.random.default_rng(2)
    from scipy.spatial.transform import Rotation

    r_foot = Rotation.from_euler("xyz", [0.1, -0.2, 0.7]).as_matrix()
    r_inertial = r_foot @ Rotation.from_euler("z", 0.4).as_matrix()  # principal axes differ
    ankle = np.array([0.3, 0.1, 0.2])
    com = ankle + r_foot @ np.array([0.01, 0.0, -0.06])
    f_contact, p_contact = rng.normal(size=3) * 100, rng.normal(size=3)
    m_f, g = 2.0, np.array([0.0, 0.0, -9.81])
    # Leg on foot balances the contact and the weight (foot at rest): about the CoM.
    f_leg = -(f_contact + m_f * g)
    m_leg_com = -np.cross(p_contact - com, f_contact)
    reaction = np.concatenate([r_inertial.T @ f_leg, r_inertial.T @ m_leg_com])
    out = ankle_wrench_from_reaction(reaction, r_inertial, com, ankle, r_foot)
    expected_f = f_contact + m_f * g
    expected_m = np.cross(p_contact - ankle, f_contact) + np.cross(com - ankle, m_f * g)
    assert np.allclose(out[:3], r_foot.T @ expected_f, atol=1e-9)
    assert np.allclose(out[3:], r_foot.T @ expected_m, atol=1e-9)


def test_vec3_matches_numpy() -> None:
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=3), rng.normal(size=3)
    r1, r2 = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))

    def t(x: np.ndarray) -> Any:
        return tuple(float(v) for v in x)

    assert np.allclose(vec3.cross(t(a), t(b)), np.cross(a, b))
    assert np.allclose(vec3.m_v(t(r1.ravel()), t(a)), r1 @ a)
    assert np.allclose(vec3.mt_v(t(r1.ravel()), t(a)), r1.T @ a)
    assert np.allclose(vec3.mat_mul(t(r1.ravel()), t(r2.ravel())), (r1 @ r2).ravel())
    assert np.allclose(vec3.mat_t(t(r1.ravel())), r1.T.ravel())
    assert np.allclose(vec3.add(t(a), t(b)), a + b)
    assert np.allclose(vec3.sub(t(a), t(b)), a - b)
    assert np.allclose(vec3.scale(2.0, t(a)), 2 * a)
    assert np.allclose(
        vec3.point_velocity(t(a), t(b), t(r1[0]), t(r2[0])), a + np.cross(b, r1[0] - r2[0])
    )
