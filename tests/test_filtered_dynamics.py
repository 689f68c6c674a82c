"""The filtered dynamic model (paper, section 4.3.3, Eqs. 41-50) and the contact forces of
section 4.3 (Eqs. 10-13) against known signals and the simulator's contact forces."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from slipwalk.closed_loop import ClosedLoop, pack_true_state, robot_model_of
from slipwalk.core.config import load_config
from slipwalk.core.feet import FOOT_NAMES
from slipwalk.estimation.contact_force_model import ContactForceModel
from slipwalk.estimation.filtered_dynamics import FilteredDynamicsForce, FirstOrderFilter
from slipwalk.settings import Settings
from slipwalk.sim.robot import RobotDescription

CUTOFF = 60.0  # rad/s


def test_first_order_filter_is_the_exact_step_response() -> None:
    dt = 1e-3
    f = FirstOrderFilter(2, dt, CUTOFF)
    u = np.array([1.0, -3.0])
    for k in range(200):
        y = f.update(u)
        # A step from t = 0: y(t) = u (1 - exp(-lambda t)) at t = k dt, exactly.
        np.testing.assert_allclose(y, u * (1.0 - math.exp(-CUTOFF * k * dt)), rtol=1e-12)


def test_first_order_filter_gain_sets_the_dc_gain() -> None:
    f = FirstOrderFilter(1, 1e-3, CUTOFF, gain=2.0 * CUTOFF)
    for _ in range(2000):
        y = f.update(np.array([1.5]))
    assert y[0] == pytest.approx(3.0, rel=1e-9)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_first_order_filter_rejects_bad_constants(bad: float) -> None:
    with pytest.raises(ValueError, match="dt"):
        FirstOrderFilter(1, bad, CUTOFF)
    with pytest.raises(ValueError, match="cutoff"):
        FirstOrderFilter(1, 1e-3, bad)


def _signals(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A time-varying xi (2x3), velocities w with their derivative, a measured term."""
    xi = np.array(
        [
            [1.0 + 0.3 * math.sin(2.0 * t), 0.5, -0.2 * math.cos(3.0 * t)],
            [0.1 * t, 2.0 - 0.4 * math.cos(1.5 * t), 0.7],
        ]
    )
    w = np.array([0.4 + math.sin(5.0 * t), 2.0 * math.cos(4.0 * t), 0.3 * t])  # w(0) != 0
    w_dot = np.array([5.0 * math.cos(5.0 * t), -8.0 * math.sin(4.0 * t), 0.3])
    measured = np.array([9.81, -2.0 * math.sin(7.0 * t)])
    return xi, w, w_dot, measured


def _errors(dt: float, seconds: float = 2.0) -> tuple[float, float, float]:
    """Max |Eq. 50 - filtered true force|, the same for the paper's sign, and the force scale."""
    ours = FilteredDynamicsForce(2, 3, dt, CUTOFF)
    truth = FirstOrderFilter(2, dt, CUTOFF)  # <xi w' + m>_Z, from the analytic acceleration
    xi_w = FirstOrderFilter(2, dt, CUTOFF)
    err = err_paper = scale = 0.0
    for k in range(round(seconds / dt)):
        xi, w, w_dot, m = _signals(k * dt)
        f = ours.update(xi, w, m)
        ref = truth.update(xi @ w_dot + m)
        # The paper's Eq. 50 subtracts <xi w>_{Z2} = -lambda <xi w>_Z instead of adding it.
        paper = f + 2.0 * CUTOFF * xi_w.update(xi @ w)
        if k * dt > 0.2:  # past the start, where both carry the boundary term
            err = max(err, float(np.max(np.abs(f - ref))))
            err_paper = max(err_paper, float(np.max(np.abs(paper - ref))))
        scale = max(scale, float(np.max(np.abs(ref))))
    return err, err_paper, scale


def test_eq50_equals_the_filtered_force_without_accelerations() -> None:
    err, err_paper, scale = _errors(1e-3)
    assert err < 1e-3 * scale  # discretization error only
    assert err_paper > 0.5 * scale  # the paper's sign of the Z2 term is wrong


def test_eq50_converges_with_the_sample_period() -> None:
    coarse, _, _ = _errors(2e-3)
    fine, _, _ = _errors(5e-4)
    assert fine < 0.1 * coarse  # second order: a quarter of the step, 1/16 of the error


def test_eq50_starts_exactly_on_a_moving_system() -> None:
    # w(0) != 0: without the boundary term the first samples would be off by K_F xi(0) w(0).
    dt = 1e-3
    ours = FilteredDynamicsForce(2, 3, dt, CUTOFF)
    truth = FirstOrderFilter(2, dt, CUTOFF)
    xi0, w0, _, _ = _signals(0.0)
    assert np.max(np.abs(CUTOFF * xi0 @ w0)) > 10.0
    for k in range(20):
        xi, w, w_dot, m = _signals(k * dt)
        f = ours.update(xi, w, m)
        ref = truth.update(xi @ w_dot + m)
    assert np.max(np.abs(f - ref)) < 1e-3 * np.max(np.abs(ref))


def test_reset_forgets_the_history() -> None:
    dt = 1e-3
    a = FilteredDynamicsForce(2, 3, dt, CUTOFF)
    b = FilteredDynamicsForce(2, 3, dt, CUTOFF)
    for k in range(50):
        a.update(*_signals(k * dt)[:2], _signals(k * dt)[3])
    a.reset()
    for k in range(30):
        xi, w, _, m = _signals(k * dt)
        np.testing.assert_allclose(a.update(xi, w, m), b.update(xi, w, m), rtol=1e-12)


# -- the base acceleration, measured or by parts ---------------------------------------------


@pytest.fixture(scope="module")
def free_flyer(biped: RobotDescription) -> pin.Model:
    return pin.buildModelFromUrdf(str(biped.urdf_path), pin.JointModelFreeFlyer())


def _accelerating_base(model: pin.Model, blind_velocity: bool) -> dict[str, np.ndarray]:
    """The robot rigid (joints still), its base swung along x, p''_x = A sin(w t), no
    rotation: the net contact force is m (p'' + g z) (Newton, the CoM moving with the base).
    Both versions of the model are fed the exact acceleration; their velocity is the true
    one, or, ``blind_velocity``, zero for the base (an odometry that sees no motion)."""
    dt, amplitude, w = 0.001, 2.0, 2.0 * math.pi * 1.5
    by_parts = ContactForceModel(model, dt, CUTOFF)
    measured = ContactForceModel(model, dt, CUTOFF, measured_base_acceleration=True)
    truth = FirstOrderFilter(3, dt, CUTOFF)
    mass = pin.computeTotalMass(model)
    q = pin.neutral(model)
    out: dict[str, list[np.ndarray]] = {"truth": [], "by_parts": [], "measured": []}
    for k in range(2000):
        t = k * dt
        q[0] = -amplitude / w**2 * math.sin(w * t)
        v = np.zeros(model.nv)
        if not blind_velocity:
            v[0] = -amplitude / w * math.cos(w * t)
        acc = np.array([amplitude * math.sin(w * t), 0.0, 0.0])
        f_truth = truth.update(mass * (acc + np.array([0.0, 0.0, 9.81])))
        f_parts = by_parts.update(q, v, acc)
        f_meas = measured.update(q, v, acc)
        if t >= 0.2:  # past the filter's start
            out["truth"].append(f_truth.copy())
            out["by_parts"].append(f_parts.copy())
            out["measured"].append(f_meas.copy())
    return {key: np.array(val) for key, val in out.items()}


def test_measured_base_acceleration_gives_newton_on_a_swinging_base(free_flyer) -> None:
    """With the true velocity both versions give m (p'' + g z) through Z(s), within 0.5 N of
    a 228 N swing; the measured one does not need the base velocity to be right."""
    r = _accelerating_base(free_flyer, blind_velocity=False)
    for key in ("by_parts", "measured"):
        assert np.abs(r[key] - r["truth"]).max() < 0.5, key


def test_a_blind_odometry_fools_the_base_by_parts_not_the_accelerometer(free_flyer) -> None:
    """Fed a base velocity of zero while the base swings (a stance foot sliding under a leg
    odometry), the version by parts misses the swing's force, m A = 228 N (filtered: more
    than 150 N of error); the measured version stays within 0.5 N."""
    r = _accelerating_base(free_flyer, blind_velocity=True)
    assert np.abs(r["by_parts"] - r["truth"])[:, 0].max() > 150.0
    assert np.abs(r["measured"] - r["truth"]).max() < 0.5


def test_measured_base_acceleration_is_required(free_flyer) -> None:
    model = ContactForceModel(free_flyer, 0.001, CUTOFF, measured_base_acceleration=True)
    with pytest.raises(ValueError, match="base_acceleration_in_world"):
        model.update(pin.neutral(free_flyer), np.zeros(free_flyer.nv))


# -- on the simulated robot ------------------------------------------------------------------


def test_contact_forces_from_the_model_match_the_simulator(tmp_path: Path) -> None:
    """Eqs. 10-13 through Eq. 50 on the walking robot's true state, against the contact
    forces PyBullet applied, filtered alike: the net force, and the stance foot's force
    (the paper's J-dagger share) in single support."""
    settings = load_config(
        Settings,
        "configs/scenarios/default.toml",
        ["run.mass_perturbation=0.0"],
    )
    loop = ClosedLoop(settings, urdf_dir=tmp_path)
    try:
        model = robot_model_of(loop.description)
        dt = settings.gait.dt_control
        estimate = ContactForceModel(model.model, dt, CUTOFF)
        measured = FirstOrderFilter(3, dt, CUTOFF)
        weight = pin.computeTotalMass(model.model) * 9.81
        errors_net, errors_foot_tangential = [], []
        truth = loop.truth
        for k in range(2500):
            q, v = pack_true_state(model, truth)
            f_model = estimate.update(q, v)
            stance = [
                foot for foot, ft in zip(FOOT_NAMES, truth.feet, strict=True) if ft.in_contact
            ]
            f_true = measured.update(sum(ft.force_in_world for ft in truth.feet))
            if k > 200:
                errors_net.append(np.abs(f_model - f_true))
                if len(stance) == 1:
                    i = FOOT_NAMES.index(stance[0])
                    f_foot = estimate.foot_forces(stance)[stance[0]]
                    true_foot = truth.feet[i].force_in_world
                    errors_foot_tangential.append(abs(f_foot[0] - true_foot[0]))
            _, truth, _ = loop.tick()
            assert not truth.fallen
    finally:
        loop.close()
    net = np.array(errors_net)
    assert len(errors_foot_tangential) > 200  # the walk reached single support
    # Net force: within 2 % of the weight (median) and 8 % (99th percentile), per axis.
    assert np.median(net, axis=0).max() < 0.02 * weight
    assert np.percentile(net, 99, axis=0).max() < 0.08 * weight
    # The stance foot's tangential force in single support, unfiltered truth: within 5 %.
    assert np.median(errors_foot_tangential) < 0.05 * weight
