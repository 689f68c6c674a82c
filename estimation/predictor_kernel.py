r"""The slip predictor's per-sample recursion, compiled, for log replay (:func:`advance`).

:meth:`FootSlipPredictor.update <slipwalk.estimation.slip_predictor.FootSlipPredictor.update>`
runs once per sample in the interpreter. A replay of a long log runs the same recursion here,
over whole arrays, compiled by numba (about a hundred times faster: the README's "Slip
predictor" figures, `slipwalk bench --only estimator`): every operation of ``update`` (and of
:class:`~slipwalk.estimation.friction_estimator.AxisFrictionEstimator`), in the same order, so
that the outputs and the state it leaves are bit-identical to calling ``update`` sample by
sample.

Why a compiled loop and not numpy's array operations: the recursion does not vectorise.
Each sample is classified against the estimates the sample before it left (Eq. 51 compares
:math:`|F_t(k)|` with :math:`\hat F_c(k-1)`), and Eqs. 53-61 update them with maxima, minima
and a conditional jump (Eq. 56) that depend on that state; the contact-settle, detection-time,
flag-hold and recovery-delay counters carry from sample to sample; with ``slip_statistic``
``"median"`` or ``"quantile"`` a slip's Step 5 waits for the slip's end and takes a statistic of
its buffered friction forces. A scan of data-dependent branches is a loop, and numba compiles
the Python loop as written (no second language, no build step: binary wheels) into a loop
that keeps the interpreter's IEEE arithmetic.

Exactness: ``njit`` without ``fastmath`` (no reassociation, no fused multiply-add, signed zeros
and NaN kept); ``math.sqrt`` is correctly rounded in both; ``max`` and ``min`` of the Python
code are written as the conditional expressions CPython's builtins evaluate (the first
argument unless the second is strictly larger, or smaller). The per-slip statistic sorts the
magnitudes of at most ``capacity`` (500) buffered friction forces by insertion: they are finite
or infinite, never NaN (their inputs were checked finite, and sums of squares and ratios of
them do not make NaN), so any sort gives the sequence of Python's ``sorted``; insertion keeps
the compile time down (numba's ``np.sort`` alone takes seconds to compile), and its quadratic
worst case, a 500-sample slip whose forces fall monotonically, still replays at millions of
samples per second.

Coverage: every configuration of :class:`~slipwalk.estimation.config.EstimatorConfig` (axes,
domain, detector, detection_time, flag_hold, contact_settle_time, recovery, torsion_radius and
its ``"sole_corners"`` model, every slip_statistic, static_reset_on_slip, sticking_at_rest),
invalid samples and the flush of a slip buffer at its capacity: there is no fallback to the
interpreter.

Compilation: on the first call in a process, ``cache=True``: the machine code is kept in
``__pycache__`` beside this file (or numba's user-wide cache directory, or
``NUMBA_CACHE_DIR``) and later processes load it. Where no cache directory is writable, numba
refuses ``cache=True``; the functions are then compiled in memory in each process, and the
log says so at INFO level (nothing is printed or warned to the user).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numba
import numpy as np
import numpy.typing as npt

__all__ = [
    "STATISTIC_CODES",
    "KernelParams",
    "KernelSignals",
    "KernelState",
    "KernelTrace",
    "advance",
]

logger = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

_NO_SLIP = 0
_TENDS = 1
_SLIPPING = 2
_STAT_MIN = 0
_STAT_MEDIAN = 1
_STAT_QUANTILE = 2
STATISTIC_CODES = {"min": _STAT_MIN, "median": _STAT_MEDIAN, "quantile": _STAT_QUANTILE}
"""``slip_statistic`` -> :attr:`KernelParams.statistic`."""


class KernelParams(NamedTuple):
    """The predictor's constants, as ``FootSlipPredictor`` derives them from its configuration.

    Field types are fixed (bool, int, float): one compiled signature for every configuration.
    """

    norm: bool  # axes = "norm"
    coefficient: bool  # domain = "coefficient"
    detector_accel: bool  # detector = "accelerometer"
    foot_mass: float  # kg
    accel_threshold: float  # Tr, m/s^2
    accel_bias_x: float  # m/s^2
    accel_bias_y: float  # m/s^2
    sole_force_threshold: float  # N
    contact_threshold: float  # N
    min_normal_force: float  # N
    torsion_radius: float  # m, 0: no torsion
    rho_per_sample: bool  # torsion_radius_model = "sole_corners"
    detection_samples: int  # >= 1
    settle_samples: int
    hold_samples: int
    statistic: int  # STATISTIC_CODES
    slip_quantile: float  # 1
    static_reset: bool
    sticking_at_rest: bool
    merge_samples: int  # slip_merge_time in samples
    episode_measures: bool  # slip_episode_measures
    min_slip_samples: int  # slip_min_duration in samples, 0: every slip
    recovery_per_sample: float  # N or 1 per sample, 0: no recovery
    recovery_delay_samples: int
    margin: float  # F_ms, N or 1
    margin_share: float  # the margin's cap as a share of F_c, 1: none
    ceiling: float  # the recovery's ceiling, N or 1


class KernelSignals(NamedTuple):
    """One sample per element, equal lengths, float64, C-contiguous and writeable (one
    compiled signature): the arguments of ``update`` (N, m/s^2, N m, m)."""

    fx: FloatArray
    fy: FloatArray
    fz: FloatArray
    ax: FloatArray
    ay: FloatArray
    ffx: FloatArray
    ffy: FloatArray
    mz: FloatArray
    rho: FloatArray


class KernelState(NamedTuple):
    """The predictor's state, read at the start of :func:`advance` and left as after its last
    sample. Per axis: shape (n_axes,); ``slip_buffer``: (n_axes, capacity), its first
    ``slip_length`` entries used, a slip's Step 5 taken when it fills; per foot: shape (1,)."""

    f_c: FloatArray
    f_s: FloatArray
    f_st: FloatArray
    f_suf: FloatArray
    stance_peak: FloatArray
    detection_count: IntArray
    axis_state: IntArray
    slip_buffer: FloatArray
    slip_length: IntArray
    slip_gap: IntArray
    episode_buffer: FloatArray
    episode_length: IntArray
    episode_f_c: FloatArray
    contact_samples: IntArray
    since_flag: IntArray
    since_slip: IntArray
    invalid_count: IntArray
    samples: IntArray
    contact: BoolArray
    slip_detected: BoolArray
    valid: BoolArray
    state: IntArray


class KernelTrace(NamedTuple):
    """Outputs after each sample: shape (n,) per foot, (n, n_axes) per axis; ``estimates``
    (4, n, n_axes) holds F_c, F_s, F_st, F_suf."""

    valid: BoolArray
    contact: BoolArray
    slip_detected: BoolArray
    state: npt.NDArray[np.int8]
    axis_state: npt.NDArray[np.int8]
    estimates: FloatArray


def _njit() -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(cache=True)``, or ``numba.njit`` (in memory) where no cache directory is
    writable: numba then refuses ``cache=True`` with a RuntimeError."""

    def probe() -> None:  # the cache's place depends on the source file: this one
        return None

    try:
        numba.njit(cache=True)(probe)
    except RuntimeError as exc:  # "cannot cache function ...: no locator available ..."
        logger.info(
            "the replay kernel is compiled in memory in each process, not cached (%s); "
            "NUMBA_CACHE_DIR names a writable folder for the cache",
            exc,
        )
        return numba.njit
    return numba.njit(cache=True)


_jit = _njit()


# The estimator's updates are functions of scalars (no arrays across the call: cheap per
# sample); each returns the estimates it changes.


@_jit
def _sufficient(f_c: float, margin: float, share: float) -> float:
    """AxisFrictionEstimator._sufficient: F_suf = F_c - min(F_ms, share F_c) (Eqs. 57, 61)."""
    cap = share * f_c
    m = margin if margin < cap else cap
    f_suf = f_c - m
    return f_suf if f_suf > 0.0 else 0.0


@_jit
def _sticking(
    f_c: float, f_s: float, f_st: float, margin: float, share: float, f_f: float
) -> tuple[float, float, float]:
    """AxisFrictionEstimator.update_sticking (Step 4, Eqs. 53-57): (F_c, F_s, F_suf)."""
    a = f_f if f_f >= 0.0 else -f_f
    f_s = f_s if f_s >= a else a
    f_c = f_s if f_s < f_c else f_c
    if a > f_c + f_st:
        f_c = abs(a - f_st)
    return f_c, f_s, _sufficient(f_c, margin, share)


@_jit
def _slipped(
    f_c: float,
    f_s: float,
    stance_peak: float,
    margin: float,
    share: float,
    static_reset: bool,
    f_f: float,
) -> tuple[float, float, float, float]:
    """FootSlipPredictor._slipped: AxisFrictionEstimator.update_slipping (Step 5,
    Eqs. 58-61), then the extension static_reset_on_slip: (F_c, F_s, F_st, F_suf)."""
    a = f_f if f_f >= 0.0 else -f_f
    f_c = a if a < f_c else f_c
    f_st = f_s - f_c
    f_st = f_st if f_st > 0.0 else 0.0
    f_suf = _sufficient(f_c, margin, share)
    if static_reset:
        f_s = stance_peak if stance_peak > f_c else f_c  # max(f_c, stance_peak)
        f_st = f_s - f_c
        f_st = f_st if f_st > 0.0 else 0.0
    return f_c, f_s, f_st, f_suf


@_jit
def _recovered(
    f_c: float,
    f_s: float,
    f_st: float,
    f_suf: float,
    margin: float,
    share: float,
    ceiling: float,
    amount: float,
) -> tuple[float, float, float, float]:
    """AxisFrictionEstimator.recover(amount): (F_c, F_s, F_st, F_suf)."""
    if amount <= 0.0 or f_c >= ceiling:
        return f_c, f_s, f_st, f_suf
    raised = f_c + amount
    f_c = ceiling if ceiling < raised else raised  # min(f_c + amount, ceiling)
    if f_s < f_c:
        f_s = f_c
    f_st = f_s - f_c
    return f_c, f_s, f_st if f_st > 0.0 else 0.0, _sufficient(f_c, margin, share)


@_jit
def _statistic(p: KernelParams, row: FloatArray, n: int, mags: FloatArray) -> float:
    """The median or quantile of the magnitudes of ``row[:n]`` (``_median``, ``_quantile`` of
    slip_predictor); ``mags``: scratch of the row's capacity."""
    for j in range(n):  # insertion sort of the magnitudes (no NaN: a total order)
        v = abs(row[j])
        m = j
        while m > 0 and mags[m - 1] > v:
            mags[m] = mags[m - 1]
            m -= 1
        mags[m] = v
    if p.statistic == _STAT_MEDIAN:
        mid = n // 2
        return mags[mid] if n % 2 else 0.5 * (mags[mid - 1] + mags[mid])
    position = p.slip_quantile * (n - 1)
    lo = int(position)
    if lo + 1 >= n:
        return mags[n - 1]
    return mags[lo] + (position - lo) * (mags[lo + 1] - mags[lo])


@_jit
def _slip_statistic(p: KernelParams, s: KernelState, i: int, mags: FloatArray) -> float:
    """The statistic of axis i's buffered slip."""
    return _statistic(p, s.slip_buffer[i], s.slip_length[i], mags)


@_jit
def _close_episode(p: KernelParams, s: KernelState, i: int, mags: FloatArray) -> None:
    """FootSlipPredictor._close_episode: F_c raised to the episode's statistic where its runs
    took it lower, never above F_c before it (unless episode_measures); empty the episode."""
    if s.episode_length[i] < p.min_slip_samples:  # slip_min_duration: not a slide
        s.episode_length[i] = 0
        return
    target = _statistic(p, s.episode_buffer[i], s.episode_length[i], mags)
    if not p.episode_measures:
        target = min(s.episode_f_c[i], target)
    s.episode_length[i] = 0
    if target > s.f_c[i]:
        s.f_c[i] = target
        if s.f_s[i] < target:
            s.f_s[i] = target
        f_st = s.f_s[i] - target
        s.f_st[i] = f_st if f_st > 0.0 else 0.0
        s.f_suf[i] = _sufficient(target, p.margin, p.margin_share)
    elif p.min_slip_samples > 0 and target < s.f_c[i]:
        # slip_min_duration: the episode's short runs took no Step 5; it does now
        s.f_c[i], s.f_s[i], s.f_st[i], s.f_suf[i] = _slipped(
            s.f_c[i], s.f_s[i], s.stance_peak[i], p.margin, p.margin_share, p.static_reset, target
        )


@_jit
def _close_slip(p: KernelParams, s: KernelState, i: int, mags: FloatArray) -> None:
    """Step 5 once for axis i's buffered slip, with its statistic (none for a slip shorter
    than min_slip_samples); empty the buffer."""
    if s.slip_length[i] < p.min_slip_samples:
        s.slip_length[i] = 0
        return
    s.f_c[i], s.f_s[i], s.f_st[i], s.f_suf[i] = _slipped(
        s.f_c[i],
        s.f_s[i],
        s.stance_peak[i],
        p.margin,
        p.margin_share,
        p.static_reset,
        _slip_statistic(p, s, i, mags),
    )
    s.slip_length[i] = 0


@_jit
def _advance(p: KernelParams, x: KernelSignals, s: KernelState, out: KernelTrace) -> None:
    """FootSlipPredictor.update for each sample of ``x``, from and into ``s``; row k of ``out``
    as after sample k. The statements follow ``update`` one for one."""
    n_axes = s.f_c.shape[0]
    capacity = s.slip_buffer.shape[1]
    mags = np.empty(capacity, dtype=np.float64)  # scratch of the slip statistic
    accel = p.detector_accel
    contact_samples = s.contact_samples[0]
    since_flag = s.since_flag[0]
    since_slip = s.since_slip[0]
    invalid_count = s.invalid_count[0]
    contact = s.contact[0]
    slip_detected = s.slip_detected[0]
    valid = s.valid[0]
    foot_state = s.state[0]
    for k in range(x.fx.shape[0]):
        fx = x.fx[k]
        fy = x.fy[k]
        fz = x.fz[k]
        ax = x.ax[k]
        ay = x.ay[k]
        ffx = x.ffx[k]
        ffy = x.ffy[k]
        mz = x.mz[k]
        rho = x.rho[k]
        ok = (
            math.isfinite(fx)
            and math.isfinite(fy)
            and math.isfinite(fz)
            and fz >= p.min_normal_force
            and (
                (math.isfinite(ax) and math.isfinite(ay))
                if accel
                else (math.isfinite(ffx) and math.isfinite(ffy))
            )
            and (p.torsion_radius == 0.0 or math.isfinite(mz))
        )
        if not ok:
            valid = False
            invalid_count += 1
        else:
            valid = True
            if fz >= p.contact_threshold:
                contact_samples += 1
            else:
                contact_samples = 0
            if contact_samples <= p.settle_samples:
                # Step 2 / Eq. 52: out of contact (or settling), estimates hold.
                for i in range(n_axes):
                    s.detection_count[i] = 0
                for i in range(n_axes):
                    if s.slip_length[i] > 0:
                        _close_slip(p, s, i, mags)
                    if s.episode_length[i] > 0:
                        _close_episode(p, s, i, mags)
                for i in range(n_axes):
                    s.stance_peak[i] = 0.0
                    s.axis_state[i] = _NO_SLIP
                contact = False
                slip_detected = False
                foot_state = _NO_SLIP
                since_flag = p.hold_samples + 1
            else:
                contact = True
                if accel:
                    ax = ax - p.accel_bias_x
                    ay = ay - p.accel_bias_y
                    ffx = fx - p.foot_mass * ax  # Eq. 5
                    ffy = fy - p.foot_mass * ay
                t1 = 0.0
                f1 = 0.0
                d1 = False
                if p.norm:
                    if p.torsion_radius > 0.0:
                        floor = p.torsion_radius
                        tz = mz / (rho if p.rho_per_sample and rho > floor else floor)
                        tz2 = tz * tz
                        t0 = math.sqrt(fx * fx + fy * fy + tz2)
                        f0 = math.sqrt(ffx * ffx + ffy * ffy + tz2)
                    else:
                        t0 = math.sqrt(fx * fx + fy * fy)
                        f0 = math.sqrt(ffx * ffx + ffy * ffy)
                    if accel:
                        d0 = math.sqrt(ax * ax + ay * ay) >= p.accel_threshold
                    else:
                        sx = fx - ffx
                        sy = fy - ffy
                        d0 = math.sqrt(sx * sx + sy * sy) >= p.sole_force_threshold
                else:
                    t0 = fx
                    t1 = fy
                    f0 = ffx
                    f1 = ffy
                    if accel:
                        d0 = abs(ax) >= p.accel_threshold
                        d1 = abs(ay) >= p.accel_threshold
                    else:
                        d0 = abs(fx - ffx) >= p.sole_force_threshold
                        d1 = abs(fy - ffy) >= p.sole_force_threshold
                r0 = d0
                r1 = d1
                if p.detection_samples > 1:
                    # detection_time: the detector must fire that long without a break.
                    s.detection_count[0] = s.detection_count[0] + 1 if d0 else 0
                    d0 = s.detection_count[0] >= p.detection_samples
                    if n_axes > 1:
                        s.detection_count[1] = s.detection_count[1] + 1 if d1 else 0
                        d1 = s.detection_count[1] >= p.detection_samples
                scale = 1.0 / fz if p.coefficient else 1.0
                worst = _NO_SLIP
                any_detected = False
                for i in range(n_axes):
                    f_t = (t0 if i == 0 else t1) * scale
                    det = d0 if i == 0 else d1
                    f_t_abs = abs(f_t)  # classify, Eq. 51 with section 6.2
                    if det or f_t_abs >= s.f_c[i]:
                        axis = _SLIPPING
                    elif f_t_abs > s.f_suf[i]:
                        axis = _TENDS
                    else:
                        axis = _NO_SLIP
                    s.axis_state[i] = axis
                    if axis > worst:
                        worst = axis
                    if det:
                        any_detected = True
                        f_f = (f0 if i == 0 else f1) * scale
                        if p.statistic != _STAT_MIN:
                            if p.merge_samples > 0:
                                if s.episode_length[i] == 0:
                                    s.episode_f_c[i] = s.f_c[i]
                                s.episode_buffer[i, s.episode_length[i]] = f_f
                                s.episode_length[i] += 1
                                s.slip_gap[i] = 0
                            s.slip_buffer[i, s.slip_length[i]] = f_f
                            s.slip_length[i] += 1
                            if s.slip_length[i] >= capacity:
                                _close_slip(p, s, i, mags)
                            if p.merge_samples > 0 and s.episode_length[i] >= capacity:
                                _close_episode(p, s, i, mags)
                        else:
                            s.f_c[i], s.f_s[i], s.f_st[i], s.f_suf[i] = _slipped(
                                s.f_c[i],
                                s.f_s[i],
                                s.stance_peak[i],
                                p.margin,
                                p.margin_share,
                                p.static_reset,
                                f_f,
                            )
                    else:
                        if s.slip_length[i] > 0:  # a slip just ended: Step 5 once
                            _close_slip(p, s, i, mags)
                        if s.episode_length[i] > 0:
                            s.slip_gap[i] += 1
                            if s.slip_gap[i] > p.merge_samples:  # the episode ended
                                _close_episode(p, s, i, mags)
                        if p.sticking_at_rest and (r0 if i == 0 else r1):
                            continue  # sticking_at_rest: an impact, not a sticking sample
                        s.f_c[i], s.f_s[i], s.f_suf[i] = _sticking(
                            s.f_c[i], s.f_s[i], s.f_st[i], p.margin, p.margin_share, f_t
                        )
                        a = f_t if f_t >= 0.0 else -f_t
                        if a > s.stance_peak[i]:
                            s.stance_peak[i] = a
                slip_detected = any_detected
                if worst != _NO_SLIP:
                    since_flag = 0
                elif since_flag <= p.hold_samples:
                    since_flag += 1
                    if since_flag <= p.hold_samples:
                        worst = _TENDS  # flag_hold
                foot_state = worst
                if p.recovery_per_sample > 0.0:
                    if any_detected:
                        since_slip = 0
                    elif since_slip >= p.recovery_delay_samples:
                        for i in range(n_axes):
                            s.f_c[i], s.f_s[i], s.f_st[i], s.f_suf[i] = _recovered(
                                s.f_c[i],
                                s.f_s[i],
                                s.f_st[i],
                                s.f_suf[i],
                                p.margin,
                                p.margin_share,
                                p.ceiling,
                                p.recovery_per_sample,
                            )
                    else:
                        since_slip += 1
        out.valid[k] = valid
        out.contact[k] = contact
        out.slip_detected[k] = slip_detected
        out.state[k] = foot_state
        for i in range(n_axes):
            out.axis_state[k, i] = s.axis_state[i]
            out.estimates[0, k, i] = s.f_c[i]
            out.estimates[1, k, i] = s.f_s[i]
            out.estimates[2, k, i] = s.f_st[i]
            out.estimates[3, k, i] = s.f_suf[i]
    s.contact_samples[0] = contact_samples
    s.since_flag[0] = since_flag
    s.since_slip[0] = since_slip
    s.invalid_count[0] = invalid_count
    s.samples[0] += x.fx.shape[0]
    s.contact[0] = contact
    s.slip_detected[0] = slip_detected
    s.valid[0] = valid
    s.state[0] = foot_state


def advance(params: KernelParams, signals: KernelSignals, state: KernelState) -> KernelTrace:
    """Run the predictor over ``signals`` from ``state``, which is left as after the last
    sample; bit-identical to ``FootSlipPredictor.update`` sample by sample.

    The first call in a process compiles the kernel, or loads it from numba's cache.
    """
    n = signals.fx.shape[0]
    n_axes = state.f_c.shape[0]
    trace = KernelTrace(
        valid=np.empty(n, dtype=np.bool_),
        contact=np.empty(n, dtype=np.bool_),
        slip_detected=np.empty(n, dtype=np.bool_),
        state=np.empty(n, dtype=np.int8),
        axis_state=np.empty((n, n_axes), dtype=np.int8),
        estimates=np.empty((4, n, n_axes), dtype=np.float64),
    )
    _advance(params, signals, state, trace)
    return trace
