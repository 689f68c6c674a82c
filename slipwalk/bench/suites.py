r"""Benchmarks of the per-tick code (``slipwalk bench``): medians over repeated runs.

Timings are wall-clock with ``time.perf_counter`` on the current machine (a busy neighbour
moves them by tens of per cent: read them with the load average that
:func:`machine_info` records). The 1 kHz control budget is 1000 us per tick. The suites:

* ``estimator``: the slip predictor of both feet per tick, and batch replay, compiled and
  against the per-sample reference loop in the same run (:func:`bench_estimator`).
* ``controller``: a headless walk of the scenario (:func:`record_walk`): the control tick
  without the physics step (:attr:`ClosedLoop.control_us`: estimators, walker, QP), the
  physics step (:attr:`ClosedLoop.physics_us`: ``World.step``, sensors and ground truth
  included), the QP's assembly and solve (:attr:`QpResult.assemble_us`,
  :attr:`QpResult.solve_us`), and the real-time factor, simulated time over the wall time of
  the ticks (no logging) (:func:`bench_controller`).
* ``qp``: the QP of one single-support and one double-support tick of that walk, exported
  from :class:`~slipwalk.controller.wbc.WholeBodyQP` (:func:`export_qp`) and solved through
  ``qpsolvers`` by every installed backend (:func:`bench_qp_backends`).
* ``placo``: the same two states and task accelerations given to placo's DynamicsSolver
  (:mod:`slipwalk.bench.placo_dynamics`), and our walking pattern against placo's
  WalkPatternGenerator on the scenario's footsteps (:mod:`slipwalk.bench.placo_crosscheck`)
  (:func:`bench_placo`).
* ``loop``: a walk with its log, every stage of the tick timed, and the whole step's ratio
  to ``stepSimulation`` measured in the same run (:mod:`slipwalk.bench.loop`).
* ``contact_force``: the paper's contact forces from the dynamic model against the
  simulator's (:mod:`slipwalk.bench.contact_force`).
* ``mpc``: the CoM MPC against the preview controller's unchanged plan when the friction
  limit drops, on the scenario's gait (:mod:`slipwalk.bench.mpc`).

A suite, a snapshot or a backend that fails is reported as ``{"error": "..."}`` in its place;
:func:`run_bench` never raises for a failing part.
"""

from __future__ import annotations

import copy
import logging
import math
import os
import platform
import statistics
import tempfile
import time
import warnings
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.controller.footsteps import Footstep
from slipwalk.controller.walk_pattern import PatternSample
from slipwalk.controller.walker import Walker, WalkerOutput
from slipwalk.controller.wbc import WholeBodyQP
from slipwalk.core.errors import SlipwalkError
from slipwalk.estimation.config import EstimatorConfig
from slipwalk.estimation.slip_predictor import (
    FootSlipPredictor,
    predict_batch,
    predict_batch_reference,
)
from slipwalk.estimation.synthetic import SyntheticFoot, simulate_foot
from slipwalk.settings import Settings
from slipwalk.sim.robot import RobotDescription

__all__ = [
    "BUDGET_US",
    "PLACO_RATIO_TARGET",
    "SUITES",
    "BenchError",
    "ExportedQp",
    "WalkRecord",
    "WalkSnapshot",
    "bench_controller",
    "bench_estimator",
    "bench_placo",
    "bench_qp_backends",
    "export_qp",
    "machine_info",
    "record_walk",
    "run_bench",
    "split_inequalities",
    "time_blocks",
]

logger = logging.getLogger(__name__)
FloatArray = npt.NDArray[np.float64]

BUDGET_US = 1000.0
#: Our QP should be no slower than this many times placo's DynamicsSolver.
PLACO_RATIO_TARGET = 1.5
SUITES = ("estimator", "controller", "qp", "placo", "contact_force", "loop", "mpc")
WALK_SECONDS = 4.0  # s of the default walk (3 steps of the straight gait)
QUICK_WALK_SECONDS = 2.0  # s: the first step and the double support after it
QUICK_WPG_STEPS = 4  # steps of the placo WalkPatternGenerator comparison in --quick

# Options given to qpsolvers per backend: tight enough that the agreement measures the
# problem, not the tolerance (our ProxQP solve in the loop stops at eps_abs = 1e-6).
_BACKEND_OPTIONS: dict[str, dict[str, Any]] = {
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
    "osqp": {"eps_abs": 1e-8, "eps_rel": 1e-8, "polishing": True, "max_iter": 20000,
             "raise_error": False},
    "piqp": {"eps_abs": 1e-9, "eps_rel": 1e-9},
}  # fmt: skip


class BenchError(SlipwalkError, RuntimeError):
    """A part of the benchmark cannot run (the message says why); reported, never fatal."""


def _error(exc: BaseException) -> dict[str, str]:
    return {"error": f"{type(exc).__name__}: {exc}"}


def _median_p99(values: Sequence[float] | FloatArray) -> dict[str, float]:
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return {"median": math.nan, "p99": math.nan}
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99))}


def _median_or_nan(values: FloatArray) -> float:
    return float(np.median(values)) if len(values) else math.nan


def machine_info() -> dict[str, Any]:
    """Python version, CPU, CPU count and the load averages (1, 5, 15 min) now."""
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover - not on Linux
        load = []
    return {
        "python": platform.python_version(),
        "processor": platform.machine(),
        "cpu_count": os.cpu_count(),
        "load_average_1_5_15min": load,
        "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


# -- estimator -----------------------------------------------------------------------------


def time_blocks(fn: Callable[[], Any], calls_per_block: int, blocks: int) -> list[float]:
    """Microseconds per call of ``fn`` in each of ``blocks`` blocks."""
    out = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(calls_per_block):
            fn()
        out.append((time.perf_counter() - t0) / calls_per_block * 1e6)
    return out


def _two_feet_ticker(cfg: EstimatorConfig, cols: list[list[float]]) -> Callable[[], None]:
    """A callable that runs one tick of both feet's predictors on the next recorded sample."""
    left, right = FootSlipPredictor(cfg), FootSlipPredictor(cfg)
    n = len(cols[0])
    k = 0

    def tick() -> None:
        nonlocal k
        i = k % n
        j = (i + n // 2) % n
        left.update(cols[0][i], cols[1][i], cols[2][i], cols[3][i], cols[4][i])
        right.update(cols[0][j], cols[1][j], cols[2][j], cols[3][j], cols[4][j])
        k += 1

    return tick


def _replay_rates(
    replay: Callable[[EstimatorConfig, dict[str, Any]], Any],
    cfg: EstimatorConfig,
    signals: dict[str, Any],
    runs: int,
) -> list[float]:
    """Samples per second of ``replay(cfg, signals)`` in each of ``runs`` runs."""
    n = len(signals["fx"])
    rates = []
    for _ in range(runs):
        t0 = time.perf_counter()
        replay(cfg, signals)
        rates.append(n / (time.perf_counter() - t0))
    return rates


def bench_estimator(samples: int = 20000, blocks: int = 15) -> dict[str, Any]:
    """Predictor update for both feet (us per tick) and batch replay (samples per second).

    The replay is timed twice in the same run: compiled (:func:`predict_batch`, the median of
    25 runs) and the per-sample Python loop it must equal bit for bit
    (:func:`predict_batch_reference`, 3 runs), with their ratio. The first replay of the
    process (numba's import and the kernel's compilation, or its load from numba's cache) is
    timed apart (``batch_first_call_s``) and kept out of the rates.
    """
    data = simulate_foot(SyntheticFoot(seed=1))
    cols = [list(map(float, data[c])) for c in ("fx", "fy", "fz", "ax", "ay")]
    signals = {c: data[c] for c in ("fx", "fy", "fz", "ax", "ay")}
    t0 = time.perf_counter()
    predict_batch(EstimatorConfig(), signals)
    results: dict[str, Any] = {"batch_first_call_s": time.perf_counter() - t0}
    for name, cfg in (
        ("paper_xy_force", EstimatorConfig()),
        ("norm_coefficient", EstimatorConfig(axes="norm", domain="coefficient")),
    ):
        per_tick = time_blocks(_two_feet_ticker(cfg, cols), samples // blocks, blocks)
        med = statistics.median(per_tick)
        predict_batch(cfg, signals)  # warm-up
        kernel = statistics.median(_replay_rates(predict_batch, cfg, signals, 25))
        reference = statistics.median(_replay_rates(predict_batch_reference, cfg, signals, 3))
        results[name] = {
            "update_both_feet_us_median": med,
            "update_both_feet_us_p90": sorted(per_tick)[int(0.9 * (len(per_tick) - 1))],
            "share_of_1khz_budget": med / BUDGET_US,
            "batch_samples_per_s_median": kernel,
            "batch_reference_samples_per_s_median": reference,
            "batch_kernel_over_reference": kernel / reference,
        }
    return results


# -- the walk ------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class ExportedQp:
    r"""One solved QP of :class:`WholeBodyQP`, in ProxQP's form.

    .. math::

        \min_x \tfrac12 x^T H x + g^T x \quad\text{s.t.}\quad A x = b,\;
        lo \le C x \le hi

    with :math:`x = [\dot v;\ f / s]` (accelerations, corner forces in units of the force
    scale ``s``). ``lo`` and ``hi`` hold ``-inf`` / ``+inf`` for one-sided rows.

    Attributes:
        H, g, A, b, C, lo, hi: The problem.
        x: Our solution of it (equality path or ProxQP), as the controller used it.
        stance: Feet in contact.
        nv: Number of accelerations (the first ``nv`` entries of ``x``).
    """

    H: FloatArray
    g: FloatArray
    A: FloatArray
    b: FloatArray
    C: FloatArray
    lo: FloatArray
    hi: FloatArray
    x: FloatArray
    stance: tuple[str, ...]
    nv: int


def export_qp(qp: WholeBodyQP, stance: tuple[str, ...]) -> ExportedQp:
    """Copy the QP of ``stance`` as last solved by ``qp``, with its solution.

    Reads the per-contact-set buffers of :class:`WholeBodyQP` (its ``_structures``: the
    export is a benchmark of that very problem); call it right after a successful solve.

    Raises:
        BenchError: no solved QP for ``stance``, or the buffers are not where expected.
    """
    structures = getattr(qp, "_structures", None)
    if not isinstance(structures, dict):
        raise BenchError("WholeBodyQP has no _structures: controller/wbc.py changed its layout")
    st = structures.get(stance)
    if st is None or not getattr(st, "has_solution", False):
        raise BenchError(f"no QP solved yet for stance {stance}")

    try:
        qp.complete_problem(stance)  # the equality path leaves ProxQP's rows unwritten
    except (AttributeError, ValueError) as exc:
        raise BenchError(f"cannot complete the QP of stance {stance}: {exc}") from None

    def copy_of(name: str) -> FloatArray:
        return np.array(getattr(st, name), dtype=np.float64)

    try:
        return ExportedQp(
            H=copy_of("H"),
            g=copy_of("g"),
            A=copy_of("A"),
            b=copy_of("b"),
            C=copy_of("C"),
            lo=copy_of("lo"),
            hi=copy_of("hi"),
            x=np.array(st.solution, dtype=np.float64),
            stance=stance,
            nv=qp.model.nv,
        )
    except AttributeError as exc:
        raise BenchError(f"cannot read the QP buffers of WholeBodyQP: {exc}") from None


@dataclass(frozen=True, eq=False)
class WalkSnapshot:
    """The state and QP of one tick of the walk (copies).

    Attributes:
        name: ``"single_support"`` or ``"double_support"``.
        time: Tick time (s).
        stance: Feet the QP treated as in contact.
        q, v: The estimated state the walker used (pinocchio's free-flyer convention).
        sample: The walking pattern at that tick.
        com_acceleration: The CoM acceleration the walker asked of the QP (m/s^2).
        mu: Friction coefficient per foot given to the QP.
        qp: The QP as solved in the loop, or None (see ``qp_error``).
        qp_error: Why the QP could not be exported ("" when it was).
    """

    name: str
    time: float
    stance: tuple[str, ...]
    q: FloatArray
    v: FloatArray
    sample: PatternSample
    com_acceleration: FloatArray
    mu: dict[str, float]
    qp: ExportedQp | None
    qp_error: str = ""


@dataclass(eq=False)
class WalkRecord:
    """What :func:`record_walk` measured (per-tick arrays in tick order).

    Attributes:
        dt: Control period (s).
        control_us, physics_us: Per tick (us).
        solve_us, assemble_us: Per tick, the QP (us).
        iterations: ProxQP iterations per tick.
        equality_path: The equality-first solution was the optimum (ProxQP not called).
        n_stance: Feet in the QP's contact set per tick (1 or 2).
        qp_ok: The QP was solved (not a fallback) per tick.
        wall_s: Wall time of the ticks (s).
        description: The robot.
        initial_feet: Left and right sole poses before the first step.
        base_height_end: Height of the base at the end (m), from the simulator's truth.
        snapshots: ``"single_support"`` and ``"double_support"`` when reached.
    """

    dt: float
    control_us: FloatArray
    physics_us: FloatArray
    solve_us: FloatArray
    assemble_us: FloatArray
    iterations: npt.NDArray[np.int64]
    equality_path: npt.NDArray[np.bool_]
    n_stance: npt.NDArray[np.int64]
    qp_ok: npt.NDArray[np.bool_]
    wall_s: float
    description: RobotDescription
    initial_feet: tuple[Footstep, Footstep]
    base_height_end: float
    snapshots: dict[str, WalkSnapshot] = field(default_factory=dict)

    @property
    def simulated_s(self) -> float:
        """Simulated time (s)."""
        return len(self.control_us) * self.dt


def _snapshot_name(sample: PatternSample, stance: tuple[str, ...], taken: set[str]) -> str:
    """The snapshot this tick is, if any: mid single support of the first step, then mid
    double support after it (both feet in the QP's contact set)."""
    if sample.phase_progress < 0.5:
        return ""
    if "single_support" not in taken and sample.phase == "single_support" and len(stance) == 1:
        return "single_support"
    if (
        "single_support" in taken
        and "double_support" not in taken
        and sample.phase == "double_support"
        and len(stance) == 2
    ):
        return "double_support"
    return ""


def record_walk(
    settings: Settings,
    duration: float,
    *,
    urdf_dir: Path,
    stop_after_snapshots: bool = False,
) -> WalkRecord:
    """Walk ``duration`` simulated seconds of the scenario headless, timing every tick.

    Takes a :class:`WalkSnapshot` at mid single support of the first step and at mid double
    support after it.

    Args:
        settings: The scenario.
        duration: Simulated seconds (> 0).
        urdf_dir: Where the robot's URDF is written (it must outlive the record's use).
        stop_after_snapshots: Stop as soon as both snapshots are taken.
    """
    from slipwalk.closed_loop import ClosedLoop

    if not duration > 0.0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    loop = ClosedLoop(settings, urdf_dir=urdf_dir)
    try:
        dt = settings.gait.dt_control
        n = max(1, round(duration / dt))
        control = np.zeros(n)
        physics = np.zeros(n)
        solve = np.zeros(n)
        assemble = np.zeros(n)
        iterations = np.zeros(n, dtype=np.int64)
        equality = np.zeros(n, dtype=np.bool_)
        n_stance = np.zeros(n, dtype=np.int64)
        ok = np.zeros(n, dtype=np.bool_)
        snapshots: dict[str, WalkSnapshot] = {}
        plan = loop.stack.walker.pattern.plan
        initial_feet = (plan.initial_foot("left"), plan.initial_foot("right"))
        wall = 0.0
        k = 0
        truth = loop.truth
        while k < n:
            t0 = time.perf_counter()
            _, truth, out = loop.tick()
            wall += time.perf_counter() - t0
            control[k] = loop.control_us
            physics[k] = loop.physics_us
            solve[k] = out.qp.solve_us
            assemble[k] = out.qp.assemble_us
            iterations[k] = out.qp.iterations
            equality[k] = out.qp.path == "equality"
            n_stance[k] = len(out.stance)
            ok[k] = out.qp.ok
            k += 1
            name = _snapshot_name(out.pattern, out.stance, set(snapshots)) if out.qp.ok else ""
            if name:
                snapshots[name] = _take_snapshot(name, loop.stack.walker, out)
                if stop_after_snapshots and len(snapshots) == 2:
                    break
        return WalkRecord(
            dt=dt,
            control_us=control[:k],
            physics_us=physics[:k],
            solve_us=solve[:k],
            assemble_us=assemble[:k],
            iterations=iterations[:k],
            equality_path=equality[:k],
            n_stance=n_stance[:k],
            qp_ok=ok[:k],
            wall_s=wall,
            description=loop.description,
            initial_feet=initial_feet,
            base_height_end=float(truth.base_position_in_world[2]),
            snapshots=snapshots,
        )
    finally:
        loop.close()


def _take_snapshot(name: str, walker: Walker, out: WalkerOutput) -> WalkSnapshot:
    try:
        exported: ExportedQp | None = export_qp(walker.qp, tuple(out.stance))
        error = ""
    except BenchError as exc:
        exported, error = None, str(exc)
    model = walker.model
    return WalkSnapshot(
        name=name,
        time=float(out.pattern.t),
        stance=tuple(out.stance),
        q=model.q.copy(),
        v=model.v.copy(),
        sample=copy.deepcopy(out.pattern),
        com_acceleration=np.array(out.com_acceleration_command, dtype=np.float64),
        mu={k: float(v) for k, v in out.mu.items()},
        qp=exported,
        qp_error=error,
    )


def bench_controller(record: WalkRecord) -> dict[str, Any]:
    """Per-tick timings of the walk (us): control tick, physics step, QP; real-time factor."""
    ds = record.n_stance == 2
    ss = record.n_stance == 1
    control_med = float(np.median(record.control_us))
    physics_med = float(np.median(record.physics_us))
    return {
        "walk_s": record.simulated_s,
        "ticks": len(record.control_us),
        "control_tick_us": _median_p99(record.control_us),
        "physics_step_us": _median_p99(record.physics_us),
        "qp_solve_us": _median_p99(record.solve_us),
        "qp_assemble_us": _median_p99(record.assemble_us),
        "qp_solve_us_median_single_support": _median_p99(record.solve_us[ss])["median"],
        "qp_solve_us_median_double_support": _median_p99(record.solve_us[ds])["median"],
        "qp_assemble_us_median_single_support": _median_p99(record.assemble_us[ss])["median"],
        "qp_assemble_us_median_double_support": _median_p99(record.assemble_us[ds])["median"],
        "qp_iterations_median": float(np.median(record.iterations)),
        "qp_equality_path_share": float(np.mean(record.equality_path)),
        "qp_solve_us_median_equality_path": _median_or_nan(record.solve_us[record.equality_path]),
        "qp_solve_us_median_proxqp": _median_or_nan(
            record.solve_us[record.qp_ok & ~record.equality_path]
        ),
        "qp_fallback_ticks": int(np.count_nonzero(~record.qp_ok)),
        "share_of_1khz_budget": (control_med + physics_med) / BUDGET_US,
        "wall_s": record.wall_s,
        "real_time_factor": record.simulated_s / record.wall_s if record.wall_s > 0 else math.nan,
        "base_height_end_m": record.base_height_end,
    }


# -- QP backends -----------------------------------------------------------------------------


def split_inequalities(
    C: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Two-sided rows ``lo <= C x <= hi`` as one-sided ``G x <= h``.

    A row with a finite ``hi`` gives ``C_i x <= hi_i``; one with a finite ``lo`` gives
    ``-C_i x <= -lo_i``; infinite bounds give no row.
    """
    upper = np.isfinite(hi)
    lower = np.isfinite(lo)
    G = np.vstack([C[upper], -C[lower]])
    h = np.concatenate([hi[upper], -lo[lower]])
    return G, h


def _violation(problem: ExportedQp, x: FloatArray) -> float:
    eq = np.abs(problem.A @ x - problem.b)
    cx = problem.C @ x
    with np.errstate(invalid="ignore"):
        over = np.maximum(cx - problem.hi, 0.0)
        under = np.maximum(problem.lo - cx, 0.0)
    return float(max(eq.max(initial=0.0), np.nanmax(over), np.nanmax(under)))


def _solve_backend(
    problem: ExportedQp, G: FloatArray, h: FloatArray, name: str, repeats: int
) -> dict[str, Any]:
    import qpsolvers

    options = dict(_BACKEND_OPTIONS.get(name, {}))
    P: Any = problem.H
    Gm: Any = G
    Am: Any = problem.A
    if name in qpsolvers.sparse_solvers and name not in qpsolvers.dense_solvers:
        import scipy.sparse as sp

        P, Gm, Am = sp.csc_matrix(P), sp.csc_matrix(Gm), sp.csc_matrix(Am)
    times = []
    x = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a backend's chatter is not the benchmark's result
        for _ in range(repeats):
            t0 = time.perf_counter()
            x = qpsolvers.solve_qp(P, problem.g, Gm, h, Am, problem.b, solver=name, **options)
            times.append((time.perf_counter() - t0) * 1e6)
            if x is None:
                break
    if x is None or not np.all(np.isfinite(x)):
        return {"error": f"{name} found no solution", "options": options}
    x = np.asarray(x, dtype=np.float64)
    return {
        "solve_us_median": statistics.median(times),
        "x_max_abs_difference": float(np.max(np.abs(x - problem.x))),
        "acceleration_max_abs_difference": float(
            np.max(np.abs(x[: problem.nv] - problem.x[: problem.nv]))
        ),
        "constraint_violation": _violation(problem, x),
        "options": options,
    }


def bench_qp_backends(
    problems: dict[str, ExportedQp],
    *,
    repeats: int = 30,
    solvers: Iterable[str] | None = None,
) -> dict[str, Any]:
    """Solve each exported QP with every ``qpsolvers`` backend and compare with ours.

    For each problem: sizes, the smallest eigenvalue of ``H``, our solution's constraint
    violation, and per backend the median wall time of ``qpsolvers.solve_qp`` over
    ``repeats`` cold calls (us; qpsolvers' conversions included, dense-to-sparse conversion
    for sparse-only backends excluded), the max abs difference of ``x`` from our ProxQP
    solution (mixed units: accelerations, then forces in units of the force scale), that of
    the accelerations alone, and the worst constraint violation of its solution.

    Args:
        problems: Exported QPs by name.
        repeats: Timed solves per backend.
        solvers: Backends to try (default ``qpsolvers.available_solvers``).
    """
    import qpsolvers

    names = list(qpsolvers.available_solvers if solvers is None else solvers)
    out: dict[str, Any] = {"available_solvers": list(qpsolvers.available_solvers)}
    for key, problem in problems.items():
        G, h = split_inequalities(problem.C, problem.lo, problem.hi)
        entry: dict[str, Any] = {
            "stance": list(problem.stance),
            "n_variables": int(problem.H.shape[0]),
            "n_equalities": int(problem.A.shape[0]),
            "n_two_sided_rows": int(problem.C.shape[0]),
            "n_one_sided_rows": int(G.shape[0]),
            "hessian_min_eigenvalue": float(np.linalg.eigvalsh(problem.H).min()),
            "ours_constraint_violation": _violation(problem, problem.x),
        }
        results: dict[str, Any] = {}
        for name in names:
            try:
                results[name] = _solve_backend(problem, G, h, name, repeats)
            except Exception as exc:  # a backend's failure is a result, not a crash
                results[name] = _error(exc)
        entry["solvers"] = results
        out[key] = entry
    return out


# -- placo ---------------------------------------------------------------------------------


def _placo_dynamics(record: WalkRecord, settings: Settings, repeats: int) -> dict[str, Any]:
    from slipwalk.bench.placo_dynamics import (
        PlacoDynamics,
        compare_dynamics_with_placo,
        reference_tasks,
    )
    from slipwalk.closed_loop import robot_model_of

    d = record.description
    model = robot_model_of(d)
    cfg = settings.controller
    placo_dyn = PlacoDynamics(d.urdf_path, model, cfg)
    out: dict[str, Any] = {}
    ratios: dict[str, Any] = {"target": PLACO_RATIO_TARGET}
    for key in ("single_support", "double_support"):
        snap = record.snapshots.get(key)
        if snap is None:
            out[key] = {"error": f"the walk ({record.simulated_s:g} s) never reached {key}"}
            continue
        try:
            model.update(snap.q, snap.v)
            tasks = reference_tasks(
                model,
                snap.sample,
                snap.stance,
                snap.com_acceleration,
                cfg,
                d.standing_joint_positions,
                snap.mu,
            )
            c = compare_dynamics_with_placo(
                model, cfg, snap.q, snap.v, tasks, placo_dyn, repeats=repeats
            )
        except Exception as exc:  # placo's failure is a result
            out[key] = _error(exc)
            continue
        in_loop = record.n_stance == len(snap.stance)
        loop_solve = float(np.median(record.solve_us[in_loop]))
        loop_assemble = float(np.median(record.assemble_us[in_loop]))
        nv = model.nv
        posture_in_h = (
            None
            if snap.qp is None
            else bool(np.all(np.diag(snap.qp.H)[6:nv] >= cfg.posture.weight))
        )
        out[key] = {
            "time_s": snap.time,
            # Whether our Hessian (as exported from the loop) holds the posture weight on the
            # joint accelerations, as controller/wbc.py's cost says it should.
            "ours_hessian_has_posture_weight": posture_in_h,
            "stance": list(c.stance),
            "ours_ok": c.ours_ok,
            "placo_success": c.placo_success,
            "torque_max_abs_difference_nm": c.torque_max_abs_difference,
            "torque_rms_difference_nm": c.torque_rms_difference,
            "force_max_abs_difference_n": c.force_max_abs_difference,
            "moment_max_abs_difference_nm": c.moment_max_abs_difference,
            "acceleration_max_abs_difference": c.acceleration_max_abs_difference,
            "com_acceleration_error_ours_mps2": c.com_acceleration_error_ours,
            "com_acceleration_error_placo_mps2": c.com_acceleration_error_placo,
            "trunk_acceleration_error_ours_radps2": c.trunk_acceleration_error_ours,
            "trunk_acceleration_error_placo_radps2": c.trunk_acceleration_error_placo,
            "force_ours_in_world_n": {f: v.tolist() for f, v in c.force_ours_in_world.items()},
            "force_placo_in_world_n": {f: v.tolist() for f, v in c.force_placo_in_world.items()},
            "torques_ours_nm": c.torques_ours.tolist(),
            "torques_placo_nm": c.torques_placo.tolist(),
            "placo_solve_us_median": c.placo_solve_us,
            "placo_update_us_median": c.placo_update_us,
            "ours_cold_solve_us_median": c.ours_solve_us,
            "ours_cold_assemble_us_median": c.ours_assemble_us,
            "ours_update_us_median": c.ours_update_us,
            "ours_in_loop_solve_us_median": loop_solve,
            "ours_in_loop_assemble_us_median": loop_assemble,
            "repeats": c.repeats,
        }
        p = c.placo_solve_us
        ratios[key] = {
            "in_loop_assemble_plus_solve": (loop_assemble + loop_solve) / p,
            "in_loop_solve_only": loop_solve / p,
            "cold_assemble_plus_solve": (c.ours_assemble_us + c.ours_solve_us) / p,
            "cold_solve_only": c.ours_solve_us / p,
            "cold_with_model_update_vs_placo_with_update": (
                c.ours_update_us + c.ours_assemble_us + c.ours_solve_us
            )
            / (c.placo_update_us + p),
        }
    solved = [ratios[k] for k in ("single_support", "double_support") if k in ratios]
    if solved:
        ratios["target_met_in_loop"] = all(
            r["in_loop_assemble_plus_solve"] <= PLACO_RATIO_TARGET for r in solved
        )
    out["ratio_ours_over_placo"] = ratios
    return out


def _placo_walk_pattern(record: WalkRecord, settings: Settings, quick: bool) -> dict[str, Any]:
    from slipwalk.bench.placo_crosscheck import compare_with_placo

    d = record.description
    gait = settings.gait
    if quick:
        gait = replace(gait, n_steps=min(gait.n_steps, QUICK_WPG_STEPS))
    left, right = record.initial_feet
    c = compare_with_placo(
        gait, d.urdf_path, left, right, foot_length=d.sole_size[0], foot_width=d.sole_size[1]
    )
    return {
        "n_steps": gait.n_steps,
        "com_rms_difference_m": c.com_rms_difference,
        "com_max_difference_m": c.com_max_difference,
        "zmp_rms_difference_m": c.zmp_rms_difference,
        "zmp_max_difference_m": c.zmp_max_difference,
        "placo_planning_ms": c.placo_planning_time * 1e3,
        "ours_planning_ms": c.ours_time * 1e3,
        "ours_gains_ms": c.ours_gains_time * 1e3,
        "placo_t_end_s": c.placo_t_end,
        "ours_t_end_s": c.ours_t_end,
    }


def bench_placo(
    record: WalkRecord, settings: Settings, *, repeats: int = 50, quick: bool = False
) -> dict[str, Any]:
    """placo's DynamicsSolver at the walk's snapshots, and placo's WalkPatternGenerator.

    ``dynamics``: per snapshot the torque, force and acceleration differences and the solve
    times (see :func:`slipwalk.bench.placo_dynamics.compare_dynamics_with_placo`), and the
    ratios of our time to placo's ``solve`` (in the loop: warm-started medians of the walk's ticks
    with the same number of feet; cold: the same state, a new ProxQP object per solve).
    ``walk_pattern``: :func:`slipwalk.bench.placo_crosscheck.compare_with_placo` on the
    scenario's footsteps (the first :data:`QUICK_WPG_STEPS` steps with ``quick``).
    """
    out: dict[str, Any] = {}
    for key, fn in (
        ("dynamics", lambda: _placo_dynamics(record, settings, repeats)),
        ("walk_pattern", lambda: _placo_walk_pattern(record, settings, quick)),
    ):
        try:
            out[key] = fn()
        except Exception as exc:  # placo's failure is a result
            out[key] = _error(exc)
    return out


# -- all -----------------------------------------------------------------------------------


def run_bench(
    settings: Settings, suites: Sequence[str] = SUITES, *, quick: bool = False
) -> dict[str, Any]:
    """Run ``suites`` (a subset of :data:`SUITES`) and return the results by suite.

    One walk serves the ``controller``, ``qp`` and ``placo`` suites: :data:`WALK_SECONDS`
    simulated seconds (:data:`QUICK_WALK_SECONDS` with ``quick``, or when the controller
    suite is not asked for, stopping once both snapshots are taken).

    Raises:
        BenchError: an unknown suite name.
    """
    unknown = [s for s in suites if s not in SUITES]
    if unknown:
        raise BenchError(f"unknown suite(s) {', '.join(unknown)} (known: {', '.join(SUITES)})")
    results: dict[str, Any] = {
        "machine": machine_info(),
        "bench": {"suites": list(suites), "quick": quick},
    }
    if "estimator" in suites:
        try:
            results["estimator"] = (
                bench_estimator(samples=4000, blocks=8) if quick else bench_estimator()
            )
        except Exception as exc:
            results["estimator"] = _error(exc)
    if "loop" in suites:
        from slipwalk.bench.loop import LOOP_SECONDS, bench_loop

        with tempfile.TemporaryDirectory(prefix="slipwalk-bench-") as tmp:
            try:
                results["loop"] = bench_loop(
                    settings, Path(tmp), seconds=QUICK_WALK_SECONDS if quick else LOOP_SECONDS
                )
            except Exception as exc:
                results["loop"] = _error(exc)
    if "contact_force" in suites:
        from slipwalk.bench.contact_force import CONTACT_FORCE_SECONDS, bench_contact_force

        with tempfile.TemporaryDirectory(prefix="slipwalk-bench-") as tmp:
            try:
                results["contact_force"] = bench_contact_force(
                    settings,
                    Path(tmp),
                    seconds=QUICK_WALK_SECONDS if quick else CONTACT_FORCE_SECONDS,
                )
            except Exception as exc:
                results["contact_force"] = _error(exc)
    if "mpc" in suites:
        from slipwalk.bench.mpc import bench_mpc

        try:
            results["mpc"] = bench_mpc(settings.gait)
        except Exception as exc:
            results["mpc"] = _error(exc)
    walk_suites = [s for s in ("controller", "qp", "placo") if s in suites]
    if not walk_suites:
        return results
    repeats_qp, repeats_placo = (10, 20) if quick else (50, 100)
    with tempfile.TemporaryDirectory(prefix="slipwalk-bench-") as tmp:
        try:
            duration = QUICK_WALK_SECONDS if quick or "controller" not in suites else WALK_SECONDS
            record = record_walk(
                settings,
                duration,
                urdf_dir=Path(tmp),
                stop_after_snapshots="controller" not in suites,
            )
        except Exception as exc:
            for s in walk_suites:
                results[s] = _error(exc)
            return results
        if "controller" in suites:
            results["controller"] = bench_controller(record)
        if "qp" in suites:
            problems = {k: s.qp for k, s in record.snapshots.items() if s.qp is not None}
            try:
                qp_results = bench_qp_backends(problems, repeats=repeats_qp)
            except Exception as exc:
                qp_results = _error(exc)
            for k in ("single_support", "double_support"):
                snap = record.snapshots.get(k)
                if snap is None:
                    qp_results[k] = {"error": f"the walk never reached {k}"}
                elif snap.qp is None:
                    qp_results[k] = {"error": snap.qp_error}
            results["qp"] = qp_results
        if "placo" in suites:
            results["placo"] = bench_placo(record, settings, repeats=repeats_placo, quick=quick)
        results["machine"]["load_average_1_5_15min_at_end"] = machine_info()[
            "load_average_1_5_15min"
        ]
    return results
