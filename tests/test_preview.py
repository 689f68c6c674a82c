"""Preview control of the ZMP (Kajita 2003): gains, tracking, optimality, continuity.

Tolerances are derived from the maths where possible: the closed-loop spectral radius bounds
the decay of the tracking error, the brute-force optimum differs from the controller only by
rounding, and the cart-table model is exact in discrete time.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from slipwalk.controller.footsteps import Footstep
from slipwalk.controller.gait_config import GaitConfig
from slipwalk.controller.preview import (
    ComState,
    PreviewController,
    PreviewError,
    PreviewGains,
    cart_table_matrices,
)
from slipwalk.controller.walk_pattern import WalkPattern

Z_C = 0.78  # m, CoM height of the SURALP-like biped
G = 9.81  # m/s^2


@pytest.fixture(scope="module")
def gains_1ms() -> PreviewGains:
    return PreviewGains.compute(0.001, Z_C, G, 1.6, 1.0, 1e-6)


def _run(gains: PreviewGains, reference: np.ndarray, steps: int, start: ComState | None = None):
    """Step a controller over ``reference`` (rows at ticks 0, 1, ...); returns the states
    x_1 .. x_steps as arrays (steps, 2) of position, velocity, acceleration, jerk, zmp."""
    n = gains.n_preview
    controller = PreviewController(gains, start if start is not None else reference[0])
    out = {key: np.empty((steps, 2)) for key in ("c", "v", "a", "u", "p")}
    for k in range(steps):
        state = controller.step(reference[k : k + n + 1])
        out["c"][k] = state.position_in_world
        out["v"][k] = state.velocity_in_world
        out["a"][k] = state.acceleration_in_world
        out["u"][k] = state.jerk_in_world
        out["p"][k] = state.zmp_in_world
    return out


def test_gains_solve_the_riccati_equation(gains_1ms: PreviewGains) -> None:
    """P~ satisfies the DARE of the augmented system to rounding, and the loop is stable."""
    A, b, c = cart_table_matrices(0.001, Z_C, G)
    A_aug = np.zeros((4, 4))
    A_aug[0, 0] = 1.0
    A_aug[0, 1:] = c @ A
    A_aug[1:, 1:] = A
    b_aug = np.concatenate([[c @ b], b]).reshape(4, 1)
    P = gains_1ms.riccati
    Q = np.diag([1.0, 0.0, 0.0, 0.0])
    residual = (
        A_aug.T @ P @ A_aug
        - P
        - A_aug.T @ P @ b_aug @ np.linalg.solve(1e-6 + b_aug.T @ P @ b_aug, b_aug.T @ P @ A_aug)
        + Q
    )
    assert np.abs(residual).max() <= 1e-9 * np.abs(P).max()
    assert gains_1ms.closed_loop_spectral_radius < 1.0
    assert gains_1ms.gain_preview[0] == pytest.approx(-gains_1ms.gain_integral, rel=1e-12)
    assert gains_1ms.n_preview == 1600


def test_preview_gains_decay_with_the_preview_time(gains_1ms: PreviewGains) -> None:
    """|G_d(j)| peaks early, then decreases monotonically to < 0.5 % of its peak at 1.6 s."""
    magnitude = np.abs(gains_1ms.gain_preview)
    peak = int(np.argmax(magnitude))
    assert peak * gains_1ms.dt < 0.05
    assert np.all(np.diff(magnitude[peak:]) <= 1e-12 * magnitude[peak])
    assert magnitude[-1] < 5e-3 * magnitude[peak]
    # The tail decays like the slowest closed-loop mode.
    rho = gains_1ms.closed_loop_spectral_radius
    ratio = magnitude[-1] / magnitude[-401]
    assert ratio == pytest.approx(rho**400, rel=0.05)


def test_controller_equals_the_brute_force_optimum() -> None:
    """Differential test: the closed loop reproduces the minimizer of Kajita's cost
    sum Qe e^2 + R du^2 found by one least-squares solve over the whole motion.

    The reference holds 1 s, then shifts 0.1 m in 0.5 s: every change lies within the 1.6 s
    window, where the truncated preview is exact, so the two may differ only by rounding and
    by the end of the finite brute-force horizon (6 s later, negligible: e^-21). Measured
    difference 4e-9 m; bound 1e-7 m.
    """
    dt, R = 0.01, 1e-6
    gains = PreviewGains.compute(dt, Z_C, G, 1.6, 1.0, R)
    n = gains.n_preview
    K = 700
    t = np.arange(K + n + 1) * dt
    reference = np.zeros((K + n + 1, 2))
    reference[:, 0] = 0.1 * np.clip((t - 1.0) / 0.5, 0.0, 1.0)
    reference[:, 1] = -0.05 * np.clip((t - 0.6) / 0.3, 0.0, 1.0)
    A, b, c = cart_table_matrices(dt, Z_C, G)
    impulse = np.empty(K)
    x = b.copy()
    for i in range(K):
        impulse[i] = c @ x
        x = A @ x
    M = scipy.linalg.toeplitz(impulse, np.zeros(K))  # p_{k+1} = sum_i h(k - i) u_i
    D = np.eye(K) - np.eye(K, k=-1)  # du_k = u_k - u_{k-1}, u_{-1} = 0
    H = M.T @ M + R * D.T @ D
    for axis in (0, 1):
        u = np.linalg.solve(H, M.T @ reference[1 : K + 1, axis])
        zmp_optimal = M @ u
        zmp = _run(gains, reference, K)["p"][:, axis]
        assert np.abs(zmp[: K - 300] - zmp_optimal[: K - 300]).max() < 1e-7, f"axis {axis}"


def test_tracks_a_stepped_reference_without_steady_state_error(gains_1ms: PreviewGains) -> None:
    """After each ZMP step, once the transient is over, the error decays at least as fast as
    the slowest closed-loop mode, |e_k| <= |step| rho^k (measured: 2.4e-5 |step| rho^k); at
    the end of a 4 s plateau the integral action leaves no error (< 1e-9 m)."""
    dt = gains_1ms.dt
    levels = [(0.0, 0.0), (0.1, -0.05), (-0.05, 0.02), (0.2, -0.1)]
    plateau = round(4.0 / dt)
    n = gains_1ms.n_preview
    total = plateau * len(levels)
    reference = np.zeros((total + n + 1, 2))
    for i, level in enumerate(levels):
        reference[i * plateau :] = level
    zmp = _run(gains_1ms, reference, total)["p"]
    error = np.abs(zmp - reference[1 : total + 1]).max(axis=1)
    rho = gains_1ms.closed_loop_spectral_radius
    for i in range(1, len(levels)):
        step = np.abs(np.subtract(levels[i], levels[i - 1])).max()
        ticks = np.arange(250, round(2.3 / dt))  # 0.25 s after the step, before the next
        bound = step * rho ** (ticks + 1)  # (2.3 s: the next step is 1.7 s ahead, unseen)
        observed = error[i * plateau + ticks]
        assert np.all(observed <= bound), f"step {i}: worst ratio {np.max(observed / bound)}"
    assert error[-1] < 1e-9


def test_rest_is_an_equilibrium_anywhere(gains_1ms: PreviewGains) -> None:
    """A CoM at rest at (5, -3) m under a constant reference there does not move: the
    integral is initialised from the first window (incremental law), so the controller is
    translation invariant although the truncated gains are not (G_x0 + sum G_d != 0)."""
    defect = gains_1ms.gain_state[0] + gains_1ms.gain_preview.sum()
    assert abs(defect) > 100.0  # the truncation defect the initialisation compensates
    n = gains_1ms.n_preview
    reference = np.tile([5.0, -3.0], (2000 + n + 1, 1))
    out = _run(gains_1ms, reference, 2000)
    assert np.abs(out["u"]).max() < 1e-6
    assert np.abs(out["c"] - [5.0, -3.0]).max() < 1e-12


def test_cart_table_zmp_and_exact_discrete_dynamics(gains_1ms: PreviewGains) -> None:
    """p = c - z_c/g c'' at every tick, and the state follows x_{k+1} = A x_k + b u_k."""
    rng = np.random.default_rng(7)
    n = gains_1ms.n_preview
    reference = np.cumsum(rng.normal(0.0, 1e-4, size=(3000 + n + 1, 2)), axis=0)
    out = _run(gains_1ms, reference, 3000, start=ComState.at_rest(reference[0]))
    assert np.allclose(out["p"], out["c"] - Z_C / G * out["a"], atol=1e-15, rtol=0.0)
    dt = gains_1ms.dt
    u = out["u"][1:]
    assert np.allclose(out["a"][1:] - out["a"][:-1], u * dt, atol=1e-12, rtol=0.0)
    predicted_v = out["v"][:-1] + out["a"][:-1] * dt + u * dt**2 / 2.0
    assert np.allclose(out["v"][1:], predicted_v, atol=1e-12, rtol=0.0)


def test_replan_keeps_the_com_smooth(gains_1ms: PreviewGains) -> None:
    """Replanning is a different future window: at the replan tick position, velocity and
    acceleration move by exactly one tick of jerk (x_{k+1} = A x_k + b u_k), and that jerk
    differs from the one of the old plan by exactly -sum_j G_d(j) (new - old)_{k+j}: the
    state itself never jumps. (The size of that jerk for gait replans is checked in
    test_walk_pattern: the plan's lead time keeps it small.)"""
    dt = gains_1ms.dt
    n = gains_1ms.n_preview
    total = 2500
    old = np.zeros((total + n + 1, 2))
    old[round(2.5 / dt) :, 0] = 0.2
    old[round(2.5 / dt) :, 1] = -0.1
    new = old.copy()
    k_replan = 1000
    new[k_replan + round(1.2 / dt) :] = [0.1, 0.05]  # a shorter step, 1.2 s ahead
    controller = PreviewController(gains_1ms, [0.0, 0.0])
    previous = controller.state.copy()
    for k in range(total):
        window = (old if k < k_replan else new)[k : k + n + 1]
        if k == k_replan:
            jerk_old_plan = controller.jerk_command(old[k : k + n + 1])
        state = controller.step(window).copy()
        if k == k_replan:
            da = state.acceleration_in_world - previous.acceleration_in_world
            dv = state.velocity_in_world - previous.velocity_in_world
            dc = state.position_in_world - previous.position_in_world
            u, a, v = (
                state.jerk_in_world,
                previous.acceleration_in_world,
                previous.velocity_in_world,
            )
            assert np.allclose(da, u * dt, atol=1e-15, rtol=0.0)
            assert np.allclose(dv, a * dt + u * dt**2 / 2.0, atol=1e-15, rtol=0.0)
            assert np.allclose(dc, v * dt + a * dt**2 / 2.0 + u * dt**3 / 6.0, atol=1e-15)
            change = (new - old)[k + 1 : k + n + 1]
            expected = jerk_old_plan - gains_1ms.gain_preview @ change
            assert np.allclose(u, expected, rtol=1e-9, atol=1e-9)
        previous = state


def test_horizon_convergence_on_a_walk() -> None:
    """The CoM of a 6-step walk with a 1.6 s and a 2.4 s preview differ by < 1 mm
    (measured 0.49 mm); |G_d| at 1.6 s is 0.3 % of its peak, so the extra 0.8 s carries
    little information."""
    left = Footstep("left", 0.0, 0.095, 0.0)
    right = Footstep("right", 0.0, -0.095, 0.0)
    trajectories = []
    for horizon in (1.6, 2.4):
        config = GaitConfig(n_steps=6, preview_horizon=horizon)
        pattern = WalkPattern(config, left, right, foot_length=0.24, foot_width=0.15)
        trajectories.append(np.array([s.com_position_in_world for s in pattern.run()]))
    assert np.abs(trajectories[0] - trajectories[1]).max() < 1e-3


def test_reanchor(gains_1ms: PreviewGains) -> None:
    """gain = 1 puts the state on the measurement; bumpless keeps the next jerk; a partial
    gain moves the state by that share; the ZMP error then dies out."""
    n = gains_1ms.n_preview
    reference = np.zeros((n + 1, 2))
    reference[800:] = [0.05, 0.02]
    controller = PreviewController(gains_1ms, [0.0, 0.0])
    for _ in range(300):
        controller.step(reference)
    before = controller.state.copy()
    jerk_before = controller.jerk_command(reference)
    measured = ComState(
        before.position_in_world + np.array([0.01, -0.004]),
        before.velocity_in_world + np.array([0.02, 0.0]),
        before.acceleration_in_world + np.array([0.1, -0.05]),
        np.zeros(2),
        np.zeros(2),
    )
    controller.reanchor(measured, gain=0.25)
    difference = measured.position_in_world - before.position_in_world
    expected = before.position_in_world + 0.25 * difference
    assert np.allclose(controller.state.position_in_world, expected, atol=1e-15)
    assert np.allclose(controller.jerk_command(reference), jerk_before, rtol=1e-9, atol=1e-9)
    controller.reanchor(measured, gain=1.0)
    assert np.allclose(controller.state.velocity_in_world, measured.velocity_in_world)
    assert np.allclose(controller.state.acceleration_in_world, measured.acceleration_in_world)
    assert np.allclose(controller.jerk_command(reference), jerk_before, rtol=1e-9, atol=1e-9)
    steady = np.tile([0.05, 0.02], (n + 1, 1))
    for _ in range(4000):
        state = controller.step(steady)
    assert np.abs(state.zmp_in_world - [0.05, 0.02]).max() < 1e-6


def test_bad_input_raises(gains_1ms: PreviewGains) -> None:
    controller = PreviewController(gains_1ms, [0.0, 0.0])
    with pytest.raises(PreviewError, match="shape"):
        controller.step(np.zeros((10, 2)))
    with pytest.raises(PreviewError, match="dt"):
        PreviewGains.compute(-0.001, Z_C, G, 1.6)
    with pytest.raises(PreviewError, match="horizon"):
        PreviewGains.compute(0.01, Z_C, G, 0.001)
    with pytest.raises(PreviewError, match="gain"):
        controller.reanchor(controller.state, gain=1.5)
    with pytest.raises(PreviewError):
        PreviewController(gains_1ms, [np.nan, 0.0])
