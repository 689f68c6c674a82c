"""``slipwalk walk``: run one closed-loop walk, log every tick, write the metrics.

Outputs in the run folder:

* ``log/``: the per-tick run log (:mod:`slipwalk.runlog`; columns in ``log/schema.json``),
  written in chunks as the run goes, so an interrupted run keeps what it logged;
* ``metrics.json``: the figures of the run (:func:`walk_metrics`);
* ``config.toml``: the resolved configuration.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.closed_loop import ClosedLoop
from slipwalk.controller.footsteps import FootstepPlan, PlannedStep
from slipwalk.controller.polygon import convex_hull_xy, signed_distance_inside_polygon_xy
from slipwalk.controller.robot_model import RobotModel
from slipwalk.controller.walker import WalkerOutput
from slipwalk.controller.wbc import friction_cone_rows
from slipwalk.core.feet import FOOT_NAMES
from slipwalk.metrics import mask_runs
from slipwalk.outputs import prepare_out_dir, write_json, write_resolved_config
from slipwalk.progress import ProgressBar
from slipwalk.runlog import Column, RunLogWriter, read_run_log
from slipwalk.settings import Settings

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "TickLogger",
    "base_velocity_errors",
    "friction_use",
    "log_columns",
    "run_walk",
    "slip_reaction_latencies",
    "walk_metrics",
]

logger = logging.getLogger(__name__)

_FALLBACK_CODES = {"": 0, "hold": 1, "gravity": 2}


def log_columns(n_axes: int, n_joints: int) -> list[Column]:
    """The columns of a walk log (see the README's "Run logs")."""
    c = Column
    cols = [
        c("t", (), "f8", "s", "simulation time at the start of the tick"),
        c("fell", (), "?", "-", "ground truth: trunk height or tilt beyond the [sim] limits"),
        c("control_us", (), "f4", "us", "wall time of the control tick (estimators, walker, QP)"),
        c("physics_us", (), "f4", "us", "wall time of the physics step with the sensor read"),
        c("qp_ok", (), "?", "-", "the whole-body QP was solved"),
        c("qp_fallback", (), "i1", "-", "0 solved, 1 held the last torques, 2 gravity comp."),
        c("qp_iterations", (), "i2", "1", "ProxQP iterations (0 on the equality path)"),
        c("qp_equality_path", (), "?", "-", "the QP's equality-first path solved it (no ProxQP)"),
        c("qp_solve_us", (), "f4", "us", "time solving (the equality path, then ProxQP if called)"),
        c("phase", (), "i1", "-", "0 double support, 1 single support (plan)"),
        c("stance_count", (), "i1", "1", "feet the controller has on the ground (0-2)"),
        c("step_index", (), "i2", "1", "index of the step being prepared or swung"),
        c("finished", (), "?", "-", "the walk plan is finished"),
        c("sigma", (), "f4", "1", "slip governor's slow-down level (1: nominal gait)"),
        c(
            "sensor_faults",
            (7,),
            "i1",
            "-",
            "this tick's faults per sensor channel (joint_position, joint_velocity, ankle_ft, "
            "foot_accelerometer, sole_force, imu_gyro, imu_accelerometer), bits: 1 invalid, "
            "2 gated, 4 bridged, 8 stuck",
        ),
        c("base_position", (3,), "f8", "m", "ground truth: root frame origin, world"),
        c("base_orientation", (4,), "f8", "1", "ground truth: root frame quaternion (x,y,z,w)"),
        c("base_velocity", (3,), "f8", "m/s", "ground truth: root frame velocity, world"),
        c("com_position", (3,), "f8", "m", "ground truth: CoM, world"),
        c("com_velocity", (3,), "f8", "m/s", "ground truth: CoM velocity, world"),
        c(
            "joint_positions",
            (n_joints,),
            "f4",
            "rad",
            "ground truth: joint positions, in the order of the robot's joint_names (for replays)",
        ),
        c("est_base_position", (3,), "f8", "m", "the controller's root frame origin, world"),
        c("est_base_velocity", (3,), "f8", "m/s", "the controller's root frame velocity, world"),
        c(
            "est_base_orientation",
            (4,),
            "f8",
            "1",
            "the controller's root frame orientation, world, quaternion (x, y, z, w)",
        ),
        c("odometry_base_velocity", (3,), "f8", "m/s", "leg odometry: root frame velocity, world"),
        c(
            "com_filter_position",
            (2,),
            "f8",
            "m",
            "CoM filter (Eqs. 20-38): CoM x, y, world (NaN: not run, controller.log_com_filter)",
        ),
        c("com_filter_velocity", (2,), "f8", "m/s", "CoM filter: CoM velocity x, y, world"),
        c(
            "com_filter_base_velocity",
            (3,),
            "f8",
            "m/s",
            "CoM filter: root frame velocity by Eq. 40 (z from the odometry), world",
        ),
        c("est_com_position", (3,), "f8", "m", "estimated CoM (model at the estimated state)"),
        c("com_reference", (3,), "f8", "m", "CoM reference of the preview controller"),
        c("zmp_reference", (2,), "f8", "m", "ZMP reference from the footsteps"),
        c("zmp_command", (2,), "f8", "m", "ZMP commanded by the DCM feedback"),
        c("zmp_measured", (2,), "f8", "m", "ZMP from the ankle F/T sensors (NaN unloaded)"),
        c(
            "support_distance",
            (),
            "f8",
            "m",
            "signed distance of the measured ZMP inside the "
            "support polygon of the stance feet (> 0 inside; NaN unloaded)",
        ),
    ]
    for f in FOOT_NAMES:
        cols += [
            c(f"{f}.planned_stance", (), "?", "-", "the plan has the foot on the ground"),
            c(f"{f}.stance", (), "?", "-", "the QP treats the foot as in contact"),
            c(f"{f}.wrench", (6,), "f4", "N, N m", "ankle F/T: foot on leg, foot frame"),
            c(f"{f}.foot_accel", (3,), "f4", "m/s^2", "foot accelerometer, foot frame"),
            c(f"{f}.mu_qp", (), "f4", "1", "friction coefficient given to the QP"),
            c(
                f"{f}.probe_force",
                (),
                "f4",
                "N",
                "friction probe: the internal force pair's magnitude on this foot when it is "
                "the probed one (0 otherwise)",
            ),
            c(f"{f}.qp_force", (3,), "f4", "N", "QP contact force (sum of corners), world"),
            c(
                f"{f}.qp_cone_margin",
                (),
                "f4",
                "N",
                "min over corners of -(cone rows . f) "
                "for the QP's mu (>= 0: inside); NaN out of stance",
            ),
            c(f"{f}.true_contact", (), "?", "-", "ground truth: the foot touches the floor"),
            c(f"{f}.true_force", (3,), "f4", "N", "ground truth: contact force, world"),
            c(f"{f}.true_normal_force", (), "f4", "N", "ground truth: F_N"),
            c(f"{f}.true_tangential_force", (), "f4", "N", "ground truth: |F_t|"),
            c(f"{f}.sliding_speed", (), "f4", "m/s", "ground truth: sole speed in the floor plane"),
            c(f"{f}.true_mu", (), "f4", "1", "ground truth: Coulomb mu under the foot"),
            c(f"{f}.true_mu_static", (), "f4", "1", "ground truth: static mu under the foot"),
            c(f"{f}.sole_position", (3,), "f4", "m", "ground truth: sole centre, world"),
            c(f"{f}.patch", (), "i2", "-", "floor patch under the sole centre (-1: base floor)"),
            c(f"{f}.est_contact", (), "?", "-", "predictor: in contact (Step 2)"),
            c(f"{f}.slip_detected", (), "?", "-", "predictor: the detector fired (Step 3)"),
            c(f"{f}.state", (), "i1", "-", "predictor: 0 no_slip, 1 tends_to_slip, 2 slipping"),
            c(
                f"{f}.mu_estimate",
                (),
                "f4",
                "1",
                "predictor: Coulomb coefficient estimate "
                "(mu_c; in the force domain F_c / F_N of the ankle sensor; min over axes)",
            ),
            c(f"{f}.est_c", (n_axes,), "f4", "N or 1", "predictor: F_c or mu_c per axis"),
            c(f"{f}.est_s", (n_axes,), "f4", "N or 1", "predictor: F_s or mu_s per axis"),
            c(f"{f}.est_st", (n_axes,), "f4", "N or 1", "predictor: F_st or mu_st per axis"),
            c(f"{f}.est_suf", (n_axes,), "f4", "N or 1", "predictor: F_suf or mu_suf per axis"),
        ]
    return cols


def _patch_index(patches: tuple[Any, ...], x: float, y: float) -> int:
    for i, r in enumerate(patches):
        if r.contains(x, y):
            return i
    return -1


class TickLogger:
    """Fills one row of the walk log (:func:`log_columns`) per tick from the loop's state.

    It runs inside the tick, so it builds the row as one list of Python numbers (a scalar
    column at its position, an array column's ``tolist()`` in its slice) that the writer
    takes whole (:meth:`~slipwalk.runlog.RunLogWriter.commit_row`): one NumPy copy per tick
    instead of one assignment per column. Positions are looked up once (``self.at``,
    ``self.span``; per foot by the unprefixed name), and the cone rows of recent mu values
    are reused.
    """

    def __init__(self, loop: ClosedLoop, writer: RunLogWriter) -> None:
        self.loop = loop
        self.writer = writer
        self.row: list[float] = [0.0] * writer.row_width
        scalar = {name for name, c in writer.columns.items() if c.shape == ()}
        #: Scalar column -> its position in the row; array column -> its slice.
        self.at = {name: s.start for name, s in writer.row_slices.items() if name in scalar}
        self.span = {name: s for name, s in writer.row_slices.items() if name not in scalar}
        self.foot_at = [_unprefixed(self.at, foot) for foot in FOOT_NAMES]
        self.foot_span = [_unprefixed(self.span, foot) for foot in FOOT_NAMES]
        #: NaN for each array column, as a list of its length.
        self.nans = {name: [math.nan] * (s.stop - s.start) for name, s in self.span.items()}
        self.foot_nans = [_unprefixed(self.nans, foot) for foot in FOOT_NAMES]
        self.patches = loop.world.floor.patches
        self.facets = loop.settings.controller.cone_facets
        self.coefficient = loop.settings.estimator.domain == "coefficient"
        self.contact_threshold = loop.settings.estimator.contact_threshold

    def write(self, t: float, out: WalkerOutput) -> None:
        """Log the tick that started at ``t`` (s) and gave ``out``."""
        loop, r, at, span = self.loop, self.row, self.at, self.span
        truth, reading = loop.truth, loop.reading
        qp = out.qp
        r[at["t"]] = t
        r[at["fell"]] = truth.fallen
        r[at["control_us"]] = loop.control_us
        r[at["physics_us"]] = loop.physics_us
        r[at["qp_ok"]] = qp.ok
        r[at["qp_fallback"]] = _FALLBACK_CODES[qp.fallback]
        r[at["qp_iterations"]] = qp.iterations
        r[at["qp_equality_path"]] = qp.path == "equality"
        r[at["qp_solve_us"]] = qp.solve_us
        r[at["phase"]] = 0 if out.pattern.phase == "double_support" else 1
        r[at["stance_count"]] = len(out.stance)
        r[at["step_index"]] = out.pattern.step_index
        r[at["finished"]] = out.pattern.finished
        reactions = loop.stack.walker.reactions
        r[at["sigma"]] = 1.0 if reactions is None else reactions.sigma
        r[span["sensor_faults"]] = loop.stack.sensor_flags()
        r[span["base_position"]] = truth.base_position_in_world.tolist()
        r[span["base_orientation"]] = truth.base_orientation_in_world.tolist()
        r[span["base_velocity"]] = truth.base_linear_velocity_in_world.tolist()
        r[span["com_position"]] = truth.com_position_in_world.tolist()
        r[span["com_velocity"]] = truth.com_velocity_in_world.tolist()
        r[span["joint_positions"]] = truth.joint_positions.tolist()
        base, com_filter = loop.stack.base, loop.stack.com_estimator
        r[span["est_base_position"]] = base.position_in_world.tolist()
        r[span["est_base_velocity"]] = base.linear_velocity_in_world.tolist()
        r[span["est_base_orientation"]] = base.quaternion_xyzw.tolist()
        r[span["odometry_base_velocity"]] = loop.stack.estimator.velocity.tolist()
        if com_filter is not None:
            r[span["com_filter_position"]] = com_filter.com_position.tolist()
            r[span["com_filter_velocity"]] = com_filter.com_velocity.tolist()
            r[span["com_filter_base_velocity"]] = com_filter.base_velocity_in_world.tolist()
        else:
            for name in ("com_filter_position", "com_filter_velocity", "com_filter_base_velocity"):
                r[span[name]] = self.nans[name]
        r[span["est_com_position"]] = loop.model.com.tolist()
        r[span["com_reference"]] = out.pattern.com_position_in_world.tolist()
        r[span["zmp_reference"]] = out.pattern.zmp_ref_in_world.tolist()
        r[span["zmp_command"]] = out.zmp_command_in_world.tolist()
        zmp = out.zmp_measured_in_world
        zx, zy = zmp.tolist()
        r[span["zmp_measured"]] = [zx, zy]
        r[at["support_distance"]] = (
            _support_distance(loop.model, out.stance, zmp)
            if math.isfinite(zx) and math.isfinite(zy)
            else math.nan
        )
        stance_sides = out.pattern.stance_sides
        pair = out.internal_force
        wrenches = reading.ankle_wrench_in_foot.tolist()
        accels = reading.foot_specific_force_in_foot.tolist()
        for i, f in enumerate(FOOT_NAMES):
            fa, fs = self.foot_at[i], self.foot_span[i]
            ft = truth.feet[i]
            r[fa["planned_stance"]] = f in stance_sides
            in_stance = f in out.stance
            r[fa["stance"]] = in_stance
            r[fs["wrench"]] = wrenches[i]
            r[fs["foot_accel"]] = accels[i]
            mu = out.mu[f]
            r[fa["mu_qp"]] = mu
            r[fa["probe_force"]] = pair[1] if pair is not None and pair[0] == f else 0.0
            forces = qp.forces.get(f)
            if forces is not None:
                r[fs["qp_force"]] = forces.sum(axis=0).tolist()
                margins = -(forces @ _cone_rows(mu, self.facets).T)
                r[fa["qp_cone_margin"]] = float(margins.min())
            else:
                r[fs["qp_force"]] = (
                    [0.0, 0.0, 0.0] if not in_stance else self.foot_nans[i]["qp_force"]
                )
                r[fa["qp_cone_margin"]] = math.nan
            r[fa["true_contact"]] = ft.in_contact
            r[fs["true_force"]] = ft.force_in_world.tolist()
            r[fa["true_normal_force"]] = ft.normal_force
            r[fa["true_tangential_force"]] = ft.tangential_force
            r[fa["sliding_speed"]] = ft.sliding_speed
            r[fa["true_mu"]] = ft.mu
            r[fa["true_mu_static"]] = ft.mu_static
            px, py, pz = ft.sole_position_in_world.tolist()
            r[fs["sole_position"]] = [px, py, pz]
            r[fa["patch"]] = _patch_index(self.patches, px, py)
            pred = loop.stack.predictors[i]
            r[fa["est_contact"]] = pred.contact
            r[fa["slip_detected"]] = pred.slip_detected
            r[fa["state"]] = pred.state
            axes = pred.axes
            mu_c = min(axis.f_c for axis in axes)
            if not self.coefficient:
                mu_c /= max(float(wrenches[i][2]), self.contact_threshold)
            r[fa["mu_estimate"]] = mu_c
            r[fs["est_c"]] = [axis.f_c for axis in axes]
            r[fs["est_s"]] = [axis.f_s for axis in axes]
            r[fs["est_st"]] = [axis.f_st for axis in axes]
            r[fs["est_suf"]] = [axis.f_suf for axis in axes]
        self.writer.commit_row(r)


def _unprefixed(by_name: Mapping[str, Any], foot: str) -> dict[str, Any]:
    """The entries of ``foot``'s columns (``left.stance``), by their unprefixed name."""
    prefix = f"{foot}."
    return {k[len(prefix) :]: v for k, v in by_name.items() if k.startswith(prefix)}


@functools.lru_cache(maxsize=16)
def _cone_rows(mu: float, facets: int) -> FloatArray:
    """:func:`friction_cone_rows`, kept for the mu values of the last ticks (read-only)."""
    rows = friction_cone_rows(mu, facets)
    rows.flags.writeable = False
    return rows


def _support_distance(model: RobotModel, stance: tuple[str, ...], zmp: FloatArray) -> float:
    """Signed distance (m) of ``zmp`` inside the support polygon of the ``stance`` feet, where
    the model puts their soles (not where the plan wanted them)."""
    corners: list[tuple[float, float]] = []  # (x, y) of each stance sole's corners, world
    corners_xy = model.corners_in_foot[:, :2]
    for f in stance:
        terms = model.frames[f]
        x, y, _ = terms.position_in_world.tolist()
        offsets = corners_xy @ terms.rotation_to_world[:2, :2].T
        corners += [(x + ox, y + oy) for ox, oy in offsets.tolist()]
    return signed_distance_inside_polygon_xy(float(zmp[0]), float(zmp[1]), convex_hull_xy(corners))


def slip_reaction_latencies(log: Mapping[str, npt.NDArray[Any]]) -> tuple[FloatArray, int]:
    """How long the controller keeps asking a slipping foot for more than the new estimate.

    For each onset of a detected slip (the predictor's ``slip_detected`` rising on a foot the
    controller has in stance), the time (s) from the onset to the first tick of the same
    stance at which the detector is quiet and the foot's QP force ratio
    :math:`|f_t| / f_n` (``qp_force``) is at or below its Coulomb estimate (``mu_estimate``).

    Returns:
        The latencies (s), and the number of onsets whose stance ended first.
    """
    t = np.asarray(log["t"], dtype=np.float64)
    out: list[float] = []
    unreached = 0
    for f in FOOT_NAMES:
        stance = np.asarray(log[f"{f}.stance"], dtype=bool)
        detected = np.asarray(log[f"{f}.slip_detected"], dtype=bool) & stance
        force = np.asarray(log[f"{f}.qp_force"], dtype=np.float64)
        mu = np.asarray(log[f"{f}.mu_estimate"], dtype=np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.hypot(force[:, 0], force[:, 1]) / force[:, 2]
        reached = stance & ~detected & (force[:, 2] > 0.0) & (ratio <= mu)
        starts, ends = mask_runs(stance)
        for onset in np.flatnonzero(detected & ~np.r_[False, detected[:-1]]):
            end = int(ends[np.searchsorted(starts, onset, side="right") - 1])
            hits = np.flatnonzero(reached[onset:end])
            if hits.size:
                out.append(float(t[onset + int(hits[0])] - t[onset]))
            else:
                unreached += 1
    return np.array(out), unreached


def _duration(settings: Settings, loop: ClosedLoop) -> tuple[float, bool]:
    """(simulated time to run, whether it ends when the walk finishes)."""
    if settings.run.duration > 0.0:
        return settings.run.duration, False
    plan = loop.stack.walker.pattern.plan
    return plan.t_end + settings.run.settle_time, True


def first_step_off_floor(
    settings: Settings, plan: FootstepPlan, duration: float, sole_size: tuple[float, float]
) -> PlannedStep | None:
    """The first planned step whose sole lands partly off the floor (``floor.x_range``,
    ``floor.y_range``), among those the run reaches: touch-down within ``duration`` of the
    plan's start and, with ``run.goal_distance``, up to the first landing at the goal
    (measured along ``run.path_direction`` from the feet's starting midpoint); None if none.
    """
    direction = np.asarray(settings.run.path_direction, dtype=np.float64)
    direction = direction / np.linalg.norm(direction)
    if not plan.steps:
        return None
    first = plan.steps[0]
    start = 0.5 * (
        np.array([first.liftoff.x_in_world, first.liftoff.y_in_world])
        + np.array([first.stance.x_in_world, first.stance.y_in_world])
    )
    half = 0.5 * np.array(sole_size[:2])
    offsets = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]]) * half
    (x0, x1), (y0, y1) = settings.floor.x_range, settings.floor.y_range
    goal = settings.run.goal_distance
    for step in plan.steps:
        if step.t_touchdown > plan.t_start + duration:
            return None
        landing = step.landing
        c, s = math.cos(landing.yaw_in_world), math.sin(landing.yaw_in_world)
        corners = offsets @ np.array([[c, s], [-s, c]]) + (landing.x_in_world, landing.y_in_world)
        if not (
            np.all((corners[:, 0] >= x0) & (corners[:, 0] <= x1))
            and np.all((corners[:, 1] >= y0) & (corners[:, 1] <= y1))
        ):
            return step
        along = float((np.array([landing.x_in_world, landing.y_in_world]) - start) @ direction)
        if goal > 0.0 and along >= goal:
            return None
    return None


def run_walk(
    settings: Settings,
    out_dir: str | Path,
    *,
    gui: bool = False,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Run one walk, writing ``log/``, ``metrics.json`` and ``config.toml`` in ``out_dir``.

    An interruption (Ctrl-C) stops the loop; what was logged is kept, the metrics of the
    part that ran are written (with ``"interrupted": true``) and the interrupt is re-raised.
    """
    out = prepare_out_dir(out_dir)
    write_resolved_config(out, settings, "walk")
    loop = ClosedLoop(settings, gui=gui, urdf_dir=out / "urdf")
    n_axes = len(loop.stack.predictors[0].axis_names)
    duration, _ = _duration(settings, loop)
    off = first_step_off_floor(
        settings, loop.stack.walker.pattern.plan, duration, loop.description.sole_size
    )
    if off is not None:
        logger.warning(
            "step %d (touch-down at %.1f s) lands at x = %.2f, y = %.2f m, off the floor "
            "(floor.x_range = [%g, %g], floor.y_range = [%g, %g] m): the walk steps off its "
            "edge; make the floor larger or the walk shorter (gait.n_steps, run.duration, "
            "run.goal_distance)",
            off.index,
            off.t_touchdown,
            off.landing.x_in_world,
            off.landing.y_in_world,
            *settings.floor.x_range,
            *settings.floor.y_range,
        )
    dt = settings.sim.dt_physics
    n_ticks = round(duration / dt)
    bar = (
        ProgressBar(duration, "walk", enabled=progress if progress is not None else None)
        if settings.run.progress
        else ProgressBar(duration, enabled=False)
    )
    interrupted = False
    fall_time: float | None = None
    goal = settings.run.goal_distance
    direction = np.asarray(settings.run.path_direction, dtype=np.float64)
    direction = direction / np.linalg.norm(direction)
    # The goal is measured as the metrics measure it: from the first logged row (the state
    # after the first tick), so that a walk stopped at the goal is one the metrics count.
    start_xy: npt.NDArray[np.float64] | None = None
    wall0 = time.perf_counter()
    ticks = 0
    columns = log_columns(n_axes, loop.description.n_joints)
    with RunLogWriter(out / "log", columns, settings.run.flush_every) as writer:
        rows = TickLogger(loop, writer)
        try:
            for _ in range(n_ticks):
                t = loop.reading.time
                _, _, output = loop.tick()
                rows.write(t, output)
                if start_xy is None:
                    start_xy = loop.truth.base_position_in_world[:2].copy()
                ticks += 1
                if loop.truth.fallen and fall_time is None:
                    fall_time = loop.truth.time
                    logger.info("fall detected at t = %.3f s", fall_time)
                if fall_time is not None and loop.truth.time - fall_time >= settings.run.fall_grace:
                    break
                if goal > 0.0 and fall_time is None:
                    gone = float((loop.truth.base_position_in_world[:2] - start_xy) @ direction)
                    if gone >= goal:
                        break
                bar.update(loop.truth.time, "FALLEN" if fall_time is not None else "")
        except KeyboardInterrupt:
            interrupted = True
        finally:
            bar.close()
            wall = time.perf_counter() - wall0
            qp_failures = loop.stack.walker.qp.failures
            reactions = loop.stack.walker.reactions
            counts: dict[str, Any] = {
                "mode": settings.reactions.mode,
                "slip_reactions": 0 if reactions is None else reactions.slip_reactions,
                "plan_checks": 0 if reactions is None else reactions.plan_checks,
                "plan_stops": 0 if reactions is None else reactions.stops,
            }
            check_ms = [] if reactions is None else [1e3 * s for s in reactions.plan_check_seconds]
            counts["plan_check_ms_median"] = float(np.median(check_ms)) if check_ms else None
            counts["plan_check_ms_max"] = max(check_ms) if check_ms else None
            invalid = loop.stack.invalid_samples()
            counts["invalid_samples"] = invalid
            counts["invalid_samples_total"] = int(sum(invalid.values()))
            faults = loop.stack.sensor_faults()
            counts["sensor_faults"] = faults
            counts["sensor_faults_total"] = {
                kind: int(sum(c[kind] for name, c in faults.items() if name != "stand_ins"))
                for kind in ("invalid", "gated", "bridged", "stuck")
            }
            probe = None if reactions is None else reactions.probe
            for outcome in ("held", "slipped", "cut"):
                counts[f"probes_{outcome}"] = (
                    0 if probe is None else sum(r.outcome == outcome for r in probe.records)
                )
            loop.close()
    log = read_run_log(out / "log")
    metrics = walk_metrics(log, settings, wall_seconds=wall, qp_failures=qp_failures)
    d = loop.description
    est = settings.estimator
    metrics.update(
        slide_friction_reading(
            log,
            foot_masses=d.foot_masses,
            ankle_in_sole=d.ankle_in_foot,
            sole_size=d.sole_size,
            torsion_radius=est.torsion_radius if est.force_source == "ankle" else 0.0,
            torsion_radius_model=est.torsion_radius_model,
            slip_speed=settings.metrics.slip_speed,
        )
    )
    metrics["interrupted"] = interrupted
    metrics["ticks"] = ticks
    counts["sigma_min_reached"] = float(np.min(log["sigma"])) if len(log["sigma"]) else None
    metrics.update(counts)
    write_json(out / "metrics.json", metrics)
    if interrupted:
        raise KeyboardInterrupt
    return metrics


def walk_metrics(
    log: dict[str, npt.NDArray[Any]],
    settings: Settings,
    *,
    wall_seconds: float,
    qp_failures: int,
) -> dict[str, Any]:
    """The figures of ``metrics.json`` from a walk log (see the README's metrics table)."""
    from slipwalk.metrics import compute_metrics

    goal = settings.run.goal_distance
    base = compute_metrics(
        log,
        settings.metrics,
        path_direction=settings.run.path_direction,
        goal_distance=goal if goal > 0.0 else None,
    )
    control = log["control_us"].astype(np.float64)
    sim_time = float(len(log["t"]) * settings.sim.dt_physics)
    stance_any = np.zeros(len(log["t"]), dtype=bool)
    leave = 0
    stance_ticks = 0
    for f in FOOT_NAMES:
        st = log[f"{f}.stance"] & log[f"{f}.true_contact"]
        stance_any |= log[f"{f}.stance"]
        fn = log[f"{f}.true_normal_force"].astype(np.float64)
        ftan = log[f"{f}.true_tangential_force"].astype(np.float64)
        mu = log[f"{f}.mu_qp"].astype(np.float64)
        loaded = st & (fn > 1.0)
        stance_ticks += int(np.count_nonzero(loaded))
        leave += int(np.count_nonzero(loaded & (ftan > mu * fn * (1 + 1e-6))))
    # The friction probe: how far the probed feet slid while the pair was on.
    probe_slip = 0.0
    for f in FOOT_NAMES:
        if f"{f}.probe_force" in log:
            on = log[f"{f}.probe_force"] > 0.0
            probe_slip += float(np.sum(log[f"{f}.sliding_speed"][on].astype(np.float64)))
    probe_slip *= settings.sim.dt_physics
    latencies, unreached = slip_reaction_latencies(log)
    margins = np.concatenate([log[f"{f}.qp_cone_margin"] for f in FOOT_NAMES])
    margins = margins[np.isfinite(margins)]
    # Single support: one foot on the ground for the controller (the plan's phase can say
    # single support while the swing foot is still loaded, or already down).
    single = (log["stance_count"] == 1) & np.isfinite(log["support_distance"])
    zmp_err = np.linalg.norm(log["zmp_measured"] - log["zmp_reference"], axis=1)
    zmp_err_single = zmp_err[single & np.isfinite(zmp_err)]
    # Walking speed: base displacement along the path between the first lift-off and the
    # last touch-down (the standing phases at the start and the end left out).
    single_idx = np.flatnonzero(log["phase"] == 1)
    walking_speed = None
    if single_idx.size >= 2:
        i0, i1 = int(single_idx[0]), int(single_idx[-1])
        if log["fell"][: i1 + 1].any():
            i1 = int(np.argmax(log["fell"]))
        direction = np.asarray(settings.run.path_direction, dtype=np.float64)
        direction /= np.linalg.norm(direction)
        dt_walk = float(log["t"][i1] - log["t"][i0])
        if dt_walk > 0.0:
            shift = log["base_position"][i1, :2] - log["base_position"][i0, :2]
            walking_speed = float(shift @ direction) / dt_walk
    metrics: dict[str, Any] = {
        **base,
        "walking_speed_mps": walking_speed,
        "qp_failures": int(qp_failures),
        "qp_solved_share": float(np.mean(log["qp_ok"])) if len(control) else None,
        # Ticks solved on the equality path (controller.qp.equality_first): no ProxQP call.
        "qp_equality_path_share": float(np.mean(log["qp_equality_path"]))
        if len(control) and "qp_equality_path" in log
        else None,
        "tick_us_median": float(np.median(control)) if len(control) else None,
        "tick_us_p99": float(np.percentile(control, 99)) if len(control) else None,
        "tick_us_max": float(np.max(control)) if len(control) else None,
        # The 1 kHz budget: control ticks (without the physics step) longer than 1 ms.
        "ticks_over_1ms": int(np.count_nonzero(control > 1000.0)),
        "physics_us_median": float(np.median(log["physics_us"])) if len(control) else None,
        "real_time_factor": sim_time / wall_seconds if wall_seconds > 0 else None,
        "probe_slip_distance_m": probe_slip,
        "slip_reaction_latency_s_median": float(np.median(latencies)) if latencies.size else None,
        "slip_reaction_latency_s_max": float(np.max(latencies)) if latencies.size else None,
        "slip_reactions_unreached": unreached,
        "qp_cone_violations": int(np.count_nonzero(margins < -1e-3)),
        "qp_cone_min_margin_n": float(margins.min()) if margins.size else None,
        "sim_force_outside_cone_share": leave / stance_ticks if stance_ticks else None,
        "zmp_inside_support_share_single": float(np.mean(log["support_distance"][single] > 0))
        if np.any(single)
        else None,
        "zmp_min_support_distance_m_single": float(np.min(log["support_distance"][single]))
        if np.any(single)
        else None,
        "zmp_error_m_rms_single": float(np.sqrt(np.mean(zmp_err_single**2)))
        if zmp_err_single.size
        else None,
        "zmp_error_m_max_single": float(np.max(zmp_err_single)) if zmp_err_single.size else None,
        **base_velocity_errors(log, settings.metrics.slip_speed),
        **friction_use(log),
    }
    return metrics


def friction_use(
    log: Mapping[str, npt.NDArray[Any]], min_normal_force: float = 30.0
) -> dict[str, float | int | None]:
    """The friction the walk used where one foot carried it (ground truth): the ratio of the
    true tangential to the true normal force of the only foot in true contact, loaded with
    more than ``min_normal_force`` (N), over the ticks before the first ``fell`` tick;
    median, 95th percentile and maximum, and the number of such ticks.

    This is what a gait demands of the floor in single support, whatever the plan assumed:
    compare it with the plan check's ``max |c''| / g`` of the same gait (the cart-table
    model leaves out the swing leg and the balance feedback). A foot that sticks stays at or
    below the floor's coefficient; a sliding one sits at its kinetic friction.
    """
    n = len(log["t"])
    fell = np.flatnonzero(log["fell"])
    walking = np.arange(n) < (int(fell[0]) if fell.size else n)
    contact = {f: log[f"{f}.true_contact"].astype(bool) for f in FOOT_NAMES}
    ratios = []
    for f, other in (("left", "right"), ("right", "left")):
        fn = log[f"{f}.true_normal_force"].astype(np.float64)
        alone = walking & contact[f] & ~contact[other] & (fn > min_normal_force)
        ratios.append(log[f"{f}.true_tangential_force"][alone].astype(np.float64) / fn[alone])
    ratio = np.concatenate(ratios)
    ratio = ratio[np.isfinite(ratio)]
    if not ratio.size:
        return {
            "friction_ratio_single_support_median": None,
            "friction_ratio_single_support_p95": None,
            "friction_ratio_single_support_max": None,
            "friction_ratio_single_support_ticks": 0,
        }
    return {
        "friction_ratio_single_support_median": float(np.median(ratio)),
        "friction_ratio_single_support_p95": float(np.percentile(ratio, 95)),
        "friction_ratio_single_support_max": float(np.max(ratio)),
        "friction_ratio_single_support_ticks": int(ratio.size),
    }


def slide_friction_reading(
    log: Mapping[str, npt.NDArray[Any]],
    *,
    foot_masses: tuple[float, float],
    ankle_in_sole: tuple[tuple[float, float, float], tuple[float, float, float]],
    sole_size: tuple[float, float],
    torsion_radius: float,
    torsion_radius_model: str,
    slip_speed: float,
    min_normal_force: float = 300.0,
) -> dict[str, float | int | None]:
    r"""How well the slip predictor's input reads a floor where it matters: on the ticks at
    which the only foot in true contact slides faster than ``slip_speed`` (m/s, truth) under
    more than ``min_normal_force`` (N) before any fall, the friction magnitude the predictor
    takes from the ankle sensors, :math:`|F_f| / F_N` with :math:`F_f = F_t - m_f \ddot p`
    (Eq. 5) and, with ``torsion_radius > 0``, the sole's torsion added on its limit surface
    (:mod:`slipwalk.estimation.torsion`), divided by the floor's true coefficient there; median,
    quartiles and the number of ticks. A sliding sole is on its limit surface, so 1 is a
    perfect reading; forces only, a sole that turns as it slides reads below 1.
    """
    from slipwalk.estimation.torsion import corner_torsion_radius

    n = len(log["t"])
    fell = np.flatnonzero(log["fell"])
    walking = np.arange(n) < (int(fell[0]) if fell.size else n)
    readings = []
    for i, (f, other) in enumerate((("left", "right"), ("right", "left"))):
        fn_true = log[f"{f}.true_normal_force"].astype(np.float64)
        mu = log[f"{f}.true_mu"].astype(np.float64)
        sel = (
            walking
            & log[f"{f}.true_contact"].astype(bool)
            & ~log[f"{other}.true_contact"].astype(bool)
            & (fn_true > min_normal_force)
            & (log[f"{f}.sliding_speed"].astype(np.float64) > slip_speed)
            & np.isfinite(mu)
            & (mu > 0.0)
        )
        w = log[f"{f}.wrench"][sel].astype(np.float64)
        a = log[f"{f}.foot_accel"][sel].astype(np.float64)
        fz = w[:, 2]
        ok = fz > 0.0
        w, a, fz, mu_sel = w[ok], a[ok], fz[ok], mu[sel][ok]
        # The predictor's input: the force on the foot (the sensor's, negated) less m_f a.
        ffx = -w[:, 0] - foot_masses[i] * a[:, 0]
        ffy = -w[:, 1] - foot_masses[i] * a[:, 1]
        magnitude2 = ffx**2 + ffy**2
        if torsion_radius > 0.0:
            h = abs(ankle_in_sole[i][2])
            px = -(w[:, 4] + h * w[:, 0]) / fz
            py = (w[:, 3] - h * w[:, 1]) / fz
            mz = w[:, 5] - px * w[:, 1] + py * w[:, 0]
            rho = np.full(len(fz), torsion_radius)
            if torsion_radius_model == "sole_corners":
                half = (0.5 * sole_size[0], 0.5 * sole_size[1])
                ox, oy = ankle_in_sole[i][0], ankle_in_sole[i][1]
                per_sample = np.array(
                    [
                        corner_torsion_radius(x + ox, y + oy, *half)
                        for x, y in zip(px, py, strict=True)
                    ]
                )
                rho = np.maximum(rho, np.nan_to_num(per_sample, nan=torsion_radius))
            magnitude2 = magnitude2 + (mz / rho) ** 2
        readings.append(np.sqrt(magnitude2) / fz / mu_sel)
    reading = np.concatenate(readings)
    reading = reading[np.isfinite(reading)]
    if not reading.size:
        return {
            "slide_reading_over_mu_median": None,
            "slide_reading_over_mu_p25": None,
            "slide_reading_over_mu_p75": None,
            "slide_reading_ticks": 0,
        }
    return {
        "slide_reading_over_mu_median": float(np.median(reading)),
        "slide_reading_over_mu_p25": float(np.percentile(reading, 25)),
        "slide_reading_over_mu_p75": float(np.percentile(reading, 75)),
        "slide_reading_ticks": int(reading.size),
    }


def base_velocity_errors(
    log: Mapping[str, npt.NDArray[Any]], slip_speed: float
) -> dict[str, float | None]:
    """Horizontal base velocity error against the truth (m/s), RMS over the run and over the
    ticks at which a stance foot slides faster than ``slip_speed`` (truth), and the maximum
    over those: for the controller's base state (``base_velocity_*``), the odometry's and
    the CoM filter's (once started), which every walk logs side by side."""
    true_v = log["base_velocity"][:, :2].astype(np.float64)
    sliding = np.zeros(len(true_v), dtype=bool)
    for f in FOOT_NAMES:
        sliding |= log[f"{f}.stance"] & (log[f"{f}.sliding_speed"] > slip_speed)
    out: dict[str, float | None] = {}
    for key, column in (
        ("base_velocity", "est_base_velocity"),
        ("odometry_velocity", "odometry_base_velocity"),
        ("com_filter_velocity", "com_filter_base_velocity"),
    ):
        if column not in log:
            continue
        err = np.linalg.norm(log[column][:, :2] - true_v, axis=1)
        ok = np.isfinite(err)
        during = ok & sliding
        out[f"{key}_error_rms_mps"] = float(np.sqrt(np.mean(err[ok] ** 2))) if ok.any() else None
        out[f"{key}_error_rms_mps_sliding"] = (
            float(np.sqrt(np.mean(err[during] ** 2))) if during.any() else None
        )
        out[f"{key}_error_max_mps_sliding"] = float(np.max(err[during])) if during.any() else None
    return out
