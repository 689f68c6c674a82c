"""The ``loop`` suite of ``slipwalk bench``: where a walk's wall time goes, stage by stage.

A walk of the scenario runs as ``slipwalk walk`` runs it (the closed loop and its log writer,
into a temporary folder) while every tick's stages are timed with ``time.perf_counter``:

* ``physics``: PyBullet's ``stepSimulation`` alone
  (:attr:`slipwalk.sim.world.World.last_physics_seconds`), the reference every other figure is
  divided by: it is measured in the same run, so the ratio carries over between machines better than
  a time;
* ``sensor_read``: the engine's state read into the sensor reading and the ground truth
  (:attr:`~slipwalk.sim.world.World.last_read_seconds`); ``world_other``: the rest of ``World.step``
  (torque commands, external forces);
* ``base_estimator``: the inputs' validity holds and the base state estimator
  (:attr:`~slipwalk.closed_loop.ClosedLoop.base_us`); ``predictor``: both feet's slip
  predictors (:attr:`~slipwalk.closed_loop.ClosedLoop.predictor_us`);
* ``model``: the robot model's terms (pinocchio); ``pattern``: the walking pattern;
  ``reactions``: the slip reactions (:class:`~slipwalk.controller.walker.Walker` timers);
* ``qp_assemble``, ``qp_solve``: the whole-body QP (:class:`~slipwalk.controller.wbc.QpResult`);
* ``walker_other``: the rest of the walker (task laws, the ZMP, the contact set);
* ``log``: the log writer's row (:class:`~slipwalk.walk_run.TickLogger`), its chunk writes
  included; ``loop_other``: the closed loop's own bookkeeping between its timers.

The whole step is the control tick plus the physics step plus the log row. Reported: its
median, p99 and maximum, its ratio to ``stepSimulation`` (totals over the walk, and per-tick
medians), each stage's share of the whole, and the control tick's median, p99, maximum and
the ticks over 5 ms. After the walk, the metrics of its log
(:func:`~slipwalk.walk_run.walk_metrics`, what ``metrics.json`` holds) are timed too, per
tick of the log.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from slipwalk.settings import Settings

__all__ = ["CONTROL_STAGES", "LONG_TICK_US", "LOOP_SECONDS", "STAGES", "bench_loop"]

LOOP_SECONDS = 6.0  # s of the walk (five steps of the default gait, start-up included)
LONG_TICK_US = 5000.0  # us: a control tick longer than this is counted
#: The timed stages of the control tick (the rest of it is ``walker_other``).
CONTROL_STAGES = (
    "base_estimator",
    "predictor",
    "model",
    "pattern",
    "reactions",
    "qp_assemble",
    "qp_solve",
)
STAGES = (
    "physics",
    "sensor_read",
    "world_other",
    *CONTROL_STAGES,
    "walker_other",
    "log",
    "loop_other",
)


def _percentiles(a: np.ndarray) -> dict[str, float]:
    return {
        "median": float(np.median(a)),
        "p99": float(np.percentile(a, 99)),
        "max": float(np.max(a)),
    }


def bench_loop(settings: Settings, out_dir: Path, seconds: float = LOOP_SECONDS) -> dict[str, Any]:
    """Walk ``seconds`` of the scenario with its log written in ``out_dir``, timing each stage.

    Raises:
        ValueError: ``seconds`` is not positive.
    """
    from slipwalk.closed_loop import ClosedLoop
    from slipwalk.runlog import RunLogWriter, read_run_log
    from slipwalk.walk_run import TickLogger, log_columns, walk_metrics

    if not seconds > 0.0:
        raise ValueError(f"seconds must be > 0, got {seconds}")
    loop = ClosedLoop(settings, urdf_dir=out_dir / "urdf")
    n = max(1, round(seconds / settings.sim.dt_physics))
    us = {name: np.zeros(n) for name in STAGES}
    whole = np.zeros(n)
    control = np.zeros(n)
    columns = log_columns(len(loop.stack.predictors[0].axis_names), loop.description.n_joints)
    perf = time.perf_counter
    try:
        with RunLogWriter(out_dir / "log", columns, settings.run.flush_every) as writer:
            rows = TickLogger(loop, writer)
            world, walker = loop.world, loop.stack.walker
            for k in range(n):
                t = loop.reading.time
                t0 = perf()
                _, _, out = loop.tick()
                t1 = perf()
                rows.write(t, out)
                t2 = perf()
                whole[k] = (t2 - t0) * 1e6
                control[k] = loop.control_us
                physics = world.last_physics_seconds * 1e6
                read = world.last_read_seconds * 1e6
                us["physics"][k] = physics
                us["sensor_read"][k] = read
                us["world_other"][k] = loop.physics_us - physics - read
                us["base_estimator"][k] = loop.stack.base_us
                us["predictor"][k] = loop.stack.predictor_us
                us["model"][k] = walker.model_us
                us["pattern"][k] = walker.pattern_us
                us["reactions"][k] = walker.reactions_us
                us["qp_assemble"][k] = out.qp.assemble_us
                us["qp_solve"][k] = out.qp.solve_us
                us["walker_other"][k] = loop.control_us - sum(us[s][k] for s in CONTROL_STAGES)
                us["log"][k] = (t2 - t1) * 1e6
                us["loop_other"][k] = (t1 - t0) * 1e6 - loop.control_us - loop.physics_us
    finally:
        loop.close()
    total = float(whole.sum())
    log = read_run_log(out_dir / "log")
    t0 = perf()
    walk_metrics(log, settings, wall_seconds=total * 1e-6, qp_failures=0)
    metrics_us_per_tick = (perf() - t0) * 1e6 / len(log["t"])
    physics_total = float(us["physics"].sum())
    return {
        "walk_s": n * settings.sim.dt_physics,
        "ticks": n,
        "whole_step_us": _percentiles(whole),
        "physics_step_us": _percentiles(us["physics"]),
        "ratio_whole_to_physics_total": total / physics_total,
        "ratio_whole_to_physics_median": float(np.median(whole) / np.median(us["physics"])),
        "control_tick_us": _percentiles(control),
        "control_ticks_over_5ms": int(np.count_nonzero(control > LONG_TICK_US)),
        "control_p99_over_median": float(np.percentile(control, 99) / np.median(control)),
        "stage_share": {s: float(us[s].sum()) / total for s in STAGES},
        "stage_us_median": {s: float(np.median(us[s])) for s in STAGES},
        "real_time_factor": n * settings.sim.dt_physics / (total * 1e-6),
        "metrics_us_per_tick": metrics_us_per_tick,
    }
