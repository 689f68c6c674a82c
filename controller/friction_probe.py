r"""The friction probe: ask a new foot's floor for what the coming single support needs, while
the other foot still carries the robot on ground already walked on.

The paper's estimator (Hashlamon et al. 2015, section 5.2) learns an upper bound on friction
only from a slip (Step 5, Eqs. 58-61) and a lower bound from every sticking sample (Step 4,
Eqs. 53-57). A walker that waits for its stance foot to slip learns the floor at full speed,
in single support, where a slip costs the most. In double support a slip is cheap: the
other foot holds the robot. :class:`FrictionProbe` uses that phase. Once the foot that has
just landed carries a settled load, it asks the QP for an internal force pair between the two
feet (:func:`slipwalk.controller.wbc.internal_force_pair`: zero net force and moment, so the CoM
does not feel it) that raises the new foot's tangential ratio :math:`|F_t|/F_N` smoothly to
``ratio``, what a single support of the gait needs, holds it for ``hold_time`` and releases
it. The same pair moves the new foot's centre of pressure ``cop_shift`` forward (and the
other foot's back), so that the probe leans on the part of the sole farthest from the ground
already walked on, the toe, where the single support will lean last: a foot that lands
across the edge of a slippery patch, heel on the old floor, is asked about the new floor,
not about its heel. Either the foot holds, and the predictor's static estimate rises to that
ratio, or it
slips a little, the predictor's detector fires (section 4.1) and its Coulomb estimate drops
to the floor's; the probe lets go (at once, or after ``slip_hold_time`` at the level it had,
so that the predictor's Step 5 reads the foot sliding under the pair: the detector confirms a
slip ``detection_time`` after it starts, and a pair let go at that tick leaves Step 5 only the
samples after it) and the reactions (tightened cones, slower steps) act before the new foot
carries the robot alone.

The probe starts once both feet have carried ``min_load`` for ``settle_time`` without a
break (a sole that bounces as it lands reads a few newtons for a millisecond or two). A load
that drops below ``min_load`` while the pair is on lets it go (the double support may be
ending); if the double support goes on, the probe waits for the loads to settle again and
starts over, so that one bounce does not leave a new floor unasked for a whole step.

With ``other_limit = "cone"`` the pair never takes the other foot beyond ``other_share`` of
its own cone; while it probes, the new foot's cone in the QP is raised to
``cone_headroom * ratio`` if it was lower (the probe asks the floor, not the current
estimate: after a slippery patch this is how a better floor is found again within a step).
On one low floor that bound is what limits the probe: there the feet share the load about
evenly in double support (the ZMP stays near the CoM's path), so the pair asks the new foot
little more than ``other_share`` times the other foot's estimate, never the floor's limit.
With ``other_limit = "new_foot"`` the other foot's ratio under the pair is bounded by the
larger of that and ``other_share * ratio``, and its cone is opened to ``cone_headroom *
other_share * ratio`` while the pair is on: a pair asks each foot its magnitude over that
foot's load, so while the new foot carries the smaller load it is asked more than the other
and, on one floor, slips first; on a floor worse than the other foot's it slips sooner
still. Only a new foot on a better floor than the other's (the way off a patch) leaves the
other foot to give first; that slip too is in double support, and the pair lets go at once
(outcome ``"cut"``). The probe needs nothing but the robot's own sensors: the ankle loads, and the
predictor's detector.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, MutableMapping
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
import numpy.typing as npt

from slipwalk.controller.reactions_config import ProbeConfig
from slipwalk.core.feet import FOOT_NAMES

__all__ = ["FrictionProbe", "ProbeOutcome", "ProbeRecord"]

logger = logging.getLogger(__name__)

ProbeOutcome = Literal["held", "slipped", "cut"]
_Phase = Literal["idle", "wait", "rise", "hold", "fall", "slip_hold", "done"]


class _Detection(Protocol):
    @property
    def slip_detected(self) -> bool: ...


@dataclass(frozen=True)
class ProbeRecord:
    """One probe, for the metrics.

    Attributes:
        foot: The probed foot.
        t_start: When the pair started to rise (s).
        t_end: When it ended: held, slipped, or cut short by the end of the double support (s).
        outcome: ``"held"`` (the full ratio, no slip), ``"slipped"`` (the detector fired),
            or ``"cut"`` (the double support ended first, or the other foot's share capped
            the pair below the ratio).
        ratio_reached: The largest ratio the pair asked of the foot (1).
        ratio_asked: The ratio the probe was to ask (1): ``config.ratio``, or what
            :meth:`FrictionProbe.ask` set.
        level_reached: The largest share of its full pair (1 at the end of the rise) the
            probe applied: a slip at a small share is the foot's own, not the probe's.
    """

    foot: str
    t_start: float
    t_end: float
    outcome: ProbeOutcome
    ratio_reached: float
    ratio_asked: float
    level_reached: float


class FrictionProbe:
    """The probe's state machine, one call per control tick (see the module docstring).

    Args:
        config: ``[reactions.probe]``.
    """

    def __init__(self, config: ProbeConfig) -> None:
        self.config = config
        self.records: list[ProbeRecord] = []
        #: This tick's pair: (probed foot, force in N, couple in N m), or None.
        self.internal_force: tuple[str, float, float] | None = None
        self._phase: _Phase = "idle"
        self._foot = ""
        self._t_land = 0.0
        self._t_phase = 0.0
        self._t_start = 0.0
        self._level = 0.0
        self._fall_from = 0.0
        self._ratio_reached = 0.0
        self._level_reached = 0.0
        self._stance_before: tuple[str, ...] = FOOT_NAMES
        self._retry = False  # the pair was let go for a load below min_load: try again
        #: The ratio the coming (or current) probe asks (1): ``config.ratio`` unless
        #: :meth:`ask` set another.
        self.ratio = config.ratio

    def ask(self, ratio: float) -> None:
        """Make the next probe ask ``ratio`` (clipped to ``(0, config.ratio]``), e.g. what
        the coming single support of the plan needs; a probe already on keeps its ratio."""
        if not self.active:
            self.ratio = min(self.config.ratio, max(float(ratio), 1e-6))

    @property
    def active(self) -> bool:
        """The pair is on (rising, held, falling, or held on after a slip)."""
        return self._phase in ("rise", "hold", "fall", "slip_hold")

    @property
    def foot(self) -> str:
        """The foot being probed (or last probed)."""
        return self._foot

    def update(
        self,
        t: float,
        stance: tuple[str, ...],
        loads: npt.NDArray[np.float64],
        estimates: Mapping[str, _Detection],
        mu: MutableMapping[str, float],
    ) -> tuple[str, float, float] | None:
        """Advance one tick; returns the internal force pair for the QP (or None).

        Args:
            t: Time (s).
            stance: The feet the QP treats as in contact this tick.
            loads: Ankle sensors' normal loads (N), in ``FOOT_NAMES`` order.
            estimates: The predictor's view of each foot (its ``slip_detected``).
            mu: Each foot's coefficient for the QP; the probed foot's is raised to
                ``cone_headroom * ratio`` while the pair is on.
        """
        cfg = self.config
        landed = [f for f in stance if f not in self._stance_before]
        self._stance_before = stance
        if len(stance) != 2:
            if self.active:
                self._finish(t, "cut")
            self._phase = "idle"
            self.internal_force = None
            return None
        if landed and len(landed) == 1:
            if self.active:
                self._finish(t, "cut")
            self._phase, self._foot, self._t_land = "wait", landed[0], t
            self._retry = False
        if self._phase in ("idle", "done"):
            self.internal_force = None
            return None

        foot = self._foot
        other = "right" if foot == "left" else "left"
        load_new = float(loads[FOOT_NAMES.index(foot)])
        load_other = float(loads[FOOT_NAMES.index(other)])
        loaded = load_new >= cfg.min_load and load_other >= cfg.min_load
        if self._phase == "wait":
            if not loaded:  # the settle time counts from the last tick below min_load
                self._t_land = t
            if t - self._t_land < cfg.settle_time or not loaded:
                self.internal_force = None
                return None
            self._phase, self._t_phase, self._t_start = "rise", t, t
            self._ratio_reached = 0.0
            self._level_reached = 0.0
        elif self._phase == "slip_hold":  # the pair stays at its level, then lets go
            if not loaded or t - self._t_phase >= cfg.slip_hold_time - 1e-9:
                self._phase = "done"
                self.internal_force = None
                return None
        elif estimates[foot].slip_detected:  # let go: the slip is cheap if short
            self._finish(t, "slipped")
            if cfg.slip_hold_time <= 0.0:
                self._phase = "done"
                self.internal_force = None
                return None
            self._phase, self._t_phase = "slip_hold", t
        elif cfg.other_limit == "new_foot" and estimates[other].slip_detected:
            # The other foot, asked beyond its estimate, found its floor first: let go at
            # once; the new foot's floor was not the one that gave.
            self._finish(t, "cut")
            self._phase = "done"
            self.internal_force = None
            return None
        elif not loaded and self._phase != "fall":  # a bounce, or the double support ends
            self._finish(t, "cut")
            self._fall(t)
            self._retry = True

        ramp = cfg.ramp_time
        if self._phase == "rise":
            self._level = min(1.0, (t - self._t_phase) / ramp)
            if self._level >= 1.0:
                self._phase, self._t_phase = "hold", t
        elif self._phase == "hold":
            self._level = 1.0
            if t - self._t_phase >= cfg.hold_time:
                # Held, if the pair did ask the full ratio (the other foot's share may cap it).
                asked_all = self._ratio_reached >= (1.0 - 1e-6) * self.ratio
                self._finish(t, "held" if asked_all else "cut")
                self._fall(t)
        if self._phase == "fall":
            self._level = self._fall_from * (1.0 - (t - self._t_phase) / ramp)
            if self._level <= 0.0:
                # Let go because a load dropped: start over once the loads settle again
                # (at the end of the double support they do not, and the probe waits).
                self._phase = "wait" if self._retry else "done"
                self._t_land, self._retry = t, False
                self.internal_force = None
                return None
        other_ratio = cfg.other_share * mu[other]
        if cfg.other_limit == "new_foot":
            mu[other] = max(mu[other], cfg.cone_headroom * cfg.other_share * self.ratio)
            other_ratio = max(other_ratio, cfg.other_share * self.ratio)
        full = min(self.ratio * max(load_new, 0.0), other_ratio * load_other)
        magnitude = self._level * max(full, 0.0)
        if self._phase in ("rise", "hold"):
            self._ratio_reached = max(self._ratio_reached, magnitude / max(load_new, 1e-9))
            self._level_reached = max(self._level_reached, self._level)
        mu[foot] = max(mu[foot], cfg.cone_headroom * self.ratio)
        couple = self._level * cfg.cop_shift * max(0.0, min(load_new, load_other))
        self.internal_force = (foot, magnitude, couple) if magnitude > 0.0 else None
        return self.internal_force

    def _fall(self, t: float) -> None:
        self._phase, self._t_phase, self._fall_from = "fall", t, self._level

    def _finish(self, t: float, outcome: ProbeOutcome) -> None:
        if self._phase not in ("rise", "hold"):
            return
        self.records.append(
            ProbeRecord(
                self._foot,
                self._t_start,
                t,
                outcome,
                float(self._ratio_reached),
                self.ratio,
                self._level_reached,
            )
        )
        if outcome == "slipped":
            logger.info("t = %.3f s: the %s foot slipped under the probe", t, self._foot)
