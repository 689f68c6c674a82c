"""Footstep plans: geometry and timing of the nominal gaits, queries, replanning rules,
and the gait configuration (validation, the TOML files)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from slipwalk.controller.footsteps import (
    Footstep,
    FootstepPlan,
    FootstepPlanError,
    feet_overlap,
    support_polygon_in_world,
)
from slipwalk.controller.gait_config import GaitConfig, load_gait_config
from slipwalk.controller.polygon import convex_hull, signed_distance_inside_polygon
from slipwalk.core.errors import ConfigError, FieldError

GAITS = Path(__file__).resolve().parents[1] / "configs" / "gaits"
LEFT = Footstep("left", 0.0, 0.095, 0.0)
RIGHT = Footstep("right", 0.0, -0.095, 0.0)
EXACT = 1e-12  # m, s, rad: sums of a few dozen floating-point terms


def _midpoint(a: Footstep, b: Footstep) -> np.ndarray:
    return 0.5 * (a.position_in_world + b.position_in_world)


def test_straight_plan_positions_and_timing() -> None:
    config = GaitConfig(n_steps=6)
    plan = FootstepPlan.from_gait(config, LEFT, RIGHT, t_start=0.5)
    assert plan.n_steps == 7  # 6 moving steps + the closing step
    sides = [s.side for s in plan.steps]
    assert sides == ["right", "left", "right", "left", "right", "left", "right"]
    for k, step in enumerate(plan.steps[:6], start=1):
        assert step.landing.x_in_world == pytest.approx(k * 0.2, abs=EXACT)
        assert step.landing.y_in_world == pytest.approx(math.copysign(0.095, 0.5 - k % 2))
        assert step.landing.yaw_in_world == 0.0
        assert plan.step_vector(step.index) == pytest.approx((0.2, 0.0, 0.0), abs=EXACT)
    closing = plan.steps[-1]
    assert closing.landing.x_in_world == pytest.approx(1.2, abs=EXACT)
    assert plan.final_foot("left").x_in_world == pytest.approx(1.2, abs=EXACT)
    # timing: initial DS, then SS / DS alternating, final DS
    assert plan.steps[0].t_double_support_start == 0.5
    assert plan.steps[0].t_liftoff == pytest.approx(0.5 + config.initial_double_support_duration)
    for a, b in zip(plan.steps, plan.steps[1:], strict=False):
        assert a.single_support_duration == pytest.approx(0.72, abs=EXACT)
        assert b.t_double_support_start == a.t_touchdown
        assert b.double_support_duration == pytest.approx(0.18, abs=EXACT)
    assert plan.t_end == pytest.approx(plan.steps[-1].t_touchdown + 1.5, abs=EXACT)
    # each step starts where the same foot landed before
    for step in plan.steps[2:]:
        assert step.liftoff == plan.steps[step.index - 2].landing


def test_lateral_plan_never_narrows_the_stance() -> None:
    config = load_gait_config(GAITS / "lateral.toml")
    plan = FootstepPlan.from_gait(config, LEFT, RIGHT)
    assert plan.steps[0].side == "left"  # the leading foot first
    widths = [abs(s.landing.y_in_world - s.stance.y_in_world) for s in plan.steps]
    assert min(widths) == pytest.approx(config.step_width, abs=EXACT)
    assert max(widths) == pytest.approx(config.step_width + 2 * config.lateral_step, abs=EXACT)
    assert all(s.landing.x_in_world == 0.0 and s.landing.yaw_in_world == 0.0 for s in plan.steps)
    final = _midpoint(plan.final_foot("left"), plan.final_foot("right"))
    assert final == pytest.approx([0.0, config.n_steps * config.lateral_step], abs=EXACT)


def test_turn_in_place_rotates_about_the_midpoint() -> None:
    config = load_gait_config(GAITS / "turn.toml")
    plan = FootstepPlan.from_gait(config, LEFT, RIGHT)
    assert plan.steps[0].side == "left"
    feet = {"left": LEFT, "right": RIGHT}
    for step in plan.steps:
        feet[step.side] = step.landing
        if step.side == "right":  # a pair done: in place, the midpoint is back at the origin
            assert _midpoint(feet["left"], feet["right"]) == pytest.approx([0, 0], abs=EXACT)
            assert feet["left"].yaw_in_world == pytest.approx(feet["right"].yaw_in_world)
        relative_yaw = abs(feet["left"].yaw_in_world - feet["right"].yaw_in_world)
        assert relative_yaw <= 2 * config.step_yaw + EXACT
    for side in ("left", "right"):
        assert plan.final_foot(side).yaw_in_world == pytest.approx(math.pi / 2, abs=EXACT)
    left, right = plan.final_foot("left"), plan.final_foot("right")
    assert left.position_in_world == pytest.approx([-config.step_width / 2, 0.0], abs=EXACT)
    assert right.position_in_world == pytest.approx([config.step_width / 2, 0.0], abs=EXACT)
    for step in plan.steps:
        assert not feet_overlap(step.landing, step.stance, 0.24, 0.15)


def test_stop_brings_the_feet_together_then_stands() -> None:
    config = load_gait_config(GAITS / "stop.toml")
    plan = FootstepPlan.from_gait(config, LEFT, RIGHT)
    left, right = plan.final_foot("left"), plan.final_foot("right")
    assert left.x_in_world == pytest.approx(right.x_in_world, abs=EXACT)
    assert left.y_in_world - right.y_in_world == pytest.approx(config.step_width, abs=EXACT)
    assert left.x_in_world == pytest.approx(config.n_steps * config.step_length, abs=EXACT)
    assert plan.t_end - plan.t_last_touchdown == pytest.approx(2.0)
    for t in (plan.t_last_touchdown + 0.1, plan.t_end + 5.0):
        phase = plan.phase_at(t)
        assert phase.phase == "double_support"
        assert phase.stance_sides == ("left", "right")
        assert phase.time_to_touchdown == math.inf
    assert plan.phase_at(plan.t_end + 5.0).progress == 1.0
    # no closing step when the last moving step already ends together (lateral, even count)
    lateral = FootstepPlan.from_gait(load_gait_config(GAITS / "lateral.toml"), LEFT, RIGHT)
    assert lateral.n_steps == 8


def test_phase_queries() -> None:
    plan = FootstepPlan.from_gait(GaitConfig(n_steps=4), LEFT, RIGHT)
    step = plan.steps[1]
    t = step.t_liftoff + 0.25 * step.single_support_duration
    phase = plan.phase_at(t)
    assert phase.phase == "single_support"
    assert phase.step_index == 1
    assert phase.swing_side == "left"
    assert phase.stance_sides == ("right",)
    assert phase.progress == pytest.approx(0.25)
    assert phase.time_to_touchdown == pytest.approx(0.75 * 0.72)
    assert plan.time_to_next_touchdown(t) == pytest.approx(0.75 * 0.72)
    swing = plan.swing_at(t)
    assert swing is not None and swing.liftoff == LEFT and swing.landing == step.landing
    assert plan.stance_feet_at(t) == (step.stance,)
    assert plan.foot_at("left", t) == LEFT  # the lift-off pose while in the air
    t_ds = step.t_double_support_start + 0.5 * step.double_support_duration
    phase = plan.phase_at(t_ds)
    assert phase.phase == "double_support" and phase.step_index == 1
    assert phase.progress == pytest.approx(0.5)
    assert plan.swing_at(t_ds) is None
    assert plan.stance_feet_at(t_ds) == (LEFT, plan.steps[0].landing)
    # boundaries: lift-off starts the swing, touch-down ends it
    assert plan.phase_at(step.t_liftoff).phase == "single_support"
    assert plan.phase_at(step.t_touchdown).phase == "double_support"
    assert plan.phase_at(step.t_touchdown).step_index == 2
    assert plan.phase_at(-1.0).phase == "double_support"  # before the start: standing


def test_replace_future_steps_changes_only_future_steps() -> None:
    plan = FootstepPlan.from_gait(GaitConfig(n_steps=8), LEFT, RIGHT)
    assert plan.replan_lead_time == 1.2
    step = plan.steps[3]
    t_now = step.t_liftoff + 0.3  # mid-swing of step 3
    before = plan.steps
    i0 = plan.first_modifiable_step(t_now)
    assert before[i0 - 1].t_liftoff <= t_now + 1.2 < before[i0].t_liftoff
    assert i0 == 5  # step 4 lifts off 0.9 s after step 3 did, before t_now + L (1.5 s)
    last = before[i0 - 1].landing
    other = "right" if last.side == "left" else "left"
    new = [Footstep(other, last.x_in_world + 0.1, -last.y_in_world, 0.0)]
    version = plan.version
    assert plan.replace_future_steps(t_now, new) == i0
    assert plan.version > version
    assert plan.steps[:i0] == before[:i0]  # frozen: poses and times identical
    assert plan.n_steps == i0 + 1
    assert plan.steps[i0].landing == new[0]
    assert plan.steps[i0].double_support_duration == pytest.approx(0.18)
    assert plan.steps[i0].t_liftoff == before[i0].t_liftoff
    # with no lead, the step right after the swing is free
    plan2 = FootstepPlan.from_gait(GaitConfig(n_steps=8, replan_lead_time=0.0), LEFT, RIGHT)
    assert plan2.first_modifiable_step(t_now) == 4


def test_retime_future_steps() -> None:
    plan = FootstepPlan.from_gait(GaitConfig(n_steps=8), LEFT, RIGHT)
    before = plan.steps
    t_now = before[2].t_liftoff + 0.1
    i0 = plan.retime_future_steps(t_now, single_support_duration=1.0, double_support_ratio=0.3)
    assert plan.steps[:i0] == before[:i0]
    kept_liftoff = before[i0].t_double_support_start <= t_now + plan.replan_lead_time
    for step in plan.steps[i0:]:
        assert step.single_support_duration == pytest.approx(1.0)
        assert step.landing == before[step.index].landing  # positions unchanged
        if step.index == i0 and kept_liftoff:
            assert step.t_liftoff == before[i0].t_liftoff
        else:
            assert step.double_support_duration == pytest.approx(0.3 / 0.7 * 1.0)
    assert plan.nominal_single_support_duration == 1.0
    with pytest.raises(FootstepPlanError, match="double_support_ratio"):
        plan.retime_future_steps(t_now, double_support_ratio=1.0)
    with pytest.raises(FootstepPlanError, match="single_support_duration"):
        plan.retime_future_steps(t_now, single_support_duration=-0.5)


def test_scale_future_step_lengths() -> None:
    plan = FootstepPlan.from_gait(GaitConfig(n_steps=8), LEFT, RIGHT)
    before = plan.steps
    t_now = before[1].t_liftoff + 0.2
    i0 = plan.scale_future_step_lengths(t_now, 0.5)
    assert plan.steps[:i0] == before[:i0]
    for step in plan.steps[i0:]:
        expected = tuple(0.5 * v for v in (0.2, 0.0, 0.0)) if step.index < 8 else (0, 0, 0)
        assert plan.step_vector(step.index) == pytest.approx(expected, abs=EXACT)
        assert step.t_liftoff == before[step.index].t_liftoff  # timing unchanged
    # the walk is shorter by half of the scaled steps
    n_scaled = 8 - i0
    assert plan.final_foot("left").x_in_world == pytest.approx(1.6 - 0.1 * n_scaled, abs=EXACT)
    # factor 1 is the identity (also on a turn), factor 0 steps in place
    turn = FootstepPlan.from_gait(load_gait_config(GAITS / "turn.toml"), LEFT, RIGHT)
    reference = turn.steps
    turn.scale_future_step_lengths(0.0, 1.0)
    for a, b in zip(turn.steps, reference, strict=True):
        assert a.landing.is_same_placement(b.landing, 1e-12)
    with pytest.raises(FootstepPlanError, match="factor"):
        plan.scale_future_step_lengths(t_now, -1.0)


def test_retarget_current_swing_and_errors() -> None:
    plan = FootstepPlan.from_gait(GaitConfig(n_steps=4), LEFT, RIGHT)
    step = plan.steps[0]
    t = step.t_liftoff + 0.1
    target = step.landing.with_pose(0.25, -0.1, 0.05)
    assert plan.retarget_current_swing(t, target) == 0
    assert plan.steps[0].landing == target
    assert plan.steps[1].stance == target
    with pytest.raises(FootstepPlanError, match="no swing"):
        plan.retarget_current_swing(0.1, target)
    with pytest.raises(FootstepPlanError, match="side"):
        plan.retarget_current_swing(t, Footstep("left", 0.0, 0.0, 0.0))
    with pytest.raises(FootstepPlanError, match="side"):
        Footstep("middle", 0.0, 0.0, 0.0)  # type: ignore[arg-type]
    with pytest.raises(FootstepPlanError, match="finite"):
        Footstep("left", math.nan, 0.0, 0.0)
    with pytest.raises(FootstepPlanError, match="initial feet"):
        FootstepPlan(
            RIGHT,
            LEFT,
            [],
            single_support_durations=0.7,
            double_support_durations=0.2,
            initial_double_support_duration=1.0,
            final_double_support_duration=1.0,
            step_width=0.19,
        )


def test_standing_plan_and_extension() -> None:
    plan = FootstepPlan.from_gait(GaitConfig(n_steps=0), LEFT, RIGHT)
    assert plan.n_steps == 0
    assert plan.t_end == pytest.approx(1.0 + 1.5)
    assert plan.phase_at(1.0).phase == "double_support"
    # extend a walk in its final double support: the new step lifts off no earlier than one
    # double support (0.18 s) after now
    walk = FootstepPlan.from_gait(GaitConfig(n_steps=2, replan_lead_time=0.0), LEFT, RIGHT)
    t_now = walk.t_last_touchdown + 0.5
    last = walk.final_foot("left")
    walk.replace_future_steps(t_now, [Footstep("right", last.x_in_world, -0.095, 0.0)])
    assert walk.steps[-1].t_liftoff == pytest.approx(t_now + 0.18)


def test_hull_and_distance_match_a_brute_force_reference() -> None:
    """The monotone chain against the definition (every point on the inner side of every
    hull edge, every hull vertex an input point), the signed distance against the distance
    to the nearest edge segment, on random sole-like point sets."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        points = rng.normal(0.0, 0.2, (int(rng.integers(3, 9)), 2))
        hull = convex_hull(points)
        assert all(any(np.array_equal(v, p) for p in points) for v in hull)
        edges = np.roll(hull, -1, axis=0) - hull
        for a, e in zip(hull, edges, strict=True):
            cross = e[0] * (points[:, 1] - a[1]) - e[1] * (points[:, 0] - a[0])
            assert np.all(cross >= -1e-12)  # counter-clockwise, nothing outside
        z = rng.normal(0.0, 0.2, 2)
        to_segments = []
        for a, e in zip(hull, edges, strict=True):
            s = np.clip((z - a) @ e / (e @ e), 0.0, 1.0)
            to_segments.append(float(np.linalg.norm(z - (a + s * e))))
        inside = all(
            e[0] * (z[1] - a[1]) - e[1] * (z[0] - a[0]) > 0.0
            for a, e in zip(hull, edges, strict=True)
        )
        distance = signed_distance_inside_polygon(z, hull)
        if inside:  # inside a convex polygon: the nearest boundary point is on the nearest edge
            assert distance == pytest.approx(min(to_segments), abs=EXACT)
        else:  # outside: negative, and no farther than the true distance
            assert distance < 0.0
            assert -distance <= min(to_segments) + EXACT


def test_support_polygon_and_distance() -> None:
    polygon = support_polygon_in_world([LEFT, RIGHT], 0.24, 0.15)
    assert polygon.shape == (4, 2)
    assert signed_distance_inside_polygon(np.array([0.0, 0.0]), polygon) == pytest.approx(0.12)
    single = support_polygon_in_world([LEFT], 0.24, 0.15)
    assert signed_distance_inside_polygon(LEFT.position_in_world, single) == pytest.approx(0.075)
    assert signed_distance_inside_polygon(np.array([0.0, -0.1]), single) < 0.0
    assert feet_overlap(LEFT, LEFT.with_pose(0.1, 0.12, 0.3), 0.24, 0.15)
    assert not feet_overlap(LEFT, RIGHT, 0.24, 0.15)


def test_gait_config_validation_and_files() -> None:
    with pytest.raises(FieldError, match="single_support_duration"):
        GaitConfig(single_support_duration=-0.7)
    with pytest.raises(FieldError, match="double_support_ratio"):
        GaitConfig(double_support_ratio=1.0)
    with pytest.raises(FieldError, match="initial_zmp_shift_duration"):
        GaitConfig(initial_double_support_duration=0.4, initial_zmp_shift_duration=0.5)
    with pytest.raises(FieldError, match="n_steps"):
        GaitConfig(n_steps=-1)
    config = GaitConfig()
    assert config.double_support_duration == pytest.approx(0.18)
    assert config.step_length / config.step_duration >= 0.2  # m/s, the nominal speed asked for
    for name in ("straight", "lateral", "turn", "stop"):
        loaded = load_gait_config(GAITS / f"{name}.toml")
        assert loaded.dt_control == 0.001
    assert load_gait_config(GAITS / "straight.toml") == GaitConfig()
    straight = load_gait_config(GAITS / "straight.toml")
    assert straight.n_steps == 20
    with pytest.raises(ConfigError, match="step_lenght"):
        load_gait_config(GAITS / "straight.toml", ["gait.step_lenght=0.3"])
