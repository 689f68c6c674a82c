"""Slip governor and plan check (issue 5): sigma -> gait, edits beyond the replan lead time,
debounce and hysteresis, no chattering, recovery without compounding, a C2 CoM across edits,
the required friction against a full walk, and the check that lowers sigma until it passes.

Inputs are synthetic flag signals (seeded where random). Tolerances are stated where they are
used: exact replays of the same arithmetic to 1e-12, FFT round-off to 1e-9, and bounds derived
from the preview gains rather than measured.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from slipwalk.controller.footsteps import Footstep, FootstepPlan
from slipwalk.controller.friction_demand import (
    FrictionDemand,
    PlanCheckError,
    PreviewStart,
    required_friction,
)
from slipwalk.controller.gait_config import GaitConfig
from slipwalk.controller.plan_check import PlanCheck
from slipwalk.controller.polygon import signed_distance_inside_polygon
from slipwalk.controller.preview import PreviewGains
from slipwalk.controller.reactions_config import (
    GovernorConfig,
    PlanCheckConfig,
    ReactionsConfig,
    load_reactions_config,
)
from slipwalk.controller.slip_governor import GovernorError, SlipGovernor, gait_scale
from slipwalk.controller.walk_pattern import PatternSample, WalkPattern
from slipwalk.core.errors import ConfigError, FieldError

REACTIONS = Path(__file__).resolve().parents[1] / "configs" / "reactions"
LEFT = Footstep("left", 0.0, 0.095, 0.0)
RIGHT = Footstep("right", 0.0, -0.095, 0.0)
SOLE = {"foot_length": 0.24, "foot_width": 0.15}  # m, SURALP (Table I)
DT = 0.001  # s, the gait's control period
EXACT = 1e-12  # s, m, rad: the same arithmetic replayed, or a few roundings of it
NO_SLIP, TENDS, SLIPPING = 0, 1, 2

FlagSignal = Callable[[int], int]  # tick -> state of the stance feet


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


def _plan(n_steps: int) -> FootstepPlan:
    return FootstepPlan.from_gait(GaitConfig(n_steps=n_steps), LEFT, RIGHT)


def _pattern(gains: PreviewGains, n_steps: int) -> WalkPattern:
    return WalkPattern(GaitConfig(n_steps=n_steps), LEFT, RIGHT, gains=gains, **SOLE)  # type: ignore[arg-type]


def _stance(plan: FootstepPlan, t: float, state: int) -> dict[str, int]:
    """The given state on every stance foot of the plan at ``t``."""
    return {side: state for side in plan.phase_at(t).stance_sides}


def _drive(governor: SlipGovernor, k_from: int, k_to: int, signal: FlagSignal) -> list[float]:
    """Update the governor at ticks k_from .. k_to - 1; returns the effective sigma per tick."""
    plan = governor.plan
    sigmas = []
    for k in range(k_from, k_to):
        t = k * DT
        governor.update(t, _stance(plan, t, signal(k)))
        sigmas.append(governor.sigma)
    return sigmas


def _episode(k_on: int, k_off: int, state: int = TENDS) -> FlagSignal:
    """Flagged at ticks [k_on, k_off), no_slip elsewhere."""
    return lambda k: state if k_on <= k < k_off else NO_SLIP


def _tick(t: float) -> int:
    return round(t / DT)


# --------------------------------------------------------------------------------------------
# sigma -> gait, configuration
# --------------------------------------------------------------------------------------------


def test_gait_scale_follows_the_documented_map() -> None:
    config = GovernorConfig(single_support_exponent=0.5, step_length_exponent=2.0)
    for sigma in (1.0, 0.8, 0.55, 0.4):
        scale = gait_scale(sigma, 0.72, 0.2, config)
        assert scale.single_support_duration == pytest.approx(0.72 / sigma**0.5, abs=EXACT)
        assert scale.step_length_factor == pytest.approx(sigma**2, abs=EXACT)
        r = 0.2 + (1.0 - sigma) * (0.5 - 0.2)
        assert scale.double_support_ratio == pytest.approx(r, abs=EXACT)
        assert scale.double_support_duration == pytest.approx(r / (1 - r) * 0.72 / sigma**0.5)
        assert scale.speed_factor(0.9) == pytest.approx(sigma**2 * 0.9 / scale.step_duration)
    nominal = gait_scale(1.0, 0.72, 0.2, GovernorConfig())
    assert (nominal.single_support_duration, nominal.double_support_duration) == pytest.approx(
        (0.72, 0.18), abs=EXACT
    )
    slowest = gait_scale(0.4, 0.72, 0.2, GovernorConfig())  # the numbers quoted in the docs
    assert slowest.single_support_duration == pytest.approx(1.8)
    assert slowest.double_support_ratio == pytest.approx(0.38)
    assert slowest.speed_factor(0.9) == pytest.approx(0.124, abs=1e-3)
    with pytest.raises(GovernorError, match="sigma"):
        gait_scale(0.3, 0.72, 0.2, GovernorConfig())
    with pytest.raises(GovernorError, match="double_support_ratio_max"):
        SlipGovernor(
            FootstepPlan.from_gait(GaitConfig(double_support_ratio=0.6), LEFT, RIGHT),
            GovernorConfig(),
        )


def test_configuration_defaults_example_file_and_errors() -> None:
    assert load_reactions_config(REACTIONS / "governor_example.toml") == ReactionsConfig()
    changed = load_reactions_config(
        REACTIONS / "governor_example.toml", ["reactions.governor.sigma_min=0.5"]
    )
    assert changed.governor.sigma_min == 0.5
    with pytest.raises(FieldError, match="slip_attack_factor"):
        GovernorConfig(attack_factor=0.6, slip_attack_factor=0.7)
    with pytest.raises(FieldError, match="attack_factor"):
        GovernorConfig(attack_factor=1.0)
    with pytest.raises(ConfigError, match=r"did you mean 'reactions\.governor\.release_time'"):
        load_reactions_config(
            REACTIONS / "governor_example.toml", ["reactions.governor.release_tme=1"]
        )
    with pytest.raises(ConfigError, match=r"plan_check\.window"):
        load_reactions_config(
            REACTIONS / "governor_example.toml", ["reactions.plan_check.window=later"]
        )


def test_bad_inputs_raise_specific_errors() -> None:
    governor = SlipGovernor(_plan(4), GovernorConfig())
    governor.update(1.0, {"left": NO_SLIP})
    with pytest.raises(GovernorError, match="time must not go back"):
        governor.update(0.5, {})
    with pytest.raises(GovernorError, match="'middle'"):
        governor.update(1.1, {"middle": TENDS})
    with pytest.raises(GovernorError, match="must be 0, 1 or 2"):
        governor.update(1.2, {"right": 3})
    with pytest.raises(GovernorError, match="ceiling"):
        governor.set_ceiling(1.3, math.nan)


# --------------------------------------------------------------------------------------------
# attack: what the plan becomes
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("state", "factor_key"), [(TENDS, "attack_factor"), (SLIPPING, "slip_attack_factor")]
)
def test_flagged_stance_foot_stretches_the_steps_beyond_the_lead_time(
    state: int, factor_key: str
) -> None:
    """Flags from 3.0 s: after trigger_time the level drops by the factor; every step that lifts
    off within the lead time after the attack is untouched; every later one has the longer
    swing T_ss0 / sigma^a, the larger double-support share and the step vector times sigma^b."""
    config = GovernorConfig()
    plan = _plan(12)
    before = plan.steps
    vectors = [plan.step_vector(i) for i in range(plan.n_steps)]
    governor = SlipGovernor(plan, config)
    k_on = _tick(3.0)
    _drive(governor, _tick(2.0), k_on + 100, _episode(k_on, k_on + 100, state))
    sigma = getattr(config, factor_key)
    t_attack = (k_on + round(config.trigger_time / DT)) * DT
    assert len(governor.history) == 1
    change = governor.history[0]
    assert change.t == pytest.approx(t_attack, abs=EXACT)
    assert change.sigma == pytest.approx(sigma, abs=EXACT)
    assert change.cause == ("attack" if state == TENDS else "slip_attack")
    scale = governor.gait_at(sigma)
    assert scale.single_support_duration > 0.72 and scale.double_support_ratio > 0.2
    t_frozen = t_attack + plan.replan_lead_time
    frozen = [s for s in before if s.t_liftoff <= t_frozen]
    assert any(s.t_liftoff > t_attack for s in frozen)  # a future step inside the lead time
    assert change.first_changed_step == len(frozen) < plan.n_steps - 2
    for old, new in zip(before, plan.steps, strict=True):
        if old.t_liftoff <= t_frozen:
            assert new == old  # poses and times
            continue
        assert new.single_support_duration == pytest.approx(scale.single_support_duration)
        if new.t_double_support_start > t_frozen:
            assert new.double_support_duration == pytest.approx(scale.double_support_duration)
        else:  # a double support already begun within the lead time keeps its lift-off
            assert new.t_liftoff == old.t_liftoff
        expected = tuple(scale.step_length_factor * v for v in vectors[new.index])
        assert plan.step_vector(new.index) == pytest.approx(expected, abs=EXACT)
    assert plan.steps[-2].landing.x_in_world < before[-2].landing.x_in_world - 0.1  # shorter
    assert plan.t_end > before[-1].t_touchdown + 1.0  # slower


# --------------------------------------------------------------------------------------------
# hysteresis
# --------------------------------------------------------------------------------------------


def test_bursts_shorter_than_trigger_time_do_nothing() -> None:
    """Seeded random bursts on random stance feet, each flagged run spanning less than
    trigger_time (at most 19 ticks of 1 ms for 20 ms), and a 1-tick-on / 1-tick-off signal:
    the level never moves and the plan is never edited."""
    config = GovernorConfig()
    plan = _plan(12)
    governor = SlipGovernor(plan, config)
    version = plan.version
    rng = np.random.default_rng(5)
    max_ticks = round(config.trigger_time / DT)  # a run of n ticks spans (n - 1) ms
    k = _tick(1.0)
    while k < _tick(8.0):
        for _ in range(int(rng.integers(1, 40))):  # quiet gap
            governor.update(k * DT, _stance(plan, k * DT, NO_SLIP))
            k += 1
        state = int(rng.choice([TENDS, SLIPPING]))
        for _ in range(int(rng.integers(1, max_ticks + 1))):
            t = k * DT
            feet = plan.phase_at(t).stance_sides
            flagged = {side: NO_SLIP for side in feet}
            flagged[feet[int(rng.integers(len(feet)))]] = state  # one foot only per burst
            governor.update(t, flagged)
            k += 1
    _drive(governor, k, k + 3000, lambda j: TENDS if j % 2 else NO_SLIP)
    assert governor.history == ()
    assert governor.sigma == 1.0
    assert plan.version == version


def test_a_direct_attack_acts_at_once_and_keeps_the_attack_interval() -> None:
    """attack(): the slip factor at once (no trigger_time), once per attack_interval, and it
    restarts the release wait like a flag."""
    config = GovernorConfig()
    plan = _plan(12)
    governor = SlipGovernor(plan, config)
    _drive(governor, 0, _tick(1.0), lambda k: NO_SLIP)
    assert governor.attack(1.0, slipping=True)
    assert governor.sigma == pytest.approx(config.slip_attack_factor)
    # Within attack_interval nothing more, neither from attack() nor from flags.
    assert not governor.attack(1.0 + 0.5 * config.attack_interval, slipping=True)
    assert governor.sigma == pytest.approx(config.slip_attack_factor)
    after = 1.0 + config.attack_interval
    assert config.attack_interval < config.release_time
    sigmas = _drive(governor, _tick(1.0) + 1, _tick(after), _episode(0, 0))
    assert max(sigmas) == pytest.approx(config.slip_attack_factor)  # no release yet
    assert governor.attack(after, slipping=False)
    assert governor.sigma == pytest.approx(config.slip_attack_factor * config.attack_factor)


def test_level_does_not_rise_before_release_time() -> None:
    """Flags over [3.0, 3.5) s: one attack at 3.02 s. The level holds until release_time after
    the last flagged tick, then rises by release_step; a 5-tick burst (below trigger_time)
    restarts the wait: the next rise comes release_time after the burst, not release_interval
    after the first rise."""
    config = GovernorConfig()
    governor = SlipGovernor(_plan(20), config)
    k_on, k_off = _tick(3.0), _tick(3.5)
    k_burst = _tick(5.9)
    burst = _episode(k_burst, k_burst + 5)

    def signal(k: int) -> int:
        return TENDS if k_on <= k < k_off else burst(k)

    sigmas = np.array(_drive(governor, _tick(2.0), _tick(12.0), signal))
    times = np.arange(_tick(2.0), _tick(12.0)) * DT
    t_last_flag = (k_off - 1) * DT
    changes = governor.history
    assert [c.cause for c in changes[:3]] == ["attack", "release", "release"]
    assert changes[0].sigma == pytest.approx(config.attack_factor)
    hold = (times >= changes[0].t) & (times < t_last_flag + config.release_time - 1e-9)
    assert np.all(sigmas[hold] == changes[0].sigma)
    assert changes[1].t == pytest.approx(t_last_flag + config.release_time, abs=EXACT)
    assert changes[1].sigma == pytest.approx(config.attack_factor + config.release_step)
    t_burst_end = (k_burst + 4) * DT
    assert changes[1].t + config.release_interval < t_burst_end + config.release_time
    assert changes[2].t == pytest.approx(t_burst_end + config.release_time, abs=EXACT)
    assert governor.sigma == 1.0


@pytest.mark.parametrize(("on", "off"), [(0.1, 0.5), (0.05, 1.9), (0.5, 0.1)])
def test_alternating_flags_do_not_chatter(on: float, off: float) -> None:
    """A square wave of flags whose quiet phases are shorter than release_time: the level only
    goes down (no release ever), by at most one attack per attack_interval, to sigma_min."""
    config = GovernorConfig()
    governor = SlipGovernor(_plan(30), config)
    period = _tick(on) + _tick(off)
    sigmas = np.array(
        _drive(governor, _tick(2.0), _tick(20.0), lambda k: TENDS if k % period < _tick(on) else 0)
    )
    assert np.all(np.diff(sigmas) <= 0.0)
    causes = {c.cause for c in governor.history}
    assert causes == {"attack"}
    attack_times = np.array([c.t for c in governor.history])
    assert np.all(np.diff(attack_times) >= config.attack_interval - 1e-9)
    assert governor.sigma == config.sigma_min


# --------------------------------------------------------------------------------------------
# recovery, no compounding
# --------------------------------------------------------------------------------------------


def test_recovery_returns_to_the_nominal_plan_after_flags_stop() -> None:
    """Seeded random flag episodes (attacks, partial releases, slips) for 20 s, then none: the
    level is back at 1 after release_time + (n - 1) release_interval, n the number of release
    steps from the last level, and every step beyond the lead time of that last edit is the
    nominal one again (timing and step vector to 1e-12: edits did not compound)."""
    config = GovernorConfig()
    plan = _plan(60)
    nominal_vectors = [plan.step_vector(i) for i in range(plan.n_steps)]
    governor = SlipGovernor(plan, config)
    rng = np.random.default_rng(11)
    episodes = []
    t = 2.0
    while t < 20.0:
        t += float(rng.uniform(0.3, 3.0))
        duration = float(rng.uniform(0.0, 1.5))
        episodes.append((_tick(t), _tick(t + duration), int(rng.choice([TENDS, SLIPPING]))))
        t += duration

    def signal(k: int) -> int:
        for k_on, k_off, state in episodes:
            if k_on <= k < k_off:
                return state
        return NO_SLIP

    k_last_flag = max(k_off for k_on, k_off, _ in episodes if k_off > k_on) - 1
    _drive(governor, _tick(1.0), k_last_flag + 1, signal)
    causes = [c.cause for c in governor.history]
    assert {"attack", "slip_attack", "release"} <= set(causes)  # the signal exercised all
    level = governor.level
    assert level < 1.0
    n_releases = math.ceil((1.0 - level) / config.release_step - 1e-9)
    t_back = k_last_flag * DT + config.release_time + (n_releases - 1) * config.release_interval
    sigmas = _drive(governor, k_last_flag + 1, _tick(t_back + 1.0), lambda k: NO_SLIP)
    assert governor.sigma == 1.0 and sigmas[-1] == 1.0
    last = governor.history[-1]
    assert last.cause == "release"
    assert last.t == pytest.approx(t_back, abs=EXACT)
    assert [c.cause for c in governor.history[-n_releases:]] == ["release"] * n_releases
    t_frozen = last.t + plan.replan_lead_time
    checked = 0
    for step in plan.steps[:-1]:  # the closing step's vector is 0 at any factor
        if step.t_double_support_start <= t_frozen:
            continue
        assert step.single_support_duration == pytest.approx(0.72, abs=EXACT)
        assert step.double_support_duration == pytest.approx(0.18, abs=EXACT)
        assert plan.step_vector(step.index) == pytest.approx(nominal_vectors[step.index], abs=EXACT)
        checked += 1
    assert checked >= 5


def test_ceiling_caps_the_release_and_rebase_restores_the_bookkeeping() -> None:
    config = GovernorConfig()
    plan = _plan(30)
    governor = SlipGovernor(plan, config)
    assert governor.set_ceiling(2.0, 0.7)
    assert governor.sigma == pytest.approx(0.7) and governor.history[-1].cause == "ceiling"
    _drive(governor, _tick(2.0), _tick(10.0), _episode(_tick(3.0), _tick(3.1)))
    assert governor.level == 1.0 and governor.sigma == pytest.approx(0.7)  # released, capped
    governor.set_ceiling(10.0, 5.0)  # clipped to 1
    assert governor.sigma == 1.0
    # a new walk command replaces the future steps with nominal ones: rebase scales them
    governor.set_ceiling(10.0, 0.5)
    t = 12.0
    i0 = plan.first_modifiable_step(t)
    stance = plan.steps[i0].stance
    side = plan.steps[i0].side
    landings = []
    for j in range(6):  # a nominal straight walk from the current stance foot: 0.2 m steps
        landings.append(
            Footstep(
                side, stance.x_in_world + 0.2 * (j + 1), 0.095 * (1 if side == "left" else -1), 0.0
            )
        )
        side = "right" if side == "left" else "left"
    plan.replace_future_steps(t, landings)
    assert plan.step_vector(i0 + 2) == pytest.approx((0.2, 0.0, 0.0), abs=EXACT)
    governor.rebase(t)
    scale = governor.gait_at(0.5)
    assert plan.first_modifiable_step(t) == i0
    for step in plan.steps[i0:]:
        assert step.single_support_duration == pytest.approx(scale.single_support_duration)
        assert plan.step_vector(step.index) == pytest.approx((0.1, 0.0, 0.0), abs=EXACT)
    # later edits keep working from the rebased bookkeeping
    governor.set_ceiling(13.0, 1.0)
    for step in plan.steps[plan.first_modifiable_step(13.0) :]:
        assert plan.step_vector(step.index) == pytest.approx((0.2, 0.0, 0.0), abs=EXACT)


def test_changes_are_logged_rate_limited_and_recorded(caplog: pytest.LogCaptureFixture) -> None:
    config = GovernorConfig(attack_interval=0.1, log_interval=5.0, sigma_min=0.05)
    governor = SlipGovernor(_plan(30), config)
    with caplog.at_level(logging.INFO, logger="slipwalk.controller.slip_governor"):
        _drive(governor, _tick(2.0), _tick(9.0), _episode(_tick(3.0), _tick(4.0)))
    infos = [r for r in caplog.records if r.levelno == logging.INFO]
    changes = governor.history
    assert len(changes) > 5
    assert len(infos) == 2  # the first attack, then the first release 5 s later
    assert "changes not logged" in infos[1].getMessage()
    times, sigmas = governor.sigma_trace()
    assert times[0] == 0.0 and sigmas[0] == 1.0
    assert list(sigmas[1:]) == [c.sigma for c in changes]
    assert all(c.t_effective == pytest.approx(c.t + 1.2) for c in changes)


# --------------------------------------------------------------------------------------------
# the CoM across governor edits
# --------------------------------------------------------------------------------------------


def test_com_stays_c2_across_governor_changes(gains: PreviewGains) -> None:
    """A walk with a slip at 3 s, a tendency at 4.5 s and the releases after: the CoM obeys
    x_{k+1} = A x_k + b u_k at every tick (no jump beyond one tick of jerk); at the first edit
    the jerk differs from the ungoverned walk's by exactly -sum_j G_d(j) dp_ref(k + j), the ZMP
    reference being unchanged for the lead time, hence by at most
    sum_{j > L/dt} |G_d(j)| max |dp_ref|; the cart-table ZMP stays on the support polygon."""
    pattern, reference = _pattern(gains, 12), _pattern(gains, 12)
    governor = SlipGovernor(pattern.plan, GovernorConfig())
    slip = _episode(_tick(3.0), _tick(3.3), SLIPPING)
    tendency = _episode(_tick(4.5), _tick(4.6), TENDS)
    samples: list[PatternSample] = []
    polygons: dict[tuple[int, str, int], np.ndarray] = {}
    worst = math.inf
    first_edit: tuple[int, np.ndarray] | None = None
    jerk_difference = None
    k = 0
    while not pattern.finished:
        t = k * DT
        sample = pattern.update(t).copy()
        samples.append(sample)
        key = (sample.step_index, sample.phase, pattern.plan.version)
        if key not in polygons:
            polygons[key] = pattern.support_polygon_in_world()
        distance = signed_distance_inside_polygon(sample.zmp_model_in_world, polygons[key])
        worst = min(worst, distance)
        if jerk_difference is None:  # the ungoverned walk in lockstep up to the first edit
            reference_jerk = reference.update(t).com_jerk_in_world[:2]
            if first_edit is not None:  # tick k_edit + 1: the first jerk with the new plan
                jerk_difference = sample.com_jerk_in_world[:2] - reference_jerk
        state = max(slip(k), tendency(k))
        if governor.update(t, _stance(pattern.plan, t, state)) and first_edit is None:
            window_times = t + np.arange(gains.n_preview + 1) * DT
            delta = pattern.zmp_reference.sample(window_times) - reference.zmp_reference.sample(
                window_times
            )
            first_edit = (k, delta)
        k += 1
    assert first_edit is not None and jerk_difference is not None
    k_edit, delta = first_edit
    n_lead = round(pattern.plan.replan_lead_time / DT)
    assert np.all(delta[: n_lead + 1] == 0.0)  # the ZMP reference of the lead time is untouched
    assert np.abs(delta).max() > 0.0  # and the edit reaches into the preview window
    gd = np.asarray(gains.gain_preview)
    assert jerk_difference == pytest.approx(-(gd @ delta[1:]), abs=1e-9)
    bound = np.abs(gd[n_lead:]).sum() * np.abs(delta).max()
    assert np.abs(jerk_difference).max() <= bound
    a = np.array([s.com_acceleration_in_world for s in samples])
    v = np.array([s.com_velocity_in_world for s in samples])
    c = np.array([s.com_position_in_world for s in samples])
    u = np.array([s.com_jerk_in_world for s in samples])
    assert np.allclose(a[1:] - a[:-1], u[1:] * DT, atol=EXACT, rtol=0.0)
    assert np.allclose(v[1:] - v[:-1], a[:-1] * DT + u[1:] * DT**2 / 2, atol=EXACT, rtol=0.0)
    assert np.allclose(
        c[1:] - c[:-1], v[:-1] * DT + a[:-1] * DT**2 / 2 + u[1:] * DT**3 / 6, atol=EXACT
    )
    assert worst > 0.0
    causes = [ch.cause for ch in governor.history]
    assert causes[:2] == ["slip_attack", "attack"] and "release" in causes
    assert k_edit == _tick(3.0) + round(governor.config.trigger_time / DT)
    assert samples[-1].com_position_in_world[0] < reference.plan.final_foot("left").x_in_world


# --------------------------------------------------------------------------------------------
# required friction and the plan check
# --------------------------------------------------------------------------------------------


def _walk_to(pattern: WalkPattern, t: float) -> None:
    for k in range(pattern.tick + 1, _tick(t) + 1):
        pattern.update(k * DT)


def _run_acceleration(pattern: WalkPattern, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, c''_xy) of the pattern stepped tick by tick from its current tick to t_end."""
    samples = pattern.run(t_end)
    times = np.array([s.t for s in samples])
    return times, np.array([s.com_acceleration_in_world[:2] for s in samples])


def _peak(times: np.ndarray, acc: np.ndarray, t_a: float, t_b: float, g: float) -> float:
    mask = (times >= t_a - 1e-9) & (times <= t_b + 1e-9)
    return float(np.hypot(acc[mask, 0], acc[mask, 1]).max()) / g


def test_required_friction_equals_the_peak_of_a_full_walk(gains: PreviewGains) -> None:
    """Mid-walk (3 s) and from the start (the controller's integral not yet initialized): the
    forward simulation of the plan check gives the same c''(t) as the WalkPattern stepped tick
    by tick over the same plan, to 1e-9 m/s^2 (FFT round-off; measured 3e-12), and so the same
    peak |c''|/g; the slow path (the controller stepped on a copy) agrees as well."""
    g = GaitConfig().gravity
    demand = FrictionDemand(gains)
    for t_now in (3.0, 0.0):
        pattern = _pattern(gains, 10)
        _walk_to(pattern, t_now)
        start = PreviewStart.of_pattern(pattern)
        assert (start.error_integral is None) == (t_now == 0.0)
        horizon = pattern.plan.t_end + 0.5 - t_now
        fast = demand.required_friction(pattern.zmp_reference, start, horizon)
        slow = demand.required_friction(pattern.zmp_reference, start, horizon, method="direct")
        t_from = t_now + 1.2
        windowed = required_friction(pattern, horizon, t_from=t_from, demand=demand)
        assert required_friction(pattern, horizon) == fast.required_friction
        times, acc = _run_acceleration(pattern, t_now + horizon)
        assert np.array_equal(times, fast.times)
        assert np.abs(fast.acceleration_in_world - acc).max() < 1e-9
        assert np.abs(slow.acceleration_in_world - acc).max() < 1e-9
        peak = _peak(times, acc, t_now, t_now + horizon, g)
        assert fast.required_friction == pytest.approx(peak, rel=1e-9)
        assert windowed == pytest.approx(_peak(times, acc, t_from, t_now + horizon, g), rel=1e-9)
        assert fast.t_peak == pytest.approx(times[np.argmax(np.hypot(acc[:, 0], acc[:, 1]))])
    # the demand of a slower plan from the same state: lower, as the module docstring says
    pattern = _pattern(gains, 10)
    _walk_to(pattern, 3.0)
    governor = SlipGovernor(pattern.plan, GovernorConfig())
    nominal = required_friction(pattern, 5.0, t_from=4.2, demand=demand)
    slower = [
        required_friction(
            pattern, 5.0, t_from=4.2, plan=governor.candidate_plan(3.0, sigma), demand=demand
        )
        for sigma in (0.8, 0.6, 0.4)
    ]
    assert nominal > slower[0] > slower[1] > slower[2]
    assert governor.sigma == 1.0 and governor.history == ()  # candidates leave the plan alone
    with pytest.raises(PlanCheckError, match="t_from"):
        required_friction(pattern, 1.0, t_from=10.0)


def _checked_walk(
    gains: PreviewGains, config: PlanCheckConfig | None = None
) -> tuple[WalkPattern, SlipGovernor, PlanCheck]:
    pattern = _pattern(gains, 12)
    governor = SlipGovernor(pattern.plan, GovernorConfig())
    check = PlanCheck(pattern, governor, PlanCheckConfig() if config is None else config)
    _walk_to(pattern, 3.0)
    return pattern, governor, check


def test_plan_check_lowers_sigma_until_the_plan_passes(gains: PreviewGains) -> None:
    """An estimate that the nominal plan exceeds (limit = 3/4 of its demand): the check lowers
    sigma by shrink_factor until the plan passes, no further; walking the plan then keeps
    |c''|/g under the limit over the checked window [t + L, t + horizon]."""
    pattern, governor, check = _checked_walk(gains)
    config = check.config
    t = 3.0
    lead = pattern.plan.replan_lead_time
    nominal, _, _ = check.evaluate()
    margin = 0.05
    limit = 0.75 * nominal
    verdict = check.ensure(limit + margin, margin)
    assert verdict.action == "slowed" and verdict.passes
    assert verdict.friction_limit == pytest.approx(limit)
    k = round(math.log(verdict.sigma) / math.log(config.shrink_factor))
    assert k >= 1 and verdict.sigma == pytest.approx(config.shrink_factor**k, rel=1e-12)
    assert verdict.evaluations == k + 1
    assert governor.sigma == verdict.sigma == governor.ceiling
    assert verdict.required_friction <= limit
    if k > 1:  # one notch faster fails (for k = 1 that is the nominal plan)
        faster = governor.candidate_plan(t, verdict.sigma / config.shrink_factor)
        assert check.evaluate(faster)[0] > limit
    times, acc = _run_acceleration(pattern, t + config.horizon)
    walked = _peak(times, acc, t + lead, t + config.horizon, GaitConfig().gravity)
    assert walked == pytest.approx(verdict.required_friction, rel=1e-9)
    assert walked <= limit


def test_plan_check_keeps_a_share_of_the_estimate(gains: PreviewGains) -> None:
    """With margin_share, the limit is (1 - share) * estimate - margin, and the check slows
    the walk to the same level as a plain margin that gives the same limit."""
    nominal = _checked_walk(gains)[2].evaluate()[0]
    estimate, margin, share = 0.9 * nominal, 0.002, 0.15
    limit = (1.0 - share) * estimate - margin
    _, governor, check = _checked_walk(gains, PlanCheckConfig(margin=margin, margin_share=share))
    verdict = check.ensure(estimate)
    assert verdict.friction_limit == pytest.approx(limit)
    assert verdict.action == "slowed" and verdict.required_friction <= limit
    _, plain_governor, plain = _checked_walk(gains, PlanCheckConfig(margin=estimate - limit))
    assert plain.ensure(estimate).sigma == pytest.approx(verdict.sigma, rel=1e-12)
    assert governor.sigma == verdict.sigma == plain_governor.sigma


def test_plan_check_says_stop_when_even_sigma_min_fails(gains: PreviewGains) -> None:
    _, governor, check = _checked_walk(gains)
    sigma_min = governor.config.sigma_min
    at_sigma_min, _, _ = check.evaluate(governor.candidate_plan(3.0, sigma_min))
    verdict = check.ensure(0.5 * at_sigma_min, 0.0)
    assert verdict.action == "stop" and not verdict.passes
    assert governor.sigma == governor.ceiling == sigma_min == verdict.sigma
    assert verdict.required_friction == pytest.approx(at_sigma_min, rel=1e-12)
    shrink = check.config.shrink_factor
    assert verdict.evaluations == 1 + math.ceil(math.log(sigma_min) / math.log(shrink))


def test_plan_check_gives_the_speed_back_as_the_estimate_recovers(gains: PreviewGains) -> None:
    """After a slow-down, a good estimate raises the ceiling to the fastest level that passes
    (back to 1 on a good floor, in one check); an estimate that even the next faster plan
    passes by less than raise_margin holds the ceiling (hysteresis)."""
    pattern, governor, check = _checked_walk(gains)
    nominal, _, _ = check.evaluate()
    shrink = check.config.shrink_factor
    check.ensure(0.6 * nominal, 0.0)
    slowed = governor.sigma
    assert slowed < 1.0
    # hysteresis: the faster plan needs d_up; with limit = d_up - r / 2 and raise_margin r
    # the current plan passes but the faster one does not pass with the extra margin
    d_now, _, _ = check.evaluate()
    d_up, _, _ = check.evaluate(governor.candidate_plan(3.0, min(1.0, slowed / shrink)))
    r = d_up - d_now
    assert r > 0.0
    holding = PlanCheck(pattern, governor, PlanCheckConfig(raise_margin=r))
    verdict = holding.ensure(d_up - r / 2, 0.0)
    assert verdict.action == "proceed" and governor.sigma == slowed
    # a good floor: back to the nominal gait at the next check
    assert check.ensure(1.0, 0.05).ceiling == 1.0 and governor.sigma == 1.0
    # a middling floor: the fastest level whose plan passes, one of the notches
    check.ensure(0.6 * nominal, 0.0)
    low = governor.sigma
    check.ensure(0.8 * nominal, 0.0)
    assert low < governor.sigma <= 1.0
    assert check.evaluate()[0] <= 0.8 * nominal - check.config.raise_margin + 1e-12


def test_plan_check_puts_the_low_friction_shape_on_before_it_slows_down(
    gains: PreviewGains,
) -> None:
    """A ZMP that rolls with the CoM and sits nearer its path shrinks |c - p|, so the same
    level in the low-friction shape needs less friction (cart-table model: c'' = w^2 (c - p)).
    An estimate between the two demands: the check puts the shape on and keeps the speed; a
    good floor takes the shape off again; an estimate below even the shaped nominal slows
    down in the shape."""
    pattern = _pattern(gains, 12)
    config = GovernorConfig(zmp_roll=0.12, zmp_inward=0.03)
    governor = SlipGovernor(pattern.plan, config)
    check = PlanCheck(pattern, governor, PlanCheckConfig())
    _walk_to(pattern, 3.0)
    nominal, _, _ = check.evaluate()
    shaped, _, _ = check.evaluate(governor.candidate_plan(3.0, 1.0, True))
    assert shaped < nominal
    verdict = check.ensure(0.5 * (shaped + nominal), 0.0)
    assert verdict.action == "reshaped" and governor.shaped and governor.sigma == 1.0
    assert verdict.required_friction == pytest.approx(shaped, rel=1e-12)
    assert check.evaluate()[0] == pytest.approx(shaped, rel=1e-12)
    first = pattern.plan.first_modifiable_step(3.0)
    assert pattern.plan.steps[first + 1].zmp_roll == pytest.approx(0.12)
    check.ensure(1.0, 0.0)
    assert not governor.shaped and check.evaluate()[0] == pytest.approx(nominal, rel=1e-12)
    verdict = check.ensure(0.8 * shaped, 0.0)
    assert verdict.action == "slowed" and governor.shaped and governor.sigma < 1.0
    assert verdict.required_friction <= 0.8 * shaped
    # the roll scales with the step length: the CoM travels lambda L0 a step
    lam = governor.gait_at(governor.sigma).step_length_factor
    assert pattern.plan.steps[-2].zmp_roll == pytest.approx(0.12 * lam)


@pytest.mark.parametrize(
    ("attack_on", "attacked_by"),
    [("flags", (TENDS, SLIPPING)), ("slips", (SLIPPING,)), ("probe_slips", ()), ("nothing", ())],
)
def test_attack_on_chooses_which_states_lower_the_level(
    attack_on: str, attacked_by: tuple[int, ...]
) -> None:
    """A stance foot flagged for 0.1 s (five times trigger_time) lowers the level only if its
    state is one that attack_on counts; a direct attack() acts in every setting."""
    for state in (TENDS, SLIPPING):
        plan = _plan(12)
        governor = SlipGovernor(plan, GovernorConfig(attack_on=attack_on))  # type: ignore[arg-type]
        _drive(governor, 0, _tick(1.0), lambda k: NO_SLIP)
        _drive(governor, _tick(1.0), _tick(1.1), lambda k, s=state: s)  # type: ignore[misc]
        assert (governor.sigma < 1.0) == (state in attacked_by)
        assert governor.attack(5.0, slipping=True) or governor.sigma == governor.config.sigma_min
        assert governor.sigma < 1.0


def test_slowest_drops_to_sigma_min_and_waits_to_release() -> None:
    """slowest(): the level goes to sigma_min at once and, like a flag, restarts the wait
    before a release (release_time)."""
    config = GovernorConfig()
    plan = _plan(12)
    governor = SlipGovernor(plan, config)
    _drive(governor, 0, _tick(1.0), lambda k: NO_SLIP)
    assert governor.slowest(1.0)
    assert governor.sigma == config.sigma_min and governor.history[-1].cause == "slowest"
    sigmas = _drive(governor, _tick(1.0) + 1, _tick(1.0 + config.release_time) - 1, _episode(0, 0))
    assert max(sigmas) == config.sigma_min
    _drive(
        governor,
        _tick(1.0 + config.release_time),
        _tick(1.0 + config.release_time) + 2,
        _episode(0, 0),
    )
    assert governor.sigma > config.sigma_min
