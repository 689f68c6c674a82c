"""Convex polygons in the plane: the hull of points and a point's signed distance inside.

The support polygon of the feet (:func:`~slipwalk.controller.footsteps.support_polygon_in_world`)
and the ZMP's margin inside it (the walk log's ``support_distance``) are built from these.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["convex_hull", "signed_distance_inside_polygon"]

FloatArray = npt.NDArray[np.float64]


def convex_hull(points: FloatArray) -> FloatArray:
    """Andrew's monotone chain; counter-clockwise, no repeated end point."""
    pts = sorted({(p[0], p[1]) for p in np.asarray(points, dtype=np.float64).tolist()})
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def signed_distance_inside_polygon(point: FloatArray, polygon: FloatArray) -> float:
    """Distance (m) from ``point`` to the boundary of the convex, counter-clockwise
    ``polygon``: positive inside, negative outside (then a lower bound of the distance)."""
    edges = np.concatenate((polygon[1:], polygon[:1])) - polygon  # vertex i+1 - vertex i
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    rel = point[None, :] - polygon
    inside = (edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]) / lengths
    return float(inside.min())
