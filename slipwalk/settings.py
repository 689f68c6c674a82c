"""The root configuration: one section per component, as in the TOML files under configs/.

A file may hold any subset of the sections; what it leaves out keeps its defaults. Files may
``include = ["other.toml", ...]`` (paths relative to the including file), merged in order
before the including file's own keys.
"""

from __future__ import annotations

from estimation.config import EstimatorConfig, LogConfig
from slipwalk.config import config_section, setting

__all__ = ["Settings"]


@config_section
class Settings:
    """Every section of a slipwalk configuration."""

    estimator: EstimatorConfig = setting(
        default_factory=EstimatorConfig, unit="-", doc="slip predictor (paper, sections 4-5)"
    )
    log: LogConfig = setting(
        default_factory=LogConfig, unit="-", doc="mapping of a recorded log (slipwalk estimate)"
    )
