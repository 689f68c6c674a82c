"""Cost of one physics tick with the full sensor and ground-truth read: :func:`bench_physics_step`.

The robot stands on the uniform floor with the default (noisy) sensors under a joint PD
computed outside the timed region; each :meth:`slipwalk.sim.world.World.step` (torques in, one
``stepSimulation``, state read, sensor models, ground truth out) is timed alone with
``time.perf_counter``, and so is the ``stepSimulation`` call inside it
(:attr:`slipwalk.sim.world.World.last_physics_seconds`).
"""

from __future__ import annotations

import logging
import time
import tomllib
from typing import Any

import numpy as np

from slipwalk.core.config import from_mapping
from slipwalk.core.config_files import find_config
from slipwalk.sim.config import FloorConfig, RobotConfig, SensorsConfig, SimConfig
from slipwalk.sim.world import World

__all__ = ["bench_physics_step", "robot_config"]

logger = logging.getLogger(__name__)


def robot_config(robot: str) -> RobotConfig:
    """The ``[robot]`` section of ``robot``: a shipped robot's name (``configs/robots/``) or a
    TOML path."""
    path = find_config(robot, "robots")
    data = tomllib.loads(path.read_text())
    return from_mapping(
        RobotConfig, data.get("robot", {}), prefix="robot.", fallback_source=str(path)
    )


def bench_physics_step(
    robot: str, n_steps: int, seed: int = 0, reuse_buffers: bool = False
) -> dict[str, Any]:
    """Microseconds per physics step, sensor read and ground truth included.

    Args:
        robot: ``"suralp"``, ``"talos"`` (files under ``configs/robots/``) or a TOML path.
        n_steps: Timed steps (after 200 steps of settling).
        seed: Sensor seed.
        reuse_buffers: :class:`~slipwalk.sim.world.World`'s option (readings overwritten in place).

    Returns:
        ``robot``, ``n_joints``, ``n_steps``, ``step_median_us`` and ``step_p99_us`` (the whole
        :meth:`World.step`), ``physics_median_us`` and ``physics_p99_us`` (the ``stepSimulation``
        call inside it), ``rest_median_us`` (the rest: torques in, state read, sensor models,
        ground truth), ``fallen``, ``reuse_buffers``.
    """
    config = robot_config(robot)
    with World(
        config, FloorConfig(), SensorsConfig(), SimConfig(), seed=seed, reuse_buffers=reuse_buffers
    ) as world:
        d = world.description
        q0 = np.array(d.standing_joint_positions)
        kp = np.clip(10.0 * np.array(d.torque_limits), 50.0, 3000.0)
        kd = kp / 40.0
        reading, truth = world.reset()
        for _ in range(200):
            reading, truth = world.step(
                kp * (q0 - reading.joint_positions) - kd * reading.joint_velocities
            )
        step_s = np.empty(n_steps)
        physics_s = np.empty(n_steps)
        clock = time.perf_counter
        for k in range(n_steps):
            tau = kp * (q0 - reading.joint_positions) - kd * reading.joint_velocities
            t0 = clock()
            reading, truth = world.step(tau)
            step_s[k] = clock() - t0
            physics_s[k] = world.last_physics_seconds
        fallen = truth.fallen
    step_us = step_s * 1e6
    physics_us = physics_s * 1e6
    result = {
        "robot": config.name,
        "n_joints": d.n_joints,
        "n_steps": n_steps,
        "step_median_us": float(np.median(step_us)),
        "step_p99_us": float(np.percentile(step_us, 99)),
        "physics_median_us": float(np.median(physics_us)),
        "physics_p99_us": float(np.percentile(physics_us, 99)),
        "rest_median_us": float(np.median(step_us - physics_us)),
        "fallen": bool(fallen),
        "reuse_buffers": reuse_buffers,
    }
    logger.info("bench %s: %s", config.name, result)
    return result
