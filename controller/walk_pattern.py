r"""The walking pattern: footsteps, ZMP reference, preview-controlled CoM and swing feet.

:class:`WalkPattern` glues :class:`~slipwalk.controller.footsteps.FootstepPlan`,
:class:`~slipwalk.controller.zmp_reference.ZmpReference`,
:class:`~slipwalk.controller.preview.PreviewController` (Kajita et al. 2003) and
:class:`~slipwalk.controller.swing.SwingTrajectory` into the references an inverse-dynamics QP needs
at every control tick: :meth:`WalkPattern.update` returns a :class:`PatternSample` with the
phase, the CoM position/velocity/acceleration (world, constant height z_c), the ZMP
reference and the cart-table ZMP, and a target per foot (pose, velocity, acceleration and
whether it is on the ground).

Time: the pattern is discrete at ``dt_control``, on the grid :math:`t_k = k \, dt`.
``update(t)`` advances the preview controller tick by tick up to the tick nearest ``t`` (one
step per call in a 1 kHz loop) and evaluates everything at that tick; calling it again at the
same tick returns the same sample without stepping. Time must not go back.

Replanning: edit ``pattern.plan`` with its methods (``replace_future_steps``,
``retime_future_steps``, ``scale_future_step_lengths``, ``retarget_current_swing``) at any
time; the next ``update`` sees the new plan version, the ZMP reference table is rebuilt from
the current tick on, and a retargeted swing is re-solved from the current foot state. The
CoM is the state of the preview controller, a triple integrator of the jerk, so it stays C2
across any replan; only its jerk reacts to the new future reference.

Feedback: the pattern is open loop by default (the CoM reference is the model state).
:meth:`WalkPattern.reanchor` pulls that state towards a measured CoM state (see
:meth:`slipwalk.controller.preview.PreviewController.reanchor`: a share ``gain`` of the difference
per call, with a bumpless shift of the error integral so that the jerk does not jump); called
every tick with a small gain it acts as an observer-like correction, continuous to within
``gain`` times the tracking error per tick.

Allocation: the sample and its arrays are preallocated and overwritten at every tick
(``sample.copy()`` keeps one).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slipwalk.controller.footsteps import (
    Footstep,
    FootstepPlan,
    PhaseName,
    feet_overlap,
    other_side,
    support_polygon_in_world,
)
from slipwalk.controller.gait_config import GaitConfig
from slipwalk.controller.preview import ComState, PreviewController, PreviewGains
from slipwalk.controller.swing import SwingSample, SwingTrajectory
from slipwalk.controller.zmp_reference import ZmpReference
from slipwalk.core.errors import SlipwalkError
from slipwalk.core.feet import SIDES, Side

__all__ = ["FootTarget", "PatternSample", "WalkPattern", "WalkPatternError"]

logger = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]

_CATCH_UP_WARNING_TICKS = 50  # log when one update has to step this many ticks


class WalkPatternError(SlipwalkError, ValueError):
    """The walk cannot be built or advanced as asked (the message says why)."""


@dataclass(slots=True, eq=False)
class FootTarget:
    """Target of one sole (world frame): pose, velocity, acceleration, contact.

    Attributes:
        side: ``"left"`` or ``"right"``.
        in_contact: True if the foot is planned on the ground (stance).
        position_in_world: Sole centre (x, y, z) (m).
        yaw_in_world: Sole yaw (rad); roll = pitch = 0.
        linear_velocity_in_world: (m/s), zero in contact.
        angular_velocity_in_world: (rad/s), zero in contact.
        linear_acceleration_in_world: (m/s^2), zero in contact.
        angular_acceleration_in_world: (rad/s^2), zero in contact.
    """

    side: Side
    in_contact: bool
    position_in_world: FloatArray
    yaw_in_world: float
    linear_velocity_in_world: FloatArray
    angular_velocity_in_world: FloatArray
    linear_acceleration_in_world: FloatArray
    angular_acceleration_in_world: FloatArray

    @classmethod
    def standing(cls, foot: Footstep, ground_height: float = 0.0) -> FootTarget:
        """A foot at rest on the ground at ``foot``."""
        return cls(
            foot.side,
            True,
            np.array([foot.x_in_world, foot.y_in_world, ground_height]),
            foot.yaw_in_world,
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
            np.zeros(3),
        )

    def set_standing(self, foot: Footstep, ground_height: float) -> None:
        """Overwrite with a foot at rest on the ground."""
        self.in_contact = True
        self.position_in_world[0] = foot.x_in_world
        self.position_in_world[1] = foot.y_in_world
        self.position_in_world[2] = ground_height
        self.yaw_in_world = foot.yaw_in_world
        self.linear_velocity_in_world[:] = 0.0
        self.angular_velocity_in_world[:] = 0.0
        self.linear_acceleration_in_world[:] = 0.0
        self.angular_acceleration_in_world[:] = 0.0

    def set_swing(self, swing: SwingSample) -> None:
        """Overwrite with a swing sample."""
        self.in_contact = False
        self.position_in_world[:] = swing.position_in_world
        self.yaw_in_world = swing.yaw_in_world
        self.linear_velocity_in_world[:] = swing.linear_velocity_in_world
        self.angular_velocity_in_world[:] = swing.angular_velocity_in_world
        self.linear_acceleration_in_world[:] = swing.linear_acceleration_in_world
        self.angular_acceleration_in_world[:] = swing.angular_acceleration_in_world

    def copy(self) -> FootTarget:
        """An independent copy."""
        return FootTarget(
            self.side,
            self.in_contact,
            self.position_in_world.copy(),
            self.yaw_in_world,
            self.linear_velocity_in_world.copy(),
            self.angular_velocity_in_world.copy(),
            self.linear_acceleration_in_world.copy(),
            self.angular_acceleration_in_world.copy(),
        )


@dataclass(slots=True, eq=False)
class PatternSample:
    """Everything the whole-body controller needs from the pattern at one tick.

    Attributes:
        t: Tick time :math:`k \\, dt` (s).
        tick: k.
        phase: ``"double_support"`` or ``"single_support"``.
        step_index: Step being prepared or swung; ``plan.n_steps`` at the end.
        stance_sides: Feet planned on the ground.
        swing_side: Foot in the air, or None.
        phase_progress: Elapsed share of the current phase, in [0, 1].
        time_to_touchdown: Time (s) to the next touch-down, ``inf`` if none.
        com_position_in_world: CoM reference (x, y, z) (m), z = ground + z_c.
        com_velocity_in_world: (m/s); z component 0.
        com_acceleration_in_world: (m/s^2); z component 0.
        com_jerk_in_world: (m/s^3) applied over the last period; z component 0.
        zmp_ref_in_world: ZMP reference (x, y) (m) at this tick.
        zmp_model_in_world: Cart-table ZMP of the CoM reference, :math:`c - z_c/g \\ddot c`.
        left_foot: Target of the left sole.
        right_foot: Target of the right sole.
        finished: True once the final double support of the plan is over.
    """

    t: float
    tick: int
    phase: PhaseName
    step_index: int
    stance_sides: tuple[Side, ...]
    swing_side: Side | None
    phase_progress: float
    time_to_touchdown: float
    com_position_in_world: FloatArray
    com_velocity_in_world: FloatArray
    com_acceleration_in_world: FloatArray
    com_jerk_in_world: FloatArray
    zmp_ref_in_world: FloatArray
    zmp_model_in_world: FloatArray
    left_foot: FootTarget
    right_foot: FootTarget
    finished: bool

    def foot(self, side: Side) -> FootTarget:
        """The target of one foot."""
        return self.left_foot if side == "left" else self.right_foot

    @property
    def swing_foot(self) -> FootTarget | None:
        """The target of the swing foot, or None in double support."""
        return None if self.swing_side is None else self.foot(self.swing_side)

    def copy(self) -> PatternSample:
        """An independent copy."""
        return PatternSample(
            self.t,
            self.tick,
            self.phase,
            self.step_index,
            self.stance_sides,
            self.swing_side,
            self.phase_progress,
            self.time_to_touchdown,
            self.com_position_in_world.copy(),
            self.com_velocity_in_world.copy(),
            self.com_acceleration_in_world.copy(),
            self.com_jerk_in_world.copy(),
            self.zmp_ref_in_world.copy(),
            self.zmp_model_in_world.copy(),
            self.left_foot.copy(),
            self.right_foot.copy(),
            self.finished,
        )


def _positive_length(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise WalkPatternError(f"{name} = {value!r}: must be a number, in m")
    if not (math.isfinite(value) and value > 0.0):
        raise WalkPatternError(f"{name} = {value!r}: must be a positive length, in m")
    return float(value)


class WalkPattern:
    """Per-tick walking references from a gait, the initial feet and the sole size.

    Args:
        config: The gait.
        left_foot: Initial pose of the left sole (world).
        right_foot: Initial pose of the right sole (world).
        foot_length: Sole length (m), along the foot x axis (from the robot).
        foot_width: Sole width (m) (from the robot).
        t_start: Time (s) of the first tick; the plan starts there.
        gains: Preview gains to reuse (must match the gait's dt, z_c, g and horizon);
            computed if None.
        initial_com_in_world: CoM (x, y) (m) at rest at ``t_start``; default: over the ZMP
            reference at ``t_start`` (the midpoint of the feet, plus the forward offset).
        ground_height: z (m) of the ground.
        plan: A ready plan to follow instead of :meth:`FootstepPlan.from_gait`.

    Raises:
        WalkPatternError: gains for another model, a ZMP offset off the sole, soles that
            overlap in the plan, bad sizes.
    """

    def __init__(
        self,
        config: GaitConfig,
        left_foot: Footstep,
        right_foot: Footstep,
        *,
        foot_length: float,
        foot_width: float,
        t_start: float = 0.0,
        gains: PreviewGains | None = None,
        initial_com_in_world: npt.ArrayLike | None = None,
        ground_height: float = 0.0,
        plan: FootstepPlan | None = None,
    ) -> None:
        self._config = config
        self._foot_length = _positive_length("foot_length", foot_length)
        self._foot_width = _positive_length("foot_width", foot_width)
        if not math.isfinite(ground_height):
            raise WalkPatternError(f"ground_height = {ground_height!r}: must be finite")
        self._ground = float(ground_height)
        forward, outward = config.zmp_offset_in_foot
        if abs(forward) >= 0.5 * self._foot_length or abs(outward) >= 0.5 * self._foot_width:
            raise WalkPatternError(
                f"zmp_offset_in_foot = {config.zmp_offset_in_foot}: must lie on the sole, "
                f"|forward| < {0.5 * self._foot_length:g} m and |outward| < "
                f"{0.5 * self._foot_width:g} m"
            )
        roll = config.zmp_roll_in_foot
        if abs(forward) + 0.5 * roll >= 0.5 * self._foot_length:
            raise WalkPatternError(
                f"zmp_roll_in_foot = {roll:g} m with the forward offset {forward:g} m: the "
                f"rolling ZMP must stay on the sole, |forward| + roll / 2 < "
                f"{0.5 * self._foot_length:g} m"
            )
        self._dt = config.dt_control
        if gains is None:
            gains = PreviewGains.compute(
                config.dt_control,
                config.com_height,
                config.gravity,
                config.preview_horizon,
                config.preview_weight_error,
                config.preview_weight_input,
            )
        elif not gains.matches(
            config.dt_control,
            config.com_height,
            config.gravity,
            config.preview_horizon,
            config.preview_weight_error,
            config.preview_weight_input,
        ):
            raise WalkPatternError(
                f"gains for dt = {gains.dt:g} s, z_c = {gains.com_height:g} m, g = "
                f"{gains.gravity:g}, horizon = {gains.horizon:g} s, Qe = {gains.weight_error:g}, "
                f"R = {gains.weight_input:g} do not match the gait (dt = {config.dt_control:g}, "
                f"z_c = {config.com_height:g}, g = {config.gravity:g}, horizon = "
                f"{config.preview_horizon:g}, Qe = {config.preview_weight_error:g}, R = "
                f"{config.preview_weight_input:g})"
            )
        self._gains = gains
        self._plan = (
            FootstepPlan.from_gait(config, left_foot, right_foot, t_start=t_start)
            if plan is None
            else plan
        )
        self._check_overlaps(0)
        self._zmp = ZmpReference(
            self._plan,
            self._dt,
            gains.n_preview,
            zmp_offset_in_foot=config.zmp_offset_in_foot,
            roll_in_foot=config.zmp_roll_in_foot,
            transition=config.zmp_transition,
            initial_shift_duration=config.initial_zmp_shift_duration,
            final_shift_duration=config.final_zmp_shift_duration,
        )
        self._tick = round(t_start / self._dt)
        com0 = (
            self._zmp.at(self._tick * self._dt)
            if initial_com_in_world is None
            else np.asarray(initial_com_in_world, dtype=float)
        )
        self._controller = PreviewController(gains, com0)
        self._com_z = self._ground + config.com_height
        self._c2 = -config.com_height / config.gravity
        self._swing: SwingTrajectory | None = None
        self._swing_index = -1
        self._swing_sample = SwingSample.zeros()
        self._seen_version = self._plan.version
        self._feet_key: tuple[int, bool, int] | None = None
        self._sample = PatternSample(
            t=self._tick * self._dt,
            tick=self._tick,
            phase="double_support",
            step_index=0,
            stance_sides=SIDES,
            swing_side=None,
            phase_progress=0.0,
            time_to_touchdown=math.inf,
            com_position_in_world=np.zeros(3),
            com_velocity_in_world=np.zeros(3),
            com_acceleration_in_world=np.zeros(3),
            com_jerk_in_world=np.zeros(3),
            zmp_ref_in_world=np.zeros(2),
            zmp_model_in_world=np.zeros(2),
            left_foot=FootTarget.standing(self._plan.initial_foot("left"), self._ground),
            right_foot=FootTarget.standing(self._plan.initial_foot("right"), self._ground),
            finished=False,
        )
        self._fill(self._tick)

    # ----------------------------------------------------------------------------------

    @property
    def config(self) -> GaitConfig:
        """The gait."""
        return self._config

    @property
    def plan(self) -> FootstepPlan:
        """The footstep plan: edit it with its methods to replan."""
        return self._plan

    @property
    def zmp_reference(self) -> ZmpReference:
        """The ZMP reference."""
        return self._zmp

    @property
    def controller(self) -> PreviewController:
        """The preview controller of the CoM."""
        return self._controller

    @property
    def gains(self) -> PreviewGains:
        """The preview gains (reusable for another walk with the same model)."""
        return self._gains

    @property
    def dt(self) -> float:
        """Control period (s)."""
        return self._dt

    @property
    def tick(self) -> int:
        """Current tick k (the state is at :math:`k \\, dt`)."""
        return self._tick

    @property
    def sample(self) -> PatternSample:
        """The last sample (owned, overwritten by :meth:`update`)."""
        return self._sample

    @property
    def finished(self) -> bool:
        """True once the final double support is over."""
        return self._sample.finished

    @property
    def foot_length(self) -> float:
        """Sole length (m)."""
        return self._foot_length

    @property
    def foot_width(self) -> float:
        """Sole width (m)."""
        return self._foot_width

    def support_polygon_in_world(self) -> FloatArray:
        """Convex hull (m, counter-clockwise, (M, 2)) of the soles in contact at this tick."""
        feet = self._plan.stance_feet_at(self._tick * self._dt)
        return support_polygon_in_world(feet, self._foot_length, self._foot_width)

    def _check_overlaps(self, first_step: int, *, strict: bool = True) -> None:
        """Soles that would intersect when both are on the ground: an error at construction,
        a warning for a replan (which the caller made on purpose)."""
        L, W = self._foot_length, self._foot_width
        pairs: list[tuple[str, Footstep, Footstep]] = []
        if first_step == 0:
            left, right = self._plan.initial_foot("left"), self._plan.initial_foot("right")
            pairs.append(("the initial feet", left, right))
        pairs += [
            (f"step {s.index} (landing {s.landing})", s.landing, s.stance)
            for s in self._plan.steps[first_step:]
        ]
        for where, a, b in pairs:
            if not feet_overlap(a, b, L, W):
                continue
            message = (
                f"the soles overlap at {where}: step_width, step_yaw or the steps are too tight "
                f"for a {L:g} x {W:g} m sole"
            )
            if strict:
                raise WalkPatternError(message)
            logger.warning(message)

    # ----------------------------------------------------------------------------------
    # per tick
    # ----------------------------------------------------------------------------------

    def update(self, t: float) -> PatternSample:
        """The references at the tick nearest ``t`` (s), stepping the CoM up to it.

        Returns:
            The sample (owned by the pattern, overwritten by the next call).

        Raises:
            WalkPatternError: ``t`` earlier than the current tick, or not finite.
        """
        k = round(t / self._dt) if math.isfinite(t) else None
        if k is None:
            raise WalkPatternError(f"t = {t!r}: must be finite")
        if k < self._tick:
            raise WalkPatternError(
                f"t = {t:g} s is before the current tick ({self._tick * self._dt:g} s): the "
                "pattern only moves forward (build a new one to restart)"
            )
        replanned = self._plan.version != self._seen_version
        if replanned:
            self._on_replan()
        steps = k - self._tick
        if steps == 0:
            if replanned:
                self._fill(k)
            return self._sample
        if steps >= _CATCH_UP_WARNING_TICKS:
            logger.warning("WalkPattern.update: catching up %d ticks at t = %.4f s", steps, t)
        controller = self._controller
        zmp = self._zmp
        for tick in range(self._tick, k):
            controller.step(zmp.window_at_tick(tick))
        self._tick = k
        self._fill(k)
        return self._sample

    def _on_replan(self) -> None:
        t_now = self._tick * self._dt
        self._seen_version = self._plan.version
        self._feet_key = None
        self._check_overlaps(self._plan.first_modifiable_step(t_now), strict=False)
        swing = self._swing
        if swing is None:
            return
        plan = self._plan
        index = self._swing_index
        if index >= plan.n_steps:
            self._swing = None
            return
        step = plan.steps[index]
        same_timing = (
            step.t_liftoff == swing.t_liftoff
            and step.t_touchdown == swing.t_touchdown
            and step.side == swing.side
        )
        if not same_timing:
            self._swing = None  # a step not yet in swing was replaced: rebuilt when needed
            return
        if not step.landing.is_same_placement(swing.landing):
            if t_now < swing.t_touchdown:
                swing.retarget(t_now, step.landing)
            else:
                self._swing = None

    def _fill(self, k: int) -> None:
        t = k * self._dt
        sample = self._sample
        plan = self._plan
        cx, vx, ax, ux, cy, vy, ay, uy = self._controller.state_floats()
        sample.t = t
        sample.tick = k
        com = sample.com_position_in_world
        com[0] = cx
        com[1] = cy
        com[2] = self._com_z
        velocity = sample.com_velocity_in_world
        velocity[0] = vx
        velocity[1] = vy
        acceleration = sample.com_acceleration_in_world
        acceleration[0] = ax
        acceleration[1] = ay
        jerk = sample.com_jerk_in_world
        jerk[0] = ux
        jerk[1] = uy
        zmp_model = sample.zmp_model_in_world
        zmp_model[0] = cx + self._c2 * ax
        zmp_model[1] = cy + self._c2 * ay
        zmp_ref = sample.zmp_ref_in_world
        zmp_ref[0], zmp_ref[1] = self._zmp.value_at_tick(k)
        i = plan.step_index_at(t)
        in_swing = plan.is_single_support(i, t)
        sample.step_index = i
        sample.finished = t >= plan.t_end
        if i >= plan.n_steps:
            start = plan.t_last_touchdown if plan.n_steps else plan.t_start
            duration = plan.t_end - start
            sample.phase = "double_support"
            sample.stance_sides = SIDES
            sample.swing_side = None
            sample.phase_progress = min(1.0, max(0.0, (t - start) / duration))
            sample.time_to_touchdown = math.inf
            self._set_standing_feet(i, False, plan.final_foot("left"), plan.final_foot("right"))
            return
        step = plan.steps[i]
        sample.time_to_touchdown = step.t_touchdown - t
        if not in_swing:
            start = step.t_double_support_start
            duration = step.t_liftoff - start
            sample.phase = "double_support"
            sample.stance_sides = SIDES
            sample.swing_side = None
            sample.phase_progress = 0.0 if t < start else (t - start) / duration
            left, right = (
                (step.liftoff, step.stance) if step.side == "left" else (step.stance, step.liftoff)
            )
            self._set_standing_feet(i, False, left, right)
            return
        sample.phase = "single_support"
        stance_side = other_side(step.side)
        sample.stance_sides = (stance_side,)
        sample.swing_side = step.side
        sample.phase_progress = (t - step.t_liftoff) / (step.t_touchdown - step.t_liftoff)
        if self._swing is None or self._swing_index != i:
            self._swing = SwingTrajectory(
                step.liftoff,
                step.landing,
                step.t_liftoff,
                step.t_touchdown,
                self._config.swing_height,
                self._ground,
                self._config.swing_horizontal_share,
            )
            self._swing_index = i
        self._swing.evaluate(t, self._swing_sample)
        sample.foot(step.side).set_swing(self._swing_sample)
        key = (i, True, plan.version)
        if self._feet_key != key:
            sample.foot(stance_side).set_standing(step.stance, self._ground)
            self._feet_key = key

    def _set_standing_feet(self, i: int, in_swing: bool, left: Footstep, right: Footstep) -> None:
        key = (i, in_swing, self._plan.version)
        if self._feet_key == key:
            return
        self._sample.left_foot.set_standing(left, self._ground)
        self._sample.right_foot.set_standing(right, self._ground)
        self._feet_key = key

    # ----------------------------------------------------------------------------------
    # feedback
    # ----------------------------------------------------------------------------------

    def reanchor(self, measured: ComState, *, gain: float = 1.0, bumpless: bool = True) -> None:
        """Pull the CoM reference towards a measured CoM state: see
        :meth:`slipwalk.controller.preview.PreviewController.reanchor`. The sample is refreshed."""
        self._controller.reanchor(measured, gain=gain, bumpless=bumpless)
        self._fill(self._tick)

    def com_state(self) -> ComState:
        """A copy of the preview controller's CoM state (x, y) at the current tick."""
        return self._controller.state.copy()

    def run(self, t_end: float | None = None) -> list[PatternSample]:
        """Step to ``t_end`` (default: the end of the plan) and return a copy of every
        sample, the current one first (for offline use: plots, tests, comparisons)."""
        t_stop = self._plan.t_end if t_end is None else t_end
        samples = [self._sample.copy()]
        k_end = round(t_stop / self._dt)
        for k in range(self._tick + 1, k_end + 1):
            samples.append(self.update(k * self._dt).copy())
        return samples
