"""A logged walk for the viewer: its configuration, robot and log (``DIR/``), and the frames
sampled from it."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.core.errors import InputFileError
from slipwalk.settings import Settings
from slipwalk.view.look import frame_ticks, worst_state_per_frame

__all__ = [
    "FootFrames",
    "ReplayFrames",
    "WalkReplay",
    "load_walk",
    "sample_frames",
]

_REQUIRED = ("t", "base_position", "base_orientation", "joint_positions")
_FOOT_REQUIRED = ("sole_position", "state", "qp_force", "mu_qp", "stance")

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class WalkReplay:
    """A walk output folder, read.

    Attributes:
        folder: The folder (``slipwalk walk --out DIR``).
        settings: Its configuration (``DIR/config.toml``).
        urdf_path: The robot's URDF (in ``DIR/urdf/``).
        joint_names: Order of ``joint_positions`` in the log.
        sole_size: Sole (length, width) (m).
        foot_frames: Names of the (left, right) sole frames in the URDF.
        feet: Foot names, the prefixes of the log's foot columns.
        log: Column name -> per-row array.
    """

    folder: Path
    settings: Settings
    urdf_path: Path
    joint_names: tuple[str, ...]
    sole_size: tuple[float, float]
    foot_frames: tuple[str, str]
    feet: tuple[str, str]
    log: dict[str, npt.NDArray[Any]]


def load_walk(
    folder: str | Path, config: str | Path | None = None, overrides: Sequence[str] = ()
) -> WalkReplay:
    """Read a walk output folder: ``config.toml``, ``log/`` and the robot.

    Args:
        folder: The walk's output folder.
        config: Configuration to use instead of ``folder/config.toml``.
        overrides: ``section.key=value`` overrides applied to it.

    Raises:
        InputFileError: the folder, its configuration or its log is missing; a log chunk is
            truncated or corrupt (naming the chunk); the log lacks a column the replay needs
            or has no rows.
        ConfigError: the configuration is invalid.
    """
    from slipwalk.core.config import load_config
    from slipwalk.core.feet import FOOT_NAMES
    from slipwalk.runlog import SCHEMA, read_run_log
    from slipwalk.sim.robot import describe_robot

    root = Path(folder)
    if not root.is_dir():
        raise InputFileError(
            str(root), "no such walk output folder (write one with `slipwalk walk --out DIR`)"
        )
    config_path = Path(config) if config is not None else root / "config.toml"
    if not config_path.is_file():
        raise InputFileError(
            str(config_path), "missing: a walk output folder holds config.toml beside log/"
        )
    settings = load_config(Settings, config_path, list(overrides))
    log_dir = root / "log"
    if not log_dir.is_dir():
        raise InputFileError(str(log_dir), "missing: the walk's per-tick log folder")
    log = read_run_log(log_dir)
    needed = list(_REQUIRED) + [f"{f}.{c}" for f in FOOT_NAMES for c in _FOOT_REQUIRED]
    missing = [name for name in needed if name not in log]
    if missing:
        raise InputFileError(
            str(log_dir / SCHEMA),
            f"the log lacks column(s) {', '.join(missing)} that the replay needs "
            "(written by `slipwalk walk` since joint positions are logged; run the walk again)",
        )
    if len(log["t"]) == 0:
        raise InputFileError(str(log_dir), "the log has no complete chunk (no rows to replay)")
    robot = describe_robot(settings.robot, root / "urdf")
    width = log["joint_positions"].shape[1]
    if width != robot.n_joints:
        raise InputFileError(
            str(log_dir / SCHEMA),
            f"joint_positions has {width} columns but the robot of {config_path} has "
            f"{robot.n_joints} joints: the log and the configuration are of different robots",
        )
    return WalkReplay(
        folder=root,
        settings=settings,
        urdf_path=robot.urdf_path,
        joint_names=robot.joint_names,
        sole_size=robot.sole_size,
        foot_frames=robot.foot_frames,
        feet=(FOOT_NAMES[0], FOOT_NAMES[1]),
        log=log,
    )


@dataclass(frozen=True)
class FootFrames:
    """One foot, per animation frame (world frame).

    Attributes:
        state: Worst predictor state code since the previous frame (0, 1, 2).
        stance: The QP treated the foot as in contact.
        qp_force: QP contact force (N).
        mu_qp: Friction coefficient the QP used (1).
        sole_position: Sole centre (m).
    """

    state: npt.NDArray[np.int8]
    stance: npt.NDArray[np.bool_]
    qp_force: npt.NDArray[np.float64]
    mu_qp: npt.NDArray[np.float64]
    sole_position: npt.NDArray[np.float64]


@dataclass(frozen=True)
class ReplayFrames:
    """The log sampled at the animation rate.

    Attributes:
        rate_hz: Frames per second of replayed time (Hz).
        ticks: Log row of each frame.
        time: Log time of each frame's row (s).
        base_position: Root frame origin (m, world).
        base_orientation: Root frame quaternion (x, y, z, w).
        joint_positions: Joint positions (rad), in the robot's joint order.
        feet: Foot name -> its frames.
    """

    rate_hz: float
    ticks: npt.NDArray[np.int64]
    time: npt.NDArray[np.float64]
    base_position: npt.NDArray[np.float64]
    base_orientation: npt.NDArray[np.float64]
    joint_positions: npt.NDArray[np.float64]
    feet: dict[str, FootFrames]

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return len(self.ticks)


def sample_frames(
    log: dict[str, npt.NDArray[Any]], feet: Sequence[str], rate_hz: float
) -> ReplayFrames:
    """Sample the log at ``rate_hz`` (Hz).

    Rows as :func:`frame_ticks` picks them; the predictor's state as
    :func:`worst_state_per_frame`.
    """
    ticks = frame_ticks(log["t"], rate_hz)

    def col(name: str) -> npt.NDArray[np.float64]:
        return np.asarray(log[name][ticks], dtype=np.float64)

    foot_frames = {
        f: FootFrames(
            state=worst_state_per_frame(log[f"{f}.state"], ticks),
            stance=np.asarray(log[f"{f}.stance"][ticks], dtype=bool),
            qp_force=col(f"{f}.qp_force"),
            mu_qp=col(f"{f}.mu_qp"),
            sole_position=col(f"{f}.sole_position"),
        )
        for f in feet
    }
    return ReplayFrames(
        rate_hz=rate_hz,
        ticks=ticks,
        time=col("t"),
        base_position=col("base_position"),
        base_orientation=col("base_orientation"),
        joint_positions=col("joint_positions"),
        feet=foot_frames,
    )
