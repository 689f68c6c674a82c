r"""Configuration of the reactions to slip (section ``[reactions]``).

:class:`ReactionsConfig` gathers what the walker does with the slip predictor's output
(:mod:`slipwalk.estimation.slip_predictor`): ``[reactions.governor]`` (:class:`GovernorConfig`)
slows the gait down while a stance foot is flagged and speeds it back up, with hysteresis, once the
flags stop; ``[reactions.plan_check]`` (:class:`PlanCheckConfig`) checks the friction a plan
needs against the estimated coefficient before the plan is executed. Both are implemented in
:mod:`slipwalk.controller.slip_governor` and :mod:`slipwalk.controller.plan_check`; the maths
in ``docs/reactions.md``.

The slow-down level :math:`\sigma \in [\sigma_{min}, 1]` (1: the nominal gait) maps to the
gait as

.. math::
    T_{ss}(\sigma) = T_{ss,0} / \sigma^{a}, \quad
    L(\sigma) = L_0 \, \sigma^{b}, \quad
    r(\sigma) = r_0 + (1 - \sigma)(r_{max} - r_0),

with the nominal single support :math:`T_{ss,0}`, step vector :math:`L_0` and double-support
ratio :math:`r_0` taken from the footstep plan, :math:`a` = ``single_support_exponent``,
:math:`b` = ``step_length_exponent``, :math:`r_{max}` = ``double_support_ratio_max``.

Units: SI (s, m); sigma, factors, ratios and friction coefficients are dimensionless.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Literal

from slipwalk.core.config import config_section, load_config, setting
from slipwalk.core.errors import FieldError

__all__ = [
    "GovernorConfig",
    "PlanCheckConfig",
    "PlanCheckWindow",
    "ProbeConfig",
    "ProbeOtherLimit",
    "ProbeRatioSource",
    "ProbeSlipReaction",
    "ReactionsConfig",
    "ReactionsFile",
    "SlipReactionConfig",
    "TighteningConfig",
    "load_reactions_config",
]

PlanCheckWindow = Literal["after_lead_time", "whole_horizon"]
ProbeSlipReaction = Literal["attack", "slowest", "slowest_on_a_new_floor"]
ProbeRatioSource = Literal["fixed", "plan"]
ProbeOtherLimit = Literal["cone", "new_foot"]


@config_section
class GovernorConfig:
    """Slip governor: attack on flagged stance feet, release with hysteresis, sigma -> gait.

    The defaults are for the nominal SURALP-like walk (0.9 s steps, replan lead time 1.2 s):
    an edit of the plan shows in the ZMP reference 1.2 s later at the earliest, so the
    governor attacks at most once per nominal step (``attack_interval``) and waits a little
    more than two steps without any flag before it speeds up again (``release_time``).
    """

    sigma_min: float = setting(
        0.4,
        unit="1",
        doc="lowest slow-down level (at 0.4 with the defaults: 1.8 s swings, 8 cm steps, "
        "38 % double support, 12 % of the nominal speed)",
        gt=0.0,
        le=1.0,
    )
    attack_on: Literal["flags", "slips", "probe_slips", "nothing"] = setting(
        "flags",
        unit="-",
        doc='what lowers the level: "flags" (tends_to_slip or slipping), "slips" (only a '
        "detected slip; a tends-to-slip foot is left to its tightened cone and to the plan "
        'check, whose limit follows the estimate), "probe_slips" (only a friction probe that '
        "slipped: the first touch of a worse floor, before its single support; the stance "
        'feet\'s slips are left to the plan check) or "nothing" (the plan check alone sets '
        "the speed from the estimate, and a probe that slips does not attack either)",
    )
    trigger_time: float = setting(
        0.02,
        unit="s",
        doc="debounce: a stance foot must be flagged (tends_to_slip or slipping) without "
        "interruption for this long before the governor attacks",
        ge=0.0,
    )
    attack_factor: float = setting(
        0.8,
        unit="1",
        doc="sigma is multiplied by this at an attack on tends_to_slip",
        gt=0.0,
        lt=1.0,
    )
    slip_attack_factor: float = setting(
        0.6,
        unit="1",
        doc="sigma is multiplied by this at an attack while a triggered foot is slipping "
        "(<= attack_factor: harder)",
        gt=0.0,
        lt=1.0,
    )
    attack_interval: float = setting(
        0.9,
        unit="s",
        doc="at most one attack per this interval (an edit acts only after the plan's "
        "replan lead time: attacking faster would pile up slow-downs before the first shows)",
        gt=0.0,
    )
    release_time: float = setting(
        2.0,
        unit="s",
        doc="hysteresis: sigma rises only after this long with no flag on any stance foot "
        "(any flagged tick, even a burst shorter than trigger_time, restarts the wait)",
        ge=0.0,
    )
    release_step: float = setting(
        0.1, unit="1", doc="sigma rises by this at each release (capped at 1)", gt=0.0, le=1.0
    )
    release_interval: float = setting(
        0.9, unit="s", doc="time between two releases while no flag comes", gt=0.0
    )
    single_support_exponent: float = setting(
        1.0,
        unit="1",
        doc="a in T_ss(sigma) = T_ss0 / sigma^a (longer swings when slower)",
        ge=0.0,
        le=4.0,
    )
    step_length_exponent: float = setting(
        1.0,
        unit="1",
        doc="b in L(sigma) = L0 * sigma^b (shorter steps when slower; the whole step vector "
        "relative to the neutral placement is scaled)",
        ge=0.0,
        le=4.0,
    )
    double_support_ratio_max: float = setting(
        0.5,
        unit="1",
        doc="r_max in r(sigma) = r0 + (1 - sigma) (r_max - r0): the double-support share the "
        "ratio tends to as sigma -> 0 (at sigma_min it is r0 + (1 - sigma_min)(r_max - r0)); "
        ">= the plan's r0",
        ge=0.0,
        lt=1.0,
    )
    zmp_roll: float = setting(
        0.0,
        unit="m",
        doc="low-friction shape: heel-to-toe travel of the single-support ZMP reference added "
        "to the gait's, at sigma = 1 (scaled by the step length factor below); the plan check "
        "puts the shape on before it slows down (0: no shape)",
        ge=0.0,
    )
    zmp_inward: float = setting(
        0.0,
        unit="m",
        doc="low-friction shape: inward shift of the single-support ZMP reference (towards "
        "the other foot: less lateral sway)",
        ge=0.0,
    )
    log_interval: float = setting(
        1.0,
        unit="s",
        doc="changes of sigma are logged (INFO) at most once per this much walk time; the "
        "others are counted and reported with the next message",
        ge=0.0,
    )

    def _check(self) -> None:
        if self.slip_attack_factor > self.attack_factor:
            raise FieldError(
                "slip_attack_factor",
                self.slip_attack_factor,
                f"a factor <= attack_factor = {self.attack_factor:g} (a slip attacks at least "
                "as hard as a tendency to slip)",
            )


@config_section
class PlanCheckConfig:
    """Plan check: the friction a plan needs under the cart-table model, against the estimate.

    Required friction of a plan: the peak of :math:`|\\ddot c_{xy}| / g` of the preview
    controller's CoM simulated forward over the plan's ZMP reference (see
    :mod:`slipwalk.controller.friction_demand`). A plan passes if that peak is at most
    ``mu_estimate - margin``.
    """

    horizon: float = setting(
        5.0,
        unit="s",
        doc="the CoM is simulated this far ahead of now (> the plan's replan lead time; 5 s "
        "cover 4 steps after the 1.2 s lead at sigma = 1, 1.3 steps at sigma = 0.4)",
        gt=0.0,
        le=60.0,
    )
    window: PlanCheckWindow = setting(
        "after_lead_time",
        unit="-",
        doc='"after_lead_time": the peak is taken over [now + lead, now + horizon], the part '
        'an edit of the plan can change; "whole_horizon": over [now, now + horizon]',
    )
    margin: float = setting(
        0.05,
        unit="1",
        doc="default margin: a plan passes if its required friction <= mu_estimate - margin "
        "(covers what the cart-table model leaves out: swing-leg inertia, angular momentum, "
        "the stabilizer's feedback, the error of the estimate)",
        ge=0.0,
    )
    margin_share: float = setting(
        0.0,
        unit="1",
        doc="a share of the estimate kept as well: a plan passes if its required friction <= "
        "(1 - margin_share) * mu_estimate - margin (the stabilizer's feedback asks a share "
        "more than the plan, not a fixed amount)",
        ge=0.0,
        lt=1.0,
    )
    shrink_factor: float = setting(
        0.85,
        unit="1",
        doc="a failing plan is re-checked at sigma * shrink_factor, then again, until it passes "
        "or sigma_min is reached (at most 1 + ceil(log(sigma_min) / log(shrink_factor)) "
        "evaluations)",
        gt=0.0,
        lt=1.0,
    )
    raise_margin: float = setting(
        0.01,
        unit="1",
        doc="hysteresis of the recovery: the speed limit set by the check is raised one notch "
        "(sigma / shrink_factor) only if that faster plan passes with this much more margin",
        ge=0.0,
    )


@config_section
class TighteningConfig:
    r"""The friction coefficient each foot's cones get in the whole-body QP.

    .. math::
        \mu_{QP} = \min\Big(\mu_{nominal},\ \max\big(\mu_{floor},\
            \hat\mu_c - \min(\mu_{ms},\ (1 - \rho)\,\hat\mu_c)\big)\Big)

    i.e. the predictor's sufficient friction :math:`\hat\mu_{suf} = \hat\mu_c - \mu_{ms}`
    (Eqs. 57, 61, coefficient domain), the band below the Coulomb estimate in which the paper
    says the foot never slips, so that the cones keep the forces out of the tends-to-slip
    band; but the margin is capped at a share :math:`1 - \rho` of the estimate, because an
    absolute margin of 0.05 leaves nothing of a 0.05 floor (the cones would forbid the
    sideways push every step needs). In ``oracle`` mode the true coefficient under the foot
    replaces :math:`\hat\mu_c`.
    """

    floor: float = setting(
        0.02,
        unit="1",
        doc="mu_QP never goes below this (a cone of zero would forbid walking)",
        ge=0.0,
    )
    single_support: Literal["estimate", "nominal"] = setting(
        "nominal",
        unit="-",
        doc='the cone of a foot alone on the ground: "estimate" (as in double support) or '
        '"nominal" (measured: on ice a tightened lone cone keeps the foot from sliding under a '
        "CoM whose sideways momentum it cannot stop, and the robot falls sideways; tightening "
        "only pays where it moves load to the other foot)",
    )
    keep_share: float = setting(
        0.8,
        unit="1",
        doc="rho: the margin below the estimate is at most (1 - rho) times the estimate",
        gt=0.0,
        le=1.0,
    )
    new_foot: Literal["own", "no_better_than_the_other"] = setting(
        "own",
        unit="-",
        doc='the cone of a foot that has just landed, in its double support: "own" (its own '
        'estimate, from where it stood a step ago); "no_better_than_the_other" (at most the '
        "other foot's until a friction probe has held on the new floor: a floor not yet "
        "asked is taken to be no better than the one under the robot)",
    )


@config_section
class SlipReactionConfig:
    """The immediate reaction to a detected slip of a stance foot."""

    reanchor: bool = setting(
        True,
        unit="-",
        doc="re-anchor the preview CoM reference on the measured CoM (bumpless), so that the "
        "CoM task stops asking for the friction that just failed",
    )
    reanchor_gain: float = setting(
        1.0, unit="1", doc="share of the CoM error absorbed by the re-anchoring", ge=0.0, le=1.0
    )


@config_section
class ProbeConfig:
    r"""The friction probe: ask a new foot's floor, in double support, for what the coming
    single support needs (:mod:`slipwalk.controller.friction_probe`).

    While both feet are down, an internal force pair (zero net force and moment, so the CoM
    does not feel it) takes the foot that has just landed to a tangential ratio
    :math:`|F_t| / F_N` = ``ratio`` while the other foot, on ground already walked on, holds
    it back. Either the new foot holds (the predictor's static estimate rises to the ratio:
    Step 4, Eqs. 53-57) or it slips a little while the robot still stands on the other foot
    (the predictor detects it and its Coulomb estimate drops to the floor's: Step 5,
    Eqs. 58-61), and the reactions act before the new foot carries the robot alone.
    """

    enabled: bool = setting(
        False, unit="-", doc="probe each new foot in double support (slip_aware mode only)"
    )
    ratio: float = setting(
        0.18,
        unit="1",
        doc="the tangential ratio the probe takes the new foot to: what a single support of "
        "the gait needs (the brisk gait's stance foot: median 0.09, p95 0.16)",
        gt=0.0,
        le=1.0,
    )
    ratio_source: ProbeRatioSource = setting(
        "fixed",
        unit="-",
        doc='"fixed": every probe asks ratio; "plan": each asks what the coming single support '
        "of the planned gait needs (the plan check's max |c''| / g over it, at the "
        "touch-down, times plan_factor), between min_ratio and ratio",
    )
    plan_factor: float = setting(
        1.25,
        unit="1",
        doc='with ratio_source = "plan": the probe asks this many times the planned demand',
        ge=1.0,
    )
    min_ratio: float = setting(
        0.04,
        unit="1",
        doc='with ratio_source = "plan": the least a probe asks',
        gt=0.0,
        le=1.0,
    )
    min_load: float = setting(
        150.0,
        unit="N",
        doc="each foot carries at least this (ankle sensor) while the probe acts",
        gt=0.0,
    )
    settle_time: float = setting(
        0.03,
        unit="s",
        doc="the probe starts this long after the new foot has become a stance foot (>= the "
        "predictor's contact_settle_time: the touch-down transient is over)",
        ge=0.0,
    )
    ramp_time: float = setting(
        0.025,
        unit="s",
        doc="the pair rises from 0 to its full ratio over this time (a slow push slips at the "
        "floor's friction, not past it), and falls back over the same time",
        gt=0.0,
    )
    hold_time: float = setting(
        0.015,
        unit="s",
        doc="the full ratio is held this long before the foot counts as holding",
        ge=0.0,
    )
    other_limit: ProbeOtherLimit = setting(
        "cone",
        unit="-",
        doc='what bounds the pair on the other foot: "cone" (its ratio <= other_share * '
        'its mu_QP, the estimate); "new_foot" (its ratio <= other_share * the larger of '
        "its mu_QP and the ratio the new foot is asked, its cone in the QP opened to "
        "cone_headroom * other_share * ratio while the pair is on: on one floor the new "
        "foot, asked more, slips first, so the pair can ask more than the estimate of "
        "either foot)",
    )
    other_share: float = setting(
        0.5,
        unit="1",
        doc="the pair never takes the other foot beyond this share of its own cone "
        '(other_limit = "cone": its ratio <= other_share * mu_QP) or of the larger of its '
        'cone and the ratio the new foot is asked ("new_foot")',
        gt=0.0,
        le=1.0,
    )
    cop_shift: float = setting(
        0.10,
        unit="m",
        doc="the pair also moves the new foot's centre of pressure this far forward (away "
        "from the other foot; the other foot's as far back, at most): the probe leans on the "
        "toe, the part of the sole farthest from known ground (0: at the sole's centre)",
        ge=0.0,
    )
    cone_headroom: float = setting(
        1.5,
        unit="1",
        doc="while it probes, the new foot's cone in the QP is at least cone_headroom * ratio "
        "(the floor is asked, not the estimate)",
        ge=1.0,
    )
    slip_hold_time: float = setting(
        0.0,
        unit="s",
        doc="after a detected slip the pair stays at its level this long before it lets go, "
        "so that the predictor's Step 5 reads the foot sliding under it, at the floor's "
        "friction, not the force left once the pair has gone (0: it lets go at once)",
        ge=0.0,
    )
    slip_min_level: float = setting(
        0.0,
        unit="1",
        doc="a slip counts as the probe's (for on_slip and the plan check) only once the pair "
        "has reached this share of its full force; before, the foot slid on its own, as it "
        "landed (0: every slip during a probe counts)",
        ge=0.0,
        le=1.0,
    )
    on_slip: ProbeSlipReaction = setting(
        "attack",
        unit="-",
        doc='what a probe that slipped does to the gait: "attack" (the governor\'s slip attack, '
        'sigma * slip_attack_factor, unless governor.attack_on = "nothing"); "slowest" '
        "(sigma_min at once: the floor ahead is worse than the estimate by an amount the "
        "probe cannot tell, since a sole across a patch edge reads a mixture; the plan check "
        "raises the level again as soon as a foot on the new floor measures it); "
        '"slowest_on_a_new_floor" (sigma_min only if the foot slipped below new_floor_share '
        "times the other foot's estimate, the floor changed under this step; otherwise the "
        "plan check against the new estimate: a foot that slips on the floor the other foot "
        "has measured tells how much it holds; and the next probe slip of the other foot, a "
        "step further on, measures the new floor: the slowest gait is lifted and the plan "
        "check sets the pace)",
    )
    new_floor_share: float = setting(
        0.5,
        unit="1",
        doc='with on_slip = "slowest_on_a_new_floor": a probe that slipped at a ratio below '
        "this share of the other foot's estimate found a new floor",
        gt=0.0,
        le=1.0,
    )

    def _check(self) -> None:
        if self.min_ratio > self.ratio:
            raise FieldError(
                "min_ratio",
                self.min_ratio,
                f"a ratio <= ratio = {self.ratio:g} (the most a probe asks)",
            )


@config_section
class ReactionsConfig:
    """Reactions of the walker to predicted slip (``[reactions]``)."""

    mode: Literal["none", "slip_aware", "oracle"] = setting(
        "none",
        unit="-",
        doc='"none": nominal mu, no reaction (the baseline); "slip_aware": the predictor gates '
        'the QP and the steps; "oracle": the true mu under each foot, same reactions',
    )
    tightening: TighteningConfig = setting(
        default_factory=TighteningConfig, unit="-", doc="mu of each foot in the QP"
    )
    slip: SlipReactionConfig = setting(
        default_factory=SlipReactionConfig, unit="-", doc="reaction to a detected slip"
    )
    check_interval: float = setting(
        0.25,
        unit="s",
        doc="the plan check runs at each touch-down and at most this often when the estimate "
        "changes by more than check_mu_change",
        gt=0.0,
    )
    check_mu_change: float = setting(
        0.02, unit="1", doc="change of the lowest estimate that triggers a plan check", ge=0.0
    )
    recheck_interval: float = setting(
        0.0,
        unit="s",
        doc="while the plan check holds the gait below the nominal one (its ceiling under 1), "
        "it runs again this long after the last check, to take the faster gait as soon as the "
        "plan's frozen part no longer forbids it (a gait that has just slowed down needs "
        "friction to speed up again, and at a touch-down the faster candidates can fail for "
        "that alone); 0: only at touch-downs, probe slips and changes of the estimate",
        ge=0.0,
    )
    check_feet: Literal["stance", "both"] = setting(
        "stance",
        unit="-",
        doc="whose estimates the plan check takes the lowest of: the stance feet's, or both "
        "feet's (a lone stance foot's own estimate may come from the floor it stood on a step "
        "ago; the swing foot's is that of the floor just walked on)",
    )
    governor: GovernorConfig = setting(
        default_factory=GovernorConfig, unit="-", doc="the slip governor (slow-down level)"
    )
    probe: ProbeConfig = setting(
        default_factory=ProbeConfig, unit="-", doc="the friction probe in double support"
    )
    plan_check: PlanCheckConfig = setting(
        default_factory=PlanCheckConfig,
        unit="-",
        doc="the friction check of a plan against the estimated coefficient",
    )


@config_section
class ReactionsFile:
    """A reactions file: one ``[reactions]`` table (``configs/reactions/*.toml``)."""

    reactions: ReactionsConfig = setting(
        default_factory=ReactionsConfig, unit="-", doc="the reactions to slip"
    )


def load_reactions_config(path: str | Path, overrides: Sequence[str] = ()) -> ReactionsConfig:
    """Read the ``[reactions]`` table of a TOML file, with ``reactions.key=value`` overrides.

    Raises:
        slipwalk.core.errors.ConfigError: unknown key, wrong type, out-of-range value.
        slipwalk.core.errors.InputFileError: the file is missing.
    """
    return load_config(ReactionsFile, path, tuple(overrides)).reactions
