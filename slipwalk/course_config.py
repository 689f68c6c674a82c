"""Configuration of a course (section ``[course]``)."""

from __future__ import annotations

from typing import Literal

from slipwalk.core.config import config_section, setting

__all__ = ["CourseConfig"]


@config_section
class CourseConfig:
    """What a course's mu grid varies (``[course]``)."""

    vary: Literal["patch", "patchwork_min", "none"] = setting(
        "patch",
        unit="-",
        doc='"patch": floor.patches[patch_index].mu; "patchwork_min": the lower end of the '
        'generated patchwork\'s mu_range (its layout seeded by the run); "none": no grid',
    )
    patch_index: int = setting(0, unit="1", doc="the patch whose mu the grid sets", ge=0)
    max_slip_distance: float = setting(
        0.25,
        unit="m",
        doc="a crossing counts as safe (mu_safe) if its walk slid at most this far (the sum "
        "over its slip events of the sole's sliding distance)",
        ge=0.0,
    )
