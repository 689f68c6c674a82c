r"""Walk metrics from the simulator's ground truth in a per-tick walk log.

:func:`compute_metrics` turns a walk log (a mapping of column name to numpy array, one row
per control tick) into a flat, JSON-ready dict: slip events, the slip predictor's
prediction quality (paper, section 6: the flags ``tends_to_slip`` and ``slipping`` of
Eq. 51 against the true slips), the error of its Coulomb estimate against the true
coefficient, and the walking figures. Pure numpy, vectorized (``slipwalk bench --only loop``
times all of a walk's metrics on its log).

Columns read (per foot ``F`` in ``left``, ``right``; other columns are ignored):

* ``t`` (s, strictly increasing), ``fell`` (bool), ``base_position`` (n, 3) (m, world);
* ``F.stance`` (bool, the controller's stance set), ``F.true_contact`` (bool),
  ``F.sliding_speed`` (m/s, NaN read as not sliding), ``F.true_mu`` (1, NaN out of contact),
  ``F.true_normal_force`` (N), ``F.state`` (0 no_slip, 1 tends_to_slip, 2 slipping),
  ``F.mu_estimate`` (1, the predictor's :math:`\hat\mu_c`), ``F.patch`` (floor patch under
  the sole centre, -1 for the base floor).

A missing column, a wrong shape or length, an infinite value, a non-increasing ``t`` or a
state outside 0-2 raise :class:`~slipwalk.core.errors.LogFormatError` naming the column.

The definitions of every figure (ticks and times, stances, slip events, flags, recall, lead
time, precision, false alarms, the estimate's error, the lower bound, the walking figures):
``docs/metrics.md``, "Precise definitions". Undefined figures (a ratio without its
denominator, a median of nothing) are None, never NaN or 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.core.errors import LogFormatError
from slipwalk.core.feet import FOOT_NAMES
from slipwalk.metrics_config import MetricsConfig

__all__ = [
    "FOOT_COLUMNS",
    "ONE_FLOOR_SPREAD",
    "REQUIRED_COLUMNS",
    "TIME_TOLERANCE",
    "MetricsConfig",
    "MuError",
    "SlipEvent",
    "compute_metrics",
    "mask_runs",
    "walking_metrics",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IndexArray = npt.NDArray[np.intp]

FOOT_COLUMNS: tuple[str, ...] = (
    "stance",
    "true_contact",
    "sliding_speed",
    "true_mu",
    "true_normal_force",
    "state",
    "mu_estimate",
    "patch",
)
"""The per-foot columns read (``left.stance``, ...)."""

REQUIRED_COLUMNS: tuple[str, ...] = (
    "t",
    "fell",
    "base_position",
    *(f"{foot}.{name}" for foot in FOOT_NAMES for name in FOOT_COLUMNS),
)
"""Every column :func:`compute_metrics` reads."""

#: The largest spread of a stance's true mu that is still one floor (the log's float32 of one
#: body's coefficient does not move; a sole across two floors reads a mixture).
ONE_FLOOR_SPREAD = 1e-6
TIME_TOLERANCE = 1e-9
"""Tolerance (s) of the comparisons of durations and times, for the rounding of ``t``."""

_MAX_STATE = 2  # slipping (Eq. 51)


@dataclass(frozen=True)
class SlipEvent:
    """One slip event of one foot.

    Attributes:
        foot: ``"left"`` or ``"right"``.
        start_index: First tick of the event.
        end_index: One past its last tick.
        start_s: Log time of the first tick (s).
        end_s: Log time at which the last tick ends (s).
        duration_s: ``end_s - start_s`` (s).
        distance_m: Slip distance, sum of sliding speed times tick length (m).
        peak_speed_mps: Largest sliding speed (m/s).
        patch: Floor patch under the sole centre at the first tick (-1: base floor).
        stance_index: Index of the foot's stance interval, from 0 at the log start.
        predicted: A flag preceded it in its stance (see the module's definitions).
        lead_time_s: Time from the first such flag to the onset (s); None if not predicted.
    """

    foot: str
    start_index: int
    end_index: int
    start_s: float
    end_s: float
    duration_s: float
    distance_m: float
    peak_speed_mps: float
    patch: int
    stance_index: int
    predicted: bool
    lead_time_s: float | None

    def as_dict(self) -> dict[str, Any]:
        """The JSON-ready form (indices dropped, times in s)."""
        return {
            "foot": self.foot,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "duration_s": self.duration_s,
            "distance_m": self.distance_m,
            "peak_speed_mps": self.peak_speed_mps,
            "patch": self.patch,
            "stance_index": self.stance_index,
            "predicted": self.predicted,
            "lead_time_s": self.lead_time_s,
        }


@dataclass(frozen=True)
class MuError:
    """The Coulomb estimate at the end of a stance with a slip, against the true mu.

    Attributes:
        foot: ``"left"`` or ``"right"``.
        patch: The patch the slip started on.
        stance_index: Index of the foot's stance interval.
        time_s: Log time of the tick whose estimate is judged: the stance's last on the patch.
        estimate: ``mu_estimate`` at that tick (1).
        true_mu: Normal-force-weighted true mu of the stance on the patch (1).
        error: ``estimate - true_mu`` (1); > 0 overestimates the available friction.
        one_floor: The sole touched one floor only over those ticks (its true mu, one body's
            coefficient, never moved); False for a sole across a patch edge, whose true mu
            is a mixture that moves with the centre of pressure.
    """

    foot: str
    patch: int
    stance_index: int
    time_s: float
    estimate: float
    true_mu: float
    error: float
    one_floor: bool = True

    def as_dict(self) -> dict[str, Any]:
        """The JSON-ready form."""
        return {
            "foot": self.foot,
            "patch": self.patch,
            "stance_index": self.stance_index,
            "time_s": self.time_s,
            "estimate": self.estimate,
            "true_mu": self.true_mu,
            "error": self.error,
            "one_floor": self.one_floor,
        }


# --------------------------------------------------------------------------------------------
# Reading and checking the log
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Foot:
    stance: BoolArray
    true_contact: BoolArray
    sliding_speed: FloatArray
    true_mu: FloatArray
    true_normal_force: FloatArray
    state: npt.NDArray[np.int8]
    mu_estimate: FloatArray
    patch: npt.NDArray[np.int64]

    def head(self, n: int) -> _Foot:
        """The first ``n`` ticks."""
        return _Foot(
            self.stance[:n],
            self.true_contact[:n],
            self.sliding_speed[:n],
            self.true_mu[:n],
            self.true_normal_force[:n],
            self.state[:n],
            self.mu_estimate[:n],
            self.patch[:n],
        )


def _raw(log: Mapping[str, Any], name: str, source: str) -> npt.NDArray[Any]:
    if name not in log:
        raise LogFormatError(
            source,
            f"missing (the metrics read {', '.join(REQUIRED_COLUMNS)})",
            column=name,
        )
    try:
        arr = np.asarray(log[name])
    except (TypeError, ValueError) as exc:
        raise LogFormatError(source, f"not an array: {exc}", column=name) from None
    if arr.dtype.kind not in "biuf":
        raise LogFormatError(
            source, f"must hold numbers or booleans, got dtype {arr.dtype}", column=name
        )
    return arr


def _check_shape(arr: npt.NDArray[Any], name: str, shape: tuple[int, ...], source: str) -> None:
    if arr.shape != shape:
        raise LogFormatError(
            source,
            f"has shape {arr.shape}, expected {shape} (one row per tick of column 't')",
            column=name,
        )


def _first_bad(mask: npt.NDArray[np.bool_]) -> int:
    return int(np.flatnonzero(mask.reshape(mask.shape[0], -1).any(axis=1))[0])


def _float_column(
    log: Mapping[str, Any],
    name: str,
    shape: tuple[int, ...],
    source: str,
    *,
    allow_nan: bool = True,
) -> FloatArray:
    arr = _raw(log, name, source).astype(np.float64)
    _check_shape(arr, name, shape, source)
    bad = np.isinf(arr) if allow_nan else ~np.isfinite(arr)
    if bad.any():
        k = _first_bad(bad)
        what = "an infinite value" if allow_nan else "a value that is not finite"
        raise LogFormatError(source, f"{what} at tick {k}", column=name)
    return arr


def _bool_column(log: Mapping[str, Any], name: str, n: int, source: str) -> BoolArray:
    arr = _raw(log, name, source)
    _check_shape(arr, name, (n,), source)
    if arr.dtype.kind == "b":
        return arr.astype(np.bool_)
    bad = ~np.isin(arr, (0, 1))
    if bad.any():
        k = _first_bad(bad)
        raise LogFormatError(
            source, f"must be booleans (or 0/1), got {arr[k]!r} at tick {k}", column=name
        )
    return arr.astype(np.bool_)


def _int_column(
    log: Mapping[str, Any], name: str, n: int, source: str, lo: int, hi: int
) -> npt.NDArray[np.int64]:
    arr = _raw(log, name, source)
    _check_shape(arr, name, (n,), source)
    as_float = arr.astype(np.float64)
    bad = ~np.isfinite(as_float) | (as_float != np.round(as_float)) | (as_float < lo)
    bad |= as_float > hi
    if bad.any():
        k = _first_bad(bad)
        raise LogFormatError(
            source,
            f"must be integers from {lo} to {hi}, got {arr[k]!r} at tick {k}",
            column=name,
        )
    return as_float.astype(np.int64)


def _read_time(log: Mapping[str, Any], source: str) -> FloatArray:
    t = _raw(log, "t", source).astype(np.float64)
    if t.ndim != 1 or t.size == 0:
        raise LogFormatError(
            source, f"must be a non-empty 1-D array, got shape {t.shape}", column="t"
        )
    if not np.all(np.isfinite(t)):
        raise LogFormatError(
            source, f"not finite at tick {_first_bad(~np.isfinite(t))}", column="t"
        )
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        k = int(np.flatnonzero(steps <= 0.0)[0]) + 1
        raise LogFormatError(
            source,
            f"must increase strictly, but t[{k}] = {t[k]!r} after t[{k - 1}] = {t[k - 1]!r}",
            column="t",
        )
    return t


def _tick_lengths(t: FloatArray) -> FloatArray:
    """Δt_k = t[k+1] - t[k], the last tick as long as the one before it (0 for one tick)."""
    if t.size < 2:
        return np.zeros_like(t)
    dt = np.diff(t)
    return np.concatenate((dt, dt[-1:]))


def _read_foot(log: Mapping[str, Any], foot: str, n: int, source: str) -> _Foot:
    p = foot + "."
    return _Foot(
        stance=_bool_column(log, p + "stance", n, source),
        true_contact=_bool_column(log, p + "true_contact", n, source),
        sliding_speed=_float_column(log, p + "sliding_speed", (n,), source),
        true_mu=_float_column(log, p + "true_mu", (n,), source),
        true_normal_force=_float_column(log, p + "true_normal_force", (n,), source),
        state=_int_column(log, p + "state", n, source, 0, _MAX_STATE).astype(np.int8),
        mu_estimate=_float_column(log, p + "mu_estimate", (n,), source),
        patch=_int_column(log, p + "patch", n, source, -1, np.iinfo(np.int32).max),
    )


def _unit_direction(path_direction: Sequence[float]) -> FloatArray:
    u = np.asarray(path_direction, dtype=np.float64)
    if u.shape != (2,) or not np.all(np.isfinite(u)) or float(np.hypot(u[0], u[1])) == 0.0:
        raise ValueError(
            f"path_direction = {list(np.ravel(u))}: must be two finite numbers (x, y), not both "
            "zero: the direction of the path in the floor plane (normalized before use)"
        )
    return u / float(np.hypot(u[0], u[1]))


def _check_goal(goal_distance: float | None) -> None:
    if goal_distance is not None and not (math.isfinite(goal_distance) and goal_distance > 0.0):
        raise ValueError(
            f"goal_distance = {goal_distance!r}: must be None (no goal) or a finite number > 0, "
            "in m along the path direction"
        )


# --------------------------------------------------------------------------------------------
# Runs of ticks
# --------------------------------------------------------------------------------------------


def mask_runs(mask: BoolArray) -> tuple[IndexArray, IndexArray]:
    """Maximal runs of true ticks, as (starts, one-past-ends) index arrays."""
    padded = np.concatenate(([False], mask, [False]))
    change = np.flatnonzero(padded[1:] != padded[:-1])
    return change[0::2].astype(np.intp), change[1::2].astype(np.intp)


def _in_runs(n: int, starts: IndexArray, ends: IndexArray) -> BoolArray:
    marks = np.zeros(n + 1, dtype=np.int64)
    np.add.at(marks, starts, 1)
    np.add.at(marks, ends, -1)
    return np.cumsum(marks[:-1]) > 0


# --------------------------------------------------------------------------------------------
# One foot
# --------------------------------------------------------------------------------------------


@dataclass
class _Tally:
    """What one foot (or both, pooled) contributes to the figures."""

    events: list[SlipEvent] = field(default_factory=list)
    steps: int = 0
    stance_time_s: float = 0.0
    flagged_time_s: float = 0.0
    flag_runs: int = 0
    true_flag_runs: int = 0
    mu_errors: list[MuError] = field(default_factory=list)
    lower_bound: dict[int, tuple[int, int]] = field(default_factory=dict)  # patch: (ok, all)


def _analyse_foot(
    name: str, t: FloatArray, dt: FloatArray, foot: _Foot, config: MetricsConfig
) -> _Tally:
    n = t.size
    t_end = t + dt
    stance = foot.stance
    stance_starts, stance_ends = mask_runs(stance)
    first_of_stance = np.zeros(n, dtype=np.int64)
    first_of_stance[stance_starts] = 1
    stance_id = np.where(stance, np.cumsum(first_of_stance) - 1, -1)

    # Slip events.
    speed = np.nan_to_num(foot.sliding_speed, nan=0.0)
    sliding = stance & (speed > config.slip_speed)
    a, b = mask_runs(sliding)
    if a.size:
        keep = t_end[b - 1] - t[a] >= config.slip_min_duration - TIME_TOLERANCE
        a, b = a[keep], b[keep]
    m = a.size
    speed_in_events = np.where(_in_runs(n, a, b), speed, 0.0)
    distance_cum = np.concatenate(([0.0], np.cumsum(speed_in_events * dt)))
    peaks = np.maximum.reduceat(speed_in_events, a) if m else np.zeros(0)
    event_stance = stance_id[a]

    # Flags and recall: the first flag at or after the window start, per event.
    flag = stance & (foot.state >= 1)
    flag_index = np.where(flag, np.arange(n), n)
    next_flag = np.concatenate((np.minimum.accumulate(flag_index[::-1])[::-1], [n]))
    window_start = stance_starts[event_stance] if m else np.zeros(0, dtype=np.intp)
    if m > 1:
        same_stance = event_stance[1:] == event_stance[:-1]
        window_start[1:] = np.where(same_stance, b[:-1], window_start[1:])
    first_flag = next_flag[window_start]
    predicted = first_flag <= a
    lead = t[a] - t[np.minimum(first_flag, max(n - 1, 0))]

    events = [
        SlipEvent(
            foot=name,
            start_index=int(a[i]),
            end_index=int(b[i]),
            start_s=float(t[a[i]]),
            end_s=float(t_end[b[i] - 1]),
            duration_s=float(t_end[b[i] - 1] - t[a[i]]),
            distance_m=float(distance_cum[b[i]] - distance_cum[a[i]]),
            peak_speed_mps=float(peaks[i]),
            patch=int(foot.patch[a[i]]),
            stance_index=int(event_stance[i]),
            predicted=bool(predicted[i]),
            lead_time_s=float(lead[i]) if predicted[i] else None,
        )
        for i in range(m)
    ]

    # Precision: the first event that ends after the run starts decides (events are ordered).
    fa, fb = mask_runs(flag)
    if m and fa.size:
        nxt = np.searchsorted(b, fa, side="right")
        has = nxt < m
        nxt = np.minimum(nxt, m - 1)
        true_run = (
            has
            & (event_stance[nxt] == stance_id[fa])
            & (t[a[nxt]] <= t_end[fb - 1] + config.precision_window + TIME_TOLERANCE)
        )
        true_runs = int(np.count_nonzero(true_run))
    else:
        true_runs = 0

    return _Tally(
        events=events,
        steps=int(stance_starts.size),
        stance_time_s=float(np.sum(dt[stance])),
        flagged_time_s=float(np.sum(dt[flag])),
        flag_runs=int(fa.size),
        true_flag_runs=true_runs,
        mu_errors=_mu_errors(name, t, foot, events, stance_starts, stance_ends),
        lower_bound=_lower_bound(foot, events, config),
    )


def _mu_errors(
    name: str,
    t: FloatArray,
    foot: _Foot,
    events: list[SlipEvent],
    stance_starts: IndexArray,
    stance_ends: IndexArray,
) -> list[MuError]:
    out: list[MuError] = []
    for sid, patch in sorted({(e.stance_index, e.patch) for e in events}):
        lo, hi = int(stance_starts[sid]), int(stance_ends[sid])
        on_patch = foot.patch[lo:hi] == patch
        estimate = foot.mu_estimate[lo:hi]
        candidates = np.flatnonzero(on_patch & np.isfinite(estimate))
        mu = foot.true_mu[lo:hi]
        weight = foot.true_normal_force[lo:hi]
        used = on_patch & foot.true_contact[lo:hi] & np.isfinite(mu) & np.isfinite(weight)
        used &= weight > 0.0
        if candidates.size == 0 or not used.any():
            continue
        k = int(candidates[-1])
        reference = float(np.sum(mu[used] * weight[used]) / np.sum(weight[used]))
        value = float(estimate[k])
        spread = float(np.max(mu[used]) - np.min(mu[used]))
        out.append(
            MuError(
                foot=name,
                patch=patch,
                stance_index=sid,
                time_s=float(t[lo + k]),
                estimate=value,
                true_mu=reference,
                error=value - reference,
                one_floor=spread <= ONE_FLOOR_SPREAD,
            )
        )
    return out


def _lower_bound(
    foot: _Foot, events: list[SlipEvent], config: MetricsConfig
) -> dict[int, tuple[int, int]]:
    slipped = np.array(sorted({e.patch for e in events}), dtype=np.int64)
    used = foot.stance & foot.true_contact & np.isfinite(foot.true_mu)
    used &= np.isfinite(foot.mu_estimate) & ~np.isin(foot.patch, slipped)
    ok = foot.mu_estimate[used] <= foot.true_mu[used] + config.lower_bound_tolerance
    patches, inverse = np.unique(foot.patch[used], return_inverse=True)
    totals = np.bincount(inverse, minlength=patches.size)
    oks = np.bincount(inverse, weights=ok.astype(np.float64), minlength=patches.size)
    return {int(p): (round(float(k)), int(c)) for p, k, c in zip(patches, oks, totals, strict=True)}


def _pool(tallies: Sequence[_Tally]) -> _Tally:
    pooled = _Tally()
    for tally in tallies:
        pooled.events.extend(tally.events)
        pooled.steps += tally.steps
        pooled.stance_time_s += tally.stance_time_s
        pooled.flagged_time_s += tally.flagged_time_s
        pooled.flag_runs += tally.flag_runs
        pooled.true_flag_runs += tally.true_flag_runs
        pooled.mu_errors.extend(tally.mu_errors)
        for patch, (ok, total) in tally.lower_bound.items():
            ok0, total0 = pooled.lower_bound.get(patch, (0, 0))
            pooled.lower_bound[patch] = (ok0 + ok, total0 + total)
    order = {foot: i for i, foot in enumerate(FOOT_NAMES)}
    pooled.events.sort(key=lambda e: (e.start_index, order.get(e.foot, len(order))))
    pooled.mu_errors.sort(key=lambda e: (e.time_s, order.get(e.foot, len(order))))
    return pooled


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------


def _ratio(numerator: float, denominator: float) -> float | None:
    return float(numerator / denominator) if denominator > 0 else None


def _figures(tally: _Tally) -> dict[str, Any]:
    events = tally.events
    predicted = [e for e in events if e.predicted]
    lead_times = [float(e.lead_time_s) for e in predicted if e.lead_time_s is not None]
    false_alarms = tally.flag_runs - tally.true_flag_runs
    errors = np.array([e.error for e in tally.mu_errors], dtype=np.float64)
    on_patches = np.array([e.error for e in tally.mu_errors if e.patch >= 0], dtype=np.float64)
    one_floor = np.array(
        [e.error for e in tally.mu_errors if e.patch >= 0 and e.one_floor], dtype=np.float64
    )
    by_patch: dict[int, list[float]] = {}
    for e in tally.mu_errors:
        by_patch.setdefault(e.patch, []).append(abs(e.error))
    lb_ok = sum(ok for ok, _ in tally.lower_bound.values())
    lb_all = sum(total for _, total in tally.lower_bound.values())
    return {
        "slip_events": len(events),
        "slip_time_s": float(sum(e.duration_s for e in events)),
        "slip_distance_m": float(sum(e.distance_m for e in events)),
        "peak_slip_speed_mps": max((e.peak_speed_mps for e in events), default=None),
        "predicted_events": len(predicted),
        "recall": _ratio(len(predicted), len(events)),
        "lead_time_s_median": float(np.median(lead_times)) if lead_times else None,
        "lead_times_s": lead_times,
        "flag_runs": tally.flag_runs,
        "true_flag_runs": tally.true_flag_runs,
        "precision": _ratio(tally.true_flag_runs, tally.flag_runs),
        "false_alarms": false_alarms,
        "steps": tally.steps,
        "false_alarms_per_step": _ratio(false_alarms, tally.steps),
        "stance_time_s": tally.stance_time_s,
        "flagged_time_s": tally.flagged_time_s,
        "controller_utilization": _ratio(tally.flagged_time_s, tally.stance_time_s),
        "mu_error_count": int(errors.size),
        "mu_error_mae": float(np.mean(np.abs(errors))) if errors.size else None,
        "mu_error_mean": float(np.mean(errors)) if errors.size else None,
        "mu_error_mae_patches": (float(np.mean(np.abs(on_patches))) if on_patches.size else None),
        "mu_error_mae_patches_one_floor": (
            float(np.mean(np.abs(one_floor))) if one_floor.size else None
        ),
        "mu_error_patch_stances_mixed": int(on_patches.size - one_floor.size),
        "mu_error_by_patch": {str(p): float(np.mean(v)) for p, v in sorted(by_patch.items())},
        "lower_bound_samples": lb_all,
        "lower_bound_ok_share": _ratio(lb_ok, lb_all),
        "lower_bound_ok_share_by_patch": {
            str(p): ok / total for p, (ok, total) in sorted(tally.lower_bound.items()) if total
        },
    }


def _walking(
    t: FloatArray,
    base_position: FloatArray,
    fell: BoolArray,
    direction: FloatArray,
    goal_distance: float | None,
) -> dict[str, Any]:
    falls = np.flatnonzero(fell)
    end = int(falls[0]) if falls.size else t.size - 1
    along = (base_position[: end + 1, :2] - base_position[0, :2]) @ direction
    duration = float(t[end] - t[0])
    time_to_goal: float | None = None
    if goal_distance is not None:
        reached = np.flatnonzero(along >= goal_distance)
        if reached.size:
            time_to_goal = float(t[reached[0]] - t[0])
    distance = float(along[-1])
    return {
        "fell": bool(falls.size),
        "fall_time_s": float(t[end]) if falls.size else None,
        "distance_m": distance,
        "duration_s": duration,
        "mean_speed_mps": _ratio(distance, duration),
        "goal_distance_m": goal_distance,
        "time_to_goal_s": time_to_goal,
    }


def walking_metrics(
    t: npt.ArrayLike,
    base_position: npt.ArrayLike,
    fell: npt.ArrayLike,
    *,
    path_direction: Sequence[float] = (1.0, 0.0),
    goal_distance: float | None = None,
) -> dict[str, Any]:
    """The walking figures: fall, distance along the path, duration, speed, time to the goal.

    Args:
        t: Tick times (s), strictly increasing.
        base_position: True base position per tick, (n, 3), world (m).
        fell: True fall flag per tick.
        path_direction: Direction (x, y) of the path in the floor plane; normalized.
        goal_distance: Distance along the path of the goal (m, > 0), or None.

    Returns:
        ``fell``, ``fall_time_s``, ``distance_m``, ``duration_s``, ``mean_speed_mps``,
        ``goal_distance_m``, ``time_to_goal_s`` (see the module's definitions).

    Raises:
        LogFormatError: a bad array (the message names it).
        ValueError: a bad ``path_direction`` or ``goal_distance``.
    """
    source = "walking_metrics"
    direction = _unit_direction(path_direction)
    _check_goal(goal_distance)
    log = {"t": t, "base_position": base_position, "fell": fell}
    times = _read_time(log, source)
    n = times.size
    base = _float_column(log, "base_position", (n, 3), source, allow_nan=False)
    return _walking(times, base, _bool_column(log, "fell", n, source), direction, goal_distance)


def compute_metrics(
    log: Mapping[str, Any],
    config: MetricsConfig | None = None,
    *,
    path_direction: Sequence[float] = (1.0, 0.0),
    goal_distance: float | None = None,
    source: str = "<walk log>",
) -> dict[str, Any]:
    """Every metric of a walk log, as a flat JSON-ready dict (see the module's definitions).

    Args:
        log: Column name to array, one row per control tick (see :data:`REQUIRED_COLUMNS`;
            other columns are ignored).
        config: Thresholds (section ``[metrics]``); the defaults if None.
        path_direction: Direction (x, y) of the path in the floor plane along which
            ``distance_m`` is measured; normalized before use.
        goal_distance: Distance along the path of the goal (m, > 0) for ``time_to_goal_s``,
            or None for no goal.
        source: Name of the log in error messages (its file, for a log read from disk).

    Returns:
        Counts (int), figures in SI units (float), ``fell`` (bool), None where undefined,
        never NaN; ``lead_times_s`` a list; ``mu_error_by_patch`` and
        ``lower_bound_ok_share_by_patch`` dicts keyed by the patch index as a string;
        ``left`` and ``right`` the per-foot figures; ``events`` and ``mu_errors`` one dict
        per slip event and per judged estimate, in time order.

    Raises:
        LogFormatError: a missing column, a wrong shape or length, a bad value (the message
            names the column and the tick).
        ValueError: a bad ``path_direction`` or ``goal_distance``.
    """
    config = MetricsConfig() if config is None else config
    direction = _unit_direction(path_direction)
    _check_goal(goal_distance)
    t = _read_time(log, source)
    n = t.size
    fell = _bool_column(log, "fell", n, source)
    base = _float_column(log, "base_position", (n, 3), source, allow_nan=False)
    feet = {foot: _read_foot(log, foot, n, source) for foot in FOOT_NAMES}

    falls = np.flatnonzero(fell)
    n_walk = int(falls[0]) if falls.size else n
    t_walk = t[:n_walk]
    dt_walk = _tick_lengths(t)[:n_walk]
    tallies = {
        foot: _analyse_foot(foot, t_walk, dt_walk, data.head(n_walk), config)
        for foot, data in feet.items()
    }
    pooled = _pool(list(tallies.values()))
    return {
        "samples": n,
        "samples_analysed": n_walk,
        **_walking(t, base, fell, direction, goal_distance),
        **_figures(pooled),
        **{foot: _figures(tally) for foot, tally in tallies.items()},
        "events": [e.as_dict() for e in pooled.events],
        "mu_errors": [e.as_dict() for e in pooled.mu_errors],
    }
