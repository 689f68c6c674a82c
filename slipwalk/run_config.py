"""Configuration of one closed-loop run (section ``[run]``)."""

from __future__ import annotations

from slipwalk.core.config import config_section, setting

__all__ = ["RunConfig"]


@config_section
class RunConfig:
    """Length, seed, model error and logging of a ``slipwalk walk`` run."""

    duration: float = setting(
        0.0,
        unit="s",
        doc="simulated time; 0: until the walk is finished plus settle_time",
        ge=0.0,
    )
    settle_time: float = setting(
        1.0, unit="s", doc="time kept after the walk is finished (duration = 0)", ge=0.0
    )
    seed: int = setting(
        0, unit="1", doc="seed of the sensors' noise and the mass perturbation", ge=0
    )
    mass_perturbation: float = setting(
        0.0,
        unit="1",
        doc="relative standard deviation of the simulated link masses (and inertias) around "
        "the controller's model, e.g. 0.02 for 2 %",
        ge=0.0,
        lt=0.5,
    )
    fall_grace: float = setting(
        0.2, unit="s", doc="time logged after a fall is detected, then the run stops", ge=0.0
    )
    flush_every: int = setting(1000, unit="ticks", doc="ticks per log chunk written to disk", ge=1)
    goal_distance: float = setting(
        0.0,
        unit="m",
        doc="the run ends once the base has gone this far along path_direction (0: no goal); "
        "a course's finish line",
        ge=0.0,
    )
    path_direction: tuple[float, float] = setting(
        (1.0, 0.0), unit="1", doc="direction (x, y) along which distance_m is measured"
    )
    progress: bool = setting(True, unit="-", doc="show a progress bar on a terminal")
