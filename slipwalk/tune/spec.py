"""What a tuning study is made of: its courses, its setup and its result; the objectives' names
and directions, the samplers."""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from slipwalk.core.errors import SlipwalkError
from slipwalk.executor_config import LOCAL, ExecutorConfig
from slipwalk.study_storage import (
    default_storage_url,
)
from slipwalk.tune_config import TuneConfig

if TYPE_CHECKING:
    pass

__all__ = [
    "DIRECTIONS",
    "OBJECTIVES",
    "SAMPLERS",
    "SLIP_AWARE",
    "CourseSpec",
    "TrialError",
    "TuneResult",
    "TuneSetup",
]

logger = logging.getLogger(__name__)


OBJECTIVES = ("falls", "slip_distance_m", "speed_mps")
DIRECTIONS = ("minimize", "minimize", "maximize")
SAMPLERS = ("tpe", "nsga2", "random")
SLIP_AWARE = 'reactions.mode="slip_aware"'


class TrialError(SlipwalkError):
    """A trial that cannot be completed: ``kind`` is "error", "config" or "duplicate"."""

    def __init__(self, kind: str, message: str) -> None:
        self.kind = kind
        super().__init__(message)


@dataclass(frozen=True)
class CourseSpec:
    """A course of the tuning or the holdout: a scenario file, optionally at a mu.

    Attributes:
        name: As given (``patch_course`` or ``patch_course:0.08``), the course's label.
        path: The scenario TOML file.
        mu: The course's mu (:func:`slipwalk.course.apply_mu`), or None: the file's.
    """

    name: str
    path: str
    mu: float | None = None

    @property
    def slug(self) -> str:
        """The name in folder names: ``patch_course`` or ``patch_course-mu0.08``."""
        stem = re.sub(r"[^A-Za-z0-9._-]", "-", Path(self.name.split(":")[0]).stem)
        return stem if self.mu is None else f"{stem}-mu{self.mu:g}"


@dataclass(frozen=True)
class TuneSetup:
    """Everything a worker process needs (picklable)."""

    out: str
    study_name: str
    courses: tuple[CourseSpec, ...]
    seeds: tuple[int, ...]
    overrides: tuple[str, ...]
    space: TuneConfig
    trials: int
    jobs: int
    sampler: str
    sampler_seed: int
    storage: str = ""
    executor: ExecutorConfig = LOCAL

    @property
    def storage_url(self) -> str:
        """The study's storage: ``storage``, or the SQLite URL of ``DIR/study.db``."""
        return self.storage or default_storage_url(self.out)


@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune` returns."""

    complete: int
    failed: int
    pareto: list[dict[str, Any]]
    chosen: dict[str, Any] | None
    holdout: dict[str, Any] | None
