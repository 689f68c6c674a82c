"""The CoM MPC (Wieber 2006 on Kajita's cart-table model): its unconstrained optimum is the
preview controller's, its constrained plans are the QP's optimum and keep their bounds, and
bad or infeasible input is named.

The slow reference path is a brute-force QP built independently of the MPC: the jerks of a
long horizon as variables (the ZMP as a Toeplitz product of the impulse response, as in
``tests/test_preview.py``), Kajita's cost without any terminal term, the constraints written
row by row, solved by quadprog (an exact active-set method) through qpsolvers. Its horizon
runs 6 s past the MPC's, where the reference is held: the truncation is then far below the
tolerances (the closed loop's slowest time constant is 0.28 s).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import qpsolvers

from slipwalk.controller.com_mpc import (
    ComMpc,
    ComMpcError,
    ComMpcInfeasibleError,
    ComMpcSettings,
    HalfPlanes,
    half_planes_of_polygon,
    preview_gains_at_period,
)
from slipwalk.controller.footsteps import Footstep, FootstepPlan
from slipwalk.controller.gait_config import load_gait_config
from slipwalk.controller.preview import (
    ComState,
    PreviewController,
    PreviewGains,
    cart_table_matrices,
)
from slipwalk.controller.zmp_reference import ZmpReference
from slipwalk.core.errors import SlipwalkError

GAIT = Path(__file__).resolve().parent.parent / "configs" / "gaits" / "brisk.toml"
DT_MPC = 0.02  # s: coarse, to keep the brute-force QPs small
N = 20  # MPC ticks (0.4 s)
TAIL = 300  # extra ticks of the brute-force horizon (6 s)
SOLE = (0.24, 0.15)  # m
T_MID_SINGLE_SUPPORT = 3.38  # s: mid single support of step 3 of the brisk walk
T_PEAK_DEMAND = 3.66  # s: near the next touch-down, the walk's largest |c''|
EQUAL_TO_PREVIEW = 1e-6  # m, the bound asked of the unconstrained plan (measured ~1e-12)
EQUAL_TO_REFERENCE_ACC = 1e-6  # m/s^2, MPC against the brute-force QP (measured 3e-9)
EQUAL_TO_REFERENCE_POS = 1e-7  # m (measured 2e-11)


@pytest.fixture(scope="module")
def walk() -> dict[str, object]:
    """The brisk walk's plan, its ZMP reference at the MPC period, the preview gains there
    and the reference as one table."""
    config = load_gait_config(GAIT)
    w = config.step_width
    plan = FootstepPlan.from_gait(
        config, Footstep("left", 0.0, 0.5 * w, 0.0), Footstep("right", 0.0, -0.5 * w, 0.0)
    )
    gains_1ms = PreviewGains.compute(
        config.dt_control,
        config.com_height,
        config.gravity,
        config.preview_horizon,
        config.preview_weight_error,
        config.preview_weight_input,
    )
    gains = preview_gains_at_period(gains_1ms, DT_MPC)
    reference = ZmpReference(
        plan,
        DT_MPC,
        gains.n_preview,
        zmp_offset_in_foot=config.zmp_offset_in_foot,
        initial_shift_duration=config.initial_zmp_shift_duration,
        final_shift_duration=config.final_zmp_shift_duration,
    )
    table = reference.sample(np.arange(600) * DT_MPC)
    return {"plan": plan, "gains": gains, "table": table}


def _preview_at(gains: PreviewGains, table: np.ndarray, t: float) -> PreviewController:
    """The preview controller walked from rest at the start to time ``t``."""
    n_l = gains.n_preview
    controller = PreviewController(gains, table[0])
    for k in range(round(t / gains.dt)):
        controller.step(table[k : k + n_l + 1])
    return controller


def _preview_state(gains: PreviewGains, table: np.ndarray, t: float) -> ComState:
    """The preview controller's state at time ``t`` of the walk."""
    return _preview_at(gains, table, t).state.copy()


def _window(table: np.ndarray, gains: PreviewGains, t: float) -> np.ndarray:
    k = round(t / gains.dt)
    return table[k : k + gains.n_preview + 1].copy()


def _held(window: np.ndarray, extra: int) -> np.ndarray:
    """The window followed by ``extra`` copies of its last row (the preview's assumption)."""
    return np.vstack([window, np.repeat(window[-1:], extra, axis=0)])


def _preview_forward(
    controller: PreviewController, window: np.ndarray, n: int
) -> dict[str, np.ndarray]:
    """``controller`` stepped n ticks on ``window``, held beyond it."""
    n_l = controller.n_preview
    reference = _held(window, n)
    out = {key: np.empty((n, 2)) for key in ("c", "a", "p")}
    for i in range(n):
        s = controller.step(reference[i : i + n_l + 1])
        out["c"][i] = s.position_in_world
        out["a"][i] = s.acceleration_in_world
        out["p"][i] = s.zmp_in_world
    return out


def _brute_force(
    gains: PreviewGains,
    state: ComState,
    window: np.ndarray,
    n_constrained: int,
    *,
    mu_limit: np.ndarray | None = None,
    facets: int = 16,
    regions: list[HalfPlanes] | None = None,
) -> dict[str, np.ndarray]:
    """Kajita's cost over n_constrained + TAIL ticks, jerks as variables, the friction
    polygon and the ZMP regions on ticks 1..n_constrained, solved by quadprog."""
    T = gains.dt
    M = n_constrained + TAIL
    A, b, c = cart_table_matrices(T, gains.com_height, gains.gravity)
    x = np.array(
        [state.position_in_world, state.velocity_in_world, state.acceleration_in_world]
    )  # (3, 2)
    # x_i = A^i x_0 + sum_{j<i} A^{i-1-j} b u_j, i = 1..M: free response and impulse rows
    free = np.empty((M, 3, 2))
    impulse = np.empty((M, 3))
    xi, hi = x.copy(), b.copy()
    for i in range(M):
        xi = A @ xi
        free[i] = xi
        impulse[i] = hi
        hi = A @ hi
    S = np.zeros((M, 3, M))  # d x_{i+1} / d u_j
    for i in range(M):
        S[i, :, : i + 1] = impulse[i::-1].T
    Sp = np.einsum("k,ikj->ij", c, S)  # ZMP rows
    Sa = S[:, 2, :]  # acceleration rows
    reference = _held(window, M)[1 : M + 1]  # p_ref at ticks 1..M
    D = np.eye(M) - np.eye(M, k=-1)
    q_e, r = gains.weight_error, gains.weight_input
    H1 = 2.0 * (q_e * Sp.T @ Sp + r * D.T @ D)
    H = np.kron(np.eye(2), H1)
    g = np.concatenate(
        [
            2.0 * q_e * Sp.T @ (free[:, :, axis] @ c - reference[:, axis])
            - 2.0 * r * D.T @ np.eye(M)[0] * state.jerk_in_world[axis]
            for axis in (0, 1)
        ]
    )
    G_rows, h_rows = [], []
    if mu_limit is not None:
        for i in range(n_constrained):
            for j in range(facets):
                phi = 2.0 * math.pi * j / facets
                row = np.concatenate([math.cos(phi) * Sa[i], math.sin(phi) * Sa[i]])
                free_a = math.cos(phi) * free[i, 2, 0] + math.sin(phi) * free[i, 2, 1]
                G_rows.append(row)
                h_rows.append(mu_limit[i] * gains.gravity * math.cos(math.pi / facets) - free_a)
    if regions is not None:
        for i, (normals, offsets) in enumerate(regions):
            free_p = free[i].T @ c  # (2,)
            for normal, offset in zip(normals, offsets, strict=True):
                G_rows.append(np.concatenate([normal[0] * Sp[i], normal[1] * Sp[i]]))
                h_rows.append(offset - normal @ free_p)
    G = np.array(G_rows) if G_rows else None
    h = np.array(h_rows) if h_rows else None
    u = qpsolvers.solve_qp(H, g, G, h, solver="quadprog")
    assert u is not None, "quadprog found no solution"
    ux, uy = u[:M], u[M:]
    acc = np.column_stack([free[:, 2, 0] + Sa @ ux, free[:, 2, 1] + Sa @ uy])
    pos = np.column_stack([free[:, 0, 0] + S[:, 0] @ ux, free[:, 0, 1] + S[:, 0] @ uy])
    zmp = np.column_stack([free[:, :, 0] @ c + Sp @ ux, free[:, :, 1] @ c + Sp @ uy])
    return {"a": acc[:n_constrained], "c": pos[:n_constrained], "p": zmp[:n_constrained]}


@pytest.mark.parametrize("n_horizon", [N, 80])
@pytest.mark.parametrize("t", [0.0, T_MID_SINGLE_SUPPORT])
def test_unconstrained_plan_is_the_preview_controllers(
    walk: dict, n_horizon: int, t: float
) -> None:
    """No constraint: the plan equals the preview controller stepped forward on the same
    window (held beyond it, as its truncated preview assumes), from rest at the start of the
    walk and mid-walk; with N = N_L the terminal cost is the Riccati P alone."""
    gains, table = walk["gains"], walk["table"]
    controller = _preview_at(gains, table, t)
    state = controller.state.copy()
    window = _window(table, gains, t)
    mpc = ComMpc(gains, ComMpcSettings(n_horizon=n_horizon))
    plan = mpc.solve(state, window)
    expected = _preview_forward(controller, window, n_horizon)
    com_error = np.abs(plan.com_position_in_world[1:] - expected["c"]).max()
    zmp_error = np.abs(plan.zmp_in_world[1:] - expected["p"]).max()
    assert com_error < EQUAL_TO_PREVIEW, f"CoM differs by {com_error:.3g} m (N = {n_horizon})"
    assert zmp_error < EQUAL_TO_PREVIEW, f"ZMP differs by {zmp_error:.3g} m (N = {n_horizon})"
    # inactive constraints change nothing
    wide = [half_planes_of_polygon([[-10, -10], [10, -10], [10, 10], [-10, 10]])] * n_horizon
    loose = mpc.solve(state, window, mu_limit=5.0, support_half_planes=wide)
    assert np.abs(loose.com_position_in_world - plan.com_position_in_world).max() < 1e-6


def test_unconstrained_plan_with_state_increment_weights(walk: dict) -> None:
    """The equality holds for Q_x > 0 too (the Delta x terms of the augmented cost)."""
    g = walk["gains"]
    gains = PreviewGains.compute(
        g.dt, g.com_height, g.gravity, g.horizon, g.weight_error, g.weight_input, (1.0, 0.5, 0.1)
    )
    table = walk["table"]
    state = ComState.at_rest(table[0])
    window = _window(table, gains, 0.0)
    plan = ComMpc(gains, ComMpcSettings(n_horizon=N)).solve(state, window)
    expected = _preview_forward(PreviewController(gains, state), window, N)
    assert np.abs(plan.com_position_in_world[1:] - expected["c"]).max() < EQUAL_TO_PREVIEW


@pytest.mark.parametrize(
    ("t", "mu_profile"),
    [
        (T_PEAK_DEMAND, "constant"),
        (T_MID_SINGLE_SUPPORT, "constant"),
        (T_MID_SINGLE_SUPPORT, "drop_in_horizon"),
    ],
)
def test_friction_bound_holds_and_plan_is_the_qp_optimum(
    walk: dict, t: float, mu_profile: str
) -> None:
    """With the friction bound active, every planned |c''_xy| <= mu g (the inscribed polygon
    touches the circle at its vertices: never above it) and the plan equals the brute-force
    QP's optimum solved by quadprog."""
    gains, table = walk["gains"], walk["table"]
    state = _preview_state(gains, table, t)
    window = _window(table, gains, t)
    mu = np.full(N, 0.05)
    if mu_profile == "drop_in_horizon":
        mu[:5] = 0.8
        mu[5:] = 0.04
    plan = ComMpc(gains, ComMpcSettings(n_horizon=N)).solve(state, window, mu_limit=mu)
    ratio = plan.tangential_ratio[1:]
    assert np.all(ratio <= mu * (1.0 + 1e-7)), f"max ratio - mu = {np.max(ratio - mu):.3g}"
    assert np.any(ratio >= mu * math.cos(math.pi / 16) - 1e-6), "the bound is never active"
    reference = _brute_force(gains, state, window, N, mu_limit=mu)
    a_error = np.abs(plan.com_acceleration_in_world[1:] - reference["a"]).max()
    c_error = np.abs(plan.com_position_in_world[1:] - reference["c"]).max()
    assert a_error < EQUAL_TO_REFERENCE_ACC, f"proxqp vs quadprog: acceleration {a_error:.3g}"
    assert c_error < EQUAL_TO_REFERENCE_POS, f"proxqp vs quadprog: CoM {c_error:.3g} m"


def _regions_off_the_reference(window: np.ndarray, offset: tuple[float, float]) -> list:
    """Per tick 1..N a 4 cm square centred ``offset`` (m) away from the ZMP reference: the
    ZMP has to leave the reference to enter it."""
    square = 0.02 * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    return [
        half_planes_of_polygon(window[i] + np.asarray(offset) + square) for i in range(1, N + 1)
    ]


def test_zmp_bound_holds_when_given(walk: dict) -> None:
    """The ZMP stays in the given regions (squares that leave out the reference, so that they
    bind) and the plan is the brute-force QP's optimum, with and without friction bound."""
    gains, table = walk["gains"], walk["table"]
    t = T_PEAK_DEMAND
    state = _preview_state(gains, table, t)
    window = _window(table, gains, t)
    regions = _regions_off_the_reference(window, (0.03, 0.01))
    mpc = ComMpc(gains, ComMpcSettings(n_horizon=N))
    free = mpc.solve(state, window)
    violation_free = max(
        float(np.max(normals @ p - offsets))
        for (normals, offsets), p in zip(regions, free.zmp_in_world[1:], strict=True)
    )
    assert violation_free > 1e-3, "the regions do not bind: the test would prove nothing"
    for mu in (None, np.full(N, 0.3)):
        plan = mpc.solve(state, window, mu_limit=mu, support_half_planes=regions)
        for i, ((normals, offsets), p) in enumerate(
            zip(regions, plan.zmp_in_world[1:], strict=True)
        ):
            assert np.all(normals @ p <= offsets + 1e-7), f"ZMP outside at tick {i + 1}"
        reference = _brute_force(gains, state, window, N, mu_limit=mu, regions=regions)
        c_error = np.abs(plan.com_position_in_world[1:] - reference["c"]).max()
        p_error = np.abs(plan.zmp_in_world[1:] - reference["p"]).max()
        assert c_error < EQUAL_TO_REFERENCE_POS, f"CoM {c_error:.3g} m (mu {mu is not None})"
        assert p_error < 1e-6, f"ZMP {p_error:.3g} m (mu {mu is not None})"


def test_infeasible_constraints_raise_one_named_error(walk: dict) -> None:
    """A ZMP region 1 m from the CoM with |c''| <= 0.05 g (|c - p| <= z_c mu = 4 cm): a
    one-line ComMpcInfeasibleError naming the bound and what is allowed; the next solve
    starts cold and works."""
    gains, table = walk["gains"], walk["table"]
    state = _preview_state(gains, table, T_MID_SINGLE_SUPPORT)
    window = _window(table, gains, T_MID_SINGLE_SUPPORT)
    far = state.position_in_world + np.array([1.0, 0.0])
    square = far + 0.05 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    mpc = ComMpc(gains, ComMpcSettings(n_horizon=N))
    with pytest.raises(ComMpcInfeasibleError) as raised:
        mpc.solve(
            state, window, mu_limit=0.05, support_half_planes=[half_planes_of_polygon(square)] * N
        )
    error = raised.value
    assert isinstance(error, SlipwalkError) and isinstance(error, ComMpcError)
    message = str(error)
    assert "\n" not in message
    assert "mu_limit in [0.05, 0.05]" in message and "allowed" in message
    assert error.mu_limit_range == (0.05, 0.05) and error.n_support_ticks == N
    assert mpc.solve(state, window, mu_limit=0.05).status == "PROXQP_SOLVED"


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"window_rows": 3}, "zmp_ref_window has shape (3, 2)"),
        ({"mu_limit": -0.1}, "mu_limit = -0.1 at horizon tick 1: must be a finite"),
        ({"mu_limit": np.full(N + 1, 0.5)}, f"mu_limit has shape ({N + 1},)"),
        ({"regions": 2}, "support_half_planes has 2 entries: must have one per horizon tick"),
    ],
)
def test_bad_input_is_named(walk: dict, kwargs: dict, words: str) -> None:
    gains, table = walk["gains"], walk["table"]
    state = ComState.at_rest(table[0])
    window = _window(table, gains, 0.0)
    if "window_rows" in kwargs:
        window = window[: kwargs["window_rows"]]
    regions = None
    if "regions" in kwargs:
        regions = [half_planes_of_polygon([[0, 0], [1, 0], [0, 1]])] * kwargs["regions"]
    mpc = ComMpc(gains, ComMpcSettings(n_horizon=N))
    with pytest.raises(ComMpcError) as raised:
        mpc.solve(state, window, mu_limit=kwargs.get("mu_limit"), support_half_planes=regions)
    assert words in str(raised.value)


def test_bad_settings_are_named(walk: dict) -> None:
    gains = walk["gains"]
    with pytest.raises(ComMpcError, match="n_horizon = 81: must be <= N_L = 80"):
        ComMpc(gains, ComMpcSettings(n_horizon=81))
    with pytest.raises(ComMpcError, match="n_friction_facets = 2: must be an integer >= 3"):
        ComMpcSettings(n_friction_facets=2)
    with pytest.raises(ComMpcError, match=r"eps_abs = 0\.0: must be a float > 0"):
        ComMpcSettings(eps_abs=0.0)
    with pytest.raises(ComMpcError, match="polygon of shape"):
        half_planes_of_polygon([[0.0, 0.0], [1.0, 0.0]])
    assert ComMpcSettings(n_friction_facets=8).friction_conservatism == pytest.approx(
        1.0 - math.cos(math.pi / 8)
    )


def test_warm_started_receding_horizon_equals_cold_solves(walk: dict) -> None:
    """Ten receding-horizon ticks under an active friction bound: the warm-started solver
    (the previous plan and duals shifted) gives the plans of fresh, cold solvers."""
    gains, table = walk["gains"], walk["table"]
    k0 = round(T_MID_SINGLE_SUPPORT / gains.dt)
    state = _preview_state(gains, table, T_MID_SINGLE_SUPPORT)
    warm = ComMpc(gains, ComMpcSettings(n_horizon=N))
    for k in range(k0, k0 + 10):
        window = table[k : k + gains.n_preview + 1]
        plan = warm.solve(state, window, mu_limit=0.05)
        cold = ComMpc(gains, ComMpcSettings(n_horizon=N, warm_start=False)).solve(
            state, window, mu_limit=0.05
        )
        difference = np.abs(plan.com_acceleration_in_world - cold.com_acceleration_in_world)
        assert difference.max() < 1e-6, f"tick {k}: {difference.max():.3g} m/s^2"
        state = plan.state_at(1)


def test_half_planes_of_polygon_contain_the_polygon() -> None:
    """Seeded points: inside the polygon (by its signed distance) exactly when the
    half-planes hold; a margin moves every facet inwards by that distance."""
    from slipwalk.controller.polygon import convex_hull, signed_distance_inside_polygon

    rng = np.random.default_rng(3)
    polygon = convex_hull(rng.uniform(-0.2, 0.2, (12, 2)))
    normals, offsets = half_planes_of_polygon(polygon)
    _, shrunk = half_planes_of_polygon(polygon, margin=0.01)
    assert np.allclose(offsets - shrunk, 0.01)
    for p in rng.uniform(-0.3, 0.3, (300, 2)):
        inside = signed_distance_inside_polygon(p, polygon) > 0.0
        assert inside == bool(np.all(normals @ p <= offsets)), p


def test_coarser_gains_keep_the_continuous_trade_off(walk: dict) -> None:
    """preview_gains_at_period keeps R T^2 (and the horizon)."""
    gains = walk["gains"]
    fine = preview_gains_at_period(gains, 0.005)
    assert fine.weight_input * 0.005**2 == pytest.approx(gains.weight_input * DT_MPC**2)
    assert fine.horizon == pytest.approx(gains.horizon)


def test_offline_benchmark_reacts_within_one_mpc_period() -> None:
    """``python -m slipwalk.bench.mpc`` on a short window: after a drop at the peak demand the
    MPC's CoM is under the new limit from the next MPC tick on, the current rule's is not
    within the replan lead time (no timing checked)."""
    from slipwalk.bench.mpc import MpcBenchSetup, bench_mpc

    setup = MpcBenchSetup(dt_mpc=0.02, n_horizon=10, window=0.6, n_friction_facets=8)
    results = bench_mpc(load_gait_config(GAIT), setup)
    drop = results["peak_demand"]
    assert drop["demand_at_drop"] > setup.mu_after
    assert drop["current_rule"]["latency_s"] is None
    assert drop["mpc_friction"]["latency_s"] == pytest.approx(setup.dt_mpc)
    assert drop["mpc_friction"]["peak_tangential_ratio_after_drop_tick"] <= setup.mu_after * (
        1.0 + 1e-6
    )
    assert drop["mpc_friction"]["unconstrained_com_difference_m"] < 1e-3
