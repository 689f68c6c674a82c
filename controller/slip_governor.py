r"""The slow-down governor: the level sigma of the gait, and the plan edits that apply it.

:class:`SlipGovernor` turns the slip predictor's per-foot state (Hashlamon et al. 2015,
Eq. 51: no_slip, tends_to_slip, slipping) into a level :math:`\sigma \in [\sigma_{min}, 1]`
with attack and release hysteresis, and applies it to the
:class:`~slipwalk.controller.footsteps.FootstepPlan` through its replanning methods
(:func:`gait_scale`: the single support :math:`T_{ss}/\sigma^a`, the step vectors
:math:`\lambda = \sigma^b`, the double-support share), never inside the plan's
``replan_lead_time``. The rules, the maths and why they lower the friction a step needs:
``docs/reactions.md``, "The slow-down governor and the plan check".
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from slipwalk.controller.footsteps import FootstepPlan
from slipwalk.controller.reactions_config import GovernorConfig
from slipwalk.core.errors import SlipwalkError
from slipwalk.core.feet import SIDES, Side
from slipwalk.estimation.friction_estimator import SlipState

__all__ = [
    "ChangeCause",
    "GaitScale",
    "GovernorError",
    "SigmaChange",
    "SlipGovernor",
    "gait_scale",
]

logger = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
ChangeCause = Literal["attack", "slip_attack", "release", "ceiling", "rebase", "slowest"]

_TIME_TOLERANCE = 1e-9  # s: comparisons of times built from ticks
_LENGTH_TOLERANCE = 1e-9  # m, rad: drift of a step vector from its nominal times the factor
_TENDS, _SLIPPING = int(SlipState.TENDS_TO_SLIP), int(SlipState.SLIPPING)  # per-tick checks


class GovernorError(SlipwalkError, ValueError):
    """Bad input to the slip governor (the message names the value and what is allowed)."""


# ----------------------------------------------------------------------------------------------
# sigma -> gait
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class GaitScale:
    """The gait at one slow-down level (see the module docstring).

    Attributes:
        sigma: The level, in [sigma_min, 1] (1).
        single_support_duration: :math:`T_{ss}(\\sigma)` (s).
        double_support_ratio: :math:`r(\\sigma)`, share of a step in double support (1).
        step_length_factor: :math:`\\lambda(\\sigma)`, factor of the nominal step vectors (1).
        zmp_roll: Extra heel-to-toe travel (m) of the single-support ZMP reference
            (:attr:`~slipwalk.controller.footsteps.PlannedStep.zmp_roll`); 0 in the nominal shape.
        zmp_inward: Extra inward shift (m) of that reference; 0 in the nominal shape.
    """

    sigma: float
    single_support_duration: float
    double_support_ratio: float
    step_length_factor: float
    zmp_roll: float = 0.0
    zmp_inward: float = 0.0

    @property
    def double_support_duration(self) -> float:
        """:math:`T_{ds} = r / (1 - r) \\, T_{ss}` (s)."""
        r = self.double_support_ratio
        return r / (1.0 - r) * self.single_support_duration

    @property
    def step_duration(self) -> float:
        """:math:`T_{ss} + T_{ds}` (s)."""
        return self.single_support_duration + self.double_support_duration

    def speed_factor(self, nominal_step_duration: float) -> float:
        """Mean speed relative to the nominal gait: :math:`\\lambda T_0 / T(\\sigma)` (1)."""
        return self.step_length_factor * nominal_step_duration / self.step_duration


def gait_scale(
    sigma: float,
    nominal_single_support_duration: float,
    nominal_double_support_ratio: float,
    config: GovernorConfig,
    shaped: bool = False,
) -> GaitScale:
    """The gait at level ``sigma``: :math:`T_{ss,0} / \\sigma^a`, :math:`\\sigma^b`,
    :math:`r_0 + (1 - \\sigma)(r_{max} - r_0)`; with ``shaped``, the low-friction ZMP shape
    (roll :math:`\\lambda(\\sigma)` ``zmp_roll``: the CoM travels :math:`\\lambda L_0` a
    step; inward shift ``zmp_inward``).

    Args:
        sigma: Level in [config.sigma_min, 1] (1).
        nominal_single_support_duration: :math:`T_{ss,0}` (s).
        nominal_double_support_ratio: :math:`r_0` (1), in [0, r_max].
        config: Exponents and limits.
        shaped: The low-friction shape (module docstring) instead of the nominal one.

    Raises:
        GovernorError: ``sigma`` or the nominal values out of range.
    """
    if not (math.isfinite(sigma) and config.sigma_min - 1e-12 <= sigma <= 1.0 + 1e-12):
        raise GovernorError(f"sigma = {sigma!r}: must be in [sigma_min = {config.sigma_min:g}, 1]")
    if not (math.isfinite(nominal_single_support_duration) and nominal_single_support_duration > 0):
        raise GovernorError(
            f"nominal_single_support_duration = {nominal_single_support_duration!r}: must be a "
            "positive duration in s"
        )
    r0, r_max = nominal_double_support_ratio, config.double_support_ratio_max
    if not (math.isfinite(r0) and 0.0 <= r0 <= r_max + 1e-12):
        raise GovernorError(
            f"nominal double-support ratio r0 = {r0!r}: must be in [0, double_support_ratio_max "
            f"= {r_max:g}] (raise reactions.governor.double_support_ratio_max above the gait's "
            "ratio)"
        )
    length_factor = sigma**config.step_length_exponent
    return GaitScale(
        sigma=float(sigma),
        single_support_duration=nominal_single_support_duration
        / sigma**config.single_support_exponent,
        double_support_ratio=r0 + (1.0 - sigma) * (r_max - r0),
        step_length_factor=length_factor,
        zmp_roll=length_factor * config.zmp_roll if shaped else 0.0,
        zmp_inward=config.zmp_inward if shaped else 0.0,
    )


def _copy_plan(plan: FootstepPlan) -> FootstepPlan:
    """An independent copy of ``plan``; its immutable poses and steps are shared, not copied."""
    memo: dict[int, object] = {}
    for step in plan.steps:
        memo[id(step)] = step
        for foot in (step.liftoff, step.landing, step.stance):
            memo[id(foot)] = foot
    for side in SIDES:
        for foot in (plan.initial_foot(side), plan.final_foot(side)):
            memo[id(foot)] = foot
    return copy.deepcopy(plan, memo)


# ----------------------------------------------------------------------------------------------
# governor
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SigmaChange:
    """One change of the effective slow-down level.

    Attributes:
        t: Time of the change (s).
        sigma: New effective level :math:`\\min(\\sigma_{flags}, \\sigma_{ceiling})` (1).
        sigma_before: Previous effective level (1).
        level: Level set by the flags (1).
        ceiling: Level allowed by the plan check (1).
        cause: ``"attack"``, ``"slip_attack"``, ``"release"``, ``"ceiling"`` or ``"rebase"``.
        first_changed_step: Index of the first step the edit changed (``n_steps``: none left).
        t_effective: ``t + replan_lead_time`` (s): the ZMP reference changes after it only.
    """

    t: float
    sigma: float
    sigma_before: float
    level: float
    ceiling: float
    cause: ChangeCause
    first_changed_step: int
    t_effective: float


class SlipGovernor:
    """Slow-down level with debounced attack and hysteretic release; edits the plan.

    See the module docstring for the rules. Per tick call :meth:`update` with the slip state
    of each stance foot; the plan is edited in the same call when the level changes, and the
    :class:`~slipwalk.controller.walk_pattern.WalkPattern` that owns the plan picks the edit up at
    its next update (which then rebuilds its ZMP table).

    Cost: an :meth:`update` without an edit is a few float operations, no allocation; an edit
    (at most one per ``attack_interval`` or ``release_interval``) rewrites the future steps.

    Args:
        plan: The plan to slow down (``WalkPattern.plan``). Its current nominal single
            support and double-support ratio are the :math:`\\sigma = 1` gait, its step
            vectors the nominal lengths.
        config: Attack, release, limits and the sigma -> gait map.
        t_start: Time (s) of the first point of :meth:`sigma_trace` (default: the plan's
            start).

    Raises:
        GovernorError: the plan's double-support ratio is above ``double_support_ratio_max``.
    """

    def __init__(
        self, plan: FootstepPlan, config: GovernorConfig, *, t_start: float | None = None
    ) -> None:
        self._plan = plan
        self._config = config
        ss0 = plan.nominal_single_support_duration
        ds0 = plan.nominal_double_support_duration
        self._ss0 = ss0
        self._r0 = ds0 / (ss0 + ds0)
        self._nominal = gait_scale(1.0, ss0, self._r0, config)  # validates r0 against r_max
        self._nominal_vectors = [plan.step_vector(i) for i in range(plan.n_steps)]
        self._length_factor_applied = 1.0
        self._level = 1.0
        self._ceiling = 1.0
        self._sigma = 1.0
        self._shaped = False
        self._t_start = plan.t_start if t_start is None else float(t_start)
        self._t_last = -math.inf
        self._since_left = math.nan  # start of the current flagged run of each foot, nan: none
        self._since_right = math.nan
        self._t_last_flag = -math.inf
        self._t_last_attack = -math.inf
        self._t_last_release = -math.inf
        self._t_last_log = -math.inf
        self._unlogged = 0
        self._lengths_warned = False
        self._history: list[SigmaChange] = []
        cfg = config
        self._trigger = cfg.trigger_time - _TIME_TOLERANCE
        self._attack_interval = cfg.attack_interval - _TIME_TOLERANCE
        self._release_time = cfg.release_time - _TIME_TOLERANCE
        self._release_interval = cfg.release_interval - _TIME_TOLERANCE
        self._ignored: tuple[int, ...] = {
            "flags": (),
            "slips": (1,),
            "probe_slips": (1, 2),
            "nothing": (1, 2),
        }[cfg.attack_on]

    # ------------------------------------------------------------------------------------------

    @property
    def config(self) -> GovernorConfig:
        """The configuration."""
        return self._config

    @property
    def plan(self) -> FootstepPlan:
        """The plan the governor edits."""
        return self._plan

    @property
    def sigma(self) -> float:
        """Effective level :math:`\\min(\\sigma_{flags}, \\sigma_{ceiling})` (the plan's)."""
        return self._sigma

    @property
    def level(self) -> float:
        """Level set by the flags (attack / release), in [sigma_min, 1]."""
        return self._level

    @property
    def ceiling(self) -> float:
        """Level allowed by the plan check (:meth:`set_ceiling`), in [sigma_min, 1]."""
        return self._ceiling

    @property
    def shaped(self) -> bool:
        """The low-friction ZMP shape is on (:meth:`set_shape`)."""
        return self._shaped

    @property
    def can_shape(self) -> bool:
        """The configuration has a low-friction shape (``zmp_roll`` or ``zmp_inward`` > 0)."""
        return self._config.zmp_roll > 0.0 or self._config.zmp_inward > 0.0

    @property
    def nominal_single_support_duration(self) -> float:
        """:math:`T_{ss,0}` (s), the plan's at construction."""
        return self._ss0

    @property
    def nominal_double_support_ratio(self) -> float:
        """:math:`r_0` (1), the plan's at construction."""
        return self._r0

    @property
    def nominal_step_duration(self) -> float:
        """Step duration (s) at :math:`\\sigma = 1`."""
        return self._nominal.step_duration

    @property
    def history(self) -> tuple[SigmaChange, ...]:
        """Every change of the effective level, in order."""
        return tuple(self._history)

    def gait_at(self, sigma: float, shaped: bool | None = None) -> GaitScale:
        """The gait at level ``sigma`` (:func:`gait_scale` with the plan's nominal values), in
        the given shape (default: the present one)."""
        shaped = self._shaped if shaped is None else shaped
        return gait_scale(sigma, self._ss0, self._r0, self._config, shaped)

    def sigma_trace(self) -> tuple[FloatArray, FloatArray]:
        """``(times, sigma)``: the effective level as a step function, from ``t_start`` (at 1)
        then one point per change (s, 1); for metrics and plots."""
        times = [self._t_start] + [c.t for c in self._history]
        values = [1.0] + [c.sigma for c in self._history]
        return np.array(times), np.array(values)

    # ------------------------------------------------------------------------------------------
    # per tick
    # ------------------------------------------------------------------------------------------

    def update(self, t: float, stance_states: Mapping[str, int] | Mapping[Side, int]) -> bool:
        """Advance the governor to time ``t`` with the slip state of each stance foot.

        Args:
            t: Current time (s), non-decreasing from call to call (one call per tick).
            stance_states: For each foot *in stance* (``"left"``, ``"right"``), its state
                (:class:`~slipwalk.estimation.friction_estimator.SlipState` or int: 0 ``no_slip``, 1
                ``tends_to_slip``, 2 ``slipping``). A foot left out is not in stance: its
                flagged run, if any, ends.

        Returns:
            True if the effective level changed, and the plan was edited, in this call.

        Raises:
            GovernorError: time going back, an unknown foot or state.
        """
        if not t >= self._t_last:  # also rejects nan
            raise GovernorError(
                f"t = {t!r} s is before the previous update ({self._t_last:g} s): time must not "
                "go back"
            )
        self._t_last = t
        for side in stance_states:
            if side != "left" and side != "right":
                raise GovernorError(
                    f"stance_states has the foot {side!r}: expected 'left' or 'right'"
                )
        flagged = triggered = slipping = False
        ignored = self._ignored  # the states that do not count as flags (attack_on)
        state = stance_states.get("left", 0)
        if state in ignored:
            state = 0
        if state:
            if state != _TENDS and state != _SLIPPING:
                raise GovernorError(f"left foot state {state!r}: must be 0, 1 or 2 (SlipState)")
            flagged = True
            if self._since_left != self._since_left:  # nan: a new run
                self._since_left = t
            if t - self._since_left >= self._trigger:
                triggered = True
                slipping = state == _SLIPPING
        else:
            self._since_left = math.nan
        state = stance_states.get("right", 0)
        if state in ignored:
            state = 0
        if state:
            if state != _TENDS and state != _SLIPPING:
                raise GovernorError(f"right foot state {state!r}: must be 0, 1 or 2 (SlipState)")
            flagged = True
            if self._since_right != self._since_right:
                self._since_right = t
            if t - self._since_right >= self._trigger:
                triggered = True
                slipping = slipping or state == _SLIPPING
        else:
            self._since_right = math.nan

        cfg = self._config
        if flagged:
            self._t_last_flag = t
            if not triggered:
                return False
            return self.attack(t, slipping)
        if (
            self._level < 1.0
            and t - self._t_last_flag >= self._release_time
            and (
                self._t_last_release < self._t_last_flag
                or t - self._t_last_release >= self._release_interval
            )
        ):
            level = self._level + cfg.release_step
            self._level = 1.0 if level >= 1.0 - 1e-12 else level
            self._t_last_release = t
            return self._refresh(t, "release")
        return False

    def attack(self, t: float, slipping: bool) -> bool:
        """Lower the level now, by ``slip_attack_factor`` (a slip) or ``attack_factor``, at
        most once per ``attack_interval`` (what :meth:`update` does once a flag has lasted
        ``trigger_time``; called directly for evidence that needs no debounce, such as a
        friction probe that slipped).

        Returns:
            True if the effective level changed (the plan was edited).
        """
        if t - self._t_last_attack < self._attack_interval:
            return False
        self._t_last_flag = max(self._t_last_flag, t)
        self._t_last_attack = t  # an attack at sigma_min still restarts the interval
        cfg = self._config
        factor = cfg.slip_attack_factor if slipping else cfg.attack_factor
        level = max(cfg.sigma_min, self._level * factor)
        if level == self._level:
            return False
        self._level = level
        return self._refresh(t, "slip_attack" if slipping else "attack")

    def slowest(self, t: float) -> bool:
        """Drop the level to ``sigma_min`` now (no plan passes the friction check: walk the
        slowest gait); the release then waits ``release_time`` from ``t`` like after a flag.

        Returns:
            True if the effective level changed (the plan was edited).
        """
        self._t_last_flag = max(self._t_last_flag, t)
        self._level = self._config.sigma_min
        return self._refresh(t, "slowest")

    def lift(self, t: float) -> bool:
        """Raise the level set by the flags to 1 now, leaving the pace to the ceiling (the
        plan check's): for evidence that the reason for a slow-down has been measured.

        Returns:
            True if the effective level changed (the plan was edited).
        """
        self._level = 1.0
        self._t_last_release = t
        return self._refresh(t, "release")

    def set_ceiling(self, t: float, ceiling: float) -> bool:
        """Set the level allowed by the plan check (clipped to [sigma_min, 1]).

        Returns:
            True if the effective level changed (the plan was edited).

        Raises:
            GovernorError: ``ceiling`` not finite.
        """
        if not math.isfinite(ceiling):
            raise GovernorError(f"ceiling = {ceiling!r}: must be a level in [sigma_min, 1]")
        self._ceiling = min(1.0, max(self._config.sigma_min, float(ceiling)))
        return self._refresh(t, "ceiling")

    def set_shape(self, t: float, shaped: bool) -> bool:
        """Put the low-friction ZMP shape on or off for the steps whose double support begins
        after ``t + L`` (:meth:`FootstepPlan.reshape_future_steps`); the level is unchanged.

        Returns:
            True if the shape changed (the plan was edited).
        """
        if shaped == self._shaped or (shaped and not self.can_shape):
            return False
        self._shaped = shaped
        scale = self.gait_at(self._sigma)
        i0 = self._plan.reshape_future_steps(t, scale.zmp_roll, scale.zmp_inward)
        logger.info(
            "slip governor: low-friction shape %s at t = %.3f s (from step %d): ZMP roll + %.3f "
            "m, inward %.3f m",
            "on" if shaped else "off",
            t,
            i0,
            scale.zmp_roll,
            scale.zmp_inward,
        )
        return True

    def rebase(self, t_now: float) -> int:
        """Take the current future steps as nominal and apply the current level to them.

        Call it after replacing the future steps by other means
        (:meth:`FootstepPlan.replace_future_steps` with nominal-length steps, e.g. a new walk
        command): their lengths are then scaled by :math:`\\lambda(\\sigma)` and their timing
        set to :math:`T_{ss}(\\sigma), r(\\sigma)`.

        Returns:
            The index of the first step changed.
        """
        plan = self._plan
        self._nominal_vectors = [plan.step_vector(i) for i in range(plan.n_steps)]
        self._length_factor_applied = 1.0
        self._lengths_warned = False
        i0 = self._apply(plan, t_now, self.gait_at(self._sigma), 1.0)
        self._length_factor_applied = self.gait_at(self._sigma).step_length_factor
        self._record(t_now, self._sigma, self._sigma, "rebase", i0)
        return i0

    def candidate_plan(
        self, t_now: float, sigma: float, shaped: bool | None = None
    ) -> FootstepPlan:
        """A copy of the plan as it would be if the level became ``sigma`` at ``t_now``, in
        the given shape (default: the present one); the governor's plan is not touched. For
        the plan check."""
        candidate = _copy_plan(self._plan)
        scale = self.gait_at(sigma, shaped)
        self._apply(candidate, t_now, scale, self._length_factor_applied)
        return candidate

    # ------------------------------------------------------------------------------------------

    def _refresh(self, t: float, cause: ChangeCause) -> bool:
        sigma = min(self._level, self._ceiling)
        if sigma == self._sigma:
            return False
        before = self._sigma
        scale = self.gait_at(sigma)
        i0 = self._apply(self._plan, t, scale, self._length_factor_applied)
        self._length_factor_applied = scale.step_length_factor
        self._sigma = sigma
        self._check_lengths(i0)
        self._record(t, sigma, before, cause, i0)
        return True

    @staticmethod
    def _apply(plan: FootstepPlan, t_now: float, scale: GaitScale, applied: float) -> int:
        """Edit the steps of ``plan`` that lift off after ``t_now + L`` to ``scale``, their step
        vectors carrying the factor ``applied`` now. Returns the first changed step."""
        ratio = scale.step_length_factor / applied
        if ratio != 1.0:
            plan.scale_future_step_lengths(t_now, ratio)
        i0 = plan.retime_future_steps(
            t_now,
            single_support_duration=scale.single_support_duration,
            double_support_ratio=scale.double_support_ratio,
        )
        plan.reshape_future_steps(t_now, scale.zmp_roll, scale.zmp_inward)
        return i0

    def _check_lengths(self, i0: int) -> None:
        """Warn (once) if the first modifiable step is not its nominal vector times the factor:
        the plan was edited outside the governor (see :meth:`rebase`)."""
        plan = self._plan
        if i0 >= plan.n_steps or self._lengths_warned:
            return
        if plan.n_steps == len(self._nominal_vectors):
            nominal = self._nominal_vectors[i0]
            factor = self._length_factor_applied
            actual = plan.step_vector(i0)
            drift = max(abs(a - factor * n) for a, n in zip(actual, nominal, strict=True))
            if drift <= _LENGTH_TOLERANCE:
                return
        else:
            drift = math.nan
        self._lengths_warned = True
        logger.warning(
            "slip governor: step %d is not its nominal step vector times %.4f (drift %.3g; "
            "steps %d, nominal %d): the plan was edited outside the governor, call rebase()",
            i0,
            self._length_factor_applied,
            drift,
            plan.n_steps,
            len(self._nominal_vectors),
        )

    def _record(self, t: float, sigma: float, before: float, cause: ChangeCause, i0: int) -> None:
        change = SigmaChange(
            t=t,
            sigma=sigma,
            sigma_before=before,
            level=self._level,
            ceiling=self._ceiling,
            cause=cause,
            first_changed_step=i0,
            t_effective=t + self._plan.replan_lead_time,
        )
        self._history.append(change)
        logger.debug("slip governor: %s", change)
        if t - self._t_last_log < self._config.log_interval:
            self._unlogged += 1
            return
        scale = self.gait_at(sigma)
        logger.info(
            "slip governor: sigma %.3f -> %.3f at t = %.3f s (%s; from step %d, t >= %.3f s): "
            "swing %.3f s, double support %.3f s, steps x %.3f%s",
            before,
            sigma,
            t,
            cause,
            i0,
            change.t_effective,
            scale.single_support_duration,
            scale.double_support_duration,
            scale.step_length_factor,
            f" ({self._unlogged} changes not logged since the last message)"
            if self._unlogged
            else "",
        )
        self._t_last_log = t
        self._unlogged = 0
