"""The oracle: the simulator's truth as the reactions' estimate source (``reactions.mode =
"oracle"``), an upper bound on what knowing the floor is worth.

The robot's stack never reads ground truth: :class:`~slipwalk.closed_loop.ClosedLoop` injects
this source in place of the slip predictors' estimates, and only in oracle mode.
"""

from __future__ import annotations

import math

from slipwalk.controller.reactions import FootEstimate
from slipwalk.core.feet import FOOT_NAMES
from slipwalk.estimation.friction_estimator import SlipState
from slipwalk.sim.floor import Floor
from slipwalk.sim.readings import GroundTruth

__all__ = ["OracleEstimates"]


class OracleEstimates:
    """Per foot: the coefficient under the sole, a slip when the sole truly slides, and
    tends-to-slip when the true tangential ratio enters the margin below the coefficient.

    Args:
        floor: The simulated floor (its ``mu_at``).
        margin: The tends-to-slip band below mu (1), the predictor's ``mu_ms``.
        slip_speed: A stance sole sliding faster than this slips (m/s).
    """

    def __init__(self, floor: Floor, margin: float, slip_speed: float) -> None:
        self.floor = floor
        self.margin = margin
        self.slip_speed = slip_speed

    def update(self, truth: GroundTruth, estimates: dict[str, FootEstimate]) -> None:
        """Overwrite ``estimates`` (per foot, as the predictor left them) with the truth."""
        for i, foot in enumerate(FOOT_NAMES):
            e = estimates[foot]
            ft = truth.feet[i]
            pos = ft.sole_position_in_world
            mu = self.floor.mu_at(float(pos[0]), float(pos[1]))
            if math.isfinite(mu):
                e.mu_c = mu
                e.mu_suf = mu - self.margin
            sliding = ft.in_contact and ft.sliding_speed > self.slip_speed
            ratio = ft.friction_ratio if ft.in_contact else 0.0
            e.slip_detected = bool(sliding)
            e.state = (
                SlipState.SLIPPING
                if sliding
                else (SlipState.TENDS_TO_SLIP if ratio > e.mu_suf else SlipState.NO_SLIP)
            )
