"""The walk pattern: speed, balance (cart-table ZMP in the support polygon), feet targets,
replanning with continuity, per-tick cost; and its ZMP reference (fast table vs slow path)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from slipwalk.controller.footsteps import Footstep, FootstepPlan, FootstepPlanError
from slipwalk.controller.gait_config import GaitConfig, load_gait_config
from slipwalk.controller.polygon import signed_distance_inside_polygon
from slipwalk.controller.preview import PreviewGains
from slipwalk.controller.walk_pattern import PatternSample, WalkPattern, WalkPatternError
from slipwalk.controller.zmp_reference import ZmpReference

GAITS = Path(__file__).resolve().parents[1] / "configs" / "gaits"
LEFT = Footstep("left", 0.0, 0.095, 0.0)
RIGHT = Footstep("right", 0.0, -0.095, 0.0)
SOLE = {"foot_length": 0.24, "foot_width": 0.15}  # m, SURALP (Table I)


@pytest.fixture(scope="module")
def gains() -> PreviewGains:
    config = GaitConfig()
    return PreviewGains.compute(
        config.dt_control,
        config.com_height,
        config.gravity,
        config.preview_horizon,
        config.preview_weight_error,
        config.preview_weight_input,
    )


def _pattern(config: GaitConfig, gains: PreviewGains, **kwargs: object) -> WalkPattern:
    return WalkPattern(config, LEFT, RIGHT, gains=gains, **SOLE, **kwargs)  # type: ignore[arg-type]


def _zmp_margin(pattern: WalkPattern, cache: dict[tuple[int, str, int], np.ndarray]) -> float:
    """Distance (m) of the cart-table ZMP inside the current support polygon (cached hull)."""
    sample = pattern.sample
    key = (sample.step_index, sample.phase, pattern.plan.version)
    if key not in cache:
        cache[key] = pattern.support_polygon_in_world()
    return signed_distance_inside_polygon(sample.zmp_model_in_world, cache[key])


def test_average_speed_of_a_straight_walk(gains: PreviewGains) -> None:
    """Between the touch-downs of steps 4 and 16 the CoM moves 12 step lengths in 12 step
    durations: in the periodic regime the speed equals step_length / step_duration; the
    start-up transient decays as exp(-t / 0.28 s) (e^-14 after 4 s), so 1e-4 relative."""
    config = load_gait_config(GAITS / "straight.toml")
    pattern = _pattern(config, gains)
    samples = pattern.run()
    t = np.array([s.t for s in samples])
    x = np.array([s.com_position_in_world[0] for s in samples])
    t_a, t_b = pattern.plan.steps[4].t_touchdown, pattern.plan.steps[16].t_touchdown
    k_a, k_b = np.searchsorted(t, [t_a - 1e-9, t_b - 1e-9])
    speed = (x[k_b] - x[k_a]) / (t[k_b] - t[k_a])
    nominal = config.step_length / config.step_duration
    assert speed == pytest.approx(nominal, rel=1e-4)
    assert nominal >= 0.2
    final = samples[-1]
    assert final.finished
    # the CoM ends between the final feet, nearly at rest (final DS 1.5 s, shift in 0.5 s)
    assert final.com_position_in_world[:2] == pytest.approx([4.0, 0.0], abs=2e-3)
    assert np.abs(final.com_velocity_in_world).max() < 0.01
    assert final.com_position_in_world[2] == config.com_height


@pytest.mark.parametrize("gait", ["straight", "lateral", "turn", "stop"])
def test_cart_table_zmp_stays_in_the_support_polygon(gait: str, gains: PreviewGains) -> None:
    """In single support the cart-table ZMP of the CoM reference stays on the stance sole,
    at least 6 cm inside its edges (the sole is 7.5 cm from centre to side edge; the
    tracking error of the preview controller is ~2 mm there); in double support it stays in
    the hull of both soles (the start-up excursion is 1.6 cm)."""
    config = load_gait_config(GAITS / f"{gait}.toml")
    pattern = _pattern(config, gains)
    worst = {"single_support": np.inf, "double_support": np.inf}
    polygons: dict[tuple[int, str, int], np.ndarray] = {}
    while not pattern.finished:
        sample = pattern.update(pattern.sample.t + config.dt_control)
        worst[sample.phase] = min(worst[sample.phase], _zmp_margin(pattern, polygons))
    assert worst["single_support"] > 0.06, worst
    assert worst["double_support"] > 0.06, worst


def test_feet_targets(gains: PreviewGains) -> None:
    config = GaitConfig(n_steps=3)
    pattern = _pattern(config, gains)
    step = pattern.plan.steps[1]
    previous: PatternSample | None = None
    max_height = 0.0
    landed = None
    for sample in pattern.run():
        if landed is None and sample.t >= step.t_touchdown:
            landed = sample.foot(step.side).copy()
        stance = [sample.foot(s) for s in sample.stance_sides]
        for foot in stance:
            assert foot.in_contact and foot.position_in_world[2] == 0.0
            assert not np.any(foot.linear_velocity_in_world)
        if sample.swing_side is not None:
            swing = sample.swing_foot
            assert swing is not None and not swing.in_contact
            assert swing.position_in_world[2] >= 0.0
            if sample.step_index == 1:
                max_height = max(max_height, swing.position_in_world[2])
        if previous is not None:  # the feet move continuously (< 1.1 m/s * 1 ms)
            for side in ("left", "right"):
                jump = sample.foot(side).position_in_world - previous.foot(side).position_in_world
                assert np.abs(jump).max() < 1.5e-3
        previous = sample
    assert max_height == pytest.approx(config.swing_height, abs=1e-6)  # 1 ms grid: h * 1e-5
    assert landed is not None and landed.in_contact
    assert landed.position_in_world[:2] == pytest.approx(step.landing.position_in_world)


def test_slip_governor_replan_keeps_the_com_c2(gains: PreviewGains) -> None:
    """Mid-swing, the governor slows down: half-length steps, 1 s swings, 30 % double
    support. Across it the CoM obeys x_{k+1} = A x_k + b u_k exactly (no jump beyond one tick
    of jerk); the plan's 1.2 s lead keeps that jerk small (measured 170 m/s^3, bound
    500 m/s^3: an acceleration step under 0.5 m/s^2, a 4 cm ZMP step) and the cart-table ZMP
    on the sole (measured 5 cm inside; bound: inside)."""
    config = GaitConfig(n_steps=10)
    pattern = _pattern(config, gains)
    t_replan = round((pattern.plan.steps[4].t_liftoff + 0.3) / config.dt_control) * 1e-3
    dt = config.dt_control
    samples = []
    worst = np.inf
    polygons: dict[tuple[int, str, int], np.ndarray] = {}
    replanned = False
    while not pattern.finished:
        if not replanned and pattern.sample.t >= t_replan - 1e-12:
            plan = pattern.plan
            plan.scale_future_step_lengths(pattern.sample.t, 0.5)
            plan.retime_future_steps(
                pattern.sample.t, single_support_duration=1.0, double_support_ratio=0.3
            )
            replanned = True
            k_replan = len(samples)
        sample = pattern.update(pattern.sample.t + dt).copy()
        samples.append(sample)
        worst = min(worst, _zmp_margin(pattern, polygons))
    assert replanned
    a = np.array([s.com_acceleration_in_world for s in samples])
    v = np.array([s.com_velocity_in_world for s in samples])
    c = np.array([s.com_position_in_world for s in samples])
    u = np.array([s.com_jerk_in_world for s in samples])
    assert np.allclose(a[1:] - a[:-1], u[1:] * dt, atol=1e-12, rtol=0.0)
    assert np.allclose(v[1:] - v[:-1], a[:-1] * dt + u[1:] * dt**2 / 2, atol=1e-12, rtol=0.0)
    assert np.allclose(
        c[1:] - c[:-1], v[:-1] * dt + a[:-1] * dt**2 / 2 + u[1:] * dt**3 / 6, atol=1e-12
    )
    assert np.abs(u[k_replan]).max() < 500.0
    assert worst > 0.0
    # the slower plan is followed: the walk ends later and shorter
    assert pattern.plan.t_end > 12.22
    assert samples[-1].com_position_in_world[0] < 2.0


def test_retargeted_swing_stays_continuous(gains: PreviewGains) -> None:
    config = GaitConfig(n_steps=4)
    pattern = _pattern(config, gains)
    step = pattern.plan.steps[1]
    t_retarget = step.t_liftoff + 0.3
    target = step.landing.with_pose(step.landing.x_in_world + 0.03, 0.12, 0.05)
    previous = None
    while pattern.sample.t < step.t_touchdown + 0.05:
        if previous is not None and abs(pattern.sample.t - t_retarget) < 5e-4:
            pattern.plan.retarget_current_swing(pattern.sample.t, target)
        sample = pattern.update(pattern.sample.t + config.dt_control).copy()
        if previous is not None and sample.swing_side == step.side:
            now, before = sample.foot(step.side), previous.foot(step.side)
            # velocity changes by at most (acceleration ~ 10 m/s^2) * dt
            dv = now.linear_velocity_in_world - before.linear_velocity_in_world
            assert np.abs(dv).max() < 0.02
        previous = sample
    landed = pattern.sample.foot(step.side)
    assert landed.in_contact
    assert landed.position_in_world[:2] == pytest.approx(target.position_in_world)
    assert landed.yaw_in_world == pytest.approx(0.05)


def test_errors(gains: PreviewGains) -> None:
    config = GaitConfig(n_steps=2)
    pattern = _pattern(config, gains)
    pattern.update(0.01)
    with pytest.raises(WalkPatternError, match="before the current tick"):
        pattern.update(0.005)
    other = PreviewGains.compute(0.002, 0.78, 9.81, 1.6)
    with pytest.raises(WalkPatternError, match="do not match"):
        _pattern(config, other)
    with pytest.raises(WalkPatternError, match="overlap"):
        _pattern(GaitConfig(step_width=0.1, n_steps=2), gains)
    with pytest.raises(WalkPatternError, match="on the sole"):
        _pattern(GaitConfig(zmp_offset_in_foot=(0.2, 0.0)), gains)


def test_zmp_reference_fast_table_equals_slow_path() -> None:
    """The sliding grid table (fast path) holds exactly what the segment evaluation (slow
    path) gives, across slides, plan changes and past the end of the plan; off the grid,
    window() evaluates the segments."""
    config = GaitConfig(n_steps=6, zmp_offset_in_foot=(0.01, 0.005), zmp_transition="smooth")
    plan = FootstepPlan.from_gait(config, LEFT, RIGHT)
    reference = ZmpReference(
        plan, 0.001, 1600, zmp_offset_in_foot=config.zmp_offset_in_foot, transition="smooth"
    )
    rng = np.random.default_rng(5)
    ticks = np.sort(rng.integers(0, round((plan.t_end + 3.0) / 0.001), 200))
    for i, k in enumerate(ticks):
        if i == 100:
            plan.scale_future_step_lengths(k * 0.001, 0.7)
        window = reference.window_at_tick(int(k))
        expected = reference.sample((k + np.arange(1601)) * 0.001)
        assert np.abs(window - expected).max() <= 1e-15
        assert not window.flags.writeable
    t = 2.3456
    assert reference.window(t) == pytest.approx(reference.sample(t + np.arange(1601) * 1e-3))


def test_zmp_reference_values() -> None:
    config = GaitConfig(n_steps=4, zmp_offset_in_foot=(0.02, 0.01))
    plan = FootstepPlan.from_gait(config, LEFT, RIGHT)
    reference = ZmpReference(
        plan, 0.001, 10, zmp_offset_in_foot=(0.02, 0.01), initial_shift_duration=0.5
    )
    # before the initial shift: the midpoint of the feet, moved forward by the offset
    assert reference.at(0.3) == pytest.approx([0.02, 0.0], abs=1e-15)
    step = plan.steps[1]  # the left foot swings, the right one (0.2, -0.095) carries
    stance_point = [0.2 + 0.02, -0.095 - 0.01]  # outward = -y for the right foot
    for t in np.linspace(step.t_liftoff, step.t_touchdown, 7):
        assert reference.at(t) == pytest.approx(stance_point, abs=1e-15)
    # mid-double support of step 2: halfway between the two single-support points
    t_mid = step.t_touchdown + 0.5 * plan.steps[2].double_support_duration
    landing_point = [0.4 + 0.02, 0.095 + 0.01]
    assert reference.at(t_mid) == pytest.approx(np.mean([stance_point, landing_point], 0))
    # long after the end: the final midpoint
    assert reference.at(plan.t_end + 10.0) == pytest.approx([0.8 + 0.02, 0.0], abs=1e-12)


def test_zmp_reference_rolls_heel_to_toe_and_reshapes_only_after_the_lead() -> None:
    """With a roll the single-support reference moves at constant speed from forward - roll/2
    at lift-off to forward + roll/2 at touch-down, and the double support ends on the heel
    point; a step's own shape (reshape_future_steps) adds to it, never changing the
    reference before t_now + L."""
    config = GaitConfig(n_steps=8, zmp_offset_in_foot=(0.01, 0.0), zmp_roll_in_foot=0.06)
    plan = FootstepPlan.from_gait(config, LEFT, RIGHT)
    reference = ZmpReference(plan, 0.001, 10, zmp_offset_in_foot=(0.01, 0.0), roll_in_foot=0.06)
    step = plan.steps[1]  # the right foot (0.2, -0.095) carries
    for s in np.linspace(0.0, 1.0, 5):
        t = step.t_liftoff + s * step.single_support_duration
        assert reference.at(t) == pytest.approx([0.2 + 0.01 - 0.03 + 0.06 * s, -0.095], abs=1e-12)
    t_now, lead = 2.0, 1.2
    before = reference.sample(np.arange(0.0, t_now + lead, 0.001))
    i0 = plan.reshape_future_steps(t_now, 0.04, 0.02, lead_time=lead)
    assert plan.steps[i0].t_double_support_start > t_now + lead
    assert plan.steps[i0 - 1].t_double_support_start <= t_now + lead
    after = reference.sample(np.arange(0.0, t_now + lead, 0.001))
    assert np.array_equal(before, after)
    step = plan.steps[i0]
    sign = -1.0 if step.stance.side == "left" else 1.0  # inward: towards the other foot
    for s in (0.0, 0.5, 1.0):
        t = step.t_liftoff + s * step.single_support_duration
        expected = [
            step.stance.x_in_world + 0.01 - 0.05 + 0.1 * s,
            step.stance.y_in_world + sign * 0.02,
        ]
        assert reference.at(t) == pytest.approx(expected, abs=1e-12)
    assert all(plan.steps[i].zmp_roll == 0.0 for i in range(i0))
    with pytest.raises(FootstepPlanError, match=r"zmp_roll = -0\.1"):
        plan.reshape_future_steps(t_now, -0.1, 0.0)
