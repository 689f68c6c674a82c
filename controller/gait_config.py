"""Configuration of the walking pattern (section ``[gait]``).

One frozen :class:`GaitConfig` describes one walk: the footstep geometry (how far and how the
feet move at each step), the timing of the steps, the swing-foot clearance, the cart-table
model of the CoM (Kajita et al. 2003, "Biped walking pattern generation by using preview
control of zero-moment point", ICRA 2003, Sec. II-III) and the weights of its preview
controller, and the control period.

Geometry of a step (see :func:`slipwalk.controller.footsteps.FootstepPlan.from_gait`): a *walking
path frame* (the midpoint between the feet, x forward) advances at every step by
``step_length`` along its own x axis. Lateral motion and turning are taken in pairs so that
the feet never come closer than ``step_width``: the foot on the side of the motion (the
*leading* foot: the left one for ``lateral_step > 0`` or ``step_yaw > 0``) moves the path by
``2 * lateral_step`` sideways and turns it by ``2 * step_yaw``, and the other foot then
follows to its neutral place. On an even number of steps the path therefore moves by
``(step_length, lateral_step, step_yaw)`` per step on average, and the average speeds are
those divided by the step duration ``single_support_duration + double_support_duration``.

Timing: ``double_support_ratio`` is the share of one step (single + double support) spent in
double support, so ``double_support_duration = ratio / (1 - ratio) * single_support_duration``.
(placo's ``HumanoidParameters.double_support_ratio`` is a different quantity, the ratio of the
double to the single support duration: ``ratio / (1 - ratio)`` here.)

Units: SI (m, s, rad). Frames: the world frame has z up and the ground at z = 0.

The robot's sole size is not part of the gait: it comes from the robot and is given to
:class:`slipwalk.controller.walk_pattern.WalkPattern` directly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

from slipwalk.core.config import config_section, load_config, setting
from slipwalk.core.errors import FieldError

__all__ = [
    "FinalStep",
    "FirstSwingSide",
    "GaitConfig",
    "GaitFile",
    "ZmpTransition",
    "load_gait_config",
]

FirstSwingSide = Literal["auto", "left", "right"]
FinalStep = Literal["together", "none"]
ZmpTransition = Literal["linear", "smooth"]


@config_section
class GaitConfig:
    """A walk: footsteps, timing, swing clearance, cart-table model and preview weights.

    The defaults are the nominal straight walk of the 114 kg SURALP-like biped (leg 0.28 +
    0.27 m, sole-to-ankle 0.124 m, sole 0.24 x 0.15 m): 0.2 m steps of 0.9 s (0.222 m/s), feet
    0.19 m apart, CoM at 0.78 m (see ``configs/gaits/straight.toml`` for the reasons).
    """

    step_length: float = setting(
        0.2,
        unit="m",
        doc="forward displacement of the walking path per step (negative: backward)",
        ge=-1.0,
        le=1.0,
    )
    step_width: float = setting(
        0.19,
        unit="m",
        doc="lateral distance between the centres of the two feet in their neutral placement",
        gt=0.0,
        le=1.0,
    )
    lateral_step: float = setting(
        0.0,
        unit="m",
        doc="average lateral displacement of the path per step, positive to the left "
        "(taken in pairs: the leading foot opens by twice this, the other foot closes)",
        ge=-0.5,
        le=0.5,
    )
    step_yaw: float = setting(
        0.0,
        unit="rad",
        doc="average yaw of the path per step, positive to the left (taken in pairs like "
        "lateral_step)",
        ge=-math.pi / 4,
        le=math.pi / 4,
    )
    n_steps: int = setting(
        20,
        unit="1",
        doc="number of steps that move the path (a closing step may be added: final_step)",
        ge=0,
    )
    first_swing_side: FirstSwingSide = setting(
        "auto",
        unit="-",
        doc='foot that swings first; "auto": the leading side of a lateral/turning walk, '
        "else the right foot",
    )
    final_step: FinalStep = setting(
        "together",
        unit="-",
        doc='"together": one last step brings the trailing foot next to the leading one (at '
        'step_width); "none": the walk ends with the last moving step',
    )
    single_support_duration: float = setting(
        0.72, unit="s", doc="duration of the single support (swing) of one step", gt=0.0
    )
    double_support_ratio: float = setting(
        0.2,
        unit="1",
        doc="share of a step (single + double support) spent in double support, in [0, 1)",
        ge=0.0,
        lt=1.0,
    )
    initial_double_support_duration: float = setting(
        1.0,
        unit="s",
        doc="double support before the first lift-off (the CoM shifts over the first stance)",
        gt=0.0,
    )
    final_double_support_duration: float = setting(
        1.5,
        unit="s",
        doc="double support after the last touch-down (the CoM settles between the feet)",
        gt=0.0,
    )
    initial_zmp_shift_duration: float = setting(
        0.5,
        unit="s",
        doc="the ZMP reference holds the initial midpoint, then shifts to the first stance "
        "foot during the last this-many seconds of the initial double support",
        gt=0.0,
    )
    final_zmp_shift_duration: float = setting(
        0.5,
        unit="s",
        doc="the ZMP reference shifts to the final midpoint during the first this-many "
        "seconds of the final double support, then holds",
        gt=0.0,
    )
    replan_lead_time: float = setting(
        1.2,
        unit="s",
        doc="plan edits (slower, shorter steps...) never change the ZMP reference of the next "
        "this-many seconds (slipwalk.controller.footsteps, replanning rule)",
        ge=0.0,
    )
    swing_height: float = setting(
        0.05,
        unit="m",
        doc="sole clearance above the ground at mid-swing (the apex of the swing)",
        gt=0.0,
        le=0.5,
    )
    swing_horizontal_share: float = setting(
        0.85,
        unit="1",
        doc="share of the swing in which the foot reaches its landing x, y and yaw; below 1 it "
        "comes down vertically at the end (no horizontal velocity at touch-down)",
        gt=0.0,
        le=1.0,
    )
    com_height: float = setting(
        0.78,
        unit="m",
        doc="z_c, constant height of the CoM above the ground (cart-table model)",
        gt=0.0,
    )
    gravity: float = setting(
        9.81, unit="m/s^2", doc="g, gravity acceleration of the cart-table model", gt=0.0
    )
    zmp_offset_in_foot: tuple[float, float] = setting(
        (0.0, 0.0),
        unit="m",
        doc="ZMP reference in single support relative to the stance sole centre: "
        "(forward, outward)",
    )
    zmp_roll_in_foot: float = setting(
        0.0,
        unit="m",
        doc="forward travel of the single-support ZMP reference along the sole, heel to toe "
        "from lift-off to touch-down, centred on the forward offset (0: constant)",
        ge=0.0,
    )
    zmp_transition: ZmpTransition = setting(
        "linear",
        unit="-",
        doc='shape of the ZMP shift in double support: "linear" or "smooth" (C1, 3s^2 - 2s^3)',
    )
    preview_horizon: float = setting(
        1.6, unit="s", doc="preview horizon N_L * dt of the preview controller", gt=0.0, le=10.0
    )
    preview_weight_error: float = setting(
        1.0,
        unit="1/m^2",
        doc="Qe, weight of the squared ZMP tracking error (Kajita 2003: 1)",
        gt=0.0,
    )
    preview_weight_input: float = setting(
        1e-6,
        unit="s^6/m^2",
        doc="R, weight of the squared jerk increment (Kajita 2003: 1e-6)",
        gt=0.0,
    )
    dt_control: float = setting(
        0.001, unit="s", doc="control period: one pattern sample per tick", gt=0.0, le=0.1
    )
    mu_nominal: float = setting(
        0.8,
        unit="1",
        doc="nominal friction coefficient the whole-body QP uses unless told otherwise",
        gt=0.0,
    )

    @property
    def double_support_duration(self) -> float:
        """Duration (s) of the double support between two steps."""
        ratio = self.double_support_ratio
        return ratio / (1.0 - ratio) * self.single_support_duration

    @property
    def step_duration(self) -> float:
        """Duration (s) of one step: single plus double support."""
        return self.single_support_duration + self.double_support_duration

    @property
    def n_preview(self) -> int:
        """N_L, the number of preview samples: ``round(preview_horizon / dt_control)``."""
        return round(self.preview_horizon / self.dt_control)

    def _check(self) -> None:
        dt = self.dt_control
        for key in (
            "single_support_duration",
            "initial_double_support_duration",
            "final_double_support_duration",
        ):
            value = getattr(self, key)
            if value < 2.0 * dt:
                raise FieldError(
                    key, value, f"a duration of at least 2 * dt_control = {2.0 * dt:g} s"
                )
        for key, limit_key in (
            ("initial_zmp_shift_duration", "initial_double_support_duration"),
            ("final_zmp_shift_duration", "final_double_support_duration"),
        ):
            value, limit = getattr(self, key), getattr(self, limit_key)
            if value > limit:
                raise FieldError(
                    key, value, f"a duration <= {limit_key} = {limit:g} s (the shift is part of it)"
                )
        ds = self.double_support_duration
        if 0.0 < ds < dt:
            raise FieldError(
                "double_support_ratio",
                self.double_support_ratio,
                f"0, or a ratio whose double support ({ds:g} s) lasts at least dt_control "
                f"= {dt:g} s",
            )
        if self.preview_horizon < 10.0 * dt:
            raise FieldError(
                "preview_horizon",
                self.preview_horizon,
                f"a horizon of at least 10 * dt_control = {10.0 * dt:g} s",
            )


@config_section
class GaitFile:
    """A gait file: one ``[gait]`` table (``configs/gaits/*.toml``)."""

    gait: GaitConfig = setting(default_factory=GaitConfig, unit="-", doc="the walk")


def load_gait_config(path: str | Path, overrides: Sequence[str] = ()) -> GaitConfig:
    """Read the ``[gait]`` table of a TOML file, with ``gait.key=value`` overrides.

    Raises:
        slipwalk.core.errors.ConfigError: unknown key, wrong type, out-of-range value.
        slipwalk.core.errors.InputFileError: the file is missing.
    """
    return load_config(GaitFile, path, tuple(overrides)).gait
