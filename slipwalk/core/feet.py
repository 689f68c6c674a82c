"""The robot's two feet: their names, in the order of every per-foot array and loop."""

from __future__ import annotations

from typing import Literal

__all__ = ["FOOT_NAMES", "SIDES", "Side"]

#: A foot (the side of the body it is on).
Side = Literal["left", "right"]
#: The feet, left first: index 0 of a per-foot array is the left foot's.
SIDES: tuple[Side, Side] = ("left", "right")
#: The same, as the plain names that key per-foot dicts and log columns.
FOOT_NAMES: tuple[str, str] = SIDES
