"""The configuration of a trial: the values Optuna suggests in the space, as overrides of the
courses' configurations, and the walks that evaluate them."""

from __future__ import annotations

import hashlib
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from slipwalk.core.config import load_config
from slipwalk.core.errors import ConfigError, UserError
from slipwalk.parallel_runs import METRIC_FIELDS, RunJob
from slipwalk.settings import Settings
from slipwalk.sweep import apply_seed, check_key, toml_text
from slipwalk.tune_config import TuneConfig

if TYPE_CHECKING:
    import optuna

from slipwalk.tune.spec import CourseSpec, TrialError

__all__ = [
    "CSV_FIELDS",
    "baseline_params",
    "config_id",
    "suggest",
    "value_overrides",
    "walk_jobs",
]

logger = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------
# Configurations of a trial
# --------------------------------------------------------------------------------------------


def _get(settings: Any, key: str) -> Any:
    obj = settings
    for part in key.split("."):
        obj = getattr(obj, part)
    return obj


def value_overrides(values: Mapping[str, Any]) -> list[str]:
    """``key=value`` overrides of tuned values, sorted by key."""
    return [f"{k}={toml_text(values[k])}" for k in sorted(values)]


def config_id(values: Mapping[str, Any]) -> str:
    """Folder name of a configuration: ``default`` or ``p-<hash of the tuned values>``."""
    if not values:
        return "default"
    text = "\n".join(value_overrides(values))
    return "p-" + hashlib.sha1(text.encode()).hexdigest()[:12]


def _check_space(space: TuneConfig, base: Settings) -> None:
    keys = {p.key for p in space.params}
    for p in space.params:
        check_key(p.key, "tune.params key")
        value = _get(base, p.key)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise UserError(f"tune.params key {p.key!r}: only numbers can be tuned ({value!r})")
        if p.relative_to:
            check_key(p.relative_to, "tune.params relative_to")
            ref = next((q for q in space.params if q.key == p.relative_to), None)
            if ref is not None and ref.relative_to:
                raise UserError(
                    f"tune.params {p.key!r}: relative_to {p.relative_to!r} is itself relative"
                )
            if p.relative_to not in keys and not isinstance(_get(base, p.relative_to), float):
                raise UserError(f"tune.params {p.key!r}: relative_to must name a number key")


def baseline_params(space: TuneConfig, base: Settings) -> dict[str, float]:
    """The study's parameters that reproduce the configuration's own values (in range only)."""
    params: dict[str, float] = {}
    for p in space.params:
        value = float(_get(base, p.key))
        if p.relative_to:
            ref = float(_get(base, p.relative_to))
            if ref == 0.0:
                continue
            value /= ref
        if p.low <= value <= p.high:
            params[p.name] = value
    return params


def suggest(trial: optuna.trial.Trial, space: TuneConfig, base: Settings) -> dict[str, Any]:
    """Sample the trial's parameters; return the configuration values (key -> value)."""
    values: dict[str, Any] = {}
    for p in (q for q in space.params if not q.relative_to):
        if isinstance(_get(base, p.key), int):
            values[p.key] = trial.suggest_int(p.name, math.ceil(p.low), int(p.high), log=p.log)
        else:
            values[p.key] = trial.suggest_float(p.name, p.low, p.high, log=p.log)
    for p in (q for q in space.params if q.relative_to):
        factor = trial.suggest_float(p.name, p.low, p.high, log=p.log)
        ref = values.get(p.relative_to, _get(base, p.relative_to))
        # 12 significant digits: the baseline's factor times its reference gives the default
        # back exactly (0.6 / 0.8 * 0.8 = 0.5999999999999999 otherwise).
        values[p.key] = float(f"{factor * float(ref):.12g}")
    return values


def _course_settings(course: CourseSpec, overrides: Sequence[str]) -> Settings:
    return load_config(Settings, course.path, list(overrides))


@dataclass(frozen=True)
class _CoursePrepare:
    """Picklable: the seed (and the course's mu, if given) of one walk."""

    seed: int
    mu: float | None

    def __call__(self, settings: Any) -> Any:
        return apply_seed(settings, self.seed, self.mu)


CSV_FIELDS = (
    "run",
    "config",
    "course",
    "seed",
    "goal_distance_m",
    "time_limit_s",
    "status",
    "error",
    *METRIC_FIELDS,
)


def walk_jobs(
    cfg: str,
    courses: Sequence[CourseSpec],
    seeds: Sequence[int],
    overrides: Sequence[str],
) -> list[RunJob]:
    """The walks of one configuration: every (course, seed), named ``<cfg>/<course>_s<seed>``.

    Raises:
        TrialError: the configuration rejects the values (kind "config").
    """
    jobs = []
    for course in courses:
        try:
            settings = _course_settings(course, overrides)
        except ConfigError as exc:
            raise TrialError("config", f"{course.name}: {exc}") from None
        labels = {
            "config": cfg,
            "course": course.name,
            "goal_distance_m": settings.run.goal_distance,
            "time_limit_s": settings.run.duration,
        }
        for seed in seeds:
            jobs.append(
                RunJob(
                    f"{cfg}/{course.slug}_s{seed}",
                    {**labels, "seed": seed},
                    settings,
                    _CoursePrepare(seed, course.mu),
                )
            )
    return jobs
