r"""What the walker does with the slip predictor: tightened cones, slower steps, recovery.

:class:`SlipReactions` runs once per control tick, after the walker has advanced its pattern
and before the QP, with the predictor's output per foot (``reactions.mode = "slip_aware"``)
or the simulator's true coefficient under each foot (``"oracle"``, an upper bound that needs
no slip to learn). With ``"none"`` it returns the nominal coefficient and does nothing else:
the same walker, the baseline.

1. **Friction-cone tightening.** Each foot's coefficient in the QP is the predictor's
   sufficient friction :math:`\hat\mu_{suf} = \hat\mu_c - \mu_{ms}` (Eqs. 57, 61), the
   paper's band in which the foot never slips, with the margin capped at
   :math:`(1-\rho)\hat\mu_c` (see :class:`~slipwalk.controller.reactions_config.TighteningConfig`);
   never above the nominal value, never below the floor. With ``tightening.new_foot =
   "no_better_than_the_other"``, a foot that has just landed gets at most the other foot's
   coefficient until a friction probe has held on it: a floor not yet asked is taken to be
   no better than the one the robot stands on.
2. **Slowing the steps.** The stance feet's states feed the
   :class:`~slipwalk.controller.slip_governor.SlipGovernor` (attack on flags, release with
   hysteresis): a detected slip, or a tends-to-slip prediction once a slip has lowered the
   estimate (:meth:`SlipReactions._governor_state`); at each touch-down, and when the lowest
   estimate moves, the :class:`~slipwalk.controller.plan_check.PlanCheck` caps the level so that
   the planned :math:`\max |\ddot c| / g` stays below the lowest coefficient estimate (of
   the stance feet, or of both feet: ``check_feet``) minus a margin. Edits reach the ZMP
   reference after the plan's replan lead time, without a jump of the CoM (preview control).
3. **Recovery.** The governor releases once the flags stop; the estimate rises back towards
   its prior at ``estimator.recovery_rate`` while no slip is seen (the extension against the
   lock-in of tightened cones that keep the forces below the estimate); the plan check then
   lifts the ceiling one notch per check.
4. **A slipping foot** (the detector fired on a stance foot) gets an immediate reaction: its
   cone drops to the new estimate at once, the governor attacks harder (``slipping``), and
   the preview CoM reference is re-anchored on the measured CoM so that the CoM task stops
   asking for the friction that just failed. Each such event is counted and logged.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from slipwalk.controller.friction_probe import FrictionProbe
from slipwalk.controller.plan_check import PlanCheck
from slipwalk.controller.preview import ComState
from slipwalk.controller.reactions_config import ReactionsConfig
from slipwalk.controller.slip_governor import GovernorError, SlipGovernor
from slipwalk.controller.walk_pattern import WalkPattern
from slipwalk.core.feet import FOOT_NAMES
from slipwalk.estimation.friction_estimator import SlipState

__all__ = ["FootEstimate", "SlipReactions"]

logger = logging.getLogger(__name__)


@dataclass
class FootEstimate:
    """What the reactions read about one foot at one tick.

    Attributes:
        state: Predictor state, 0 no_slip, 1 tends_to_slip, 2 slipping.
        slip_detected: The predictor's detector fired.
        mu_c: Coulomb coefficient estimate (1) (the truth in oracle mode).
        mu_suf: Sufficient coefficient, mu_c minus the margin (1).
    """

    state: int
    slip_detected: bool
    mu_c: float
    mu_suf: float


def _check_shape_on_sole(config: ReactionsConfig, pattern: WalkPattern) -> None:
    """The low-friction ZMP shape must keep the reference on the sole (a ZMP at the sole's
    edge leaves the stabilizer nothing)."""
    gait = pattern.config
    governor = config.governor
    forward, outward = gait.zmp_offset_in_foot
    reach = abs(forward) + 0.5 * (gait.zmp_roll_in_foot + governor.zmp_roll)
    if reach >= 0.5 * pattern.foot_length:
        raise GovernorError(
            f"reactions.governor.zmp_roll = {governor.zmp_roll:g} m: with the gait's roll and "
            f"forward offset the ZMP reference reaches {reach:g} m from the sole centre; "
            f"allowed < {0.5 * pattern.foot_length:g} m (half the sole length)"
        )
    side = abs(outward - governor.zmp_inward)
    if side >= 0.5 * pattern.foot_width:
        raise GovernorError(
            f"reactions.governor.zmp_inward = {governor.zmp_inward:g} m: with the gait's outward "
            f"offset {outward:g} m the ZMP reference is {side:g} m from the sole centre; "
            f"allowed < {0.5 * pattern.foot_width:g} m (half the sole width)"
        )


class SlipReactions:
    """Per-tick reactions of the walker (see the module docstring).

    Args:
        config: ``[reactions]``.
        pattern: The walker's pattern (its plan is edited).
        mu_nominal: The gait's nominal coefficient (1).
        dt: Control period (s).
    """

    def __init__(
        self, config: ReactionsConfig, pattern: WalkPattern, mu_nominal: float, dt: float
    ) -> None:
        self.config = config
        self.mode = config.mode
        self.pattern = pattern
        self.mu_nominal = mu_nominal
        self.dt = dt
        self.mu = {foot: mu_nominal for foot in FOOT_NAMES}
        self.slip_reactions = 0
        self.stops = 0
        self.plan_checks = 0
        self.plan_check_seconds: list[float] = []  # wall time of each check (s)
        self._was_slipping = {foot: False for foot in FOOT_NAMES}
        self._last_check_t = -math.inf
        self._last_check_mu = mu_nominal
        self._stance_before: tuple[str, ...] = FOOT_NAMES
        self._new_foot: str | None = None  # landed in this double support, floor not asked
        self._slipped_probe: tuple[str, float] | None = None  # (foot, its mu_c at the slip)
        self._new_floor_foot: str | None = None  # whose probe slip last found a new floor
        self.governor: SlipGovernor | None = None
        self.check: PlanCheck | None = None
        self.probe: FrictionProbe | None = None
        if self.mode != "none":
            _check_shape_on_sole(config, pattern)
            self.governor = SlipGovernor(pattern.plan, config.governor)
            self.check = PlanCheck(pattern, self.governor, config.plan_check)
            if config.probe.enabled:
                self.probe = FrictionProbe(config.probe)

    @property
    def internal_force(self) -> tuple[str, float, float] | None:
        """This tick's internal force pair for the QP (the friction probe's), or None."""
        return None if self.probe is None else self.probe.internal_force

    @property
    def sigma(self) -> float:
        """The governor's slow-down level (1 = nominal)."""
        return 1.0 if self.governor is None else self.governor.sigma

    def update(
        self,
        t: float,
        stance: tuple[str, ...],
        estimates: Mapping[str, FootEstimate],
        com_position: np.ndarray,
        com_velocity: np.ndarray,
        loads: np.ndarray | None = None,
    ) -> dict[str, float]:
        """React to this tick's estimates; returns the coefficient of each foot for the QP.

        Args:
            t: Time of the tick (s), the pattern's.
            stance: Feet in contact this tick (the walker's decision).
            estimates: Per foot, the predictor's (or the oracle's) view.
            com_position, com_velocity: Estimated CoM (world; x, y used) for re-anchoring.
            loads: The ankle sensors' normal loads (N), ``FOOT_NAMES`` order, for the
                friction probe (:attr:`internal_force`); without them it does not probe.
        """
        if self.governor is None or self.check is None:
            return self.mu
        cfg = self.config
        floor = cfg.tightening.floor
        keep = cfg.tightening.keep_share
        for foot in FOOT_NAMES:
            e = estimates[foot]
            # mu_suf = mu_c - mu_ms, with the margin capped at (1 - keep) mu_c.
            mu = max(e.mu_suf, keep * e.mu_c)
            self.mu[foot] = min(self.mu_nominal, max(floor, mu))
        if len(stance) == 1 and cfg.tightening.single_support == "nominal":
            self.mu[stance[0]] = self.mu_nominal
        self._cap_the_new_foot(stance)
        probe_slipped = new_floor = False
        if self.probe is not None and loads is not None:
            n_records = len(self.probe.records)
            self.probe.update(t, stance, loads, estimates, self.mu)
            new = self.probe.records[n_records:]
            if any(r.outcome == "held" and r.foot == self._new_foot for r in new):
                self._new_foot = None  # the new floor has answered
            slipped = [
                r
                for r in new
                if r.outcome == "slipped" and r.level_reached >= cfg.probe.slip_min_level
            ]
            probe_slipped = bool(slipped)
            if slipped and cfg.probe.on_slip == "slowest_on_a_new_floor":
                foot = slipped[0].foot
                self._slipped_probe = (foot, estimates[foot].mu_c)
            verdict = self._probe_slip_verdict(stance, estimates)
            new_floor = verdict == "new_floor"
            if verdict == "measured":
                # The first foot fully on the floor that made the walk take its slowest gait
                # has measured it: the plan check sets the pace from here (below).
                self.governor.lift(t)
                self._check(t, estimates, stance)
        states = {foot: self._governor_state(estimates[foot]) for foot in stance}
        self.governor.update(t, states)
        if (probe_slipped and cfg.probe.on_slip == "slowest") or new_floor:
            # The new floor holds less than the estimate, by how much the probe cannot tell
            # (a sole across a patch edge reads a mixture): slow down while the other foot
            # stands on known ground; the plan check speeds up once the floor is measured.
            # ("slowest_on_a_new_floor": only if the slip's estimate is well below the other
            # foot's; on the same floor the slip measures it, and the plan check acts.)
            self.governor.slowest(t)
        elif (
            probe_slipped and cfg.probe.on_slip == "attack" and cfg.governor.attack_on != "nothing"
        ):
            # the new foot slipped under the probe: a slip, not a flag to debounce
            self.governor.attack(t, slipping=True)

        # Immediate reaction to a stance foot that starts slipping.
        for foot in FOOT_NAMES:
            slipping = foot in stance and estimates[foot].slip_detected
            if slipping and not self._was_slipping[foot]:
                self.slip_reactions += 1
                logger.info("t = %.3f s: %s foot slips; immediate reaction", t, foot)
                if cfg.slip.reanchor:
                    measured = ComState(
                        np.asarray(com_position[:2], dtype=float).copy(),
                        np.asarray(com_velocity[:2], dtype=float).copy(),
                        self.pattern.com_state().acceleration_in_world.copy(),
                        np.zeros(2),
                        np.asarray(com_position[:2], dtype=float).copy(),
                    )
                    self.pattern.reanchor(measured, gain=cfg.slip.reanchor_gain, bumpless=True)
                if t - self._last_check_t >= cfg.check_interval:
                    self._check(t, estimates, stance)
            self._was_slipping[foot] = slipping

        touchdown = any(f in stance and f not in self._stance_before for f in FOOT_NAMES)
        self._stance_before = stance
        mu_low = self._floor_estimate(estimates, stance)
        moved = abs(mu_low - self._last_check_mu) > cfg.check_mu_change
        # A probe that slipped has just measured the new floor, while the other foot still
        # holds the robot: check the plan against it now, not check_interval later.
        since_check = t - self._last_check_t
        recheck = (
            cfg.recheck_interval > 0.0
            and self.governor.ceiling < 1.0
            and since_check >= cfg.recheck_interval
        )
        if touchdown or probe_slipped or recheck or (moved and since_check >= cfg.check_interval):
            self._check(t, estimates, stance)
        if touchdown and self.probe is not None and cfg.probe.ratio_source == "plan":
            self._ask_for_the_coming_single_support(t)
        return self.mu

    def _floor_estimate(
        self, estimates: Mapping[str, FootEstimate], stance: tuple[str, ...]
    ) -> float:
        """The coefficient the plan check takes for the floor ahead: the lowest estimate of
        the stance feet, or of both feet (``check_feet``); nominal with no foot down."""
        if not stance:
            return self.mu_nominal
        feet = FOOT_NAMES if self.config.check_feet == "both" else stance
        return min(estimates[f].mu_c for f in feet)

    def _probe_slip_verdict(
        self, stance: tuple[str, ...], estimates: Mapping[str, FootEstimate]
    ) -> str | None:
        """With ``probe.on_slip = "slowest_on_a_new_floor"``: what a probe's slip says, once
        the slipped foot's estimate has taken it in (Step 5 runs when the slip ends) or the
        double support has ended (None before, or without a slip):

        - ``"measured"``: the other foot's probe slip was the last ``"new_floor"``: this
          foot, a step further on, measures that floor (the first foothold on a floor may
          straddle its edge and read a mixture);
        - ``"new_floor"``: the estimate is below ``new_floor_share`` times the other foot's
          (the floor changed under this step, by how much the slip cannot tell);
        - ``"same_floor"``: otherwise (the slip measures the floor the other foot stands on).
        """
        if self._slipped_probe is None:
            return None
        foot, mu_at_slip = self._slipped_probe
        if foot in stance and len(stance) == 2 and estimates[foot].mu_c == mu_at_slip:
            return None  # the slip goes on
        self._slipped_probe = None
        other = "right" if foot == "left" else "left"
        if self._new_floor_foot == other:
            self._new_floor_foot = None
            return "measured"
        if estimates[foot].mu_c < self.config.probe.new_floor_share * estimates[other].mu_c:
            self._new_floor_foot = foot
            return "new_floor"
        self._new_floor_foot = None
        return "same_floor"

    def _cap_the_new_foot(self, stance: tuple[str, ...]) -> None:
        """With ``tightening.new_foot = "no_better_than_the_other"``: from the touch-down of
        a foot while the other stands, until a probe holds on it or the double support ends,
        its cone is at most the other foot's."""
        if len(stance) != 2:
            self._new_foot = None
            return
        landed = [f for f in stance if f not in self._stance_before]
        if len(landed) == 1:
            self._new_foot = landed[0]
        foot = self._new_foot
        if foot is None or self.config.tightening.new_foot == "own":
            return
        other = stance[1] if stance[0] == foot else stance[0]
        self.mu[foot] = min(self.mu[foot], self.mu[other])

    def _ask_for_the_coming_single_support(self, t: float) -> None:
        """Set the new foot's probe to what the single support after this double support
        needs in the plan as checked (``ratio_source = "plan"``): a floor that carries the
        planned gait confirms it, instead of slipping under the nominal gait's ratio."""
        if self.probe is None or self.check is None:
            return
        plan = self.pattern.plan
        phase = plan.phase_at(t)
        if phase.phase != "double_support" or phase.step_index >= plan.n_steps:
            return
        step = plan.steps[phase.step_index]
        demand = self.check.demand_between(step.t_liftoff, step.t_touchdown)
        probe = self.config.probe
        self.probe.ask(max(probe.min_ratio, probe.plan_factor * demand))

    def _governor_state(self, e: FootEstimate) -> int:
        """What the governor reacts to: a detected slip (2), or a tends-to-slip prediction (1)
        once the estimate has been lowered by a slip (0 otherwise).

        Before any slip the Coulomb estimate is the prior, and a force near it says nothing
        about the floor. Section 6.2's "slipping" (the force at or above the estimate) with
        the detector quiet is a foot that sticks under more than the estimate: evidence of a
        better floor (Eq. 56 raises the estimate), not a warning; counting it kept the walk
        slow after a slippery patch. The plan check keeps the plan within the estimate.
        """
        if e.slip_detected:
            return SlipState.SLIPPING
        if e.state == SlipState.TENDS_TO_SLIP and e.mu_c < self.mu_nominal - 1e-9:
            return SlipState.TENDS_TO_SLIP
        return SlipState.NO_SLIP

    def _check(
        self, t: float, estimates: Mapping[str, FootEstimate], stance: tuple[str, ...]
    ) -> None:
        check, governor = self.check, self.governor
        if check is None or governor is None or not stance:
            return
        mu_low = self._floor_estimate(estimates, stance)
        verdict = check.ensure(mu_low)
        self.plan_checks += 1
        self.plan_check_seconds.append(verdict.compute_time)
        self._last_check_t = t
        self._last_check_mu = mu_low
        if verdict.action == "stop":
            # No plan passes: the slowest gait (the check kept the least demanding plan of
            # its candidates, which on the way down may be a faster one).
            self.stops += 1
            governor.slowest(t)
            logger.info(
                "t = %.3f s: every candidate needs more than %.3f (the least %.3f): slowest gait",
                t,
                verdict.friction_limit,
                verdict.required_friction,
            )
