r"""The plan check: the level at which the plan's friction demand fits the estimate.

:class:`PlanCheck` compares the friction the plan needs (:mod:`.friction_demand`) with the
predictor's estimate under the feet, less a margin, and moves the governor's level (and the
low-friction shape of the gait) to the fastest one that passes, or stops the walk; each call
returns a :class:`PlanVerdict`. The rules: ``docs/reactions.md``, "The slow-down governor and
the plan check".
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from slipwalk.controller.footsteps import FootstepPlan
from slipwalk.controller.friction_demand import (
    FrictionDemand,
    PlanCheckError,
    PreviewStart,
    zmp_reference_for_plan,
)
from slipwalk.controller.reactions_config import PlanCheckConfig
from slipwalk.controller.slip_governor import SlipGovernor
from slipwalk.controller.walk_pattern import WalkPattern

__all__ = ["PlanCheck", "PlanVerdict", "VerdictAction"]

logger = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
VerdictAction = Literal["proceed", "reshaped", "slowed", "stop"]

_TIME_TOLERANCE = 1e-9  # s: comparisons of times built from ticks


@dataclass(frozen=True, slots=True)
class PlanVerdict:
    """Outcome of :meth:`PlanCheck.ensure`.

    Attributes:
        action: ``"proceed"`` (the plan passes; the ceiling may have been raised one notch),
            ``"slowed"`` (the ceiling was lowered until the plan passes), ``"stop"`` (even
            sigma_min fails: stop stepping, hold the double support).
        t: Time of the check (s).
        sigma: Effective level after the check (1).
        sigma_before: Effective level before it (1).
        ceiling: The governor's ceiling after the check (1).
        required_friction: Required friction (1) of the plan as it now stands, over the
            checked window (at sigma_min for ``"stop"``).
        friction_limit: ``(1 - margin_share) mu_estimate - margin`` (1).
        required_friction_within_lead: Peak over [t, t + L] (1), which edits cannot change.
        t_peak: Time (s) of the peak of the checked window.
        evaluations: Number of plans simulated.
        compute_time: Wall time of the check (s).
    """

    action: VerdictAction
    t: float
    sigma: float
    sigma_before: float
    ceiling: float
    required_friction: float
    friction_limit: float
    required_friction_within_lead: float
    t_peak: float
    evaluations: int
    compute_time: float

    @property
    def passes(self) -> bool:
        """True unless the verdict is ``"stop"``."""
        return self.action != "stop"


class PlanCheck:
    """Checks the plan's friction demand against the estimate and limits the governor.

    Call :meth:`ensure` after :meth:`WalkPattern.update` and :meth:`SlipGovernor.update` of a
    tick, at each replan: once a step (e.g. at touch-down), after a change of the governor's
    level, or when the estimate moves by more than the margin; not every tick (see the module
    docstring for its cost). It evaluates from the pattern's current tick.

    Args:
        pattern: The walk; the check simulates its preview controller.
        governor: The governor of ``pattern.plan``; the check sets its ceiling.
        config: Horizon, window, margins, shrink factor.
        demand: A :class:`FrictionDemand` to reuse, built if None.

    Raises:
        PlanCheckError: the governor edits another plan, or the horizon is not longer than
            the plan's replan lead time.
    """

    def __init__(
        self,
        pattern: WalkPattern,
        governor: SlipGovernor,
        config: PlanCheckConfig,
        *,
        demand: FrictionDemand | None = None,
    ) -> None:
        if governor.plan is not pattern.plan:
            raise PlanCheckError("the governor must edit the pattern's plan (pattern.plan)")
        lead = pattern.plan.replan_lead_time
        if config.horizon <= lead:
            raise PlanCheckError(
                f"plan_check.horizon = {config.horizon:g} s: must be longer than the plan's "
                f"replan lead time {lead:g} s (the part an edit can change comes after it)"
            )
        self._pattern = pattern
        self._governor = governor
        self._config = config
        self._demand = FrictionDemand(pattern.gains) if demand is None else demand
        self._t_last_lead_warning = -math.inf

    @property
    def config(self) -> PlanCheckConfig:
        """The configuration."""
        return self._config

    @property
    def demand(self) -> FrictionDemand:
        """The forward simulation."""
        return self._demand

    def evaluate(self, plan: FootstepPlan | None = None) -> tuple[float, float, float]:
        """Required friction of ``plan`` (default: the pattern's) from the pattern's state:
        ``(checked window peak, peak within the lead time, time of the checked peak)``."""
        pattern = self._pattern
        reference = (
            pattern.zmp_reference
            if plan is None or plan is pattern.plan
            else zmp_reference_for_plan(pattern, plan)
        )
        start = PreviewStart.of_pattern(pattern)
        t0 = start.tick * pattern.dt
        lead = pattern.plan.replan_lead_time
        t_from = t0 + lead if self._config.window == "after_lead_time" else t0
        result = self._demand.required_friction(
            reference, start, self._config.horizon, t_from=t_from
        )
        return result.required_friction, result.peak_between(t0, t0 + lead), result.t_peak

    def demand_between(self, t_a: float, t_b: float) -> float:
        """Required friction (1) of the pattern's plan over [t_a, t_b] (s), simulated from the
        pattern's state: the peak of :math:`|\\ddot c_{xy}| / g` there (0 if the window
        is not ahead of the pattern)."""
        pattern = self._pattern
        start = PreviewStart.of_pattern(pattern)
        t0 = start.tick * pattern.dt
        if t_b <= t0:
            return 0.0
        horizon = max(self._config.horizon, t_b - t0 + pattern.dt)
        result = self._demand.required_friction(pattern.zmp_reference, start, horizon)
        return result.peak_between(max(t_a, t0), t_b)

    def ensure(self, mu_estimate: float, margin: float | None = None) -> PlanVerdict:
        """Make the plan pass ``required friction <= (1 - margin_share) mu_estimate - margin``
        (module docstring).

        Args:
            mu_estimate: Estimated friction coefficient (1) of the floor the coming steps
                stand on (the lowest estimate of the feet, for one number).
            margin: Safety margin (1); default ``config.margin``.

        Returns:
            The verdict; on ``"stop"`` the caller should stop stepping.

        Raises:
            PlanCheckError: ``mu_estimate`` or ``margin`` not finite, or margin < 0.
        """
        started = time.perf_counter()
        if not math.isfinite(mu_estimate):
            raise PlanCheckError(f"mu_estimate = {mu_estimate!r}: must be a finite coefficient")
        margin = self._config.margin if margin is None else margin
        if not (math.isfinite(margin) and margin >= 0.0):
            raise PlanCheckError(f"margin = {margin!r}: must be a coefficient >= 0")
        limit = (1.0 - self._config.margin_share) * mu_estimate - margin
        governor = self._governor
        t = self._pattern.tick * self._pattern.dt
        sigma_min = governor.config.sigma_min
        shrink = self._config.shrink_factor
        before = governor.sigma
        demand, within_lead, t_peak = self.evaluate()
        evaluations = 1
        action: VerdictAction = "proceed"
        if demand > limit:
            needed = demand
            shaped_before = governor.shaped
            shaped = shaped_before or governor.can_shape
            # First the same level in the low-friction shape (no time lost), then slower
            # levels in it.
            candidates = [before] if shaped and not shaped_before else []
            candidate = before
            while candidate > sigma_min:
                candidate = max(sigma_min, candidate * shrink)
                candidates.append(candidate)
            passed = False
            # If no candidate passes, keep the one that needs the least friction: slowing
            # down is itself a deceleration that needs friction, so the slowest gait is not
            # always the least demanding one on the way there.
            best = (demand, before, within_lead, t_peak, shaped_before)
            for candidate in candidates:
                plan = governor.candidate_plan(t, candidate, shaped)
                demand, within_lead, t_peak = self.evaluate(plan)
                evaluations += 1
                if demand < best[0]:
                    best = (demand, candidate, within_lead, t_peak, shaped)
                if demand <= limit:
                    best = (demand, candidate, within_lead, t_peak, shaped)
                    passed = True
                    break
            demand, candidate, within_lead, t_peak, shaped = best
            governor.set_shape(t, shaped)
            if candidate < before or passed:
                governor.set_ceiling(t, candidate)
            if not passed:
                action = "stop"
            elif governor.sigma < before:
                action = "slowed"
            else:
                action = "reshaped"
            (logger.info if passed else logger.warning)(
                "plan check at t = %.3f s: the plan needs mu %.3f > %.3f (estimate %.3f - margin "
                "%.3f); sigma %.3f -> %.3f%s, which needs %.3f%s",
                t,
                needed,
                limit,
                mu_estimate,
                margin,
                before,
                governor.sigma,
                ", low-friction shape" if governor.shaped else "",
                demand,
                "" if passed else ": no candidate passes; kept the least demanding",
            )
        else:
            if governor.ceiling < 1.0:
                # Recovery: the fastest level that passes with raise_margin to spare, from the
                # nominal gait down to one notch above the present ceiling.
                candidates = []
                candidate = 1.0
                while candidate > governor.ceiling * (1.0 + 1e-9):
                    candidates.append(candidate)
                    candidate *= shrink
                for candidate in candidates:
                    faster_plan = governor.candidate_plan(t, candidate)
                    faster, faster_within, faster_peak = self.evaluate(faster_plan)
                    evaluations += 1
                    if faster <= limit - self._config.raise_margin:
                        governor.set_ceiling(t, candidate)
                        if governor.sigma != before:
                            demand, within_lead, t_peak = faster, faster_within, faster_peak
                        logger.info(
                            "plan check at t = %.3f s: sigma ceiling raised to %.3f (needs mu "
                            "%.3f <= %.3f)",
                            t,
                            governor.ceiling,
                            faster,
                            limit - self._config.raise_margin,
                        )
                        break
            if governor.shaped and governor.ceiling >= 1.0:
                # Recovery of the shape once the level is back: the nominal shape at the
                # present level, with the same spare margin.
                nominal_plan = governor.candidate_plan(t, governor.sigma, False)
                nominal, nominal_within, nominal_peak = self.evaluate(nominal_plan)
                evaluations += 1
                if nominal <= limit - self._config.raise_margin:
                    governor.set_shape(t, False)
                    demand, within_lead, t_peak = nominal, nominal_within, nominal_peak
        lead = self._pattern.plan.replan_lead_time
        if within_lead > limit and t - self._t_last_lead_warning >= lead:
            # the frozen window is a new one only every lead time: warn once per window
            self._t_last_lead_warning = t
            logger.warning(
                "plan check at t = %.3f s: the next %.2f s (frozen: edits cannot change them) "
                "need mu %.3f > %.3f",
                t,
                lead,
                within_lead,
                limit,
            )
        return PlanVerdict(
            action=action,
            t=t,
            sigma=governor.sigma,
            sigma_before=before,
            ceiling=governor.ceiling,
            required_friction=demand,
            friction_limit=limit,
            required_friction_within_lead=within_lead,
            t_peak=t_peak,
            evaluations=evaluations,
            compute_time=time.perf_counter() - started,
        )
