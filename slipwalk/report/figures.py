r"""The figures of ``slipwalk report`` (matplotlib, headless Agg backend).

Each function draws one figure from plain arrays and saves it as a PNG of a fixed size
(:data:`FIGURE_SIZES_PX`: ``figsize`` times :data:`DPI`, no tight bounding box), written to a
temporary file and renamed, so an interrupted report never leaves a half-written image.

* :func:`plot_estimates`: the paper's Fig. 9 (Hashlamon et al. 2015, section 6.1): the
  estimates :math:`\hat F_s, \hat F_{st}` and :math:`\hat F_c, F_{suf}` of one axis over
  time (Eqs. 52-62), contact and swing shaded;
* :func:`plot_prediction`: the paper's Figs. 10 and 11 (section 6.2): the tangential force
  against the bands of Eq. 51, the foot acceleration against :math:`\pm T_r`, and the
  predicted state, detected slip and true slip on one time axis (Fig. 11 is the same figure
  on a window, ``window``);
* :func:`plot_friction`: the Coulomb estimate against the true coefficient under each foot,
  with the floor patches under the foot;
* :func:`plot_top_view`: the floor's patches, the base and CoM paths, the footprints and the
  fall, seen from above;
* :func:`plot_course_bars`: mu_crit and the figures per mode and mu of a course.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.colors import Colormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.transforms import Affine2D

from slipwalk.plots import MODE_COLOURS

__all__ = [
    "DPI",
    "FIGURE_SIZES_PX",
    "STATE_COLOURS",
    "STATE_NAMES",
    "Footprint",
    "PatchRect",
    "contiguous_runs",
    "figure_of_kind",
    "plot_course_bars",
    "plot_estimates",
    "plot_friction",
    "plot_prediction",
    "plot_top_view",
    "save_figure",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

DPI = 100
"""Resolution of every PNG (dots per inch of ``figsize``)."""

_FIGSIZE_IN: dict[str, tuple[float, float]] = {
    "estimates": (11.0, 6.5),
    "prediction": (11.0, 8.5),
    "friction": (11.0, 6.5),
    "top_view": (12.0, 6.0),
    "course_bars": (12.0, 8.0),
    "sweep_key": (12.0, 4.0),
    "tune_history": (12.0, 7.5),
}

FIGURE_SIZES_PX: dict[str, tuple[int, int]] = {
    **{kind: (round(w * DPI), round(h * DPI)) for kind, (w, h) in _FIGSIZE_IN.items()},
    "course": (1100, 440),  # slipwalk.plots.plot_course: 10 x 4 in at 110 dpi
    "pareto": (700, 500),  # slipwalk.tune.pareto_figure: 7 x 5 in at DPI
}
"""(width, height) in pixels of each kind of figure; ``course`` is :func:`plot_course`'s."""

STATE_NAMES = ("no_slip", "tends_to_slip", "slipping")
"""The predictor's states (Eq. 51), by value."""

STATE_COLOURS = ("#2ca02c", "#ff7f0e", "#d62728")
"""Colour of each predictor state."""

_TOP_VIEW_ASPECT = 2.3  # x span over y span that fills the top view's axes
_CONTACT_COLOUR = "#1f77b4"
_SWING_COLOUR = "#bbbbbb"
_TRUE_SLIP_COLOUR = "#9467bd"
_DETECTED_COLOUR = "#ff7f0e"


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Save ``fig`` as a PNG at :data:`DPI` atomically (temporary file, then rename); close it.

    The PNG carries no software tag (no URL inside the image).
    """
    target = Path(path)
    tmp = target.with_name(f".{target.stem}.tmp-{os.getpid()}.png")
    try:
        fig.savefig(tmp, dpi=DPI, format="png", metadata={"Software": None})
        os.replace(tmp, target)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return target


def figure_of_kind(kind: str, nrows: int, ncols: int = 1, **kwargs: Any) -> tuple[Figure, Any]:
    """A figure of the size of ``kind`` with a grid of axes (always 2-D)."""
    fig, axes = plt.subplots(
        nrows, ncols, figsize=_FIGSIZE_IN[kind], layout="constrained", squeeze=False, **kwargs
    )
    return fig, axes


def contiguous_runs(mask: npt.ArrayLike) -> list[tuple[int, int]]:
    """The maximal runs ``[i, j)`` of True in a 1-D boolean array."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return []
    d = np.diff(np.concatenate(([0], m.astype(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True)]


def _shade(
    ax: Axes,
    t: FloatArray,
    mask: BoolArray,
    colour: str,
    label: str,
    *,
    alpha: float = 0.12,
    y: tuple[float, float] = (0.0, 1.0),
) -> None:
    """Shade the time spans where ``mask`` holds (a step per sample: each tick to the next)."""
    if t.size == 0:
        return
    ax.fill_between(
        t,
        y[0],
        y[1],
        where=cast(Any, mask),
        step="post",
        transform=ax.get_xaxis_transform(),
        color=colour,
        alpha=alpha,
        linewidth=0,
        label=label,
    )


def _phases(ax: Axes, t: FloatArray, contact: BoolArray, contact_label: str) -> None:
    """Shade contact (blue) and swing (grey)."""
    _shade(ax, t, contact, _CONTACT_COLOUR, contact_label, alpha=0.10)
    _shade(ax, t, ~contact, _SWING_COLOUR, "swing (no contact)", alpha=0.18)


def _fall_line(ax: Axes, fall_time_s: float | None, label: bool) -> None:
    """A vertical dashed line at the fall (s), if any."""
    if fall_time_s is not None and math.isfinite(fall_time_s):
        ax.axvline(
            fall_time_s, color="k", linestyle="--", linewidth=1.2, label="fall" if label else None
        )


def _window(t: FloatArray, window: tuple[float, float] | None) -> slice:
    """The samples of ``t`` within ``window`` (s), one more on each side."""
    if window is None or t.size == 0:
        return slice(0, t.size)
    i0 = int(np.searchsorted(t, window[0], side="left"))
    i1 = int(np.searchsorted(t, window[1], side="right"))
    return slice(max(0, i0 - 1), min(t.size, i1 + 1))


def plot_estimates(
    path: str | Path,
    t: FloatArray,
    estimates: Mapping[str, FloatArray],
    contact: BoolArray,
    *,
    unit: str,
    title: str,
    contact_label: str = "contact (predictor, Step 2)",
    fall_time_s: float | None = None,
) -> Path:
    r"""The paper's Fig. 9 for one foot and axis: the friction estimates over time.

    Args:
        path: PNG to write.
        t: Time of each sample (s).
        estimates: ``"s", "st", "c", "suf"``: :math:`\hat F_s, \hat F_{st}, \hat F_c, F_{suf}`
            per sample, in ``unit``.
        contact: The predictor's contact per sample (shaded; the rest is swing, Eq. 52).
        unit: ``"N"`` (force domain) or ``"1"`` (coefficient domain).
        title: Figure title.
        contact_label: Legend text of the contact shading.
        fall_time_s: Time of the fall (s), drawn as a vertical line, or None.
    """
    sym = "F" if unit == "N" else "mu"
    fig, axes = figure_of_kind("estimates", 2, sharex=True)
    top, bottom = axes[0, 0], axes[1, 0]
    top.plot(t, estimates["s"], color="#1f77b4", label=f"{sym}_s: static estimate (Eq. 54)")
    top.plot(t, estimates["st"], color="#8c564b", label=f"{sym}_st: Stribeck term (Eq. 60)")
    bottom.plot(t, estimates["c"], color="#d62728", label=f"{sym}_c: Coulomb estimate (Eqs. 55-58)")
    bottom.plot(
        t,
        estimates["suf"],
        color="#2ca02c",
        linestyle="--",
        label=f"{sym}_suf = {sym}_c - margin (Eq. 57)",
    )
    for i, ax in enumerate((top, bottom)):
        _phases(ax, t, contact, contact_label)
        _fall_line(ax, fall_time_s, label=True)
        ax.set_ylabel(f"estimate ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
        ax.set_title(
            (
                "(a) static friction and Stribeck term",
                "(b) Coulomb friction and sufficient friction",
            )[i],
            fontsize=10,
            loc="left",
        )
    bottom.set_xlabel("time t (s)")
    if t.size:
        bottom.set_xlim(float(t[0]), float(t[-1]))
    fig.suptitle(title)
    return save_figure(fig, path)


def plot_prediction(
    path: str | Path,
    t: FloatArray,
    *,
    tangential: FloatArray | None,
    tangential_label: str,
    f_c: FloatArray,
    f_suf: FloatArray,
    unit: str,
    accel: Mapping[str, FloatArray] | None,
    accel_threshold: float,
    state: npt.NDArray[np.integer[Any]],
    detected: BoolArray,
    true_slip: BoolArray | None,
    true_slip_label: str,
    contact: BoolArray,
    title: str,
    window: tuple[float, float] | None = None,
    fall_time_s: float | None = None,
    missing_note: str = "",
) -> Path:
    r"""The paper's Fig. 10 (or, with ``window``, its zoom Fig. 11) for one foot and axis.

    Panels on one time axis: (a) the tangential force against :math:`\hat F_c` and
    :math:`F_{suf}` (Eq. 51: below :math:`F_{suf}` no slip, between them tends to slip, above
    :math:`\hat F_c` slipping); (b) the foot acceleration (bias removed) against
    :math:`\pm T_r` (section 4.1); (c) the predicted state, the detected slip (Step 3) and
    the true slip.

    Args:
        path: PNG to write.
        t: Time of each sample (s).
        tangential: The tangential force the predictor compares, in ``unit`` (NaN where not
            defined), or None if not available (``missing_note`` says why).
        tangential_label: Legend text of ``tangential``.
        f_c, f_suf: :math:`\hat F_c` and :math:`F_{suf}` per sample, in ``unit``.
        unit: ``"N"`` or ``"1"``.
        accel: Named foot accelerations (m/s^2) per sample, or None if not available.
        accel_threshold: :math:`T_r` (m/s^2).
        state: Predicted state per sample (0 no_slip, 1 tends_to_slip, 2 slipping).
        detected: The detector fired (Step 3), per sample.
        true_slip: Ground truth slip per sample, or None if unknown.
        true_slip_label: Legend text of the true slip (its definition).
        contact: Contact per sample (shaded).
        title: Figure title.
        window: (start, end) of the zoom (s), or None for the whole log.
        fall_time_s: Time of the fall (s), or None.
        missing_note: Text drawn in a panel whose data is missing.
    """
    w = _window(t, window)
    tw = t[w]
    cw = contact[w]
    fig, axes = figure_of_kind("prediction", 3, sharex=True)
    ax_f, ax_a, ax_s = axes[0, 0], axes[1, 0], axes[2, 0]
    sym = "F" if unit == "N" else "mu"

    # (a) tangential force and the bands of Eq. 51.
    fc, fs = f_c[w], f_suf[w]
    if tw.size:
        top = np.nanmax(np.concatenate((fc, fs, [0.0])))
        if tangential is not None and np.any(np.isfinite(tangential[w])):
            top = max(top, float(np.nanpercentile(tangential[w], 99.5)))
        top = 1.15 * top if top > 0 else 1.0
        ax_f.fill_between(
            tw,
            0.0,
            fs,
            step="post",
            color=STATE_COLOURS[0],
            alpha=0.10,
            label="no slip band (below suf)",
        )
        ax_f.fill_between(
            tw,
            fs,
            fc,
            step="post",
            color=STATE_COLOURS[1],
            alpha=0.25,
            label="tends-to-slip band (suf to c)",
        )
        ax_f.fill_between(
            tw,
            fc,
            top,
            step="post",
            color=STATE_COLOURS[2],
            alpha=0.08,
            label="slipping band (above c)",
        )
        ax_f.step(tw, fc, where="post", color="#d62728", linewidth=1.2, label=f"{sym}_c estimate")
        ax_f.step(
            tw, fs, where="post", color="#2ca02c", linewidth=1.0, linestyle="--", label=f"{sym}_suf"
        )
        ax_f.set_ylim(0.0, top)
    if tangential is not None:
        ax_f.plot(tw, tangential[w], color="k", linewidth=0.8, label=tangential_label)
    else:
        ax_f.text(0.5, 0.5, missing_note, transform=ax_f.transAxes, ha="center", va="center")
    ax_f.set_ylabel("tangential force (N)" if unit == "N" else "tangential / normal force (1)")
    ax_f.set_title(
        "(a) tangential force against the estimated bands (Eq. 51)", fontsize=10, loc="left"
    )

    # (b) foot acceleration against +-Tr.
    if accel is not None:
        colours = ("#1f77b4", "#ff7f0e", "#444444")
        for (name, a), colour in zip(accel.items(), colours, strict=False):
            ax_a.plot(tw, a[w], color=colour, linewidth=0.8, label=name)
        lim = 3.0 * accel_threshold
        finite = [a[w][np.isfinite(a[w])] for a in accel.values()]
        peak = max((float(np.max(np.abs(f))) for f in finite if f.size), default=0.0)
        ax_a.set_ylim(
            -min(max(lim, 1.1 * peak), 20.0 * accel_threshold),
            min(max(lim, 1.1 * peak), 20.0 * accel_threshold),
        )
    else:
        ax_a.text(0.5, 0.5, missing_note, transform=ax_a.transAxes, ha="center", va="center")
    ax_a.axhline(
        accel_threshold, color="#d62728", linestyle=":", label=f"+-Tr = {accel_threshold:g}"
    )
    ax_a.axhline(-accel_threshold, color="#d62728", linestyle=":")
    ax_a.set_ylabel("foot acceleration (m/s^2)")
    ax_a.set_title(
        "(b) foot acceleration (bias removed) against the detector threshold Tr",
        fontsize=10,
        loc="left",
    )

    # (c) predicted state, detected slip and true slip.
    ax_s.step(tw, state[w], where="post", color="k", linewidth=1.0, label="predicted state")
    _shade(
        ax_s,
        tw,
        detected[w],
        _DETECTED_COLOUR,
        "detected slip (Step 3, any axis)",
        alpha=0.9,
        y=(0.78, 0.86),
    )
    if true_slip is not None:
        _shade(
            ax_s, tw, true_slip[w], _TRUE_SLIP_COLOUR, true_slip_label, alpha=0.9, y=(0.88, 0.96)
        )
    else:
        ax_s.text(
            0.99,
            0.92,
            "no ground truth of slip in this output",
            transform=ax_s.transAxes,
            ha="right",
            va="center",
            fontsize=8,
        )
    ax_s.set_ylim(-0.3, 3.3)
    ax_s.set_yticks([0, 1, 2], list(STATE_NAMES))
    ax_s.set_ylabel("state (-)")
    ax_s.set_title("(c) predicted state, detected slip and true slip", fontsize=10, loc="left")
    ax_s.set_xlabel("time t (s)")

    for i, ax in enumerate((ax_f, ax_a, ax_s)):
        _shade(ax, tw, cw, _CONTACT_COLOUR, "contact" if i == 0 else "", alpha=0.06)
        _fall_line(ax, fall_time_s, label=i == 0)
        ax.grid(True, alpha=0.3)
        handles, labels = ax.get_legend_handles_labels()
        keep = [(h, lab) for h, lab in zip(handles, labels, strict=True) if lab]
        ax.legend(
            [h for h, _ in keep],
            [lab for _, lab in keep],
            loc="upper left",
            bbox_to_anchor=(1.0, 1.0),
            fontsize=8,
        )
    if tw.size:
        ax_s.set_xlim(float(tw[0]), float(tw[-1]))
    fig.suptitle(title)
    return save_figure(fig, path)


@dataclass(frozen=True)
class PatchRect:
    """A floor patch for the figures (world frame).

    Attributes:
        x_min, x_max, y_min, y_max: Bounds (m).
        mu: Friction coefficient (1).
        index: Patch index (the log's ``<foot>.patch``).
    """

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    mu: float
    index: int


def _mu_norm(values: Sequence[float]) -> tuple[Normalize, Colormap]:
    """Colour scale of friction coefficients (viridis over their range)."""
    finite = [v for v in values if math.isfinite(v)]
    lo, hi = (min(finite), max(finite)) if finite else (0.0, 1.0)
    if hi - lo < 1e-6:
        lo, hi = lo - 0.05, hi + 0.05
    return Normalize(lo, hi), plt.get_cmap("viridis")


def plot_friction(
    path: str | Path,
    t: FloatArray,
    feet: Mapping[str, Mapping[str, npt.NDArray[Any]]],
    patches: Sequence[PatchRect],
    base_mu: float,
    *,
    fall_time_s: float | None = None,
    title: str = "",
) -> Path:
    """The Coulomb estimate against the true coefficient under each foot, over time.

    Args:
        path: PNG to write.
        t: Time of each sample (s).
        feet: Per foot, ``mu_estimate``, ``true_mu``, ``mu_qp`` (1) and ``patch`` (the patch
            under the sole centre, -1 for the base floor) per sample.
        patches: The floor's patches (their ``mu`` annotates the shaded spans).
        base_mu: The base floor's coefficient (1).
        fall_time_s: Time of the fall (s), or None.
        title: Figure title.
    """
    names = list(feet)
    fig, axes = figure_of_kind("friction", len(names), sharex=True)
    by_index = {p.index: p for p in patches}
    norm, cmap = _mu_norm([base_mu, *(p.mu for p in patches)])
    finite_max = [base_mu]
    t_first, t_last = (float(t[0]), float(t[-1])) if t.size else (0.0, 1.0)
    edge = 0.03 * (t_last - t_first)  # keeps the patch labels inside the axes
    for row, foot in enumerate(names):
        ax = axes[row, 0]
        data = feet[foot]
        patch = np.asarray(data["patch"])
        labelled = False
        for i0, i1 in contiguous_runs(patch >= 0):
            # Split a run where the patch index changes.
            idx = patch[i0:i1]
            cuts = [i0, *(i0 + 1 + np.flatnonzero(np.diff(idx) != 0)).tolist(), i1]
            for a, b in itertools.pairwise(cuts):
                p = by_index.get(int(patch[a]))
                mu = p.mu if p is not None else math.nan
                t0 = float(t[a])
                t1 = float(t[b]) if b < t.size else float(t[-1])
                ax.axvspan(
                    t0,
                    t1,
                    color=cmap(norm(mu)) if math.isfinite(mu) else "#cccccc",
                    alpha=0.25,
                    linewidth=0,
                    label=None if labelled else "sole over a floor patch",
                )
                labelled = True
                ax.text(
                    min(max(0.5 * (t0 + t1), t_first + edge), t_last - edge),
                    0.97,
                    f"patch {int(patch[a])}\nmu={mu:.3g}",
                    transform=ax.get_xaxis_transform(),
                    ha="center",
                    va="top",
                    fontsize=7,
                )
        est = np.asarray(data["mu_estimate"], dtype=np.float64)
        true = np.asarray(data["true_mu"], dtype=np.float64)
        qp = np.asarray(data["mu_qp"], dtype=np.float64)
        ax.plot(
            t, true, color="k", linewidth=3.0, alpha=0.45, label="true mu under the foot (Coulomb)"
        )
        ax.plot(t, est, color="#d62728", linewidth=1.0, label="mu_c estimate (predictor)")
        ax.plot(t, qp, color="#1f77b4", linewidth=1.0, linestyle="--", label="mu given to the QP")
        ax.axhline(
            base_mu,
            color="#7f7f7f",
            linestyle=":",
            linewidth=1.0,
            label=f"base floor mu = {base_mu:g}",
        )
        for arr in (true, qp):
            f = arr[np.isfinite(arr)]
            if f.size:
                finite_max.append(float(np.max(f)))
        _fall_line(ax, fall_time_s, label=True)
        ax.set_ylabel(f"{foot}: friction coefficient (1)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    top = 1.3 * max(finite_max)
    for row in range(len(names)):
        axes[row, 0].set_ylim(-0.02, top)
    axes[-1, 0].set_xlabel("time t (s)")
    if t.size:
        axes[-1, 0].set_xlim(float(t[0]), float(t[-1]))
    fig.suptitle(title or "friction estimate against the true coefficient")
    return save_figure(fig, path)


@dataclass(frozen=True)
class Footprint:
    """A sole at touch-down (world frame).

    Attributes:
        foot: ``"left"`` or ``"right"``.
        x, y: Sole centre (m).
        yaw: Heading of the sole (rad).
        state: The colour's predictor state (0-2).
        true_slip: The foot truly slipped during this stance.
        time_s: Touch-down time (s).
    """

    foot: str
    x: float
    y: float
    yaw: float
    state: int
    true_slip: bool
    time_s: float


def plot_top_view(
    path: str | Path,
    *,
    floor_x: tuple[float, float],
    floor_y: tuple[float, float],
    base_mu: float,
    patches: Sequence[PatchRect],
    base_xy: FloatArray,
    com_xy: FloatArray | None,
    footprints: Sequence[Footprint],
    sole_size: tuple[float, float],
    fall_xy: tuple[float, float] | None,
    fall_time_s: float | None,
    state_rule: str,
    title: str = "",
) -> Path:
    """The course from above: patches coloured by mu, paths, footprints and the fall.

    Args:
        path: PNG to write.
        floor_x, floor_y: Extent of the floor (m, world).
        base_mu: The base floor's coefficient (1).
        patches: The floor's patches.
        base_xy: Base (root frame) path, shape (n, 2) (m, world).
        com_xy: CoM path, shape (n, 2) (m, world), or None.
        footprints: The soles at each touch-down.
        sole_size: (length, width) of a sole (m).
        fall_xy: Base position at the fall (m), or None.
        fall_time_s: Time of the fall (s), or None.
        state_rule: How a footprint's state was chosen (legend title).
        title: Figure title.
    """
    fig, axes = figure_of_kind("top_view", 1)
    ax: Axes = axes[0, 0]
    norm, cmap = _mu_norm([base_mu, *(p.mu for p in patches)])
    ax.add_patch(
        Rectangle(
            (floor_x[0], floor_y[0]),
            floor_x[1] - floor_x[0],
            floor_y[1] - floor_y[0],
            facecolor=cmap(norm(base_mu)),
            edgecolor="none",
            zorder=0,
        )
    )
    pts = [base_xy[np.all(np.isfinite(base_xy), axis=1)]]
    pts += [np.array([[f.x, f.y]]) for f in footprints]
    allpts = np.concatenate([p for p in pts if p.size]) if any(p.size for p in pts) else None
    if allpts is not None:
        x0, x1 = float(allpts[:, 0].min()) - 0.5, float(allpts[:, 0].max()) + 0.5
        y0, y1 = float(allpts[:, 1].min()) - 0.5, float(allpts[:, 1].max()) + 0.5
    else:
        (x0, x1), (y0, y1) = floor_x, floor_y
    # Fill the wide axes: grow the shorter side to an x:y ratio of _TOP_VIEW_ASPECT.
    grow_y = max(0.0, 0.5 * ((x1 - x0) / _TOP_VIEW_ASPECT - (y1 - y0)))
    grow_x = max(0.0, 0.5 * ((y1 - y0) * _TOP_VIEW_ASPECT - (x1 - x0)))
    x0, x1, y0, y1 = x0 - grow_x, x1 + grow_x, y0 - grow_y, y1 + grow_y
    x0, x1 = max(x0, floor_x[0]), min(x1, floor_x[1])
    y0, y1 = max(y0, floor_y[0]), min(y1, floor_y[1])
    visible = [
        p for p in patches if p.x_max > x0 and p.x_min < x1 and p.y_max > y0 and p.y_min < y1
    ]
    for p in patches:
        ax.add_patch(
            Rectangle(
                (p.x_min, p.y_min),
                p.x_max - p.x_min,
                p.y_max - p.y_min,
                facecolor=cmap(norm(p.mu)),
                edgecolor="white",
                linewidth=0.6,
                zorder=1,
            )
        )
    for p in visible:
        shown_w = min(p.x_max, x1) - max(p.x_min, x0)
        shown_h = min(p.y_max, y1) - max(p.y_min, y0)
        if shown_w >= 0.07 * (x1 - x0) and shown_h >= 0.08 * (y1 - y0):
            cx = 0.5 * (max(p.x_min, x0) + min(p.x_max, x1))
            cy = min(p.y_max, y1) - 0.04 * (y1 - y0)
            ax.text(
                cx,
                cy,
                f"mu = {p.mu:.2g}",
                ha="center",
                va="top",
                fontsize=7,
                color="k" if norm(p.mu) > 0.6 else "w",
                zorder=2,
                alpha=0.9,
            )
    length, width = sole_size
    for f in footprints:
        tr = Affine2D().rotate_around(f.x, f.y, f.yaw) + ax.transData
        ax.add_patch(
            Rectangle(
                (f.x - 0.5 * length, f.y - 0.5 * width),
                length,
                width,
                facecolor=STATE_COLOURS[max(0, min(2, f.state))],
                edgecolor="#9467bd" if f.true_slip else "k",
                linewidth=2.0 if f.true_slip else 0.6,
                hatch="///" if f.true_slip else None,
                transform=tr,
                zorder=4,
            )
        )
    ax.plot(base_xy[:, 0], base_xy[:, 1], color="w", linewidth=2.2, zorder=5)
    ax.plot(base_xy[:, 0], base_xy[:, 1], color="k", linewidth=1.2, zorder=5)
    if com_xy is not None:
        ax.plot(
            com_xy[:, 0], com_xy[:, 1], color="#e377c2", linewidth=1.0, linestyle="--", zorder=5
        )
    if base_xy.size:
        ax.plot(base_xy[0, 0], base_xy[0, 1], "o", color="w", markeredgecolor="k", zorder=6)
    if fall_xy is not None:
        ax.plot(
            fall_xy[0],
            fall_xy[1],
            "X",
            color="#d62728",
            markersize=14,
            markeredgecolor="k",
            zorder=7,
        )
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x, world (m)")
    ax.set_ylabel("y, world (m)")
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, label="floor friction coefficient mu (1)", shrink=0.9)
    handles: list[Any] = [
        Line2D([], [], color="k", linewidth=1.2, label="base path"),
        Line2D([], [], color="w", marker="o", markeredgecolor="k", linestyle="", label="start"),
    ]
    if com_xy is not None:
        handles.append(Line2D([], [], color="#e377c2", linestyle="--", label="CoM path"))
    handles += [
        Patch(facecolor=STATE_COLOURS[i], edgecolor="k", label=f"footprint: {STATE_NAMES[i]}")
        for i in range(3)
    ]
    handles.append(
        Patch(facecolor="w", edgecolor="#9467bd", hatch="///", label="true slip in that stance")
    )
    if fall_xy is not None:
        when = f" at t = {fall_time_s:.2f} s" if fall_time_s is not None else ""
        handles.append(
            Line2D(
                [],
                [],
                color="#d62728",
                marker="X",
                markersize=10,
                markeredgecolor="k",
                linestyle="",
                label=f"fall{when}",
            )
        )
    fig.legend(
        handles=handles,
        loc="outside lower center",
        ncol=5,
        fontsize=8,
        title=state_rule,
        title_fontsize=8,
    )
    fig.suptitle(title or "course, top view")
    return save_figure(fig, path)


def _grouped_bars(
    ax: Axes, modes: Mapping[str, Any], key: str, ylabel: str, *, share_of_runs: bool = False
) -> None:
    """Bars of a grid figure per mu (x) and mode (colour)."""
    mus: list[Any] = []
    for data in modes.values():
        for c in data["grid"]:
            if c["mu"] not in mus:
                mus.append(c["mu"])
    n_modes = max(1, len(modes))
    width = 0.8 / n_modes
    x = np.arange(len(mus), dtype=np.float64)
    for k, (mode, data) in enumerate(modes.items()):
        cells = {c["mu"]: c for c in data["grid"]}
        vals = []
        for mu in mus:
            c = cells.get(mu)
            if c is None:
                vals.append(math.nan)
            elif share_of_runs:
                vals.append(c["crossed"] / c["runs"] if c["runs"] else math.nan)
            else:
                v = c.get(key)
                vals.append(float(v) if v is not None else math.nan)
        ax.bar(
            x + (k - 0.5 * (n_modes - 1)) * width,
            vals,
            width,
            label=mode,
            color=MODE_COLOURS.get(mode, f"C{k}"),
        )
    ax.set_xticks(x, ["-" if mu is None else f"{mu:g}" for mu in mus])
    ax.set_xlabel("grid friction coefficient mu (1)")
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(title="reactions.mode", fontsize=8)


def plot_course_bars(path: str | Path, summary: Mapping[str, Any]) -> Path:
    """A course's mu_crit per mode and its figures per mode and grid mu, as bar charts.

    Args:
        path: PNG to write.
        summary: The contents of ``course.json`` (``modes -> {mu_crit, grid}``).
    """
    modes = summary["modes"]
    fig, axes = figure_of_kind("course_bars", 2, 2)
    ax = axes[0, 0]
    names = list(modes)
    crit = [modes[m].get("mu_crit") for m in names]
    heights = [float(c) if c is not None else 0.0 for c in crit]
    bars = ax.bar(names, heights, color=[MODE_COLOURS.get(m, f"C{i}") for i, m in enumerate(names)])
    for i, c in enumerate(crit):
        ax.text(i, heights[i], "none in grid" if c is None else f"{c:g}", ha="center", va="bottom")
    ax.set_ylabel("mu_crit (1): lowest mu crossed in every seed")
    ax.set_xlabel("reactions.mode")
    ax.set_title("mu_crit per mode (lower is better)", fontsize=10)
    ax.legend(bars, names, fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    _grouped_bars(axes[0, 1], modes, "crossed", "share of seeds crossing (1)", share_of_runs=True)
    axes[0, 1].set_ylim(0.0, 1.05)
    axes[0, 1].set_title("crossings without a fall", fontsize=10)
    _grouped_bars(axes[1, 0], modes, "recall", "recall of slip prediction (1)")
    axes[1, 0].set_ylim(0.0, 1.05)
    axes[1, 0].set_title("share of slip events predicted", fontsize=10)
    _grouped_bars(axes[1, 1], modes, "walking_speed_mps", "walking speed (m/s)")
    axes[1, 1].set_title("mean walking speed", fontsize=10)
    fig.suptitle("course: figures per mode")
    return save_figure(fig, path)
