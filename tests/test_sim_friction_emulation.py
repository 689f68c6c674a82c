"""Static/kinetic friction emulation: a box pushed by a slowly rising force breaks away at
mu_s and slides at mu_c; without the emulation PyBullet's plain Coulomb gives one mu."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from slipwalk.sim.config import FloorConfig, StaticFrictionConfig
from slipwalk.sim.floor import build_floor, set_lateral_friction
from slipwalk.sim.friction_emulation import StaticFrictionEmulation

DT = 0.001
MASS = 10.0  # kg
G = 9.81


def _contact_force_on(cid: int, box: int) -> np.ndarray:
    """Total contact force on ``box`` (N), from the unfiltered contact list (engine order:
    the force on body A is N n + f1 d1 + f2 d2, see slipwalk.sim.world)."""
    f = np.zeros(3)
    for cp in pb.getContactPoints(physicsClientId=cid):
        s = 1.0 if cp[1] == box else -1.0
        f += s * (cp[9] * np.array(cp[7]) + cp[10] * np.array(cp[11]) + cp[12] * np.array(cp[13]))
    return f


def _push_box(mu_c: float, emulation: StaticFrictionEmulation) -> dict[str, float]:
    """Push a 10 kg box (the foot's 0.24 x 0.15 m sole) along +x at its CoM height with a
    force rising from 0 to mu_s m g in 1.5 s. Returns the largest friction ratio while it
    sticks (the break-away coefficient), the push ratio at which it starts to move, and the
    mean friction ratio once it slides faster than 20 v_s."""
    mu_s = emulation.static_coefficient(mu_c)
    cid = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0.0, 0.0, -G, physicsClientId=cid)
        pb.setPhysicsEngineParameter(fixedTimeStep=DT, numSolverIterations=50, physicsClientId=cid)
        build_floor(cid, FloorConfig(mu=mu_c))
        col = pb.createCollisionShape(
            pb.GEOM_BOX, halfExtents=[0.12, 0.075, 0.025], physicsClientId=cid
        )
        box = pb.createMultiBody(MASS, col, basePosition=[0.0, 0.0, 0.025], physicsClientId=cid)
        pb.changeDynamics(box, -1, linearDamping=0.0, physicsClientId=cid)
        pb.changeDynamics(box, -1, angularDamping=0.0, physicsClientId=cid)
        set_lateral_friction(cid, box, -1, 1.0)
        for _ in range(200):
            pb.stepSimulation(physicsClientId=cid)
        weight = MASS * G
        speed = 0.0
        peak = 0.0
        start = math.nan
        sliding: list[float] = []
        for k in range(3000):
            push = mu_s * weight * k * DT / 1.5
            emulation.apply(cid, box, -1, speed)
            pb.applyExternalForce(
                box, -1, [push, 0.0, 0.0], [0.0, 0.0, 0.025], pb.WORLD_FRAME, physicsClientId=cid
            )
            pb.stepSimulation(physicsClientId=cid)
            v, _ = pb.getBaseVelocity(box, physicsClientId=cid)
            speed = math.hypot(v[0], v[1])
            f = _contact_force_on(cid, box)
            ratio = math.hypot(f[0], f[1]) / f[2]
            if speed < 1e-4:  # sticking (PyBullet's stiction creeps below 0.1 mm/s)
                peak = max(peak, ratio)
            elif math.isnan(start):
                start = push / weight
            if speed > 20 * emulation.config.stribeck_velocity:
                assert f[0] < 0.0  # friction opposes the motion
                sliding.append(ratio)
                if len(sliding) >= 200:
                    break
    finally:
        pb.disconnect(physicsClientId=cid)
    assert sliding, "the box never slid"
    return {"peak": peak, "start": start, "sliding": float(np.mean(sliding))}


@pytest.mark.parametrize("mu_c", [0.1, 0.3, 0.6])
def test_box_breaks_away_at_mu_s_and_slides_at_mu_c(mu_c: float) -> None:
    cfg = StaticFrictionConfig(enabled=True, static_ratio=1.5, stribeck_velocity=0.01)
    out = _push_box(mu_c, StaticFrictionEmulation(cfg))
    mu_s = 1.5 * mu_c
    # Sticking, friction reaches mu_s and the box starts moving at a push of mu_s m g, within
    # 2 %: PyBullet's iterative solver ends 0.1 % (mu_s = 0.15) to 1.1 % (mu_s = 0.9) short of
    # the cone while the load shifts between the four contact points.
    assert out["peak"] == pytest.approx(mu_s, rel=0.02), out
    assert out["start"] == pytest.approx(mu_s, rel=0.02), out
    # Sliding faster than 20 v_s: mu(v) = mu_c (1 + 0.5 e^-400) = mu_c, to 1 %.
    assert out["sliding"] == pytest.approx(mu_c, rel=0.01), out


def test_without_emulation_one_coefficient() -> None:
    """PyBullet alone: sticks up to, and slides at, the same mu (no static/kinetic gap)."""
    out = _push_box(0.3, StaticFrictionEmulation(StaticFrictionConfig(enabled=False)))
    assert out["peak"] == pytest.approx(0.3, rel=0.01), out
    assert out["start"] == pytest.approx(0.3, rel=0.01), out
    assert out["sliding"] == pytest.approx(0.3, rel=0.01), out


def test_friction_law() -> None:
    e = StaticFrictionEmulation(
        StaticFrictionConfig(enabled=True, static_ratio=2.0, stribeck_velocity=0.02)
    )
    assert e.multiplier(0.0) == 2.0
    assert e.coefficient(0.3, 0.02) == pytest.approx(0.3 * (1.0 + math.exp(-1.0)))
    assert e.coefficient(0.3, 1.0) == pytest.approx(0.3, rel=1e-12)
    assert e.static_coefficient(0.3) == pytest.approx(0.6)
    off = StaticFrictionEmulation(StaticFrictionConfig())
    assert off.multiplier(0.0) == 1.0 and off.static_coefficient(0.3) == 0.3
