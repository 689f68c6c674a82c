"""The gating of the walker by the slip predictor (controller/reactions.py), on synthetic
inputs: cone tightening, the governor stretching the steps, hysteresis, recovery, the
immediate reaction to a slip, and the baseline doing nothing."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from slipwalk.controller.footsteps import Footstep
from slipwalk.controller.gait_config import GaitConfig
from slipwalk.controller.reactions import FootEstimate, SlipReactions
from slipwalk.controller.reactions_config import (
    GovernorConfig,
    ProbeConfig,
    ReactionsConfig,
    TighteningConfig,
)
from slipwalk.controller.walk_pattern import WalkPattern

DT = 0.001
LOADS = np.array([550.0, 550.0])  # N on each ankle: both feet loaded enough to probe


def make(mode: str = "slip_aware", **cfg) -> tuple[SlipReactions, WalkPattern]:
    gait = GaitConfig()
    pattern = WalkPattern(
        gait,
        Footstep("left", 0.0, 0.095, 0.0),
        Footstep("right", 0.0, -0.095, 0.0),
        foot_length=0.24,
        foot_width=0.15,
    )
    reactions = SlipReactions(ReactionsConfig(mode=mode, **cfg), pattern, gait.mu_nominal, DT)
    return reactions, pattern


def est(state: int = 0, detected: bool = False, mu_c: float = 0.8, margin: float = 0.05):
    return FootEstimate(state, detected, mu_c, mu_c - margin)


def step(reactions, pattern, t, estimates, loads=None):
    """One tick of the pattern and the reactions (``loads``: the ankle loads, for the probe)."""
    sample = pattern.update(t)
    stance = tuple(sample.stance_sides)
    c = sample.com_position_in_world
    v = sample.com_velocity_in_world
    return reactions.update(sample.t, stance, estimates, c, v, loads), sample


def test_baseline_returns_the_nominal_mu_and_never_edits_the_plan() -> None:
    reactions, pattern = make("none")
    version = pattern.plan.version
    for k in range(3000):
        mu, _ = step(reactions, pattern, k * DT, {f: est(2, True, 0.1) for f in ("left", "right")})
        assert mu == {"left": 0.8, "right": 0.8}
    assert pattern.plan.version == version
    assert reactions.sigma == 1.0


def test_a_flagged_foot_lowers_its_mu_in_the_qp() -> None:
    """mu_QP = min(nominal, max(floor, mu_c - min(mu_ms, (1 - rho) mu_c))) per foot."""
    reactions, pattern = make()
    mu, _ = step(reactions, pattern, 0.0, {"left": est(0, False, 0.3), "right": est()})
    assert mu["left"] == pytest.approx(0.25)  # 0.3 - 0.05
    assert mu["right"] == pytest.approx(0.75)
    mu, _ = step(reactions, pattern, DT, {"left": est(2, True, 0.05), "right": est()})
    assert mu["left"] == pytest.approx(0.04)  # the margin capped at 20 % of 0.05
    mu, _ = step(reactions, pattern, 2 * DT, {"left": est(2, True, 0.01), "right": est()})
    assert mu["left"] == TighteningConfig().floor  # never below the floor
    mu, _ = step(reactions, pattern, 3 * DT, {"left": est(0, False, 2.0), "right": est()})
    assert mu["left"] == 0.8  # never above the nominal value


def _durations(plan, first: int) -> list[float]:
    return [s.single_support_duration for s in plan.steps[first:]]


def test_flags_stretch_the_coming_steps_then_recovery_restores_them() -> None:
    reactions, pattern = make()
    plan = pattern.plan
    nominal_ss = plan.steps[-2].single_support_duration
    nominal_len = abs(plan.step_vector(len(plan.steps) - 3)[0])
    # Walk 3 s with the stance feet flagged tends_to_slip, their estimate lowered to 0.5 by an
    # earlier slip (a floor the plan still passes on: only the flags slow the walk).
    t = 0.0
    for k in range(3000):
        t = k * DT
        step(reactions, pattern, t, {f: est(1, False, 0.5) for f in ("left", "right")})
    assert reactions.sigma < 1.0
    late = plan.steps[-2]
    assert late.single_support_duration > nominal_ss  # longer steps ...
    assert abs(plan.step_vector(len(plan.steps) - 3)[0]) < nominal_len  # ... shorter ones
    assert (
        late.double_support_duration / (late.double_support_duration + late.single_support_duration)
        > GaitConfig().double_support_ratio
    )  # ... with more double support
    slowed = reactions.sigma
    # Hysteresis: right after the flags stop, nothing is released yet.
    t0 = t
    for k in range(1, 1000):
        step(reactions, pattern, t0 + k * DT, {f: est() for f in ("left", "right")})
    assert reactions.sigma == slowed
    # Recovery: flag-free for long enough, the level returns to the nominal gait.
    for k in range(1000, 15000):
        step(reactions, pattern, t0 + k * DT, {f: est() for f in ("left", "right")})
        if reactions.sigma == 1.0:
            break
    assert reactions.sigma == 1.0


def test_flags_against_the_prior_do_not_slow_the_walk() -> None:
    """Before any slip the estimate is the prior: a force near it says nothing about the floor
    and the governor ignores it (the plan check still guards the plan)."""
    reactions, pattern = make()
    version = pattern.plan.version
    for k in range(3000):
        step(reactions, pattern, k * DT, {f: est(1, False, 0.8) for f in ("left", "right")})
    assert reactions.sigma == 1.0 and pattern.plan.version == version


def test_a_low_estimate_caps_the_level_through_the_plan_check() -> None:
    """With mu_c = 0.1 under the stance feet (no flags at all), the plan check slows the walk
    until the planned |c''| / g stays below 0.1 minus the margin."""
    reactions, pattern = make()
    for k in range(1500):
        step(reactions, pattern, k * DT, {f: est(0, False, 0.1) for f in ("left", "right")})
    assert reactions.plan_checks >= 1
    assert reactions.sigma < 1.0
    assert reactions.governor is not None
    assert reactions.governor.ceiling < 1.0


def test_the_plan_check_runs_again_at_recheck_interval_only_while_it_holds_the_gait_back() -> None:
    """With a steady estimate (no change to trigger a check), recheck_interval runs the check
    every 0.1 s while its ceiling is under 1 (0.1 under both feet), and not at all beyond the
    touch-downs while the nominal gait passes (0.8)."""
    counts = {}
    for mu in (0.1, 0.8):
        for interval in (0.0, 0.1):
            reactions, pattern = make(recheck_interval=interval)
            for k in range(3000):
                step(reactions, pattern, k * DT, {f: est(0, False, mu) for f in ("left", "right")})
            counts[mu, interval] = reactions.plan_checks
    assert counts[0.1, 0.1] >= counts[0.1, 0.0] + 20  # about 3 s / 0.1 s while slowed
    assert counts[0.8, 0.1] == counts[0.8, 0.0]  # the nominal gait passes: no recheck


def test_the_plan_check_can_take_the_swing_foots_estimate_too() -> None:
    """A low estimate (0.1) on the foot that swings first, 0.8 on the other: with check_feet
    = "stance" the checks of its single support see only the stance foot's 0.8, and the walk
    keeps its pace through it; with "both" they take the 0.1 of the floor just walked on."""
    levels = {}
    for feet in ("stance", "both"):
        reactions, pattern = make(check_feet=feet)
        first = pattern.plan.steps[0]
        swing, t_liftoff = first.side, first.t_liftoff
        other = "right" if swing == "left" else "left"
        for k in range(round((t_liftoff + 0.2) / DT)):
            t = k * DT
            # 0.8 under both feet until the lift-off, so that the first checks pass
            low = 0.1 if t >= t_liftoff else 0.8
            step(reactions, pattern, t, {swing: est(0, False, low), other: est(0, False, 0.8)})
        levels[feet] = reactions.sigma
    assert levels["stance"] == 1.0
    assert levels["both"] < 1.0


def test_a_slipping_stance_foot_gets_an_immediate_reaction() -> None:
    reactions, pattern = make()
    for k in range(1200):
        step(reactions, pattern, k * DT, {f: est() for f in ("left", "right")})
    sample = pattern.update(1.2)
    before = pattern.com_state().position_in_world.copy()
    measured_com = sample.com_position_in_world + np.array([-0.03, 0.01, 0.0])
    stance = tuple(sample.stance_sides)
    estimates = {f: est() for f in ("left", "right")}
    estimates[stance[0]] = est(2, True, 0.1)
    reactions.update(sample.t, stance, estimates, measured_com, sample.com_velocity_in_world)
    assert reactions.slip_reactions == 1
    # The preview CoM reference moved onto the measured CoM (re-anchoring, gain 1).
    after = pattern.com_state().position_in_world
    np.testing.assert_allclose(after, measured_com[:2], atol=1e-12)
    assert not np.allclose(after, before)
    # The same slip continuing is one reaction, not one per tick.
    reactions.update(sample.t + DT, stance, estimates, measured_com, sample.com_velocity_in_world)
    assert reactions.slip_reactions == 1


def _probe_slip(
    on_slip: str, slip_after: float = 0.045, slip_min_level: float = 0.0, other_mu: float = 0.8
) -> tuple[float, float]:
    """Walk to the first touch-down, let its probe push the new foot, fire the detector on it
    ``slip_after`` s after the touch-down (the pair starts rising 30 ms after it and takes
    25 ms): the governor's level just before and just after that tick."""
    reactions, pattern = make(
        probe=ProbeConfig(enabled=True, on_slip=on_slip, slip_min_level=slip_min_level),
        governor=GovernorConfig(attack_on="probe_slips", sigma_min=0.3, slip_attack_factor=0.6),
    )
    landing = pattern.plan.steps[1]
    t_touchdown = pattern.plan.steps[0].t_touchdown
    new_foot = pattern.plan.steps[0].side
    assert landing.t_double_support_start == pytest.approx(t_touchdown)
    sigma_before = 1.0
    for k in range(round((t_touchdown + 0.2) / DT)):
        t = k * DT
        slipped = t >= t_touchdown + slip_after
        estimates = {f: est(mu_c=0.8 if f == new_foot else other_mu) for f in ("left", "right")}
        if slipped:
            estimates[new_foot] = est(2, True, 0.8)
        sigma_before = reactions.sigma
        step(reactions, pattern, t, estimates, LOADS)
        if slipped:
            break
    assert reactions.probe is not None
    assert [r.outcome for r in reactions.probe.records] == ["slipped"]
    return sigma_before, reactions.sigma


def test_a_probe_that_slips_slows_the_walk_on_that_tick() -> None:
    """ "attack": sigma times the slip attack factor; "slowest": sigma_min at once (the floor
    ahead is worse than the estimate by an amount the probe cannot tell)."""
    before, after = _probe_slip("attack")
    assert before == 1.0 and after == pytest.approx(0.6)
    before, after = _probe_slip("slowest")
    assert before == 1.0 and after == pytest.approx(0.3)


def test_a_slip_before_the_probe_has_pushed_is_the_foots_own() -> None:
    """With slip_min_level = 0.5, a slip 3 ms into the rise (an eighth of the pair) does not
    count as the probe's; one at 15 ms (0.6 of it) does."""
    before, after = _probe_slip("slowest", slip_after=0.033, slip_min_level=0.5)
    assert before == 1.0 and after == 1.0
    before, after = _probe_slip("slowest", slip_after=0.045, slip_min_level=0.5)
    assert before == 1.0 and after == pytest.approx(0.3)


def _probe_slip_then_estimate(other_mu: float, slip_mu: float) -> list[float]:
    """ "slowest_on_a_new_floor": the first touch-down's probe slips 45 ms after it for 5 ms,
    then the new foot's estimate drops to ``slip_mu`` (Step 5 at the end of the slip); the
    other foot's estimate is ``other_mu`` throughout. The level at the tick before the slip,
    at its last tick, and at the tick the estimate drops."""
    reactions, pattern = make(
        probe=ProbeConfig(enabled=True, on_slip="slowest_on_a_new_floor"),
        governor=GovernorConfig(attack_on="probe_slips", sigma_min=0.3),
    )
    first = pattern.plan.steps[0]
    new_foot, t_touchdown = first.side, first.t_touchdown
    t_slip, t_end = t_touchdown + 0.045, t_touchdown + 0.050
    levels = []
    for k in range(round((t_end + 0.001) / DT) + 1):
        t = k * DT
        estimates = {f: est(mu_c=other_mu) for f in ("left", "right")}
        estimates[new_foot] = est(mu_c=0.8)
        if t_slip - 1e-9 <= t < t_end - 1e-9:
            estimates[new_foot] = est(2, True, 0.8)
        elif t >= t_end - 1e-9:
            estimates[new_foot] = est(0, False, slip_mu)
        step(reactions, pattern, t, estimates, LOADS)
        if abs(t - (t_slip - DT)) < 1e-9 or abs(t - (t_end - DT)) < 1e-9 or abs(t - t_end) < 1e-9:
            levels.append(reactions.sigma)
    return levels


def test_a_probe_slip_on_the_other_foots_floor_leaves_the_speed_to_the_plan_check() -> None:
    """ "slowest_on_a_new_floor" waits for the slip's estimate: below half the other foot's
    (0.1 against 0.8) the floor changed under the step, sigma_min at once; 0.1 against 0.15
    is the floor the other foot stands on, and the level stays where the plan check puts it."""
    before, during, after = _probe_slip_then_estimate(other_mu=0.8, slip_mu=0.1)
    assert before == during == 1.0 and after == pytest.approx(0.3)
    before, during, after = _probe_slip_then_estimate(other_mu=0.15, slip_mu=0.1)
    assert before == during and after > 0.3


def test_the_next_foot_measures_the_new_floor_and_the_plan_check_sets_the_pace() -> None:
    """ "slowest_on_a_new_floor": the first foothold's probe slips and its estimate ends at
    0.15 against the other foot's 0.8 (a new floor: sigma_min); the next foothold's probe
    slips and its estimate ends at 0.1, a step further on: that measures the new floor, the
    slowest gait is lifted and the level is the plan check's ceiling for 0.1."""
    reactions, pattern = make(
        probe=ProbeConfig(enabled=True, on_slip="slowest_on_a_new_floor"),
        governor=GovernorConfig(attack_on="probe_slips", sigma_min=0.3),
    )
    mu = {"left": 0.8, "right": 0.8}
    after_slip = [0.15, 0.1]  # each foothold's estimate once its probe slip has ended
    landings: list[tuple[str, float]] = []
    before = tuple(pattern.update(0.0).stance_sides)
    levels = []
    t = 0.0
    while t < 12.0 and not (len(landings) == 2 and t > landings[1][1] + 0.1):
        t += DT
        estimates = {f: est(0, False, mu[f], 0.0) for f in ("left", "right")}
        for foot, t_land in landings[:2]:
            if t_land + 0.045 - 1e-9 <= t < t_land + 0.050 - 1e-9:
                estimates[foot] = est(2, True, mu[foot], 0.0)
            elif abs(t - (t_land + 0.050)) < 0.5 * DT:
                mu[foot] = after_slip[landings.index((foot, t_land))]
                estimates[foot] = est(0, False, mu[foot], 0.0)
        _, sample = step(reactions, pattern, t, estimates, LOADS)
        now = tuple(sample.stance_sides)
        landed = [f for f in now if f not in before]
        if len(now) == 2 and len(landed) == 1:
            if landings:
                levels.append(reactions.sigma)  # the level as the second foot lands
            landings.append((landed[0], t))
        before = now
    assert len(landings) >= 2
    assert levels[0] == pytest.approx(0.3)  # the first probe's new floor
    assert reactions.governor is not None
    assert reactions.sigma > 0.3
    assert reactions.sigma == pytest.approx(reactions.governor.ceiling)
    assert reactions.governor.level == 1.0


def _probe_ratio_at_a_touchdown(slow_down: bool) -> tuple[float, float]:
    """With ``ratio_source = "plan"``: the ratio the probe of a touch-down is set to, and the
    peak |c''| / g of the single support after it, from the pattern itself stepped forward
    tick by tick on a copy (the slow, obvious reference of the plan check's simulation)."""
    reactions, pattern = make(probe=ProbeConfig(enabled=True, ratio_source="plan"))
    assert reactions.probe is not None and reactions.governor is not None
    plan = pattern.plan
    if slow_down:
        reactions.governor.slowest(0.0)  # lands after the lead time: steps 2 on are slower
    index = next(
        s.index for s in plan.steps if s.t_double_support_start > plan.replan_lead_time + 1.0
    )
    k = 0
    while k * DT < plan.steps[index].t_double_support_start + 1.5 * DT:  # the touch-down tick
        step(reactions, pattern, k * DT, {f: est() for f in ("left", "right")}, LOADS)
        k += 1
    coming = plan.steps[index]  # as the governor's edits left it
    ratio = reactions.probe.ratio
    ahead = copy.deepcopy(pattern)
    peak = 0.0
    while k * DT < coming.t_touchdown + 0.5 * DT:
        s = ahead.update(k * DT)
        if k * DT >= coming.t_liftoff - 0.5 * DT:
            a = s.com_acceleration_in_world
            peak = max(peak, float(np.hypot(a[0], a[1])) / GaitConfig().gravity)
        k += 1
    return ratio, peak


def test_a_plan_probe_asks_what_the_coming_single_support_needs() -> None:
    """ratio = plan_factor x the peak planned |c''| / g of the coming single support, the
    peak taken from the pattern stepped forward; a slower gait asks the floor for less."""
    factor = ProbeConfig().plan_factor
    nominal, peak = _probe_ratio_at_a_touchdown(slow_down=False)
    assert nominal == pytest.approx(factor * peak, rel=1e-6)
    slow, slow_peak = _probe_ratio_at_a_touchdown(slow_down=True)
    assert slow == pytest.approx(max(ProbeConfig().min_ratio, factor * slow_peak), rel=1e-6)
    assert slow < nominal < ProbeConfig().ratio


def _new_foot_cones(new_foot_rule: str, probe_holds: bool) -> list[tuple[float, float, float]]:
    """Walk to the first touch-down with the new foot's estimate 0.8 and the other's 0.1:
    per double-support tick, (time since touch-down, the new foot's mu_QP, the other's)."""
    reactions, pattern = make(
        tightening=TighteningConfig(new_foot=new_foot_rule, keep_share=1.0),
        probe=ProbeConfig(enabled=probe_holds, ratio=0.05),
    )
    first = pattern.plan.steps[0]
    new_foot, t_touchdown = first.side, first.t_touchdown
    other = "right" if new_foot == "left" else "left"
    out = []
    for k in range(round((t_touchdown + 0.3) / DT)):
        t = k * DT
        estimates = {new_foot: est(0, False, 0.8, 0.0), other: est(0, False, 0.1, 0.0)}
        mu, sample = step(reactions, pattern, t, estimates, LOADS)
        if t >= t_touchdown - 1e-9 and len(sample.stance_sides) == 2:
            out.append((t - t_touchdown, mu[new_foot], mu[other]))
    return out


def test_a_new_foot_is_no_better_than_the_other_until_its_floor_has_answered() -> None:
    """ "own": the new foot's cone is its own estimate (0.8) from the touch-down;
    "no_better_than_the_other": the other foot's (0.1) until a probe holds on the new foot
    (then its own again), or for the whole double support without a probe."""
    own = _new_foot_cones("own", probe_holds=False)
    assert own and all(m == pytest.approx(0.8) for _, m, _ in own)
    capped = _new_foot_cones("no_better_than_the_other", probe_holds=False)
    assert capped and all(m == pytest.approx(o) == pytest.approx(0.1) for _, m, o in capped)
    probed = _new_foot_cones("no_better_than_the_other", probe_holds=True)
    # settle 30 ms, rise 25 ms, hold 15 ms: held 70 ms after the touch-down; while the pair
    # is on, the probe opens the cone to cone_headroom * ratio.
    before = [m for dt, m, _ in probed if dt < 0.03 - 1e-9]
    after = [m for dt, m, _ in probed if dt > 0.07 + 0.002]
    assert before and all(m == pytest.approx(0.1) for m in before)
    assert after and all(m == pytest.approx(0.8) for m in after)
