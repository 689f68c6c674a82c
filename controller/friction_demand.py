r"""The friction a plan needs: the preview controller simulated forward over a plan.

:class:`FrictionDemand` evaluates the closed loop of the preview controller (Kajita 2003)
over a plan's ZMP reference as a free response plus FFT convolutions with the loop's impulse
responses (equal to stepping :class:`~slipwalk.controller.preview.PreviewController` tick by
tick, far faster), and returns the cart-table model's required friction
:math:`\max \| \ddot c_{xy} \| / g` over a window of the future
(:func:`required_friction`). The derivation: ``docs/reactions.md``, "The slow-down governor
and the plan check".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
import scipy.signal

from slipwalk.controller.footsteps import FootstepPlan
from slipwalk.controller.preview import ComState, PreviewController, PreviewGains
from slipwalk.controller.walk_pattern import WalkPattern
from slipwalk.controller.zmp_reference import ZmpReference
from slipwalk.core.errors import SlipwalkError

__all__ = [
    "FrictionDemand",
    "FrictionDemandResult",
    "PlanCheckError",
    "PreviewStart",
    "required_friction",
    "zmp_reference_for_plan",
]

FloatArray = npt.NDArray[np.float64]

_TIME_TOLERANCE = 1e-9  # s: comparisons of times built from ticks


class PlanCheckError(SlipwalkError, ValueError):
    """Bad input to the plan check or the friction demand (the message says why)."""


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
