"""The search space and the constraint of ``slipwalk tune`` (section ``[tune]``).

A tuning file (``configs/tune/*.toml``, ``slipwalk tune --space FILE``) holds one ``[tune]``
table: the false-alarm limit and, as ``[[tune.params]]``, the keys to tune with their ranges.
Without a file the defaults below apply (``configs/tune/default.toml`` writes them out).

A parameter with ``relative_to`` is tuned as a factor of another key's value: the value set
is ``factor * value(relative_to)``, with the factor sampled in ``[low, high]``. This keeps an
order the configuration requires (``slip_attack_factor <= attack_factor``) inside the space
instead of wasting trials on rejected combinations.
"""

from __future__ import annotations

from pathlib import Path

from slipwalk.core.config import config_section, load_config, setting
from slipwalk.core.errors import FieldError

__all__ = ["DEFAULT_PARAMS", "TuneConfig", "TuneFile", "TuneParam", "load_tune_config"]


@config_section
class TuneParam:
    """One tuned key (``[[tune.params]]``)."""

    key: str = setting(unit="-", doc="the dotted configuration key, e.g. estimator.accel_threshold")
    low: float = setting(unit="key's unit", doc="lowest value (or factor, with relative_to)")
    high: float = setting(unit="key's unit", doc="highest value (or factor, with relative_to)")
    log: bool = setting(False, unit="-", doc="sample on a log scale (low > 0)")
    relative_to: str = setting(
        "",
        unit="-",
        doc="if set, the sampled number is a factor: the key gets factor * value of this key "
        "(tuned or not)",
    )

    def _check(self) -> None:
        if not self.key or "." not in self.key:
            raise FieldError("key", self.key, "a dotted configuration key such as run.seed")
        if not self.high > self.low:
            raise FieldError("high", self.high, f"a number > low = {self.low:g}")
        if self.log and self.low <= 0.0:
            raise FieldError("low", self.low, "a number > 0 when log = true")
        if self.relative_to == self.key:
            raise FieldError("relative_to", self.relative_to, "another key than key itself")

    @property
    def name(self) -> str:
        """The parameter's name in the Optuna study: the key, or ``key/relative_to_tail``."""
        if not self.relative_to:
            return self.key
        return f"{self.key}/{self.relative_to.rsplit('.', 1)[-1]}"


#: The default search space: the predictor's margin and thresholds, the governor, the plan
#: check's margin and the cones' tightening (their defaults lie inside every range).
DEFAULT_PARAMS = (
    TuneParam(key="estimator.coefficient.margin", low=0.0, high=0.2),
    TuneParam(key="estimator.accel_threshold", low=0.3, high=5.0, log=True),
    TuneParam(key="estimator.detection_time", low=0.0, high=0.02),
    TuneParam(key="estimator.recovery_rate", low=0.0, high=0.5),
    TuneParam(key="reactions.governor.attack_factor", low=0.5, high=0.95),
    TuneParam(
        key="reactions.governor.slip_attack_factor",
        low=0.5,
        high=1.0,
        relative_to="reactions.governor.attack_factor",
    ),
    TuneParam(key="reactions.governor.release_time", low=0.5, high=5.0),
    TuneParam(key="reactions.governor.release_step", low=0.05, high=0.5),
    TuneParam(key="reactions.governor.sigma_min", low=0.2, high=0.8),
    TuneParam(key="reactions.plan_check.margin", low=0.0, high=0.15),
    TuneParam(key="reactions.tightening.keep_share", low=0.5, high=1.0),
)


@config_section
class TuneConfig:
    """What ``slipwalk tune`` searches and under which constraint (``[tune]``)."""

    false_alarms_limit: float = setting(
        0.5,
        unit="1/step",
        doc="constraint: the trial's mean false_alarms_per_step over its walks must be <= this",
        ge=0.0,
    )
    slip_tolerance: float = setting(
        0.1,
        unit="1",
        doc="trade-off: among the trials with the fewest falls, those within (1 + this) times "
        "the least slip distance count as tied and the fastest of them is chosen",
        ge=0.0,
    )
    params: tuple[TuneParam, ...] = setting(
        default_factory=lambda: DEFAULT_PARAMS,
        unit="-",
        doc="the tuned keys and their ranges ([[tune.params]])",
        min_length=1,
    )

    def _check(self) -> None:
        keys = [p.key for p in self.params]
        for key in keys:
            if keys.count(key) > 1:
                raise FieldError("params", key, "each key once")


@config_section
class TuneFile:
    """A tuning file: one ``[tune]`` table."""

    tune: TuneConfig = setting(default_factory=TuneConfig, unit="-", doc="the search space")


def load_tune_config(path: str | Path | None, overrides: tuple[str, ...] = ()) -> TuneConfig:
    """The ``[tune]`` table of ``path`` (None: the defaults), with ``tune.key=value`` overrides.

    Raises:
        slipwalk.core.errors.ConfigError: unknown key, wrong type, out-of-range value.
        slipwalk.core.errors.InputFileError: the file is missing.
    """
    return load_config(TuneFile, path, overrides).tune
