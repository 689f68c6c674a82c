"""The whole-body inverse-dynamics QP on analytic cases (controller/wbc.py).

Physics checked: Newton's law on the contact forces, friction cones at every corner, the
CoM task giving way when a cone cannot carry it, torque limits, and a failed solve falling
back without an exception.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from slipwalk.closed_loop import robot_model_of
from slipwalk.controller.config import ControllerConfig
from slipwalk.controller.robot_model import RobotModel
from slipwalk.controller.wbc import QpTasks, WholeBodyQP, friction_cone_rows, internal_force_pair
from slipwalk.sim.robot import RobotDescription

G = 9.81


def _standing_model(biped: RobotDescription) -> RobotModel:
    d = biped
    m = robot_model_of(d)
    zeros = np.zeros(3)
    q, v = m.pack_state(
        zeros,
        np.array([0.0, 0.0, 0.0, 1.0]),
        zeros,
        zeros,
        np.array(d.standing_joint_positions),
        np.zeros(m.n_joints),
    )
    m.update(q, v)
    q[2] -= m.frames["left"].position_in_world[2]  # soles on z = 0
    m.update(q, v)
    return m


@pytest.fixture(scope="module")
def standing(biped: RobotDescription) -> RobotModel:
    return _standing_model(biped)


@pytest.fixture(scope="module")
def stepped(biped: RobotDescription) -> RobotModel:
    """The standing robot with the legs moved in pitch and roll (feet neither abreast nor
    coplanar): a state where a pair along a wrong line would carry a net moment."""
    m = _standing_model(biped)
    rng = np.random.default_rng(7)
    q = m.q.copy()
    q[7:] += rng.normal(0.0, 0.08, m.n_joints)
    m.update(q, np.zeros(m.nv))
    return m


def tasks(m: RobotModel, stance=("left", "right"), mu=0.8, com_acc=(0.0, 0.0, 0.0)) -> QpTasks:
    return QpTasks(
        stance=stance,
        mu={"left": mu, "right": mu},
        com_acceleration=np.array(com_acc, dtype=float),
        trunk_angular_acceleration=np.zeros(3),
        posture_acceleration=np.zeros(m.n_joints),
    )


def total_force(result) -> np.ndarray:
    return sum(f.sum(axis=0) for f in result.forces.values())


def achieved_com_acc(m: RobotModel, result) -> np.ndarray:
    return m.com_jacobian @ result.accelerations + m.com_drift


def assert_cones(result, mu: float, facets: int, tol: float = 1e-6) -> None:
    for foot, f in result.forces.items():
        ft = np.hypot(f[:, 0], f[:, 1])
        assert np.all(f[:, 2] >= -tol), foot
        # Inner approximation: inside the true cone of mu, and inside mu cos(pi/N) on facets.
        assert np.all(ft <= mu * f[:, 2] + tol), (foot, ft / f[:, 2])
        assert np.all(friction_cone_rows(mu, facets) @ f.T <= tol)


def test_standing_forces_sum_to_the_weight(standing: RobotModel) -> None:
    m = standing
    cfg = ControllerConfig()
    qp = WholeBodyQP(m, cfg)
    r = qp.solve(tasks(m))
    assert r.ok
    f = total_force(r)
    # At rest with zero desired accelerations: sum of contact forces = m g, no tangential.
    np.testing.assert_allclose(f, [0.0, 0.0, m.mass * G], atol=1e-3 * m.mass * G)
    assert_cones(r, 0.8, cfg.cone_facets)
    # Each foot carries about half the weight (the stance is symmetric).
    fz = {foot: v[:, 2].sum() for foot, v in r.forces.items()}
    assert fz["left"] == pytest.approx(fz["right"], rel=0.05)


def test_single_support_carries_the_weight_on_one_foot(standing: RobotModel) -> None:
    m = standing
    qp = WholeBodyQP(m, ControllerConfig())
    r = qp.solve(tasks(m, stance=("left",)))
    assert r.ok and set(r.forces) == {"left"}
    # The CoM is not above the left foot, so it must accelerate: Newton on the whole robot.
    acc = achieved_com_acc(m, r)
    np.testing.assert_allclose(
        total_force(r), m.mass * (acc + np.array([0.0, 0.0, G])), rtol=1e-3, atol=1.0
    )


def test_newton_holds_for_any_request(standing: RobotModel) -> None:
    """Sum of contact forces = m (c_ddot + g) whatever is asked (the dynamics are hard)."""
    m = standing
    qp = WholeBodyQP(m, ControllerConfig())
    rng = np.random.default_rng(0)
    for _ in range(5):
        req = rng.normal(0, 1.0, 3)
        r = qp.solve(tasks(m, com_acc=req))
        assert r.ok
        acc = achieved_com_acc(m, r)
        np.testing.assert_allclose(
            total_force(r), m.mass * (acc + np.array([0.0, 0.0, G])), rtol=1e-3, atol=1.0
        )


@pytest.mark.parametrize("facets", [4, 8])
def test_cone_holds_and_com_task_gives_way(standing: RobotModel, facets: int) -> None:
    """Ask for 3 m/s^2 forward with mu = 0.1: the cones hold at every corner and the CoM
    gets at most what friction allows, mu cos(pi/N) g (the inner cone's reach)."""
    m = standing
    mu = 0.1
    cfg = replace(ControllerConfig(), cone_facets=facets)
    qp = WholeBodyQP(m, cfg)
    r = qp.solve(tasks(m, mu=mu, com_acc=(3.0, 0.0, 0.0)))
    assert r.ok
    assert_cones(r, mu, facets)
    acc = achieved_com_acc(m, r)
    f = total_force(r)
    reach = mu * math.cos(math.pi / facets)
    assert abs(f[0]) <= reach * f[2] * (1 + 1e-6)
    assert acc[0] < 3.0 * 0.5  # the task gave way...
    assert acc[0] == pytest.approx(reach * (G + acc[2]), rel=0.05)  # ...up to the cone's reach


def test_friction_cone_rows_are_an_inner_approximation() -> None:
    rng = np.random.default_rng(1)
    for facets in (3, 4, 8, 16):
        rows = friction_cone_rows(0.5, facets)
        f = np.column_stack([rng.uniform(-1, 1, (5000, 2)), np.ones(5000)])
        inside = np.all(f @ rows.T <= 0.0, axis=1)
        assert inside.any()
        assert np.all(np.hypot(f[inside, 0], f[inside, 1]) <= 0.5 + 1e-12)
        # The inscribed circle of the polygon, radius mu cos(pi/N), is entirely admitted.
        ang = rng.uniform(0, 2 * np.pi, 1000)
        r = 0.5 * math.cos(math.pi / facets) * (1 - 1e-9)
        circle = np.column_stack([r * np.cos(ang), r * np.sin(ang), np.ones(1000)])
        assert np.all(circle @ rows.T <= 0.0)


def test_torque_limits_hold(standing: RobotModel) -> None:
    m = standing
    limits = m.torque_limits.copy()
    cfg = ControllerConfig()
    qp = WholeBodyQP(m, cfg)
    free = qp.solve(tasks(m, com_acc=(0.0, 0.0, -2.0)))
    assert free.ok
    # Halve each limit below what the unconstrained solution used, where it used any.
    tight = np.maximum(0.6 * np.abs(free.torques), 1.0)
    m.torque_limits = np.minimum(limits, tight)
    try:
        r = WholeBodyQP(m, cfg).solve(tasks(m, com_acc=(0.0, 0.0, -2.0)))
        assert r.ok
        assert np.all(np.abs(r.torques) <= m.torque_limits * (1 + 1e-6))
        # The limits hold on the dynamics' torques themselves, not by clipping the output:
        # tau = M_a vdot + h_a - J_a^T f.
        jv = m.joint_v_index
        tau = m.M[jv] @ r.accelerations + m.h[jv]
        for foot, f in r.forces.items():
            tau -= m.corner_jacobians(foot)[1][:, jv].T @ f.reshape(-1)
        assert np.all(np.abs(tau) <= m.torque_limits * (1 + 1e-4) + 1e-6)
        np.testing.assert_allclose(tau, r.torques, atol=1e-4 * m.torque_limits.max())
    finally:
        m.torque_limits = limits


def test_a_failed_solve_falls_back_and_is_counted(standing: RobotModel) -> None:
    m = standing
    limits = m.torque_limits.copy()
    # Every stance corner must push 1 kN: feasible with the real torque limits (the robot
    # is thrown upwards), infeasible once torques are capped at 1e-3 N m, because bent legs
    # cannot pass such forces without torque.
    base = ControllerConfig(min_corner_force=1000.0)
    cfg = replace(base, qp=replace(base.qp, max_iter=100, fallback_hold_ticks=3))
    qp = WholeBodyQP(m, cfg)
    good = qp.solve(tasks(m))
    assert good.ok
    m.torque_limits = np.full_like(limits, 1e-3)
    try:
        r = qp.solve(tasks(m))
        assert not r.ok and r.fallback == "hold"
        np.testing.assert_allclose(r.torques, good.torques)
        assert qp.failures == 1
        for _ in range(cfg.qp.fallback_hold_ticks):
            r = qp.solve(tasks(m))
        assert r.fallback == "gravity" and np.all(np.isfinite(r.torques))
        assert qp.failures == cfg.qp.fallback_hold_ticks + 1
    finally:
        m.torque_limits = limits
    r = qp.solve(tasks(m))
    assert r.ok  # recovers as soon as the problem is feasible again


def test_bad_mu_is_an_error(standing: RobotModel) -> None:
    qp = WholeBodyQP(standing, ControllerConfig())
    with pytest.raises(ValueError, match="friction coefficient"):
        qp.solve(tasks(standing, mu=math.nan))


def test_hessian_carries_the_posture_and_regularization(standing: RobotModel) -> None:
    """The cost's Hessian is positive definite: posture weight on the joints' diagonal,
    acceleration regularization on every acceleration, force regularization."""
    m = standing
    cfg = ControllerConfig()
    qp = WholeBodyQP(m, cfg)
    for stance in (("left", "right"), ("left",)):
        qp.solve(tasks(m, stance=stance))
        st = qp._structures[stance]
        nv = m.nv
        H = st.H
        reg = cfg.acceleration_weight
        jv = m.joint_v_index
        # The base rows carry no posture; the joint rows do, on top of the task terms.
        without = H.copy()
        without[jv, jv] -= cfg.posture.weight
        without[np.arange(nv), np.arange(nv)] -= reg
        np.fill_diagonal(without[nv:, nv:], 0.0)
        assert np.linalg.eigvalsh(without[:nv, :nv]).min() > -1e-9  # tasks alone: PSD
        assert np.linalg.eigvalsh(H).min() >= 0.9 * min(reg, cfg.force_weight)


@pytest.mark.parametrize("stance", [("left", "right"), ("left",), ("right",)])
def test_equality_path_is_the_qp_optimum(standing: RobotModel, stance: tuple[str, ...]) -> None:
    """Where no inequality is active, the equality-first solution (forces eliminated in
    closed form) is the optimum ProxQP finds on the full problem, solved tightly."""
    m = standing
    base = ControllerConfig()
    fast = WholeBodyQP(m, base)
    tight = replace(base.qp, equality_first=False, eps_abs=1e-10, max_iter=500, max_iter_in=200)
    reference = WholeBodyQP(m, replace(base, qp=tight))
    rng = np.random.default_rng(3)
    # Ask for the CoM acceleration that puts the ZMP under the middle of the support (the
    # LIPM's c'' = g / z (c - p)), so the corners are loaded and the cones have reserve.
    middle = np.mean([m.frames[f].position_in_world for f in stance], axis=0)
    lipm = G / m.com[2] * (m.com - middle)
    lipm[2] = 0.0
    served = 0
    for _ in range(8):
        t = tasks(m, stance=stance, com_acc=lipm + rng.normal(0.0, 0.1, 3))
        t.posture_acceleration = rng.normal(0.0, 2.0, m.n_joints)
        t.trunk_angular_acceleration = rng.normal(0.0, 0.5, 3)
        r = fast.solve(t)
        ref = reference.solve(t)
        assert r.ok and ref.ok and ref.path == "proxqp"
        if r.path != "equality":
            continue
        served += 1
        np.testing.assert_allclose(r.accelerations, ref.accelerations, atol=1e-6)
        for foot in stance:
            np.testing.assert_allclose(r.forces[foot], ref.forces[foot], atol=1e-5)
        np.testing.assert_allclose(r.torques, ref.torques, atol=1e-5)
    assert served >= 4  # mild requests leave the inequalities inactive
    assert fast.equality_solves == served


def test_active_inequalities_go_to_proxqp(standing: RobotModel) -> None:
    """A request beyond the cone: the equality solution violates it, ProxQP solves."""
    m = standing
    qp = WholeBodyQP(m, ControllerConfig())
    r = qp.solve(tasks(m, mu=0.1, com_acc=(3.0, 0.0, 0.0)))
    assert r.ok and r.path == "proxqp" and r.iterations > 0
    assert qp.equality_solves == 0
    assert_cones(r, 0.1, ControllerConfig().cone_facets)


def test_equality_path_needs_a_force_regularization(standing: RobotModel) -> None:
    m = standing
    qp = WholeBodyQP(m, ControllerConfig(force_weight=0.0))
    r = qp.solve(tasks(m))
    assert r.ok and r.path == "proxqp"


def test_internal_force_pair_is_in_the_null_space_of_the_base_rows(stepped) -> None:
    """Zero net force and moment: J_u^T f = 0 for the corners' base Jacobian columns."""
    m = stepped
    for foot, couple in (("left", 0.0), ("right", 0.0), ("left", 40.0), ("right", 55.0)):
        fa, fb = internal_force_pair(m, foot, 150.0, couple)
        other = "right" if foot == "left" else "left"
        _, ja = m.corner_jacobians(foot)
        ja = ja.copy()
        _, jb = m.corner_jacobians(other)
        wrench = ja[:, :6].T @ fa.reshape(-1) + jb[:, :6].T @ fb.reshape(-1)
        np.testing.assert_allclose(wrench, 0.0, atol=1e-9 * 150.0)
        # The floor pushes `foot` towards the other foot, with the magnitude asked for.
        towards = m.frames[other].position_in_world - m.frames[foot].position_in_world
        total = fa.sum(axis=0)
        assert math.isclose(float(np.linalg.norm(total[:2])), 150.0, rel_tol=0.05)
        assert float(total @ towards) > 0.0
        np.testing.assert_allclose(fb.sum(axis=0), -total, atol=1e-9)
        # The couple moves the foot's centre of pressure forward (away from the other foot)
        # by couple / f_z: its normal forces' first moment along the forward axis.
        forward = m.frames[foot].rotation_to_world[:, 0]
        if float(forward @ towards) > 0.0:
            forward = -forward
        corners, _ = m.corner_jacobians(foot)
        centre = corners.mean(axis=0)
        assert math.isclose(float(((corners - centre) @ forward) @ fa[:, 2]), couple, abs_tol=1e-9)


@pytest.mark.parametrize("equality_first", [True, False])
def test_internal_force_shifts_the_forces_and_nothing_else(stepped, equality_first) -> None:
    """The pair in the forces' regularization: with no inequality active, the same
    accelerations (so the same CoM), the forces shifted by exactly the pair, the torques by
    -J_a^T f_pair (both QP paths)."""
    m = stepped
    cfg = ControllerConfig()
    cfg = replace(cfg, qp=replace(cfg.qp, equality_first=equality_first, eps_abs=1e-9))
    plain = tasks(m)
    probed = replace(plain, internal_force=("left", 120.0, 10.0))
    a = WholeBodyQP(m, cfg).solve(plain)
    b = WholeBodyQP(m, cfg).solve(probed)
    assert a.ok and b.ok
    assert a.path == b.path == ("equality" if equality_first else "proxqp")
    np.testing.assert_allclose(b.accelerations, a.accelerations, atol=1e-6)
    fa, fb = internal_force_pair(m, "left", 120.0, 10.0)
    np.testing.assert_allclose(b.forces["left"] - a.forces["left"], fa, atol=1e-3)
    np.testing.assert_allclose(b.forces["right"] - a.forces["right"], fb, atol=1e-3)
    _, jl = m.corner_jacobians("left")
    jl = jl.copy()
    _, jr = m.corner_jacobians("right")
    jv = m.joint_v_select
    shift = -(jl[:, jv].T @ fa.reshape(-1) + jr[:, jv].T @ fb.reshape(-1))
    np.testing.assert_allclose(b.torques - a.torques, shift, atol=1e-3)


def test_internal_force_stays_inside_the_cones(standing) -> None:
    """A pair beyond what the probed foot's cone allows is cut by the cone, not the cone by
    the pair."""
    m = standing
    cfg = ControllerConfig()
    probed = replace(tasks(m, mu=0.05), internal_force=("left", 400.0, 0.0))
    result = WholeBodyQP(m, cfg).solve(probed)
    assert result.ok
    assert result.path == "proxqp"
    assert_cones(result, 0.05, cfg.cone_facets)
    np.testing.assert_allclose(total_force(result), [0.0, 0.0, m.mass * G], atol=0.5)
