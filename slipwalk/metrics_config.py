"""Configuration of the walk metrics (section ``[metrics]``), see :mod:`slipwalk.metrics`.

The thresholds that turn a per-tick ground-truth log into slip events and judge the slip
predictor's flags against them. The path direction along which ``distance_m`` is measured is
the run's (``[run] path_direction``) and is passed to :func:`slipwalk.metrics.compute_metrics`.
"""

from __future__ import annotations

from slipwalk.core.config import config_section, setting

__all__ = ["MetricsConfig"]


@config_section
class MetricsConfig:
    """Definitions of slip events, of a true flag and of a valid lower bound.

    A slip event is a run of a stance foot's ticks with the true sole speed above
    ``slip_speed`` that lasts at least ``slip_min_duration``; a run of predictor flags is true
    when a slip of the same foot overlaps it or starts at most ``precision_window`` after it
    ends, in the same stance; where a foot never slipped on a patch its Coulomb estimate is
    a valid lower bound when it is at most the true mu plus ``lower_bound_tolerance``.
    """

    slip_speed: float = setting(
        0.02, unit="m/s", doc="a stance sole sliding faster than this is slipping", gt=0.0
    )
    slip_min_duration: float = setting(
        0.005, unit="s", doc="a slip event lasts at least this long (shorter: not counted)", ge=0.0
    )
    precision_window: float = setting(
        0.5,
        unit="s",
        doc="a flag run is true if a slip starts at most this long after it ends (same stance)",
        ge=0.0,
    )
    lower_bound_tolerance: float = setting(
        0.02,
        unit="1",
        doc="where the foot never slipped: mu_estimate <= true mu + this is a valid lower bound",
        ge=0.0,
    )
