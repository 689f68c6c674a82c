"""Cross-check of the walking pattern against placo's WalkPatternGenerator (a helper, not a
test dependency).

placo 0.10.2's ``WalkPatternGenerator`` is not Kajita's preview control: it solves one QP over
a piecewise-constant CoM jerk on a coarser grid (``planning_dt``), with the ZMP constrained to
the support polygons and pulled towards the sole centres. On the same footsteps and timing
both should give CoM trajectories that agree to a few centimetres; their ZMPs differ more in
double support (placo's moves freely inside the polygon, ours follows a linear shift).

Mapping of the parameters (placo's ``HumanoidParameters``):

* ``single_support_duration`` and ``single_support_timesteps = single_support_duration /
  planning_dt``;
* ``double_support_ratio`` (placo: double / single support) = our
  ``double_support_duration / single_support_duration``;
* ``startend_double_support_ratio`` = our initial double support / single support; placo uses
  it for the final double support too, so the comparison stops at the earlier of the two ends;
* ``walk_com_height = com_height``, ``foot_length``, ``foot_width``, ``feet_spacing =
  step_width``, ``foot_zmp_target_x/y`` = our ZMP offset.

placo's footstep list is ``[first swing foot's initial pose, other initial foot, landings...]``
and ``FootstepsPlanner.make_supports(footsteps, t_start, True, has_double_support, True)``
builds the supports; our plan must therefore alternate feet.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.controller.footsteps import Footstep, other_side
from slipwalk.controller.gait_config import GaitConfig
from slipwalk.controller.walk_pattern import WalkPattern
from slipwalk.core.errors import InputFileError, SlipwalkError

__all__ = ["PlacoComparison", "PlacoCrossCheckError", "compare_with_placo"]

FloatArray = npt.NDArray[np.float64]


class PlacoCrossCheckError(SlipwalkError, ValueError):
    """The walk cannot be given to placo as it is (the message says why)."""


@dataclass(frozen=True, eq=False)
class PlacoComparison:
    """CoM and ZMP of our pattern and of placo's on a common time grid (world frame).

    Attributes:
        times: Sample times (s), (M,).
        com_ours_in_world: Our CoM (x, y) (m), (M, 2).
        com_placo_in_world: placo's CoM (x, y) (m), (M, 2).
        zmp_ours_in_world: Our cart-table ZMP (m), (M, 2).
        zmp_placo_in_world: placo's ZMP (m), (M, 2).
        com_rms_difference: RMS of |CoM difference| (m).
        com_max_difference: Max of |CoM difference| (m).
        zmp_rms_difference: RMS of |ZMP difference| (m).
        zmp_max_difference: Max of |ZMP difference| (m).
        placo_planning_time: Wall time (s) of placo's ``WalkPatternGenerator.plan``.
        ours_time: Wall time (s) to build our pattern (gains included) and run it to the end.
        ours_gains_time: Of which the preview gains (s).
        placo_t_end: End of placo's trajectory (s).
        ours_t_end: End of our plan (s).
    """

    times: FloatArray
    com_ours_in_world: FloatArray
    com_placo_in_world: FloatArray
    zmp_ours_in_world: FloatArray
    zmp_placo_in_world: FloatArray
    com_rms_difference: float
    com_max_difference: float
    zmp_rms_difference: float
    zmp_max_difference: float
    placo_planning_time: float
    ours_time: float
    ours_gains_time: float
    placo_t_end: float
    ours_t_end: float


def _import_placo() -> Any:
    try:
        import placo
    except ImportError as exc:  # pragma: no cover - placo is a pinned dependency
        raise ImportError(
            f"compare_with_placo needs placo ({exc}); install it with "
            "`pip install placo==0.10.2 pin==3.8.0` (placo 0.10.2 requires exactly pin 3.8.0)"
        ) from None
    return placo


def _frame(foot: Footstep) -> FloatArray:
    c, s = math.cos(foot.yaw_in_world), math.sin(foot.yaw_in_world)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[0, 3] = foot.x_in_world
    T[1, 3] = foot.y_in_world
    return T


def _check_multiple(name: str, duration: float, planning_dt: float) -> int:
    n = round(duration / planning_dt)
    if n < 1 or abs(n * planning_dt - duration) > 1e-9:
        raise PlacoCrossCheckError(
            f"{name} = {duration:g} s is not a multiple of planning_dt = {planning_dt:g} s: "
            "placo would round it and the timings would not match; choose planning_dt"
        )
    return n


def compare_with_placo(
    config: GaitConfig,
    urdf_path: str | Path,
    left_foot: Footstep,
    right_foot: Footstep,
    *,
    foot_length: float,
    foot_width: float,
    planning_dt: float = 0.02,
    sample_dt: float = 0.01,
    zmp_margin: float = 0.02,
) -> PlacoComparison:
    """Plan the same walk with our :class:`WalkPattern` and with placo, and compare.

    Args:
        config: The gait.
        urdf_path: URDF of the robot for ``placo.HumanoidRobot`` (frames ``left_foot``,
            ``right_foot`` and ``trunk`` required; the WPG itself only needs the model).
        left_foot: Initial pose of the left sole (world).
        right_foot: Initial pose of the right sole (world).
        foot_length: Sole length (m).
        foot_width: Sole width (m).
        planning_dt: placo's planning step (s); every duration of the gait must be a
            multiple of it.
        sample_dt: Period (s) of the comparison samples (a multiple of ``dt_control``).
        zmp_margin: placo's margin (m) of the ZMP inside the support polygon.

    Raises:
        InputFileError: no URDF at ``urdf_path``.
        PlacoCrossCheckError: durations off placo's grid, or a plan that does not alternate.
        ImportError: placo is not installed.
    """
    path = Path(urdf_path)
    if not path.is_file():
        raise InputFileError(str(path), "URDF file not found")
    placo = _import_placo()

    started = time.perf_counter()
    pattern = WalkPattern(
        config, left_foot, right_foot, foot_length=foot_length, foot_width=foot_width
    )
    samples = pattern.run()
    ours_time = time.perf_counter() - started
    plan = pattern.plan
    if plan.n_steps == 0:
        raise PlacoCrossCheckError("the plan has no step: nothing to compare")
    for a, b in zip(plan.steps, plan.steps[1:], strict=False):
        if a.side == b.side:
            raise PlacoCrossCheckError(
                f"steps {a.index} and {b.index} swing the same foot: placo's supports need "
                "alternating feet"
            )

    ss = config.single_support_duration
    ss_steps = _check_multiple("single_support_duration", ss, planning_dt)
    _check_multiple("double_support_duration", config.double_support_duration, planning_dt)
    _check_multiple(
        "initial_double_support_duration", config.initial_double_support_duration, planning_dt
    )
    parameters = placo.HumanoidParameters()
    parameters.single_support_duration = ss
    parameters.single_support_timesteps = ss_steps
    parameters.double_support_ratio = config.double_support_duration / ss
    parameters.startend_double_support_ratio = config.initial_double_support_duration / ss
    parameters.walk_com_height = config.com_height
    parameters.walk_foot_height = config.swing_height
    parameters.foot_length = foot_length
    parameters.foot_width = foot_width
    parameters.feet_spacing = config.step_width
    parameters.foot_zmp_target_x = config.zmp_offset_in_foot[0]
    parameters.foot_zmp_target_y = config.zmp_offset_in_foot[1]
    parameters.zmp_margin = zmp_margin
    parameters.planned_timesteps = math.ceil(plan.t_end / planning_dt) + 10

    def placo_footstep(foot: Footstep) -> Any:
        step = placo.Footstep(foot_width, foot_length)
        step.side = (
            placo.HumanoidRobot_Side.left if foot.side == "left" else placo.HumanoidRobot_Side.right
        )
        step.frame = _frame(foot)
        return step

    first = plan.steps[0].side
    other = other_side(first)
    footsteps = [
        placo_footstep(plan.initial_foot(first)),
        placo_footstep(plan.initial_foot(other)),
        *(placo_footstep(step.landing) for step in plan.steps),
    ]
    supports = placo.FootstepsPlanner.make_supports(
        footsteps, plan.t_start, True, parameters.has_double_support(), True
    )
    robot = placo.HumanoidRobot(str(path))
    generator = placo.WalkPatternGenerator(robot, parameters)
    com0 = np.array([*samples[0].com_position_in_world[:2], config.com_height])
    started = time.perf_counter()
    trajectory = generator.plan(supports, com0, plan.t_start)
    placo_time = time.perf_counter() - started

    t_stop = min(float(trajectory.t_end), plan.t_end)
    stride = max(1, round(sample_dt / config.dt_control))
    chosen = [s for s in samples[::stride] if s.t <= t_stop + 1e-12]
    times = np.array([s.t for s in chosen])
    com_ours = np.array([s.com_position_in_world[:2] for s in chosen])
    zmp_ours = np.array([s.zmp_model_in_world for s in chosen])
    omega = math.sqrt(config.gravity / config.com_height)
    com_placo = np.array([np.asarray(trajectory.get_p_world_CoM(t))[:2] for t in times])
    zmp_placo = np.array([np.asarray(trajectory.get_p_world_ZMP(t, omega))[:2] for t in times])
    com_error = np.linalg.norm(com_ours - com_placo, axis=1)
    zmp_error = np.linalg.norm(zmp_ours - zmp_placo, axis=1)
    return PlacoComparison(
        times=times,
        com_ours_in_world=com_ours,
        com_placo_in_world=com_placo,
        zmp_ours_in_world=zmp_ours,
        zmp_placo_in_world=zmp_placo,
        com_rms_difference=float(np.sqrt(np.mean(com_error**2))),
        com_max_difference=float(com_error.max()),
        zmp_rms_difference=float(np.sqrt(np.mean(zmp_error**2))),
        zmp_max_difference=float(zmp_error.max()),
        placo_planning_time=placo_time,
        ours_time=ours_time,
        ours_gains_time=pattern.gains.compute_time,
        placo_t_end=float(trajectory.t_end),
        ours_t_end=plan.t_end,
    )
