r"""Slip-aware slow-down of the walk: a governor with hysteresis and a friction check of plans.

The slip predictor (:mod:`slipwalk.estimation.slip_predictor`, Hashlamon et al. 2015, Eqs.
51-62) gives every tick, for each foot, a state in {0 ``no_slip``, 1 ``tends_to_slip``, 2
``slipping``} (:class:`slipwalk.estimation.friction_estimator.SlipState`) and an estimate of the
friction coefficient. This module turns them into a slower gait.

Slow-down level
---------------
One number :math:`\sigma \in [\sigma_{min}, 1]` (1: the nominal gait) sets the future steps
(:func:`gait_scale`):

.. math::
    T_{ss}(\sigma) = \frac{T_{ss,0}}{\sigma^{a}}, \qquad
    \lambda(\sigma) = \sigma^{b}, \qquad
    r(\sigma) = r_0 + (1 - \sigma)(r_{max} - r_0), \qquad
    T_{ds}(\sigma) = \frac{r(\sigma)}{1 - r(\sigma)} T_{ss}(\sigma),

the single support :math:`T_{ss}` (s) longer, every step vector (forward, lateral and yaw
displacement relative to the neutral placement, :meth:`FootstepPlan.step_vector`) scaled by
:math:`\lambda` (shorter steps), the double-support share :math:`r` of a step larger. The
nominal :math:`T_{ss,0}` and :math:`r_0` are those of the plan when the governor is built,
:math:`a, b, r_{max}` come from :class:`slipwalk.controller.reactions_config.GovernorConfig`. The
mean speed is :math:`\lambda L_0 (1 - r) / T_{ss}`: 12 % of nominal at :math:`\sigma = 0.4` with
the defaults.

Why it lowers the friction a step needs: under the LIPM the horizontal ground reaction is
:math:`m \ddot c = m \omega^2 (c - p)`; shorter steps bring the CoM closer to the ZMP at the
end of a swing, and longer swings and double supports give the CoM the time to move over the
next support before the ZMP gets there (measured on the default walk: peak
:math:`|\ddot c|/g` 0.13 at :math:`\sigma = 1`, 0.095 at 0.8, 0.062 at 0.6, 0.033 at 0.4).

Low-friction shape
------------------
Slowing down is not the only way to need less friction. With ``zmp_roll`` or ``zmp_inward``
set, the governor has a second gait at every level, its *low-friction shape*: the
single-support ZMP reference rolls :math:`\lambda(\sigma)` ``zmp_roll`` from heel to toe
during the swing (the CoM moves forward a step length, and a ZMP that follows it keeps
:math:`|c_x - p_x|` small) and sits ``zmp_inward`` nearer the other foot (less lateral sway);
see :attr:`~slipwalk.controller.footsteps.PlannedStep.zmp_roll`. On the brisk gait at full speed the
shape with a 0.14 m roll and 4 cm inward halves the planned :math:`\max |\ddot c|/g`
(0.174 to 0.084, at no cost in speed): the plan check tries it before any slow-down
(:meth:`SlipGovernor.set_shape`). The shape leaves less of the sole to the balance feedback,
so it is taken off again once the nominal shape passes with ``raise_margin`` to spare.

Edits of the plan
-----------------
A change of :math:`\sigma` is applied at once to the
:class:`~slipwalk.controller.footsteps.FootstepPlan` through its replanning methods
(:meth:`~slipwalk.controller.footsteps.FootstepPlan.scale_future_step_lengths`, then
:meth:`~slipwalk.controller.footsteps.FootstepPlan.retime_future_steps`), which never touch a step
that lifts off before ``t_now + L`` (the plan's ``replan_lead_time``): the ZMP reference of the
next L seconds is unchanged and the CoM, the state of the preview controller (a triple
integrator of the jerk), stays C2; only its jerk answers the new future, with
:math:`|\Delta u_k| \le \sum_{j > L/T} |G_d(j)| \max_j |\Delta p^{ref}_{k+j}|`.

The timing is set in absolute terms (:math:`T_{ss}(\sigma)`, :math:`r(\sigma)`), the lengths
relatively: the steps still modifiable at ``t_now`` are exactly those that were modifiable at
every earlier edit (a step that was frozen never changes its lift-off time, and so stays
frozen), so they all carry the same applied factor :math:`\lambda_{applied}`, and the new
factor is reached by scaling with :math:`\lambda(\sigma) / \lambda_{applied}`. Repeated edits
therefore do not compound (round-off 1e-16 per edit; checked after each edit against the step
vectors captured as nominal). Editing the future steps otherwise (``replace_future_steps``,
e.g. a new walk command) breaks that bookkeeping: call :meth:`SlipGovernor.rebase` after it.

Governor (:class:`SlipGovernor`), hysteresis
--------------------------------------------
Per tick :meth:`SlipGovernor.update` takes the state of each *stance* foot (a swing foot has
no friction to lose). A foot is *flagged* when its state is ``tends_to_slip`` or ``slipping``.

* Attack: when a stance foot has been flagged without interruption for ``trigger_time``
  (debounce), the level drops, :math:`\sigma \leftarrow \max(\sigma_{min}, f \sigma)`, with
  :math:`f` = ``slip_attack_factor`` if a triggered foot is ``slipping`` now, else
  ``attack_factor``; at most once per ``attack_interval`` (an edit only shows after the
  lead time, so attacking faster would pile up slow-downs before the first one acts).
* Release: only after ``release_time`` with no flag on any stance foot (any flagged tick, even
  of a burst too short to attack, restarts that wait) does the level rise, by
  ``release_step`` every ``release_interval``, back to 1. From a level :math:`\sigma` after
  the last flag at :math:`t_f` the nominal gait is back at
  :math:`t_f + T_{release} + (\lceil (1 - \sigma)/\Delta \rceil - 1) T_{interval}`, the plan
  following one lead time later: "when the floor gets better, the speed comes back".

``attack_on`` chooses which states count as flags: both (``"flags"``), only a detected slip
(``"slips"``: a tends-to-slip foot is left to its tightened cone and to the plan check), or
none (``"probe_slips"`` and ``"nothing"``: the plan check alone sets the speed from the
estimate, which persists; :meth:`SlipGovernor.attack` still acts when called, which the
reactions do for a friction probe that slipped unless ``"nothing"``).

So a flag signal that alternates faster than ``trigger_time`` does nothing, and one that
alternates faster than ``release_time`` only ever lowers the level: no chattering. On a floor
that stays slippery the flags may stop *because* the walk is slow; the governor then speeds up
after ``release_time`` and slows down again on the next flags, a cycle of at least
``release_time`` + L. The plan check below removes it: its limit follows the friction
estimate, which persists, not the flags.

The effective level is :math:`\sigma = \min(\sigma_{flags}, \sigma_{ceiling})`, with the
ceiling set by the plan check (1 by default). Each change is logged (INFO, at most once per
``log_interval`` of walk time, the others counted) and recorded in
:attr:`SlipGovernor.history` (:class:`SigmaChange`) for metrics.

Plan check (:class:`PlanCheck`, :class:`FrictionDemand`)
---------------------------------------------------------
Before a plan is executed it is checked against the friction estimate. On the cart-table
model the CoM stays at the height :math:`z_c`, so the total ground reaction is
:math:`f = m (\ddot c_x, \ddot c_y, g)` (angular momentum about the CoM neglected, as in the
model) and the ratio of its tangential to its normal part, the friction coefficient the step
needs at the least, is

.. math::
    \mu_{req}(t) = \frac{\| \ddot c_{xy}(t) \|}{g}, \qquad
    \mu_{req} = \max_{t \in W} \mu_{req}(t) .

It is exact in single support (one foot carries it all) and a lower bound per foot in double
support (the forces may be shared in that same ratio, and no sharing does better). It is
computed honestly: the preview controller is simulated forward from its current state
(position, velocity, acceleration and error integral, both axes) over the plan's future ZMP
reference, ticks :math:`k_0 \dots k_0 + H/T`, and :math:`\| \ddot c_{xy} \|` is the
horizontal norm. The closed loop is linear and time-invariant, so the simulation is evaluated
as a free response plus FFT convolutions of the reference with the loop's impulse responses
(:class:`FrictionDemand`), equal to the tick-by-tick
:meth:`~slipwalk.controller.preview.PreviewController.step` (``method="direct"``) to ~3e-12 m/s^2
and more than an order of magnitude faster (the ZMP reference's sampling and two
convolutions per plan, against a Python step per tick); a candidate plan adds a copy and an
edit. That is cheap at each replan (once a step, at a change of :math:`\sigma` or of the
estimate), not every tick: a check that lowers :math:`\sigma` from 1 to 0.4 evaluates 7
plans, milliseconds in all: run it off the 1 kHz thread on a real robot (``slipwalk bench
--only loop`` reports the reactions' stage, whose maximum is such a check).

The window :math:`W` is by default :math:`[t + L, t + H]`: before :math:`t + L` the ZMP
reference cannot change any more, and the CoM hardly answers an edit there (the preview gains
beyond L carry 1.1 % of :math:`\sum |G_d|`; measured: the peak within the lead moved by 0.05 %
between :math:`\sigma = 1` and 0.72), so that part is reported
(:attr:`PlanVerdict.required_friction_within_lead`, and a warning once per lead time when it
exceeds the limit) but does not steer the check: no level of :math:`\sigma` can fix it.

:meth:`PlanCheck.ensure` (``mu_estimate``, ``margin``): if the plan needs more than
``mu_estimate - margin``, the same level in the low-friction shape is tried first (if the
governor has one and it is off: verdict ``"reshaped"`` when it passes), then candidate
plans at :math:`\sigma \cdot s^k` (``shrink_factor``),
clipped at :math:`\sigma_{min}`, are evaluated on copies of the plan until one passes; its
:math:`\sigma` becomes the governor's ceiling. If even :math:`\sigma_{min}` fails, the ceiling
goes to :math:`\sigma_{min}` and the verdict says ``"stop"``: the caller should stop stepping
(hold the double support). When the plan passes and the ceiling is below 1, the ceiling rises
one notch (:math:`\sigma / s`) if that faster plan passes with ``raise_margin`` more: the
recovery of the speed as the estimate comes back.

References: Kajita et al., ICRA 2003 (cart-table model, preview control); Hashlamon et al.
2015 (slip predictor).
"""

from __future__ import annotations

import copy
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
import scipy.signal

from slipwalk.controller.footsteps import FootstepPlan
from slipwalk.controller.preview import ComState, PreviewController, PreviewGains
from slipwalk.controller.reactions_config import GovernorConfig, PlanCheckConfig
from slipwalk.controller.walk_pattern import WalkPattern
from slipwalk.controller.zmp_reference import ZmpReference
from slipwalk.core.errors import SlipwalkError
from slipwalk.core.feet import SIDES, Side
from slipwalk.estimation.friction_estimator import SlipState

__all__ = [
    "ChangeCause",
    "FrictionDemand",
    "FrictionDemandResult",
    "GaitScale",
    "GovernorError",
    "PlanCheck",
    "PlanCheckError",
    "PlanVerdict",
    "PreviewStart",
    "SigmaChange",
    "SlipGovernor",
    "VerdictAction",
    "gait_scale",
    "required_friction",
    "zmp_reference_for_plan",
]

logger = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
ChangeCause = Literal["attack", "slip_attack", "release", "ceiling", "rebase", "slowest"]
VerdictAction = Literal["proceed", "reshaped", "slowed", "stop"]

_TIME_TOLERANCE = 1e-9  # s: comparisons of times built from ticks
_LENGTH_TOLERANCE = 1e-9  # m, rad: drift of a step vector from its nominal times the factor
_TENDS, _SLIPPING = int(SlipState.TENDS_TO_SLIP), int(SlipState.SLIPPING)  # per-tick checks


class GovernorError(SlipwalkError, ValueError):
    """Bad input to the slip governor (the message names the value and what is allowed)."""


class PlanCheckError(SlipwalkError, ValueError):
    """Bad input to the plan check or the friction demand (the message says why)."""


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


# ----------------------------------------------------------------------------------------------
# friction demand of a plan: the preview controller simulated forward
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PreviewStart:
    """The state the preview controller starts a forward simulation from.

    Attributes:
        tick: k0, the tick of the state (time k0 * dt).
        com_state: CoM position, velocity, acceleration (x, y) at k0 (a copy).
        error_integral: :math:`\\sum e` (m) per axis, or None if the controller has not
            stepped since its reset (it then initializes the integral at its first step).
    """

    tick: int
    com_state: ComState
    error_integral: FloatArray | None

    @classmethod
    def of_controller(cls, controller: PreviewController, tick: int) -> PreviewStart:
        """The current state of ``controller``, taken to be at ``tick``. A controller that has
        not stepped since its reset (``state.tick == 0``) is taken to start its integral at its
        first step, as :class:`~slipwalk.controller.walk_pattern.WalkPattern` builds it."""
        state = controller.state
        integral = None if state.tick == 0 else controller.error_integral
        return cls(tick, state.copy(), integral)

    @classmethod
    def of_pattern(cls, pattern: WalkPattern) -> PreviewStart:
        """The current state of the pattern's preview controller, at its current tick."""
        return cls.of_controller(pattern.controller, pattern.tick)


@dataclass(frozen=True, eq=False)
class FrictionDemandResult:
    """Friction a plan needs over a window (cart-table model).

    Attributes:
        required_friction: :math:`\\max_W \\|\\ddot c_{xy}\\| / g` (1).
        t_peak: Time (s) of that maximum.
        peak_acceleration_in_world: :math:`\\ddot c_{xy}` (m/s^2) at ``t_peak``.
        t_from: Start (s) of the window W.
        t_to: End (s) of the window W (the end of the simulation).
        times: Tick times (s) of the simulation, from its start to ``t_to``.
        acceleration_in_world: :math:`\\ddot c_{xy}` (m/s^2) at ``times``, shape (n, 2).
        gravity: g (m/s^2) of the model.
    """

    required_friction: float
    t_peak: float
    peak_acceleration_in_world: FloatArray
    t_from: float
    t_to: float
    times: FloatArray
    acceleration_in_world: FloatArray
    gravity: float

    def peak_between(self, t_a: float, t_b: float) -> float:
        """:math:`\\max \\|\\ddot c_{xy}\\| / g` over the ticks in [t_a, t_b] (0 if none)."""
        mask = (self.times >= t_a - _TIME_TOLERANCE) & (self.times <= t_b + _TIME_TOLERANCE)
        if not np.any(mask):
            return 0.0
        a = self.acceleration_in_world[mask]
        return float(np.sqrt(np.max(a[:, 0] ** 2 + a[:, 1] ** 2))) / self.gravity


def zmp_reference_for_plan(pattern: WalkPattern, plan: FootstepPlan) -> ZmpReference:
    """A ZMP reference of ``plan`` with the pattern's settings (period, horizon, offset in the
    foot, transition, shift durations): the reference the pattern would follow on ``plan``."""
    config = pattern.config
    return ZmpReference(
        plan,
        pattern.dt,
        pattern.gains.n_preview,
        zmp_offset_in_foot=config.zmp_offset_in_foot,
        roll_in_foot=config.zmp_roll_in_foot,
        transition=config.zmp_transition,
        initial_shift_duration=config.initial_zmp_shift_duration,
        final_shift_duration=config.final_zmp_shift_duration,
    )


class FrictionDemand:
    r"""Forward simulation of the preview controller's CoM acceleration over a ZMP reference.

    Per axis, with :math:`z_k = [E_{k-1}, c_k, \dot c_k, \ddot c_k]` (the error integral before
    tick k and the state), the closed loop of :meth:`PreviewController.step` is

    .. math::
        z_{k+1} = M z_k + q_p \, p^{ref}_k + q_f \, f_k, \qquad
        f_k = \sum_{j=1}^{N_L} G_d(j) \, p^{ref}_{k+j},

    .. math::
        M = \begin{bmatrix} 1 & C \\ -b G_i & A - b (G_i C + G_x) \end{bmatrix}, \quad
        q_p = \begin{bmatrix} -1 \\ b G_i \end{bmatrix}, \quad
        q_f = \begin{bmatrix} 0 \\ -b \end{bmatrix}, \quad C = [1, 0, -z_c/g],

    so :math:`\ddot c_{k_0+m} = R_m z_{k_0} + \sum_{i<m} h_p(m-1-i) p^{ref}_{k_0+i} + h_f(m-1-i)
    f_{k_0+i}` with :math:`R_m = e_4^T M^m`, :math:`h_p = R q_p`, :math:`h_f = R q_f`: the rows
    :math:`R_m` are built once (by doubling, O(log n) matrix products) and grown on demand,
    and each evaluation is three FFT convolutions (``scipy.signal.oaconvolve``) for both axes.

    Args:
        gains: The preview controller's gains.
    """

    def __init__(self, gains: PreviewGains) -> None:
        self._gains = gains
        A = np.asarray(gains.state_matrix)
        b = np.asarray(gains.input_matrix)
        c2 = float(gains.output_matrix[2])
        gi = gains.gain_integral
        gx = np.asarray(gains.gain_state)
        M = np.zeros((4, 4))
        M[0] = [1.0, 1.0, 0.0, c2]
        M[1:, 0] = -b * gi
        M[1:, 1:] = A - np.outer(b, [gi + gx[0], gx[1], gi * c2 + gx[2]])
        self._M = M
        self._q_p = np.concatenate([[-1.0], b * gi])
        self._q_f = np.concatenate([[0.0], -b])
        self._gd_reversed = np.ascontiguousarray(np.asarray(gains.gain_preview)[::-1, None])
        self._rows = np.array([[0.0, 0.0, 0.0, 1.0]])  # R_0 .. R_{n-1}
        self._power = M.copy()  # M^len(rows)
        self._h_p = self._rows @ self._q_p
        self._h_f = self._rows @ self._q_f

    @property
    def gains(self) -> PreviewGains:
        """The preview gains."""
        return self._gains

    def _grow(self, n_rows: int) -> None:
        rows = self._rows
        while rows.shape[0] < n_rows:
            rows = np.vstack([rows, rows @ self._power])
            self._power = self._power @ self._power
        if rows is not self._rows:
            self._rows = rows
            self._h_p = rows @ self._q_p
            self._h_f = rows @ self._q_f

    def acceleration_profile(
        self,
        reference: ZmpReference,
        start: PreviewStart,
        n_ticks: int,
        *,
        method: Literal["fft", "direct"] = "fft",
    ) -> FloatArray:
        """:math:`\\ddot c_{xy}` (m/s^2) at ticks ``start.tick .. start.tick + n_ticks``,
        shape (n_ticks + 1, 2): row 0 is the start state's.

        Args:
            reference: The ZMP reference to follow (period and horizon of the gains).
            start: Initial state.
            n_ticks: Number of periods to simulate, >= 0.
            method: ``"fft"`` (fast, see the class docstring) or ``"direct"`` (the controller
                stepped tick by tick on a copy of its state: the slow reference path).

        Raises:
            PlanCheckError: a reference for another period or horizon, ``n_ticks`` < 0.
        """
        gains = self._gains
        if not math.isclose(reference.dt, gains.dt, rel_tol=1e-12) or (
            reference.n_preview != gains.n_preview
        ):
            raise PlanCheckError(
                f"ZMP reference with dt = {reference.dt:g} s and N_L = {reference.n_preview}: "
                f"the gains have dt = {gains.dt:g} s and N_L = {gains.n_preview}"
            )
        if isinstance(n_ticks, bool) or not isinstance(n_ticks, int) or n_ticks < 0:
            raise PlanCheckError(f"n_ticks = {n_ticks!r}: must be an integer >= 0")
        if method not in ("fft", "direct"):
            raise PlanCheckError(f"method = {method!r}: must be 'fft' or 'direct'")
        n_preview = gains.n_preview
        out = np.empty((n_ticks + 1, 2))
        out[0] = start.com_state.acceleration_in_world
        if n_ticks == 0:
            return out
        # the reference at ticks k0 .. k0 + n_ticks - 1 + N_L (the last window's end), sampled
        # from its segments: the pattern's own table is left alone
        p_ref = reference.sample((start.tick + np.arange(n_ticks + n_preview)) * reference.dt)
        state = start.com_state
        integral = start.error_integral
        done = 0
        if method == "direct" or integral is None:
            # one honest tick starts the integral as PreviewController does at its first step
            controller = PreviewController(gains, state)
            controller.reset(state, error_integral=integral)
            done = n_ticks if method == "direct" else 1
            for m in range(done):
                window = p_ref[m : m + n_preview + 1]
                out[m + 1] = controller.step(window).acceleration_in_world
            if done == n_ticks:
                return out
            state = controller.state
            integral = controller.error_integral
        self._fft_tail(p_ref[done:], state, integral, out[done:])
        return out

    def _fft_tail(
        self, p_ref: FloatArray, state: ComState, integral: FloatArray, out: FloatArray
    ) -> None:
        """Fill rows 1.. of ``out`` (n + 1, 2) with the accelerations at ticks k0 + 1 .. k0 + n,
        from the state at k0 and the reference ``p_ref`` at ticks k0 .. k0 + n - 1 + N_L."""
        n = out.shape[0] - 1
        self._grow(n + 1)
        f = scipy.signal.oaconvolve(p_ref[1:], self._gd_reversed, mode="valid", axes=0)
        z0 = np.vstack(
            [
                integral,
                state.position_in_world,
                state.velocity_in_world,
                state.acceleration_in_world,
            ]
        )
        acc = self._rows[1 : n + 1] @ z0
        acc += scipy.signal.oaconvolve(self._h_p[:n, None], p_ref[:n], axes=0)[:n]
        acc += scipy.signal.oaconvolve(self._h_f[:n, None], f, axes=0)[:n]
        out[1:] = acc

    def required_friction(
        self,
        reference: ZmpReference,
        start: PreviewStart,
        horizon: float,
        *,
        t_from: float | None = None,
        method: Literal["fft", "direct"] = "fft",
    ) -> FrictionDemandResult:
        """:math:`\\max \\|\\ddot c_{xy}\\| / g` over ticks in [t_from, t0 + horizon], the
        CoM simulated from ``start`` (time t0 = start.tick * dt) over ``reference``.

        Args:
            reference: ZMP reference of the plan.
            start: Initial state of the preview controller.
            horizon: Simulated duration (s), > 0.
            t_from: Start (s) of the window of the maximum, in [t0, t0 + horizon]; default t0.
            method: See :meth:`acceleration_profile`.

        Raises:
            PlanCheckError: ``horizon`` or ``t_from`` out of range.
        """
        dt = self._gains.dt
        if not (math.isfinite(horizon) and horizon > 0.0):
            raise PlanCheckError(f"horizon = {horizon!r}: must be a positive duration in s")
        t0 = start.tick * dt
        n = max(1, round(horizon / dt))
        t_to = (start.tick + n) * dt
        t_a = t0 if t_from is None else float(t_from)
        if not (t0 - _TIME_TOLERANCE <= t_a <= t_to + _TIME_TOLERANCE):
            raise PlanCheckError(
                f"t_from = {t_from!r} s: must be within the simulated [{t0:g}, {t_to:g}] s"
            )
        acc = self.acceleration_profile(reference, start, n, method=method)
        times = (start.tick + np.arange(n + 1, dtype=np.float64)) * dt
        first = max(0, math.ceil((t_a - t0) / dt - 1e-6))
        norm2 = acc[first:, 0] ** 2 + acc[first:, 1] ** 2
        j = first + int(np.argmax(norm2))
        gravity = self._gains.gravity
        return FrictionDemandResult(
            required_friction=math.sqrt(float(norm2[j - first])) / gravity,
            t_peak=float(times[j]),
            peak_acceleration_in_world=acc[j].copy(),
            t_from=float(times[first]),
            t_to=float(t_to),
            times=times,
            acceleration_in_world=acc,
            gravity=gravity,
        )


def required_friction(
    pattern: WalkPattern,
    horizon: float,
    *,
    t_from: float | None = None,
    plan: FootstepPlan | None = None,
    demand: FrictionDemand | None = None,
) -> float:
    """Friction coefficient the walk needs: :math:`\\max \\|\\ddot c_{xy}\\| / g` (1) over
    [t_from, now + horizon], the pattern's preview controller simulated forward from its
    current state (tick ``pattern.tick``) on a copy.

    Args:
        pattern: The walk (its CoM state, gains and ZMP settings).
        horizon: Simulated duration (s) from the pattern's current tick.
        t_from: Start (s) of the window of the maximum (default: now).
        plan: Another plan to follow from the pattern's state (e.g. a candidate from
            :meth:`SlipGovernor.candidate_plan`); default the pattern's own.
        demand: A :class:`FrictionDemand` to reuse (its kernels), built if None.
    """
    evaluator = FrictionDemand(pattern.gains) if demand is None else demand
    reference = (
        pattern.zmp_reference
        if plan is None or plan is pattern.plan
        else zmp_reference_for_plan(pattern, plan)
    )
    start = PreviewStart.of_pattern(pattern)
    return evaluator.required_friction(reference, start, horizon, t_from=t_from).required_friction


# ----------------------------------------------------------------------------------------------
# plan check
# ----------------------------------------------------------------------------------------------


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
        friction_limit: ``mu_estimate - margin`` (1).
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

    def ensure(self, mu_estimate: float, margin: float | None = None) -> PlanVerdict:
        """Make the plan pass ``required friction <= mu_estimate - margin`` (module docstring).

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
        limit = mu_estimate - margin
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
