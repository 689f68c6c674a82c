r"""The time figures shared by walk and estimate reports: the paper's Figs. 9, 10 and 11.

:class:`Series` holds one foot's samples; :func:`time_figures` draws, for each estimator axis,
Fig. 9 (the estimates), Fig. 10 (the tangential force against the bands of Eq. 51, the foot
acceleration against :math:`\pm T_r`, the predicted, detected and true slip) and Fig. 11
(Fig. 10 on a window around the first true slip, or the middle of the log).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.report.common import BoolArray, FigureFile, FloatArray, Report

__all__ = ["Series", "axis_names", "first_true", "time_figures", "zoom_window"]


def axis_names(axes_setting: str, n_axes: int) -> tuple[str, ...]:
    """The estimator's axis names (``norm`` or ``x, y``) for ``n_axes`` logged axes."""
    names: tuple[str, ...] = ("norm",) if axes_setting == "norm" else ("x", "y")
    if len(names) != n_axes:
        names = tuple(f"axis{i}" for i in range(n_axes))
    return names


def _tangential(
    axis: str, fx: FloatArray, fy: FloatArray, fz: FloatArray, coefficient: bool, thr: float
) -> tuple[FloatArray, str]:
    """What the predictor compares with the bands (Eq. 51) for one axis, and its label."""
    if axis == "y":
        ft, name = np.abs(fy), "|F_t,y|"
    elif axis == "x":
        ft, name = np.abs(fx), "|F_t,x|"
    else:
        ft, name = np.hypot(fx, fy), "|F_t| = |(F_x, F_y)|"
    if not coefficient:
        return ft, f"{name} (N), ankle F/T"
    ratio = np.full_like(ft, np.nan)
    loaded = np.isfinite(fz) & (fz >= thr)
    ratio[loaded] = ft[loaded] / fz[loaded]
    return ratio, f"{name} / F_N (F_N >= {thr:g} N)"


def _accelerations(ax: FloatArray, ay: FloatArray, axis: str) -> dict[str, FloatArray]:
    """The foot accelerations (m/s^2, bias removed) drawn against Tr."""
    out = {"a_x - bias (m/s^2)": ax, "a_y - bias (m/s^2)": ay}
    if axis not in ("x", "y"):
        out["|a_xy - bias|: detector input (m/s^2)"] = np.hypot(ax, ay)
    return out


def zoom_window(t: FloatArray, first_slip: float | None, zoom_s: float) -> tuple[float, float]:
    """Fig. 11's window (s): ``zoom_s`` long, centred on the first slip (else the middle),
    moved inside the log.
    """
    if t.size == 0:
        return (0.0, 1.0)
    t0, t1 = float(t[0]), float(t[-1])
    centre = first_slip if first_slip is not None else 0.5 * (t0 + t1)
    half = 0.5 * zoom_s
    lo, hi = centre - half, centre + half
    if lo < t0:
        lo, hi = t0, min(t1, t0 + zoom_s)
    if hi > t1:
        lo, hi = max(t0, t1 - zoom_s), t1
    return (lo, hi)


def first_true(t: FloatArray, mask: BoolArray | None) -> float | None:
    """Time (s) of the first sample where ``mask`` holds, or None."""
    if mask is None or not np.any(mask):
        return None
    return float(t[int(np.argmax(mask))])


@dataclass
class Series:
    """The time series of one foot for Figs. 9-11."""

    foot: str
    t: FloatArray
    axes: tuple[str, ...]
    estimates: dict[str, FloatArray]  # "s", "st", "c", "suf": shape (n, n_axes)
    contact: BoolArray
    contact_label: str
    state: dict[str, npt.NDArray[np.int64]]  # per axis
    state_label: str
    detected: BoolArray
    fx: FloatArray | None
    fy: FloatArray | None
    fz: FloatArray | None
    ax: FloatArray | None
    ay: FloatArray | None
    true_slip: BoolArray | None
    true_slip_label: str
    first_slip: float | None
    source: str


def time_figures(
    out: Path,
    report: Report,
    series: Series,
    *,
    unit: str,
    coefficient: bool,
    contact_threshold: float,
    accel_threshold: float,
    zoom_s: float,
    fall_time_s: float | None,
    missing_note: str,
) -> None:
    """Draw Figs. 9, 10 and 11 of every axis of ``series`` into ``out``; add them to ``report``.

    Args:
        out: The report folder.
        report: Receives the figures.
        series: One foot's samples.
        unit: ``"N"`` (force domain) or ``"1"`` (coefficient domain).
        coefficient: Divide the tangential force by the normal force (coefficient domain).
        contact_threshold: Normal force (N) below which the ratio is not drawn.
        accel_threshold: Tr (m/s^2).
        zoom_s: Length of Fig. 11's window (s).
        fall_time_s: Time of the fall (s), or None.
        missing_note: Text of a panel whose data is missing.
    """
    from slipwalk.report.figures import plot_estimates, plot_prediction

    s = series
    sym = "F" if unit == "N" else "mu"
    tag = f"{s.foot}_" if s.foot else ""
    who = f"{s.foot} foot, " if s.foot else ""
    window = zoom_window(s.t, s.first_slip, zoom_s)
    for i, axis in enumerate(s.axes):
        est = {k: v[:, i] for k, v in s.estimates.items()}
        p = plot_estimates(
            out / f"fig9_{tag}{axis}.png",
            s.t,
            est,
            s.contact,
            unit=unit,
            title=f"Fig. 9: friction estimates, {who}axis {axis}",
            contact_label=s.contact_label,
            fall_time_s=fall_time_s,
        )
        report.figures.append(
            FigureFile(
                p,
                "estimates",
                f"Paper Fig. 9 ({who}axis {axis}): {sym}_s and {sym}_st (top), {sym}_c and "
                f"{sym}_suf (bottom) over time in {unit}, from {s.source}; {s.contact_label} "
                "shaded blue, swing grey (the estimates hold, Eq. 52).",
            )
        )
        tangential = None
        label = ""
        if s.fx is not None and s.fy is not None and s.fz is not None:
            tangential, label = _tangential(axis, s.fx, s.fy, s.fz, coefficient, contact_threshold)
        accel = None
        if s.ax is not None and s.ay is not None:
            accel = _accelerations(s.ax, s.ay, axis)
        common: dict[str, Any] = {
            "tangential": tangential,
            "tangential_label": label,
            "f_c": est["c"],
            "f_suf": est["suf"],
            "unit": unit,
            "accel": accel,
            "accel_threshold": accel_threshold,
            "state": s.state[axis],
            "detected": s.detected,
            "true_slip": s.true_slip,
            "true_slip_label": s.true_slip_label,
            "contact": s.contact,
            "fall_time_s": fall_time_s,
            "missing_note": missing_note,
        }
        where = (
            f"first true slip at t = {s.first_slip:.3f} s"
            if s.first_slip is not None
            else "no true slip: the middle of the log"
        )
        for name, kind_title, win in (
            ("fig10", "Fig. 10: slip prediction", None),
            ("fig11", "Fig. 11: zoom", window),
        ):
            title = f"{kind_title}, {who}axis {axis}"
            if win is not None:
                title += f", t = {win[0]:.2f} to {win[1]:.2f} s ({where})"
            p = plot_prediction(
                out / f"{name}_{tag}{axis}.png", s.t, title=title, window=win, **common
            )
            caption = (
                f"Paper Fig. {name[3:]} ({who}axis {axis}"
                + (f", window {win[0]:.2f}-{win[1]:.2f} s around the {where}" if win else "")
                + f"): (a) {label or 'tangential force'} against {sym}_c and {sym}_suf; (b) the "
                f"foot acceleration with the bias removed against +-Tr = {accel_threshold:g} "
                f"m/s^2; (c) {s.state_label}, the detected slip (Step 3) and "
                f"{s.true_slip_label if s.true_slip is not None else 'no ground truth of slip'}."
                f" From {s.source}."
            )
            report.figures.append(FigureFile(p, "prediction", caption))
