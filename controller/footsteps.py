r"""Footsteps and their timing: the plan of a walk, editable while walking.

A :class:`Footstep` is the pose of one sole on flat ground, in the world frame (z up, ground
at z = 0): the sole centre :math:`(x, y)` in m and the yaw in rad (roll = pitch = 0).

A :class:`FootstepPlan` is the sequence of steps of one walk. Step ``i`` moves the foot
``steps[i].side`` from its lift-off pose (where it stood) to its landing pose. Its timing is

.. code-block:: text

    t_double_support_start(i)   t_liftoff(i)          t_touchdown(i) = t_double_support_start(i+1)
    |------ double support ------|---- single support ----|
         both feet on the ground     the other foot carries the robot

The plan starts at ``t_start`` with step 0's double support (its duration is the *initial*
double support) and ends at ``t_end``, after the *final* double support that follows the last
touch-down. Before ``t_start`` and after ``t_end`` the robot stands in double support.

Replanning rule (what may change while walking, at time ``t_now``, with the plan's
``replan_lead_time`` L; :meth:`FootstepPlan.from_gait` takes L from the gait, 1.2 s by
default; L = 0 is the minimal rule):

* a step whose lift-off time is ``<= t_now + L`` never changes through
  :meth:`FootstepPlan.replace_future_steps`, :meth:`FootstepPlan.retime_future_steps` or
  :meth:`FootstepPlan.scale_future_step_lengths`; in particular a step whose swing has
  started (or which has landed) never does;
* a step whose double support begins ``<= t_now + L`` (before its lift-off) keeps its lift-off
  time, but its landing pose and single-support duration may change;
* every later step may change completely, and so may the final double support if it begins
  after ``t_now + L``.

So an edit never changes the ZMP reference before ``t_now + L``. Why a lead: the preview
controller answers a change of the reference :math:`\tau` s ahead with a jerk proportional to
:math:`|G_d(\tau / dt)| \propto e^{-\tau / 0.28 s}` (the unconstrained optimum of Kajita's
cost). For the default gait, stretching the next double support from 0.18 to 0.43 s and the
swings to 1 s, 0.1 s before a touch-down, made the cart-table ZMP leave the sole by 2 m
(jerk 9000 m/s^3) with L = 0, by 1 cm with L = 0.9 s, and kept it 5 cm inside with
L = 1.2 s (jerk 100 m/s^3, nominal 25 m/s^3).

The one deliberate exception is :meth:`FootstepPlan.retarget_current_swing`, which moves the
landing pose of the step in swing (for a stepping stabilizer); the swing trajectory is then
re-solved from its current state (:meth:`slipwalk.controller.swing.SwingTrajectory.retarget`).

Every change increments :attr:`FootstepPlan.version`, so that users (the ZMP reference, the
walk pattern) know when to refresh their caches.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from slipwalk.controller.polygon import convex_hull
from slipwalk.core.errors import SlipwalkError
from slipwalk.core.feet import FOOT_NAMES, SIDES, Side

if TYPE_CHECKING:
    from slipwalk.controller.gait_config import GaitConfig

__all__ = [
    "Footstep",
    "FootstepPlan",
    "FootstepPlanError",
    "GaitPhase",
    "PhaseName",
    "PlannedStep",
    "SwingPhase",
    "feet_overlap",
    "other_side",
    "support_polygon_in_world",
    "wrap_angle",
]

PhaseName = Literal["double_support", "single_support"]

FloatArray = npt.NDArray[np.float64]

_POSE_TOLERANCE = 1e-9  # m and rad: poses closer than this are the same placement


class FootstepPlanError(SlipwalkError, ValueError):
    """A footstep plan cannot be built or edited as asked (the message says why)."""


def other_side(side: Side) -> Side:
    """The opposite foot."""
    return "right" if side == "left" else "left"


def wrap_angle(angle: float) -> float:
    """``angle`` (rad) wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _side_sign(side: Side) -> float:
    """+1 for the left foot (to the left of the right one), -1 for the right foot."""
    return 1.0 if side == "left" else -1.0


@dataclass(frozen=True, slots=True)
class Footstep:
    """Pose of one sole on the ground, in the world frame.

    Attributes:
        side: ``"left"`` or ``"right"``.
        x_in_world: x of the sole centre (m).
        y_in_world: y of the sole centre (m).
        yaw_in_world: Yaw of the sole about the world z axis (rad); roll = pitch = 0.
    """

    side: Side
    x_in_world: float
    y_in_world: float
    yaw_in_world: float

    def __post_init__(self) -> None:
        if self.side not in FOOT_NAMES:
            raise FootstepPlanError(f"Footstep side {self.side!r}: must be 'left' or 'right'")
        for name in ("x_in_world", "y_in_world", "yaw_in_world"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise FootstepPlanError(f"Footstep {name} = {value!r}: must be a number")
            if not math.isfinite(value):
                raise FootstepPlanError(f"Footstep {name} = {value!r}: must be finite")
            object.__setattr__(self, name, float(value))

    @property
    def position_in_world(self) -> FloatArray:
        """Sole centre ``[x, y]`` in the world frame (m), a new array."""
        return np.array([self.x_in_world, self.y_in_world])

    def point_to_world(self, forward: float, leftward: float) -> tuple[float, float]:
        """World (x, y) of the point at (forward, leftward) m in the sole frame."""
        c, s = math.cos(self.yaw_in_world), math.sin(self.yaw_in_world)
        return (
            self.x_in_world + c * forward - s * leftward,
            self.y_in_world + s * forward + c * leftward,
        )

    def corners_in_world(self, foot_length: float, foot_width: float) -> FloatArray:
        """The 4 corners (m) of the sole rectangle in the world, counter-clockwise, (4, 2)."""
        hl, hw = 0.5 * foot_length, 0.5 * foot_width
        return np.array(
            [self.point_to_world(fx, fy) for fx, fy in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))]
        )

    def with_pose(self, x_in_world: float, y_in_world: float, yaw_in_world: float) -> Footstep:
        """The same foot at another pose."""
        return Footstep(self.side, x_in_world, y_in_world, yaw_in_world)

    def is_same_placement(self, other: Footstep, tolerance: float = _POSE_TOLERANCE) -> bool:
        """True if ``other`` is the same side at the same pose (within ``tolerance`` m/rad)."""
        return (
            self.side == other.side
            and abs(self.x_in_world - other.x_in_world) <= tolerance
            and abs(self.y_in_world - other.y_in_world) <= tolerance
            and abs(wrap_angle(self.yaw_in_world - other.yaw_in_world)) <= tolerance
        )


def _compose(
    x: float, y: float, yaw: float, dx: float, dy: float, dyaw: float
) -> tuple[float, float, float]:
    """SE(2) composition: the pose (dx, dy, dyaw), given in the frame (x, y, yaw), in world."""
    c, s = math.cos(yaw), math.sin(yaw)
    return x + c * dx - s * dy, y + s * dx + c * dy, yaw + dyaw


def _midpoint(left: Footstep, right: Footstep) -> tuple[float, float, float]:
    """The frame between two feet: mean position, circular mean yaw."""
    yaw = left.yaw_in_world + 0.5 * wrap_angle(right.yaw_in_world - left.yaw_in_world)
    return (
        0.5 * (left.x_in_world + right.x_in_world),
        0.5 * (left.y_in_world + right.y_in_world),
        yaw,
    )


@dataclass(frozen=True, slots=True)
class PlannedStep:
    """One step of a plan, with the poses and times derived from the plan.

    Attributes:
        index: Position in the plan (0-based).
        side: The swing foot.
        liftoff: Pose the swing foot leaves (world).
        landing: Pose the swing foot lands on (world); ``landing.side == side``.
        stance: Pose of the other foot, which carries the robot during the swing (world).
        t_double_support_start: Start (s) of the double support before the swing.
        t_liftoff: Lift-off time (s), end of the double support.
        t_touchdown: Touch-down time (s), end of the single support.
        zmp_roll: Extra heel-to-toe travel (m) of the single-support ZMP reference on the
            stance sole during the swing, added to the reference's own
            (:class:`~slipwalk.controller.zmp_reference.ZmpReference`); set by
            :meth:`FootstepPlan.reshape_future_steps`.
        zmp_inward: Extra inward shift (m) of that reference, towards the other foot.
    """

    index: int
    side: Side
    liftoff: Footstep
    landing: Footstep
    stance: Footstep
    t_double_support_start: float
    t_liftoff: float
    t_touchdown: float
    zmp_roll: float = 0.0
    zmp_inward: float = 0.0

    @property
    def double_support_duration(self) -> float:
        """Duration (s) of the double support before the swing."""
        return self.t_liftoff - self.t_double_support_start

    @property
    def single_support_duration(self) -> float:
        """Duration (s) of the swing."""
        return self.t_touchdown - self.t_liftoff


@dataclass(frozen=True, slots=True)
class GaitPhase:
    """Where the walk is at one time.

    Attributes:
        phase: ``"double_support"`` or ``"single_support"``.
        step_index: The step being prepared (double support) or swung (single support);
            ``n_steps`` during the final double support and after the end.
        t_phase_start: Start (s) of the current phase.
        t_phase_end: End (s) of the current phase (``inf`` after the end of the plan).
        progress: Elapsed share of the phase, in [0, 1] (1 after the end of the plan).
        stance_sides: The feet on the ground.
        swing_side: The foot in the air, or None.
        time_to_touchdown: Time (s) to the next touch-down (``inf`` if none is planned).
    """

    phase: PhaseName
    step_index: int
    t_phase_start: float
    t_phase_end: float
    progress: float
    stance_sides: tuple[Side, ...]
    swing_side: Side | None
    time_to_touchdown: float


@dataclass(frozen=True, slots=True)
class SwingPhase:
    """The swing in progress at one time.

    Attributes:
        step_index: Index of the step in swing.
        side: The swing foot.
        liftoff: Lift-off pose (world).
        landing: Landing pose (world).
        t_liftoff: Lift-off time (s).
        t_touchdown: Touch-down time (s).
        progress: Elapsed share of the swing, in [0, 1).
    """

    step_index: int
    side: Side
    liftoff: Footstep
    landing: Footstep
    t_liftoff: float
    t_touchdown: float
    progress: float


def _nominal(given: float | Sequence[float], values: Sequence[float], fallback: float) -> float:
    """The scalar ``given``, else the last of ``values``, else ``fallback``."""
    if isinstance(given, int | float):
        return float(given)
    return float(values[-1]) if len(values) else fallback


def _as_durations(name: str, value: float | Sequence[float], n: int, minimum: float) -> list[float]:
    values = [float(value)] * n if isinstance(value, int | float) else [float(v) for v in value]
    if len(values) != n:
        raise FootstepPlanError(f"{name}: {len(values)} durations given for {n} steps")
    for v in values:
        if not math.isfinite(v) or v < minimum:
            raise FootstepPlanError(f"{name} = {v!r}: must be a finite duration >= {minimum:g} s")
    return values


class FootstepPlan:
    """The footsteps of one walk with their timing; future steps can be edited while walking.

    Build one with :meth:`from_gait` (straight, lateral, turning walks, stopping with the feet
    together) or directly from a list of landing poses. See the module docstring for the
    timing and the replanning rule.

    Args:
        left_foot: Initial pose of the left sole (world); side must be ``"left"``.
        right_foot: Initial pose of the right sole (world); side must be ``"right"``.
        landings: Landing pose of each step, in order; the side of each is its swing foot.
        single_support_durations: Swing duration (s) of every step, or one per step.
        double_support_durations: Double-support duration (s) before the swing of every step
            except the first, or one per step (the first entry is then ignored: step 0 uses
            ``initial_double_support_duration``).
        initial_double_support_duration: Double support (s) before the first lift-off.
        final_double_support_duration: Double support (s) after the last touch-down.
        step_width: Nominal lateral distance (m) between the feet centres, the neutral
            placement of :meth:`scale_future_step_lengths`.
        t_start: Start time (s) of the plan.
        replan_lead_time: L (s) of the replanning rule (module docstring), >= 0.
        min_duration: Shortest single support or end double support accepted (s): at least
            a few control periods.

    Raises:
        FootstepPlanError: wrong sides, non-finite poses, durations out of range.
    """

    def __init__(
        self,
        left_foot: Footstep,
        right_foot: Footstep,
        landings: Sequence[Footstep],
        *,
        single_support_durations: float | Sequence[float],
        double_support_durations: float | Sequence[float],
        initial_double_support_duration: float,
        final_double_support_duration: float,
        step_width: float,
        t_start: float = 0.0,
        replan_lead_time: float = 0.0,
        min_duration: float = 0.002,
    ) -> None:
        if left_foot.side != "left" or right_foot.side != "right":
            raise FootstepPlanError(
                f"initial feet: got sides {left_foot.side!r} and {right_foot.side!r}, "
                "expected 'left' then 'right'"
            )
        if not (math.isfinite(step_width) and step_width > 0.0):
            raise FootstepPlanError(f"step_width = {step_width!r}: must be a positive length")
        if not math.isfinite(t_start):
            raise FootstepPlanError(f"t_start = {t_start!r}: must be finite")
        if not (math.isfinite(replan_lead_time) and replan_lead_time >= 0.0):
            raise FootstepPlanError(f"replan_lead_time = {replan_lead_time!r}: must be >= 0 s")
        self._lead = float(replan_lead_time)
        if not (math.isfinite(min_duration) and min_duration > 0.0):
            raise FootstepPlanError(f"min_duration = {min_duration!r}: must be > 0")
        self._min_duration = float(min_duration)
        self._initial_feet: dict[Side, Footstep] = {"left": left_foot, "right": right_foot}
        self._step_width = float(step_width)
        self._t_start = float(t_start)
        n = len(landings)
        self._landings: list[Footstep] = list(self._checked_landings(landings))
        self._ss: list[float] = _as_durations(
            "single_support_durations", single_support_durations, n, self._min_duration
        )
        ds = _as_durations("double_support_durations", double_support_durations, n, 0.0)
        initial = _as_durations(
            "initial_double_support_duration",
            initial_double_support_duration,
            1,
            self._min_duration,
        )[0]
        if n:
            ds[0] = initial
        self._ds: list[float] = ds
        self._shape: list[tuple[float, float]] = [(0.0, 0.0)] * n
        self._nominal_shape = (0.0, 0.0)
        self._initial_ds = initial
        self._nominal_ss = _nominal(single_support_durations, self._ss, 0.5)
        self._nominal_ds = _nominal(double_support_durations, ds[1:], 0.25 * self._nominal_ss)
        self._final_ds = _as_durations(
            "final_double_support_duration", final_double_support_duration, 1, self._min_duration
        )[0]
        self._version = 0
        self._rebuild()

    # ----------------------------------------------------------------------------------
    # construction
    # ----------------------------------------------------------------------------------

    @classmethod
    def from_gait(
        cls,
        config: GaitConfig,
        left_foot: Footstep,
        right_foot: Footstep,
        t_start: float = 0.0,
    ) -> FootstepPlan:
        """The plan of the walk described by ``config``, from the initial feet.

        The walking path frame starts at the midpoint of the feet (circular mean yaw) and, at
        step ``k`` with swing foot ``s``, advances by the SE(2) increment
        ``(step_length, 2 * lateral_step * [s leads laterally], 2 * step_yaw * [s leads in
        yaw])`` in its own frame; the foot lands at ``(0, +-step_width / 2)`` in the new path
        frame. The leading side of a lateral (turning) motion is the left foot for a positive
        ``lateral_step`` (``step_yaw``). With ``final_step = "together"`` a last step puts
        the trailing foot back at its neutral place next to the leading one (skipped if it
        is there already).
        """
        if config.first_swing_side != "auto":
            first: Side = config.first_swing_side
        elif config.step_yaw != 0.0:
            first = "left" if config.step_yaw > 0.0 else "right"
        elif config.lateral_step != 0.0:
            first = "left" if config.lateral_step > 0.0 else "right"
        else:
            first = "right"
        lateral_leader: Side = "left" if config.lateral_step > 0.0 else "right"
        yaw_leader: Side = "left" if config.step_yaw > 0.0 else "right"
        half_width = 0.5 * config.step_width
        px, py, pyaw = _midpoint(left_foot, right_foot)
        feet: dict[Side, Footstep] = {"left": left_foot, "right": right_foot}
        landings: list[Footstep] = []
        side = first
        for _ in range(config.n_steps):
            dy = 2.0 * config.lateral_step if side == lateral_leader else 0.0
            dyaw = 2.0 * config.step_yaw if side == yaw_leader else 0.0
            px, py, pyaw = _compose(px, py, pyaw, config.step_length, dy, dyaw)
            x, y, yaw = _compose(px, py, pyaw, 0.0, _side_sign(side) * half_width, 0.0)
            feet[side] = Footstep(side, x, y, yaw)
            landings.append(feet[side])
            side = other_side(side)
        if config.final_step == "together" and config.n_steps > 0:
            x, y, yaw = _compose(px, py, pyaw, 0.0, _side_sign(side) * half_width, 0.0)
            closing = Footstep(side, x, y, yaw)
            if not closing.is_same_placement(feet[side]):
                landings.append(closing)
        return cls(
            left_foot,
            right_foot,
            landings,
            single_support_durations=config.single_support_duration,
            double_support_durations=config.double_support_duration,
            initial_double_support_duration=config.initial_double_support_duration,
            final_double_support_duration=config.final_double_support_duration,
            step_width=config.step_width,
            t_start=t_start,
            replan_lead_time=config.replan_lead_time,
            min_duration=2.0 * config.dt_control,
        )

    @staticmethod
    def _checked_landings(landings: Sequence[Footstep]) -> list[Footstep]:
        out = []
        for i, step in enumerate(landings):
            if not isinstance(step, Footstep):
                raise FootstepPlanError(f"landing {i}: {step!r} is not a Footstep")
            out.append(step)
        return out

    def _rebuild(self) -> None:
        """Derive poses and times of every step from landings and durations."""
        feet = dict(self._initial_feet)
        steps: list[PlannedStep] = []
        t = self._t_start
        for i, landing in enumerate(self._landings):
            side = landing.side
            t_ds = t
            t_lo = t_ds + self._ds[i]
            t_td = t_lo + self._ss[i]
            roll, inward = self._shape[i]
            steps.append(
                PlannedStep(
                    i,
                    side,
                    feet[side],
                    landing,
                    feet[other_side(side)],
                    t_ds,
                    t_lo,
                    t_td,
                    roll,
                    inward,
                )
            )
            feet[side] = landing
            t = t_td
        if not steps:
            t = self._t_start + self._initial_ds
        self._steps: tuple[PlannedStep, ...] = tuple(steps)
        self._final_feet = feet
        self._t_last_touchdown = t
        self._t_end = t + self._final_ds
        self._t_ds_list = [s.t_double_support_start for s in steps]
        self._t_lo_list = [s.t_liftoff for s in steps]
        self._t_td_list = [s.t_touchdown for s in steps]
        self._version += 1

    # ----------------------------------------------------------------------------------
    # read access
    # ----------------------------------------------------------------------------------

    @property
    def version(self) -> int:
        """Incremented by every change of the plan."""
        return self._version

    @property
    def steps(self) -> tuple[PlannedStep, ...]:
        """All steps, in order."""
        return self._steps

    @property
    def n_steps(self) -> int:
        """Number of steps."""
        return len(self._steps)

    @property
    def t_start(self) -> float:
        """Start of the plan (s): beginning of the initial double support."""
        return self._t_start

    @property
    def t_end(self) -> float:
        """End of the plan (s): end of the final double support."""
        return self._t_end

    @property
    def t_last_touchdown(self) -> float:
        """Last touch-down (s), start of the final double support."""
        return self._t_last_touchdown

    @property
    def replan_lead_time(self) -> float:
        """L (s): edits never change the plan before ``t_now + L`` (module docstring)."""
        return self._lead

    @property
    def step_width(self) -> float:
        """Nominal lateral distance (m) between the feet centres."""
        return self._step_width

    @property
    def nominal_single_support_duration(self) -> float:
        """Swing duration (s) given to new steps by default (updated by retiming)."""
        return self._nominal_ss

    @property
    def nominal_double_support_duration(self) -> float:
        """Double support (s) given to new steps by default (updated by retiming)."""
        return self._nominal_ds

    @property
    def final_double_support_duration(self) -> float:
        """Double support (s) after the last touch-down."""
        return self._final_ds

    def initial_foot(self, side: Side) -> Footstep:
        """Pose of a foot before the first step."""
        return self._initial_feet[side]

    def final_foot(self, side: Side) -> Footstep:
        """Pose of a foot after the last step."""
        return self._final_feet[side]

    def step_index_at(self, t: float) -> int:
        """Index of the step in progress at ``t`` (its double support or swing), or
        ``n_steps`` in the final double support and after the end."""
        return bisect.bisect_right(self._t_td_list, t)

    def is_single_support(self, index: int, t: float) -> bool:
        """True if step ``index`` (from :meth:`step_index_at`) is in swing at ``t``."""
        return index < len(self._steps) and t >= self._t_lo_list[index]

    def phase_at(self, t: float) -> GaitPhase:
        """Phase, stance and swing feet, progress and time to the next touch-down at ``t``."""
        i = self.step_index_at(t)
        n = len(self._steps)
        if i >= n:
            start = self._t_last_touchdown if n else self._t_start
            end = self._t_end
            progress = 1.0 if t >= end else max(0.0, (t - start) / (end - start))
            return GaitPhase(
                "double_support",
                n,
                start,
                end if t < end else math.inf,
                progress,
                SIDES,
                None,
                math.inf,
            )
        step = self._steps[i]
        if t >= step.t_liftoff:
            return GaitPhase(
                "single_support",
                i,
                step.t_liftoff,
                step.t_touchdown,
                (t - step.t_liftoff) / (step.t_touchdown - step.t_liftoff),
                (other_side(step.side),),
                step.side,
                step.t_touchdown - t,
            )
        start = step.t_double_support_start
        duration = step.t_liftoff - start
        progress = 0.0 if t < start else (t - start) / duration
        return GaitPhase(
            "double_support",
            i,
            start,
            step.t_liftoff,
            progress,
            SIDES,
            None,
            step.t_touchdown - t,
        )

    def swing_at(self, t: float) -> SwingPhase | None:
        """The swing in progress at ``t``, or None in double support."""
        i = self.step_index_at(t)
        if not self.is_single_support(i, t):
            return None
        step = self._steps[i]
        return SwingPhase(
            i,
            step.side,
            step.liftoff,
            step.landing,
            step.t_liftoff,
            step.t_touchdown,
            (t - step.t_liftoff) / (step.t_touchdown - step.t_liftoff),
        )

    def foot_at(self, side: Side, t: float) -> Footstep:
        """Pose of a foot at ``t`` when it is on the ground; during its swing, its lift-off
        pose (use :meth:`swing_at` and :mod:`slipwalk.controller.swing` for the pose in the air)."""
        i = self.step_index_at(t)
        if i >= len(self._steps):
            return self._final_feet[side]
        step = self._steps[i]
        return step.liftoff if step.side == side else step.stance

    def stance_feet_at(self, t: float) -> tuple[Footstep, ...]:
        """Poses of the feet on the ground at ``t`` (one in single support, two else)."""
        i = self.step_index_at(t)
        if self.is_single_support(i, t):
            return (self._steps[i].stance,)
        if i < len(self._steps):
            step = self._steps[i]
            return (
                (step.liftoff, step.stance)
                if step.side == "left"
                else (
                    step.stance,
                    step.liftoff,
                )
            )
        return (self._final_feet["left"], self._final_feet["right"])

    def time_to_next_touchdown(self, t: float) -> float:
        """Time (s) from ``t`` to the next touch-down, ``inf`` if none is planned."""
        i = self.step_index_at(t)
        return self._t_td_list[i] - t if i < len(self._steps) else math.inf

    def first_modifiable_step(self, t_now: float, lead_time: float | None = None) -> int:
        """Index of the first step that may still change at ``t_now``: the first one whose
        lift-off is later than ``t_now + lead_time`` (default: :attr:`replan_lead_time`);
        ``n_steps`` if there is none."""
        lead = self._lead if lead_time is None else lead_time
        return bisect.bisect_right(self._t_lo_list, t_now + lead)

    # ----------------------------------------------------------------------------------
    # edits (replanning): see the module docstring for the rule
    # ----------------------------------------------------------------------------------

    def _frozen_until(self, t_now: float, lead_time: float | None) -> float:
        """``t_now + L``: nothing before it changes; validates both."""
        if not math.isfinite(t_now):
            raise FootstepPlanError(f"t_now = {t_now!r}: must be finite")
        lead = self._lead if lead_time is None else lead_time
        if not (math.isfinite(lead) and lead >= 0.0):
            raise FootstepPlanError(f"lead_time = {lead!r}: must be >= 0 s")
        return t_now + lead

    def _first_double_support(self, i0: int, t_now: float, requested: float) -> float:
        """Double-support duration of the new step ``i0`` replacing the plan from ``t_now``.

        Before ``t_start`` step 0 keeps the initial double support. A double support in
        progress keeps its lift-off time; one that has begun after the last touch-down (a
        walk extended in its final double support) lasts until ``requested`` s after
        ``t_now`` at least, so that the CoM has the time to shift to the stance foot.
        """
        n = len(self._steps)
        if i0 < n:
            step = self._steps[i0]
            if step.t_double_support_start <= t_now or i0 == 0:
                return step.double_support_duration
            return requested
        t_ds = self._t_last_touchdown if n else self._t_start
        default = requested if n else self._initial_ds
        if t_ds <= t_now:
            return max(default, t_now - t_ds + requested)
        return default

    def replace_future_steps(
        self,
        t_now: float,
        landings: Sequence[Footstep],
        *,
        single_support_duration: float | Sequence[float] | None = None,
        double_support_duration: float | Sequence[float] | None = None,
        final_double_support_duration: float | None = None,
        lead_time: float | None = None,
    ) -> int:
        """Replace every step that does not lift off before ``t_now + L`` by ``landings``.

        Args:
            t_now: Current time (s).
            landings: New landing poses, in order (may be empty: the walk then stops after the
                step in swing, if any).
            single_support_duration: Swing duration(s) (s) of the new steps; default: the
                plan's nominal one (:attr:`nominal_single_support_duration`).
            double_support_duration: Double support(s) (s) before each new step; default: the
                nominal one. A double support already in progress keeps its lift-off.
            final_double_support_duration: New final double support (s), default unchanged;
                ignored (with the old value kept) if it begins before ``t_now + L``.
            lead_time: L (s) for this edit; default :attr:`replan_lead_time`.

        Returns:
            The index of the first replaced step.

        Raises:
            FootstepPlanError: non-Footstep items, durations out of range.
        """
        t_frozen = self._frozen_until(t_now, lead_time)
        i0 = self.first_modifiable_step(t_frozen, 0.0)
        new = self._checked_landings(landings)
        n_new = len(new)
        ref_ss, ref_ds = self._nominal_ss, self._nominal_ds
        ss = _as_durations(
            "single_support_duration",
            ref_ss if single_support_duration is None else single_support_duration,
            n_new,
            self._min_duration,
        )
        ds = _as_durations(
            "double_support_duration",
            ref_ds if double_support_duration is None else double_support_duration,
            n_new,
            0.0,
        )
        if n_new:
            ds[0] = self._first_double_support(i0, t_frozen, ds[0])
        final_ds = self._final_ds
        if final_double_support_duration is not None and (
            n_new > 0 or self._t_last_touchdown > t_frozen
        ):
            final_ds = _as_durations(
                "final_double_support_duration",
                final_double_support_duration,
                1,
                self._min_duration,
            )[0]
        self._landings = self._landings[:i0] + new
        self._ss = self._ss[:i0] + ss
        self._ds = self._ds[:i0] + ds
        self._shape = self._shape[:i0] + [self._nominal_shape] * n_new
        self._final_ds = final_ds
        self._rebuild()
        return i0

    def retime_future_steps(
        self,
        t_now: float,
        *,
        single_support_duration: float | None = None,
        double_support_ratio: float | None = None,
        final_double_support_duration: float | None = None,
        lead_time: float | None = None,
    ) -> int:
        """Change the timing of the steps that do not lift off before ``t_now + L``.

        Args:
            t_now: Current time (s).
            single_support_duration: New swing duration (s) of those steps; default: each
                keeps its own.
            double_support_ratio: New share of a step in double support, in [0, 1):
                ``double_support = ratio / (1 - ratio) * single_support``; default: each step
                keeps its double-support duration. A double support that begins before
                ``t_now + L`` keeps its lift-off time.
            final_double_support_duration: New final double support (s), if it begins after
                ``t_now + L``.
            lead_time: L (s) for this edit; default :attr:`replan_lead_time`.

        Returns:
            The index of the first retimed step.

        Raises:
            FootstepPlanError: durations or ratio out of range.
        """
        t_frozen = self._frozen_until(t_now, lead_time)
        if single_support_duration is not None:
            _as_durations("single_support_duration", single_support_duration, 1, self._min_duration)
        if double_support_ratio is not None and not (0.0 <= double_support_ratio < 1.0):
            raise FootstepPlanError(
                f"double_support_ratio = {double_support_ratio!r}: must be in [0, 1)"
            )
        i0 = self.first_modifiable_step(t_frozen, 0.0)
        if single_support_duration is not None:
            self._nominal_ss = float(single_support_duration)
        if double_support_ratio is not None:
            share = double_support_ratio / (1.0 - double_support_ratio)
            self._nominal_ds = share * self._nominal_ss
        for i in range(i0, len(self._steps)):
            if single_support_duration is not None:
                self._ss[i] = float(single_support_duration)
            step = self._steps[i]
            if double_support_ratio is None or step.t_double_support_start <= t_frozen or i == 0:
                continue
            self._ds[i] = double_support_ratio / (1.0 - double_support_ratio) * self._ss[i]
        if final_double_support_duration is not None and self._t_last_touchdown > t_frozen:
            self._final_ds = _as_durations(
                "final_double_support_duration",
                final_double_support_duration,
                1,
                self._min_duration,
            )[0]
        self._rebuild()
        return i0

    def reshape_future_steps(
        self,
        t_now: float,
        zmp_roll: float,
        zmp_inward: float,
        *,
        lead_time: float | None = None,
    ) -> int:
        """Set the ZMP shape (:attr:`PlannedStep.zmp_roll`, :attr:`PlannedStep.zmp_inward`)
        of every step whose double support begins after ``t_now + L``, and of the steps added
        later by :meth:`replace_future_steps`.

        The reference before ``t_now + L`` is unchanged: a step whose double support has begun
        by then keeps its shape, since the double-support shift ends on the step's heel point.

        Args:
            t_now: Current time (s).
            zmp_roll: Extra heel-to-toe travel (m), >= 0.
            zmp_inward: Extra inward shift (m), >= 0.
            lead_time: L (s) for this edit; default :attr:`replan_lead_time`.

        Returns:
            The index of the first reshaped step (``n_steps`` if none).

        Raises:
            FootstepPlanError: a negative or non-finite shape.
        """
        t_frozen = self._frozen_until(t_now, lead_time)
        for name, value in (("zmp_roll", zmp_roll), ("zmp_inward", zmp_inward)):
            if not (math.isfinite(value) and value >= 0.0):
                raise FootstepPlanError(f"{name} = {value!r}: must be a length >= 0 m")
        shape = (float(zmp_roll), float(zmp_inward))
        self._nominal_shape = shape
        i0 = bisect.bisect_right(self._t_ds_list, t_frozen)
        changed = False
        for i in range(i0, len(self._steps)):
            changed = changed or self._shape[i] != shape
            self._shape[i] = shape
        if changed:
            self._rebuild()
        return i0

    def step_vector(self, index: int) -> tuple[float, float, float]:
        """Step ``index`` as (forward m, leftward m, yaw rad) relative to its *neutral
        placement*: ``step_width`` to the side of its stance foot, in the stance foot frame,
        with the stance yaw. A straight step of length L is (L, 0, 0)."""
        step = self._steps[index]
        return self._vector_from(step.stance, step.landing)

    def _vector_from(self, stance: Footstep, landing: Footstep) -> tuple[float, float, float]:
        nx, ny = stance.point_to_world(0.0, _side_sign(landing.side) * self._step_width)
        c, s = math.cos(stance.yaw_in_world), math.sin(stance.yaw_in_world)
        dx, dy = landing.x_in_world - nx, landing.y_in_world - ny
        return (
            c * dx + s * dy,
            -s * dx + c * dy,
            wrap_angle(landing.yaw_in_world - stance.yaw_in_world),
        )

    def scale_future_step_lengths(
        self, t_now: float, factor: float, *, lead_time: float | None = None
    ) -> int:
        """Scale the step vectors (:meth:`step_vector`) of the steps that do not lift off
        before ``t_now + L`` by ``factor`` (0 = step in place), and recompose their landing
        poses in sequence from the feet they start from, so that later steps follow.
        ``lead_time`` overrides L (:attr:`replan_lead_time`) for this edit.

        Returns:
            The index of the first changed step.

        Raises:
            FootstepPlanError: ``factor`` negative or not finite.
        """
        t_frozen = self._frozen_until(t_now, lead_time)
        if not (math.isfinite(factor) and factor >= 0.0):
            raise FootstepPlanError(f"factor = {factor!r}: must be a finite number >= 0")
        i0 = self.first_modifiable_step(t_frozen, 0.0)
        if i0 >= len(self._steps):
            return i0
        vectors = [self.step_vector(i) for i in range(i0, len(self._steps))]
        feet = {"left": self._steps[i0].liftoff, "right": self._steps[i0].liftoff}
        feet[other_side(self._steps[i0].side)] = self._steps[i0].stance
        for i, (vx, vy, vyaw) in zip(range(i0, len(self._steps)), vectors, strict=True):
            side = self._landings[i].side
            stance = feet[other_side(side)]
            x, y, yaw = _compose(
                stance.x_in_world,
                stance.y_in_world,
                stance.yaw_in_world,
                factor * vx,
                _side_sign(side) * self._step_width + factor * vy,
                factor * vyaw,
            )
            feet[side] = Footstep(side, x, y, yaw)
            self._landings[i] = feet[side]
        self._rebuild()
        return i0

    def retarget_current_swing(self, t_now: float, landing: Footstep) -> int:
        """Move the landing pose of the step in swing at ``t_now`` (the one exception to the
        replanning rule: it changes the ZMP reference from this swing's touch-down on, so
        the CoM jerk reacts at once; meant for a stepping stabilizer). Later steps keep their
        poses. Use
        :meth:`slipwalk.controller.swing.SwingTrajectory.retarget` (``WalkPattern`` does it) to keep
        the swing foot C2.

        Returns:
            The index of the retargeted step.

        Raises:
            FootstepPlanError: no swing at ``t_now``, or ``landing`` is the other foot.
        """
        self._frozen_until(t_now, 0.0)
        i = self.step_index_at(t_now)
        if not self.is_single_support(i, t_now):
            raise FootstepPlanError(f"no swing in progress at t = {t_now:g} s to retarget")
        if landing.side != self._landings[i].side:
            raise FootstepPlanError(
                f"retarget: landing side {landing.side!r} is not the swing foot "
                f"{self._landings[i].side!r}"
            )
        self._landings[i] = landing
        self._rebuild()
        return i

    def __repr__(self) -> str:
        return (
            f"FootstepPlan({self.n_steps} steps, t = {self._t_start:g} .. {self._t_end:g} s, "
            f"version {self._version})"
        )


def support_polygon_in_world(
    feet: Sequence[Footstep], foot_length: float, foot_width: float
) -> FloatArray:
    """Convex hull (counter-clockwise, (M, 2), m) of the soles of ``feet`` in the world."""
    points = np.concatenate([f.corners_in_world(foot_length, foot_width) for f in feet])
    return convex_hull(points)


def feet_overlap(
    a: Footstep, b: Footstep, foot_length: float, foot_width: float, margin: float = 0.0
) -> bool:
    """True if the sole rectangles of ``a`` and ``b``, grown by ``margin`` (m), intersect
    (separating-axis test on the 4 edge normals)."""
    corners_a = a.corners_in_world(foot_length + 2.0 * margin, foot_width + 2.0 * margin)
    corners_b = b.corners_in_world(foot_length + 2.0 * margin, foot_width + 2.0 * margin)
    for yaw in (a.yaw_in_world, b.yaw_in_world):
        for axis in ((math.cos(yaw), math.sin(yaw)), (-math.sin(yaw), math.cos(yaw))):
            pa = corners_a @ np.asarray(axis)
            pb = corners_b @ np.asarray(axis)
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True
