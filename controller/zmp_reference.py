r"""ZMP reference of a footstep plan: the input :math:`p^{ref}` of Kajita's preview control.

Kajita et al. 2003 (ICRA, "Biped walking pattern generation by using preview control of
zero-moment point") drive the cart-table model with a ZMP reference that sits in the
support polygon. Here, in the world frame (m):

* in the single support of step ``i`` the reference is constant at the stance sole centre,
  moved by ``zmp_offset_in_foot = (forward, outward)`` in the stance sole frame (outward:
  +y for the left foot, -y for the right one); with ``roll_in_foot`` > 0 it rolls instead,
  at constant speed, from ``forward - roll/2`` at lift-off to ``forward + roll/2`` at
  touch-down (heel to toe): the CoM moves forward during the swing, and a ZMP that follows it
  asks for less forward acceleration :math:`\ddot c_x = \omega^2 (c_x - p_x)`; each planned
  step may add its own roll and inward shift
  (:attr:`~slipwalk.controller.footsteps.PlannedStep.zmp_roll`, ``zmp_inward``: the slip governor's
  low-friction shape);
* in the double support before step ``i`` it moves from the previous single-support point
  (for step 0: the midpoint of the initial feet) to the one of step ``i``, linearly or with
  the C1 shape :math:`3 s^2 - 2 s^3` (``transition = "smooth"``), :math:`s` the phase
  progress;
* in the final double support it moves to the midpoint of the final feet (moved forward by
  the offset), and stays there after the end of the plan; before the start it stays at the
  initial midpoint;
* the shifts of the initial and final double supports may take only part of them
  (``initial_shift_duration``: the last part of the initial one, the reference holding the
  midpoint before; ``final_shift_duration``: the first part of the final one). A CoM at rest
  cannot follow a reference that moves at once: the preview controller would move the ZMP
  the other way first (the cart-table is non-minimum phase), by about 5 cm for the default
  gait if the shift spans the whole initial double support; holding the reference for 0.5 s
  before shifting brings that under 2 cm, 1 s under 3 mm.

The reference is a list of segments (start time, end time, start point, end point). Sampled
on the control grid :math:`t_k = k \, dt` it is cached as one table, rebuilt when the plan
changes (:attr:`slipwalk.controller.footsteps.FootstepPlan.version`) from the current tick on, so
that the per-tick preview window :math:`p^{ref}(k), \dots, p^{ref}(k + N_L)` is a slice of that
table: no evaluation at all. The table is a preallocated buffer of N_L + 1 + 1000 ticks that
slides forward (once a second of walking, and once per plan change). Off the
grid, :meth:`ZmpReference.sample` evaluates the segments directly (vectorized, O(N log S));
it is also the slow reference path the tests compare the table with.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import numpy.typing as npt

from slipwalk.controller.footsteps import Footstep, FootstepPlan
from slipwalk.core.errors import SlipwalkError

__all__ = ["ZmpReference", "ZmpReferenceError", "zmp_point_of_foot"]

FloatArray = npt.NDArray[np.float64]
Transition = Literal["linear", "smooth"]

_GRID_TOLERANCE = 1e-6  # share of dt within which a time is taken to be on the grid


class ZmpReferenceError(SlipwalkError, ValueError):
    """Bad arguments for a ZMP reference (the message names the value and the range)."""


def zmp_point_of_foot(foot: Footstep, forward: float, outward: float) -> tuple[float, float]:
    """World (x, y) (m) of the single-support ZMP reference on ``foot``."""
    sign = 1.0 if foot.side == "left" else -1.0
    return foot.point_to_world(forward, sign * outward)


def _midpoint_point(left: Footstep, right: Footstep, forward: float) -> tuple[float, float]:
    yaw = left.yaw_in_world + 0.5 * (
        (right.yaw_in_world - left.yaw_in_world + math.pi) % (2.0 * math.pi) - math.pi
    )
    mx = 0.5 * (left.x_in_world + right.x_in_world)
    my = 0.5 * (left.y_in_world + right.y_in_world)
    return mx + math.cos(yaw) * forward, my + math.sin(yaw) * forward


class ZmpReference:
    """Piecewise ZMP reference of a :class:`~slipwalk.controller.footsteps.FootstepPlan`.

    Args:
        plan: The plan; the reference follows its changes.
        dt: Sampling period (s) of the control grid and of the preview window.
        n_preview: N_L: a window holds ``n_preview + 1`` samples, from now to now + N_L dt.
        zmp_offset_in_foot: (forward, outward) (m) of the single-support reference in the
            stance sole frame.
        transition: ``"linear"`` or ``"smooth"`` shift in double support.
        roll_in_foot: Forward travel (m) of the single-support reference along the sole,
            centred on the forward offset (0: constant).
        initial_shift_duration: The reference holds the initial midpoint and shifts to the
            first stance foot during the last ``initial_shift_duration`` s of the initial
            double support (None or longer: the whole of it).
        final_shift_duration: It shifts to the final midpoint during the first
            ``final_shift_duration`` s of the final double support, then holds (None or
            longer: the whole of it).

    Raises:
        ZmpReferenceError: non-positive ``dt`` or ``n_preview``, unknown transition.
    """

    def __init__(
        self,
        plan: FootstepPlan,
        dt: float,
        n_preview: int,
        *,
        zmp_offset_in_foot: tuple[float, float] = (0.0, 0.0),
        transition: Transition = "linear",
        roll_in_foot: float = 0.0,
        initial_shift_duration: float | None = None,
        final_shift_duration: float | None = None,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ZmpReferenceError(f"dt = {dt!r}: must be a positive duration in s")
        if isinstance(n_preview, bool) or not isinstance(n_preview, int) or n_preview < 1:
            raise ZmpReferenceError(f"n_preview = {n_preview!r}: must be an integer >= 1")
        if transition not in ("linear", "smooth"):
            raise ZmpReferenceError(f"transition = {transition!r}: must be 'linear' or 'smooth'")
        for name, value in (
            ("initial_shift_duration", initial_shift_duration),
            ("final_shift_duration", final_shift_duration),
        ):
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ZmpReferenceError(f"{name} = {value!r}: must be a positive duration in s")
        self._initial_shift = initial_shift_duration
        self._final_shift = final_shift_duration
        forward, outward = (float(v) for v in zmp_offset_in_foot)
        if not (math.isfinite(forward) and math.isfinite(outward)):
            raise ZmpReferenceError(f"zmp_offset_in_foot = {zmp_offset_in_foot!r}: not finite")
        if not (math.isfinite(roll_in_foot) and roll_in_foot >= 0.0):
            raise ZmpReferenceError(f"roll_in_foot = {roll_in_foot!r}: must be >= 0 m")
        self._roll = float(roll_in_foot)
        self._plan = plan
        self._dt = float(dt)
        self._n_preview = n_preview
        self._offset = (forward, outward)
        self._smooth = transition == "smooth"
        self._buffer = np.empty((n_preview + 1, 2))
        self._offsets = np.arange(n_preview + 1) * self._dt
        self._segments_version = -1
        self._table_version = -1
        self._chunk = max(1000, n_preview)  # ticks evaluated per slide of the table
        self._table = np.empty((n_preview + 1 + self._chunk, 2))
        self._table_k0 = 0
        self._seg_t0 = np.empty(0)
        self._seg_t1 = np.empty(0)
        self._seg_p0 = np.empty((0, 2))
        self._seg_dp = np.empty((0, 2))
        self._final = np.zeros(2)

    @property
    def plan(self) -> FootstepPlan:
        """The plan the reference follows."""
        return self._plan

    @property
    def dt(self) -> float:
        """Sampling period (s)."""
        return self._dt

    @property
    def n_preview(self) -> int:
        """N_L: number of future samples in a window (the window has N_L + 1 rows)."""
        return self._n_preview

    def tick_of(self, t: float) -> int:
        """Index k of the grid time :math:`k \\, dt` nearest ``t``."""
        return round(t / self._dt)

    # ----------------------------------------------------------------------------------
    # segments (exact reference)
    # ----------------------------------------------------------------------------------

    def _refresh_segments(self) -> None:
        plan = self._plan
        if self._segments_version == plan.version:
            return
        forward, outward = self._offset
        t0: list[float] = []
        t1: list[float] = []
        p0: list[tuple[float, float]] = []
        p1: list[tuple[float, float]] = []
        previous = _midpoint_point(plan.initial_foot("left"), plan.initial_foot("right"), forward)
        for step in plan.steps:
            half_roll = 0.5 * (self._roll + step.zmp_roll)
            side_offset = outward - step.zmp_inward
            heel = zmp_point_of_foot(step.stance, forward - half_roll, side_offset)
            toe = zmp_point_of_foot(step.stance, forward + half_roll, side_offset)
            t_shift = step.t_double_support_start
            if step.index == 0 and self._initial_shift is not None:
                t_shift = max(t_shift, step.t_liftoff - self._initial_shift)
            t0 += [t_shift, step.t_liftoff]
            t1 += [step.t_liftoff, step.t_touchdown]
            p0 += [previous, heel]
            p1 += [heel, toe]
            previous = toe
        final = _midpoint_point(plan.final_foot("left"), plan.final_foot("right"), forward)
        t_final_start = plan.t_last_touchdown if plan.n_steps else plan.t_start
        t_final_end = plan.t_end
        if self._final_shift is not None:
            t_final_end = min(t_final_end, t_final_start + self._final_shift)
        t0.append(t_final_start)
        t1.append(t_final_end)
        p0.append(previous)
        p1.append(final)
        self._seg_t0 = np.array(t0)
        self._seg_t1 = np.array(t1)
        self._seg_p0 = np.array(p0)
        self._seg_dp = np.array(p1) - self._seg_p0
        self._final = np.array(final)
        self._segments_version = plan.version

    def sample(self, times: npt.ArrayLike, out: FloatArray | None = None) -> FloatArray:
        """The reference (m, world) at arbitrary ``times`` (s), shape (len(times), 2).

        Exact evaluation of the segments, vectorized; the slow path of :meth:`window`.
        """
        self._refresh_segments()
        tau = np.asarray(times, dtype=float).reshape(-1)
        j = np.searchsorted(self._seg_t0, tau, side="right") - 1
        np.clip(j, 0, len(self._seg_t0) - 1, out=j)
        t0 = self._seg_t0[j]
        duration = self._seg_t1[j] - t0
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(duration > 0.0, (tau - t0) / np.where(duration > 0.0, duration, 1.0), 1.0)
        np.clip(s, 0.0, 1.0, out=s)
        if self._smooth:
            s = s * s * (3.0 - 2.0 * s)
        result = self._seg_p0[j] + s[:, None] * self._seg_dp[j]
        if out is None:
            return result
        out[...] = result
        return out

    def at(self, t: float) -> FloatArray:
        """The reference (m, world) at time ``t`` (s), a new (2,) array."""
        return self.sample([t])[0]

    # ----------------------------------------------------------------------------------
    # grid table (fast path)
    # ----------------------------------------------------------------------------------

    def _evaluate_ticks(self, k_from: int, out: FloatArray) -> None:
        """Write the reference at ticks ``k_from, k_from + 1, ...`` into the rows of ``out``.

        Segment by segment (a sample belongs to the last segment starting at or before it,
        as in :meth:`sample`, with the same arithmetic): O(rows + segments).
        """
        self._refresh_segments()
        rows = out.shape[0]
        tau = np.arange(k_from, k_from + rows) * self._dt
        starts = np.searchsorted(tau, self._seg_t0, side="left").tolist()
        starts.append(rows)
        first = starts[0]
        if first > 0:
            out[:first] = self._seg_p0[0]
        t0s, t1s = self._seg_t0, self._seg_t1
        for j in range(len(starts) - 1):
            a, b = starts[j], starts[j + 1]
            if a >= b:
                continue
            duration = t1s[j] - t0s[j]
            if duration > 0.0:
                s = (tau[a:b] - t0s[j]) / duration
                np.clip(s, 0.0, 1.0, out=s)
                if self._smooth:
                    s = s * s * (3.0 - 2.0 * s)
            else:
                s = np.ones(b - a)
            out[a:b] = self._seg_p0[j] + s[:, None] * self._seg_dp[j]

    def _table_row(self, k: int) -> int:
        """Row of tick ``k`` in the table, which is made to hold ticks k .. k + N_L.

        The table holds N_L + 1 + chunk consecutive ticks. When the plan has changed it is
        refilled from ``k``; when a window would run past its end it slides: the rows still
        needed move to the front and the next chunk is evaluated. Either costs
        O(N_L + chunk), once per plan change or per chunk of ticks.
        """
        table = self._table
        if self._table_version != self._plan.version or k < self._table_k0:
            self._table_k0 = k
            self._evaluate_ticks(k, table)
            self._table_version = self._plan.version
            return 0
        row = k - self._table_k0
        if row + self._n_preview + 1 > table.shape[0]:
            keep = table.shape[0] - row
            if keep > 0:
                table[:keep] = table[row:]
            else:
                keep = 0
            self._table_k0 = k
            self._evaluate_ticks(k + keep, table[keep:])
            return 0
        return row

    def window_at_tick(self, k: int, out: FloatArray | None = None) -> FloatArray:
        """The preview window :math:`p^{ref}(k) .. p^{ref}(k + N_L)` on the grid, (N_L+1, 2).

        Without ``out``, a read-only view into the cached table, valid until the next call;
        with ``out``, copied into it. O(1) per tick, plus an occasional refill (see
        :meth:`_table_row`).
        """
        row = self._table_row(k)
        view = self._table[row : row + self._n_preview + 1]
        if out is None:
            view.flags.writeable = False
            return view
        out[...] = view
        return out

    def value_at_tick(self, k: int) -> tuple[float, float]:
        """The reference (m, world) at the grid time :math:`k \\, dt`, from the table."""
        x, y = self._table[self._table_row(k)].tolist()
        return x, y

    def window(self, t: float, out: FloatArray | None = None) -> FloatArray:
        """The preview window starting at ``t`` (s): samples at ``t + j dt``, j = 0..N_L.

        On the grid (``t`` within 1e-6 dt of a tick) this is :meth:`window_at_tick`;
        otherwise the segments are evaluated into ``out`` (or an internal buffer).
        """
        k = self.tick_of(t)
        if abs(t - k * self._dt) <= _GRID_TOLERANCE * self._dt:
            return self.window_at_tick(k, out)
        buffer = self._buffer if out is None else out
        return self.sample(t + self._offsets, out=buffer)

    def single_support_point(self, stance: Footstep) -> FloatArray:
        """The single-support reference (m, world) on ``stance``, a new (2,) array."""
        return np.array(zmp_point_of_foot(stance, *self._offset))
