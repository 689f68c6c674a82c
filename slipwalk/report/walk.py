"""``slipwalk report`` of a walk output: ``metrics.json``, ``log/`` and ``config.toml``."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.core.errors import InputFileError
from slipwalk.core.feet import FOOT_NAMES
from slipwalk.report.common import (
    BoolArray,
    FigureFile,
    FloatArray,
    Report,
    number,
    read_json,
)
from slipwalk.report.html import column_header, scalar_rows, table, unit_of
from slipwalk.report.series import Series, axis_names, first_true, time_figures

__all__ = ["WALK_COLUMNS", "write_walk"]

_WALK_FOOT_COLUMNS = (
    "stance",
    "est_contact",
    "wrench",
    "foot_accel",
    "mu_qp",
    "sliding_speed",
    "true_mu",
    "sole_position",
    "patch",
    "slip_detected",
    "state",
    "mu_estimate",
    "est_c",
    "est_s",
    "est_st",
    "est_suf",
)
WALK_COLUMNS = (
    "t",
    "base_position",
    "base_orientation",
    "com_position",
    *(f"{foot}.{name}" for foot in FOOT_NAMES for name in _WALK_FOOT_COLUMNS),
)
"""The walk-log columns the report reads."""


def _read_walk_log(folder: Path) -> dict[str, npt.NDArray[Any]]:
    """The walk log of ``folder/log/``, checked for the columns the report reads."""
    from slipwalk.runlog import read_run_log

    log_dir = folder / "log"
    if not log_dir.is_dir():
        raise InputFileError(str(log_dir), "missing: the run log of this walk")
    log = read_run_log(log_dir)
    schema = str(log_dir / "schema.json")
    for name in WALK_COLUMNS:
        if name not in log:
            raise InputFileError(
                schema, f"column {name!r} is missing: the report needs a walk log of slipwalk walk"
            )
    n = log["t"].shape[0]
    if n == 0:
        raise InputFileError(str(log_dir), "the log holds no ticks (no part-*.npz chunk)")
    for name in WALK_COLUMNS:
        if log[name].shape[0] != n:
            raise InputFileError(
                schema, f"column {name!r} has {log[name].shape[0]} ticks, 't' has {n}"
            )
    return log


def _true_slip(
    t: FloatArray, stance: BoolArray, speed: FloatArray, slip_speed: float, min_duration: float
) -> BoolArray:
    """Ticks of the metrics' slip events: in stance, sliding faster than ``slip_speed`` (m/s),
    in a run lasting at least ``min_duration`` (s) (:mod:`slipwalk.metrics`)."""
    from slipwalk.metrics import TIME_TOLERANCE
    from slipwalk.report.figures import contiguous_runs

    fast = stance & (np.nan_to_num(speed, nan=0.0) > slip_speed)
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if t.size > 1 else 0.0))
    out = np.zeros_like(fast)
    for a, b in contiguous_runs(fast):
        if float(np.sum(dt[a:b])) >= min_duration - TIME_TOLERANCE:
            out[a:b] = True
    return out


def _yaw(q: FloatArray) -> FloatArray:
    """Yaw (rad) of quaternions (x, y, z, w), shape (n, 4)."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _patch_rects(settings: Any) -> list[Any]:
    """The floor's patches (explicit, then generated) for the figures."""
    from slipwalk.report.figures import PatchRect
    from slipwalk.sim.floor_layout import all_patches

    return [
        PatchRect(r.x_min, r.x_max, r.y_min, r.y_max, r.mu, r.patch)
        for r in all_patches(settings.floor)
    ]


def _sole_size(settings: Any) -> tuple[float, float]:
    """(length, width) of the robot's sole (m)."""
    robot = settings.robot
    if robot.kind == "generated":
        return (float(robot.biped.foot_length), float(robot.biped.foot_width))
    return (float(robot.urdf.sole_size[0]), float(robot.urdf.sole_size[1]))


def write_walk(
    folder: Path, out: Path, report: Report, settings: Any, zoom_s: float
) -> list[tuple[str, str]]:
    """Draw a walk's figures into ``out``; return the page's sections (heading, HTML).

    Reads ``folder/metrics.json`` and the run log ``folder/log/``; ``settings`` is the run's
    configuration (estimator domain, Tr, contact threshold, floor, robot, metrics).
    """
    from slipwalk.report.figures import (
        Footprint,
        contiguous_runs,
        plot_friction,
        plot_top_view,
    )

    metrics = read_json(folder / "metrics.json", "metrics (slipwalk walk)")
    log = _read_walk_log(folder)
    est_cfg = settings.estimator
    coefficient = est_cfg.domain == "coefficient"
    unit = "1" if coefficient else "N"
    slip_speed = float(settings.metrics.slip_speed)
    min_duration = float(settings.metrics.slip_min_duration)
    slip_text = f"true slip (stance, sliding > {slip_speed:g} m/s for >= {1e3 * min_duration:g} ms)"
    t = log["t"].astype(np.float64)
    fell = bool(metrics.get("fell"))
    fall_time = number(metrics.get("fall_time_s")) if fell else None
    raw_events = metrics.get("events")
    events: list[Any] = raw_events if isinstance(raw_events, list) else []
    first_any = min(
        (
            float(ev["start_s"])
            for ev in events
            if isinstance(ev, dict) and number(ev.get("start_s")) is not None
        ),
        default=None,
    )
    bias = np.asarray(est_cfg.accel_bias, dtype=np.float64)
    source = (
        f"the run log {folder / 'log'} (<foot>.est_s/st/c/suf, est_contact, wrench, foot_accel, "
        "state, slip_detected; the true slip from <foot>.sliding_speed in <foot>.stance, as the "
        "metrics' slip events)"
    )
    true_slips: dict[str, BoolArray] = {}
    states: dict[str, npt.NDArray[np.int64]] = {}
    for foot in FOOT_NAMES:
        pre = foot + "."
        est = {k: log[pre + f"est_{k}"].astype(np.float64) for k in ("s", "st", "c", "suf")}
        n_axes = est["c"].shape[1] if est["c"].ndim == 2 else 1
        if est["c"].ndim == 1:
            est = {k: v[:, None] for k, v in est.items()}
        axes = axis_names(est_cfg.axes, n_axes)
        stance = log[pre + "stance"].astype(bool)
        speed = log[pre + "sliding_speed"].astype(np.float64)
        true_slip = _true_slip(t, stance, speed, slip_speed, min_duration)
        true_slips[foot] = true_slip
        state = log[pre + "state"].astype(np.int64)
        states[foot] = state
        wrench = log[pre + "wrench"].astype(np.float64)
        accel = log[pre + "foot_accel"].astype(np.float64)
        first = next(
            (
                float(ev["start_s"])
                for ev in events
                if isinstance(ev, dict)
                and ev.get("foot") == foot
                and number(ev.get("start_s")) is not None
            ),
            None,
        )
        if first is None:
            first = first_true(t, true_slip)
        if first is None:
            first = first_any
        series = Series(
            foot=foot,
            t=t,
            axes=axes,
            estimates=est,
            contact=log[pre + "est_contact"].astype(bool),
            contact_label="contact (predictor, Step 2: F_N >= contact_threshold)",
            state={a: state for a in axes},
            state_label="the foot's predicted state (worst of its axes, Eq. 51)",
            detected=log[pre + "slip_detected"].astype(bool),
            # The sensor reports the foot's wrench on the leg: the force on the foot is -F.
            fx=-wrench[:, 0],
            fy=-wrench[:, 1],
            fz=wrench[:, 2],
            ax=accel[:, 0] - bias[0],
            ay=accel[:, 1] - bias[1],
            true_slip=true_slip,
            true_slip_label=slip_text,
            first_slip=first,
            source=source,
        )
        time_figures(
            out,
            report,
            series,
            unit=unit,
            coefficient=coefficient,
            contact_threshold=float(est_cfg.contact_threshold),
            accel_threshold=float(est_cfg.accel_threshold),
            zoom_s=zoom_s,
            fall_time_s=fall_time,
            missing_note="",
        )

    patches = _patch_rects(settings)
    base_mu = float(settings.floor.mu)
    feet_data = {
        foot: {name: log[f"{foot}.{name}"] for name in ("mu_estimate", "true_mu", "mu_qp", "patch")}
        for foot in FOOT_NAMES
    }
    p = plot_friction(out / "friction.png", t, feet_data, patches, base_mu, fall_time_s=fall_time)
    report.figures.append(
        FigureFile(
            p,
            "friction",
            "Friction coefficient under each foot over time: the predictor's Coulomb estimate "
            "(<foot>.mu_estimate), the true coefficient under the sole (<foot>.true_mu, NaN "
            "out of contact) and the coefficient given to the QP (<foot>.mu_qp); the spans "
            "where the sole centre is over a floor patch (<foot>.patch >= 0) are shaded in the "
            "patch's colour of the top view and annotated with its mu from config.toml [floor].",
        )
    )

    base = log["base_position"].astype(np.float64)
    com = log["com_position"].astype(np.float64)
    yaw = _yaw(log["base_orientation"].astype(np.float64))
    prints: list[Footprint] = []
    for foot in FOOT_NAMES:
        stance = log[f"{foot}.stance"].astype(bool)
        sole = log[f"{foot}.sole_position"].astype(np.float64)
        for a, b in contiguous_runs(stance):
            if not np.all(np.isfinite(sole[a, :2])):
                continue
            if fall_time is not None and t[a] > fall_time:
                continue  # what the feet do on the floor after the fall is not walking
            prints.append(
                Footprint(
                    foot,
                    float(sole[a, 0]),
                    float(sole[a, 1]),
                    float(yaw[a]) if math.isfinite(float(yaw[a])) else 0.0,
                    int(np.max(states[foot][a:b])),
                    bool(np.any(true_slips[foot][a:b])),
                    float(t[a]),
                )
            )
    fall_xy = None
    if fell:
        k = int(np.searchsorted(t, fall_time, side="left")) if fall_time is not None else t.size
        k = min(k, t.size - 1)
        fall_xy = (float(base[k, 0]), float(base[k, 1]))
    rule = (
        "footprint: the sole at each touch-down (start of <foot>.stance), rotated by the base "
        "yaw then; colour: the worst predicted state of that stance"
    )
    p = plot_top_view(
        out / "top_view.png",
        floor_x=tuple(settings.floor.x_range),
        floor_y=tuple(settings.floor.y_range),
        base_mu=base_mu,
        patches=patches,
        base_xy=base[:, :2],
        com_xy=com[:, :2],
        footprints=prints,
        sole_size=_sole_size(settings),
        fall_xy=fall_xy,
        fall_time_s=fall_time,
        state_rule=rule,
    )
    report.figures.append(
        FigureFile(
            p,
            "top_view",
            "Top view of the course: the base floor and its patches coloured by mu (config.toml "
            "[floor], generated cells rebuilt with slipwalk.sim.floor_layout.all_patches); the "
            "base path (base_position) and the CoM path (com_position); a sole rectangle (robot's "
            "foot size) at each touch-down (<foot>.sole_position at the first tick of each stance, "
            "rotated by the base yaw from base_orientation: the foot's own yaw is not logged), "
            "coloured by the worst predicted state of that stance (the state at the landing tick "
            "itself is always no_slip: the predictor is not in contact yet), hatched when the "
            "foot truly slipped in it (a slip event of the metrics); touch-downs after the fall "
            "are left out; the fall (base position at metrics fall_time_s) as a red cross.",
        )
    )
    return _walk_tables(metrics)


def _walk_tables(metrics: Mapping[str, Any]) -> list[tuple[str, str]]:
    """The metrics as tables: scalars, per foot, slip events, friction-estimate errors."""
    sections = [
        (
            "Metrics (metrics.json)",
            table(("key", "value", "unit"), scalar_rows(metrics, FOOT_NAMES)),
        )
    ]
    left = metrics.get("left")
    right = metrics.get("right")
    if isinstance(left, dict) and isinstance(right, dict):
        rows = [
            [k, metrics.get(k), left.get(k), right.get(k), unit_of(k, left.get(k))] for k in left
        ]
        sections.append(("Per foot", table(("key", "both feet", "left", "right", "unit"), rows)))
    events = metrics.get("events")
    if isinstance(events, list) and events and isinstance(events[0], dict):
        keys = list(events[0])
        rows = [[ev.get(k) for k in keys] for ev in events if isinstance(ev, dict)]
        sections.append(
            (
                f"Slip events ({len(rows)})",
                table([column_header(k) for k in keys], rows),
            )
        )
    errors = metrics.get("mu_errors")
    if isinstance(errors, list) and errors and isinstance(errors[0], dict):
        keys = list(errors[0])
        rows = [[ev.get(k) for k in keys] for ev in errors if isinstance(ev, dict)]
        sections.append(
            ("Friction estimate at the end of each stance with a slip", table(keys, rows))
        )
    return sections
