"""The sole's torsion and its friction radius (slipwalk.estimation.torsion), and how the slip
predictor counts the friction a turning sole spends.

* The centre of pressure and the torsion about it against a wrench built from known parts.
* The corner radius against its definition written out (explicit corner loads), its known
  values, and against PyBullet: a box sole on the floor, loaded at several centres of
  pressure, starts to turn at mu F_N rho.
* The predictor's estimate on the ellipsoidal limit surface, with a fixed radius and with a
  radius per sample.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from slipwalk.core.errors import FieldError
from slipwalk.estimation.config import EstimatorConfig, FrictionPrior
from slipwalk.estimation.slip_predictor import FootSlipPredictor, predict_batch
from slipwalk.estimation.torsion import centre_of_pressure, corner_torsion_radius, sole_torsion

A, B = 0.12, 0.075  # half sizes of the SURALP-like sole (m)
# A prior far above the slides' coefficients: Step 5 (Eq. 58) can only lower F_c, so the
# estimate after a slide is the slide's own sample.
PRIOR = FrictionPrior(coulomb=0.8, static=0.8, stribeck=0.0, margin=0.02)


def test_sole_torsion_is_the_yaw_moment_about_the_centre_of_pressure() -> None:
    """A floor wrench made of a force f at a known point p of the sole plus a pure yaw
    couple tau, transported to a sensor h above the sole centre: sole_torsion gives tau back,
    whatever p and f (seeded)."""
    rng = np.random.default_rng(11)
    h = 0.124
    for _ in range(20):
        f = np.array([*rng.uniform(-80.0, 80.0, 2), rng.uniform(200.0, 1200.0)])
        p = np.array([*rng.uniform(-0.1, 0.1, 2), -h])  # relative to the sensor
        tau = rng.uniform(-10.0, 10.0)
        m = np.cross(p, f) + np.array([0.0, 0.0, tau])  # moment about the sensor
        assert sole_torsion(*f, *m, h) == pytest.approx(tau, abs=1e-9)
    assert math.isnan(sole_torsion(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, h))


def test_torsion_radius_counts_the_friction_a_turning_sole_spends() -> None:
    """A sole that slides while it turns on a mu = 0.1 floor: its force and torsion lie on the
    ellipsoidal limit surface (F_t / (mu F_N))^2 + (M_z / (mu F_N rho))^2 = 1, here with
    F_t = 0.06 F_N. The paper's estimate (forces only) is 0.06; with torsion_radius = rho it
    is mu."""
    mu, rho, fz = 0.1, 0.1, 800.0
    ft = 0.06 * fz
    tau = rho * math.sqrt((mu * fz) ** 2 - ft**2)
    estimates = {}
    for radius in (0.0, rho):
        cfg = EstimatorConfig(
            axes="norm",
            domain="coefficient",
            torsion_radius=radius,
            sample_period=0.001,
            coefficient=PRIOR,
        )
        p = FootSlipPredictor(cfg)
        for _ in range(50):
            p.update(5.0, 0.0, fz, 0.0, 0.0, mz=0.0)
        accel = 2.0
        p.update(ft + cfg.foot_mass * accel, 0.0, fz, accel, 0.0, mz=tau)
        estimates[radius] = p.axes[0].f_c
    assert estimates[0.0] == pytest.approx(0.06, rel=1e-9)
    assert estimates[rho] == pytest.approx(mu, rel=1e-9)
    with pytest.raises(FieldError, match="torsion_radius"):
        EstimatorConfig(axes="xy", torsion_radius=0.1)


def test_centre_of_pressure_is_where_the_force_acts() -> None:
    """A force f at the sole point p, measured h above the sole centre: the centre of pressure
    is p (seeded); NaN without a normal force."""
    rng = np.random.default_rng(3)
    h = 0.124
    for _ in range(20):
        f = np.array([*rng.uniform(-80.0, 80.0, 2), rng.uniform(200.0, 1200.0)])
        p = np.array([*rng.uniform(-0.1, 0.1, 2), -h])
        m = np.cross(p, f)
        assert centre_of_pressure(*f, m[0], m[1], h) == pytest.approx(tuple(p[:2]), abs=1e-12)
    assert all(math.isnan(v) for v in centre_of_pressure(1.0, 0.0, 0.0, 0.0, 0.0, h))


def _corner_loads(px: float, py: float) -> tuple[np.ndarray, np.ndarray]:
    """The bilinear corner loads (shares) and the corners, written out."""
    corners = np.array([[A, B], [A, -B], [-A, B], [-A, -B]])
    u, v = px / A, py / B
    shares = (
        np.array([(1 + u) * (1 + v), (1 + u) * (1 - v), (1 - u) * (1 + v), (1 - u) * (1 - v)]) / 4.0
    )
    return shares, corners


def test_corner_radius_is_the_load_weighted_distance_of_the_corners() -> None:
    """The corner loads are a distribution (non-negative, summing to 1) whose centre is the
    centre of pressure, and the radius is their weighted distance to it (seeded); a centre of
    pressure beyond the sole is clipped onto its edge."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        px, py = rng.uniform(-A, A), rng.uniform(-B, B)
        shares, corners = _corner_loads(px, py)
        assert shares.min() >= 0.0 and shares.sum() == pytest.approx(1.0)
        assert shares @ corners == pytest.approx([px, py], abs=1e-12)
        slow = float(shares @ np.linalg.norm(corners - [px, py], axis=1))
        assert corner_torsion_radius(px, py, A, B) == pytest.approx(slow, rel=1e-12)
    assert corner_torsion_radius(0.3, -0.2, A, B) == corner_torsion_radius(A, -B, A, B)
    assert corner_torsion_radius(0.0, 0.0, A, B) == pytest.approx(math.hypot(A, B))
    assert corner_torsion_radius(A, 0.0, A, B) == pytest.approx(B)  # middle of the toe edge
    assert corner_torsion_radius(0.0, -B, A, B) == pytest.approx(A)  # middle of a side
    assert corner_torsion_radius(A, B, A, B) == pytest.approx(0.0)
    assert math.isnan(corner_torsion_radius(math.nan, 0.0, A, B))
    with pytest.raises(ValueError, match="half sizes"):
        corner_torsion_radius(0.0, 0.0, 0.0, B)


@pytest.mark.parametrize("cop", [(0.0, 0.0), (0.08, 0.0), (0.115, 0.0), (0.0, -0.06)])
def test_a_box_sole_in_pybullet_starts_to_turn_at_mu_n_rho(cop: tuple[float, float]) -> None:
    """A 50 kg box with the sole's size on a mu = 0.3 floor, its centre of mass above the
    centre of pressure ``cop``, under a yaw torque that rises by 10 N m/s: it turns (yaw rate
    over 0.05 rad/s) at mu F_N rho with rho = corner_torsion_radius(cop), within 12 %
    (PyBullet splits the load over its four corner contacts by its own solver, not
    bilinearly)."""
    mu, mass = 0.3, 50.0
    cid = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0.0, 0.0, -9.81, physicsClientId=cid)
        pb.setTimeStep(0.001, physicsClientId=cid)
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid)
        ground = pb.createMultiBody(0.0, plane, physicsClientId=cid)
        box = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[A, B, 0.015], physicsClientId=cid)
        body = pb.createMultiBody(
            mass,
            box,
            basePosition=[0.0, 0.0, 0.0151],
            baseInertialFramePosition=[cop[0], cop[1], 0.0],
            physicsClientId=cid,
        )
        # PyBullet multiplies the two bodies' coefficients: the floor's is the pair's.
        pb.changeDynamics(ground, -1, lateralFriction=mu, physicsClientId=cid)
        pb.changeDynamics(body, -1, lateralFriction=1.0, physicsClientId=cid)
        for _ in range(300):
            pb.stepSimulation(physicsClientId=cid)
        torque_at_turn = math.nan
        for k in range(4000):
            torque = 0.01 * k
            pb.applyExternalTorque(body, -1, [0, 0, torque], pb.WORLD_FRAME, physicsClientId=cid)
            pb.stepSimulation(physicsClientId=cid)
            if abs(pb.getBaseVelocity(body, physicsClientId=cid)[1][2]) > 0.05:
                torque_at_turn = torque
                break
    finally:
        pb.disconnect(cid)
    expected = mu * mass * 9.81 * corner_torsion_radius(*cop, A, B)
    assert torque_at_turn == pytest.approx(expected, rel=0.12)


def _slide_estimate(cfg: EstimatorConfig, ft: float, fz: float, tau: float, rho: float) -> float:
    p = FootSlipPredictor(cfg)
    for _ in range(50):
        p.update(5.0, 0.0, fz, 0.0, 0.0, mz=0.0)
    accel = 2.0
    p.update(ft + cfg.foot_mass * accel, 0.0, fz, accel, 0.0, mz=tau, rho=rho)
    return p.axes[0].f_c


def test_a_radius_per_sample_counts_the_torsion_on_that_sample_s_limit_surface() -> None:
    """A slide on the ellipsoidal limit surface of a sole whose radius is rho at that sample:
    with torsion_radius_model = "sole_corners" and rho given, the estimate is mu; a rho below
    torsion_radius is floored at it; without a rho the predictor takes torsion_radius; and
    predict_batch takes a rho column to the same numbers."""
    mu, fz = 0.1, 800.0
    ft = 0.06 * fz
    cfg = EstimatorConfig(
        axes="norm",
        domain="coefficient",
        torsion_radius=0.04,
        torsion_radius_model="sole_corners",
        sample_period=0.001,
        coefficient=PRIOR,
    )
    for rho in (0.06, 0.12):
        tau = rho * math.sqrt((mu * fz) ** 2 - ft**2)
        assert _slide_estimate(cfg, ft, fz, tau, rho) == pytest.approx(mu, rel=1e-9)
        # a rho under the floor: the floor's radius
        expected = math.hypot(ft, tau / 0.04) / fz
        assert _slide_estimate(cfg, ft, fz, tau, 0.02) == pytest.approx(expected, rel=1e-9)
        assert _slide_estimate(cfg, ft, fz, tau, math.nan) == pytest.approx(expected, rel=1e-9)
        n = 51
        signals = {
            "fx": [5.0] * 50 + [ft + cfg.foot_mass * 2.0],
            "fy": [0.0] * n,
            "fz": [fz] * n,
            "ax": [0.0] * 50 + [2.0],
            "ay": [0.0] * n,
            "mz": [0.0] * 50 + [tau],
            "rho": [math.nan] * 50 + [rho],
        }
        assert predict_batch(cfg, signals).f_c[-1, 0] == pytest.approx(mu, rel=1e-9)
    with pytest.raises(FieldError, match="torsion_radius"):
        EstimatorConfig(axes="norm", torsion_radius_model="sole_corners")
