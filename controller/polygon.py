"""Convex polygons in the plane: the hull of points and a point's signed distance inside.

The support polygon of the feet (:func:`~slipwalk.controller.footsteps.support_polygon_in_world`)
and the ZMP's margin inside it (the walk log's ``support_distance``) are built from these.

Two forms of each: on arrays (:func:`convex_hull`, :func:`signed_distance_inside_polygon`,
the reference), and on lists of ``(x, y)`` pairs (:func:`convex_hull_xy`,
:func:`signed_distance_inside_polygon_xy`) for a few points every tick, where NumPy's
per-call cost dominates. Both forms give the same floats, bit for bit: the same operations
on the same values, with NumPy's ``hypot`` and ``min`` (whose last bit may differ from the
``math`` module's).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import numpy.typing as npt

__all__ = [
    "convex_hull",
    "convex_hull_xy",
    "signed_distance_inside_polygon",
    "signed_distance_inside_polygon_xy",
]

FloatArray = npt.NDArray[np.float64]
PointXY = tuple[float, float]


def _cross(o: PointXY, a: PointXY, b: PointXY) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def convex_hull_xy(points: Iterable[Sequence[float]]) -> list[PointXY]:
    """Andrew's monotone chain on ``(x, y)`` pairs of floats (m); counter-clockwise from the
    lowest x, no repeated end point, collinear points dropped. Two points or fewer are
    returned sorted."""
    pts = sorted({(p[0], p[1]) for p in points})
    if len(pts) <= 2:
        return pts
    lower: list[PointXY] = []
    for p in pts:
        while len(lower) >= 2 and _cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: list[PointXY] = []
    for p in reversed(pts):
        while len(upper) >= 2 and _cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def convex_hull(points: FloatArray) -> FloatArray:
    """Andrew's monotone chain; counter-clockwise, no repeated end point, shape (n, 2)."""
    return np.array(convex_hull_xy(np.asarray(points, dtype=np.float64).tolist()))


def signed_distance_inside_polygon(point: FloatArray, polygon: FloatArray) -> float:
    """Distance (m) from ``point`` to the boundary of the convex, counter-clockwise
    ``polygon``: positive inside, negative outside (then a lower bound of the distance)."""
    edges = np.concatenate((polygon[1:], polygon[:1])) - polygon  # vertex i+1 - vertex i
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    rel = point[None, :] - polygon
    inside = (edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0]) / lengths
    return float(inside.min())


def signed_distance_inside_polygon_xy(x: float, y: float, polygon: Sequence[PointXY]) -> float:
    """:func:`signed_distance_inside_polygon` of the point ``(x, y)`` (m) and a polygon given
    as ``(x, y)`` pairs (a :func:`convex_hull_xy`), with the same result to the bit."""
    cross: list[float] = []
    edge_x: list[float] = []
    edge_y: list[float] = []
    x0, y0 = polygon[-1]
    for x1, y1 in polygon:  # the edge from vertex i-1 to vertex i
        dx, dy = x1 - x0, y1 - y0
        cross.append(dx * (y - y0) - dy * (x - x0))
        edge_x.append(dx)
        edge_y.append(dy)
        x0, y0 = x1, y1
    return float(np.divide(cross, np.hypot(edge_x, edge_y)).min())
