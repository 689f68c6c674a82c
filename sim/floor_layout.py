"""Geometry of a mixed-friction floor: generated patches and their flush decomposition.

Pure geometry, no physics engine: :func:`generate_patches` draws the patches of
``[floor.generator]``, :func:`floor_rectangles` splits the whole floor into non-overlapping
rectangles (each patch one rectangle, the base floor around them cut into as few rectangles as
a row-then-column merge gives), every one with its own coefficient. Built as boxes whose top
faces are all at z = 0 (:mod:`slipwalk.sim.floor`), they make a flush floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from slipwalk.sim.config import FloorConfig, FloorGeneratorConfig

__all__ = ["Rect", "all_patches", "floor_rectangles", "generate_patches"]


@dataclass(frozen=True, slots=True)
class Rect:
    """An axis-aligned rectangle of the floor (world frame, m) and its coefficient.

    Attributes:
        x_min, x_max, y_min, y_max: Bounds (m).
        mu: Friction coefficient (1).
        patch: Index of the patch in :func:`all_patches`, or -1 for the base floor.
    """

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    mu: float
    patch: int = -1

    @property
    def area(self) -> float:
        """Area (m^2)."""
        return (self.x_max - self.x_min) * (self.y_max - self.y_min)

    def contains(self, x: float, y: float) -> bool:
        """(x, y) is inside or on the border."""
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max


def _grid(lo: float, hi: float, size: float) -> list[float]:
    """Cuts lo, lo + size, ... up to hi (the last cell may be shorter), rounded to 1e-9 m."""
    n = max(1, math.ceil((hi - lo) / size - 1e-9))
    return [round(lo + i * size, 9) for i in range(n)] + [hi]


def _cycle_cells(
    g: FloorGeneratorConfig, along_y: bool
) -> list[tuple[float, float, float, float, float]]:
    xs = _grid(g.x_range[0], g.x_range[1], g.cell_length)
    ys = _grid(g.y_range[0], g.y_range[1], g.cell_width) if along_y else list(g.y_range)
    n = len(g.mu_values)
    out = []
    for i in range(len(xs) - 1):
        for j in range(len(ys) - 1):
            mu = g.mu_values[(i + j) % n]
            out.append((xs[i], xs[i + 1], ys[j], ys[j + 1], mu))
    return out


def _random_cuts(rng: np.random.Generator, lo: float, hi: float, size: float) -> list[float]:
    cuts = [lo]
    while True:
        nxt = round(cuts[-1] + size * rng.uniform(0.5, 1.5), 9)
        if nxt >= hi - 0.25 * size:
            cuts.append(hi)
            return cuts
        cuts.append(nxt)


def generate_patches(g: FloorGeneratorConfig) -> tuple[Rect, ...]:
    """The patches of ``[floor.generator]`` (empty for ``kind = "none"``).

    Stripes and checkerboard cycle through ``mu_values``; a patchwork is drawn from
    ``np.random.default_rng(seed)``, so the same seed gives the same floor.
    """
    if g.kind == "none":
        return ()
    if g.kind in ("stripes", "checkerboard"):
        cells = _cycle_cells(g, along_y=g.kind == "checkerboard")
    else:
        rng = np.random.default_rng(g.seed)
        cells = []
        xs = _random_cuts(rng, g.x_range[0], g.x_range[1], g.cell_length)
        for i in range(len(xs) - 1):
            ys = _random_cuts(rng, g.y_range[0], g.y_range[1], g.cell_width)
            for j in range(len(ys) - 1):
                mu = float(rng.uniform(g.mu_range[0], g.mu_range[1]))
                cells.append((xs[i], xs[i + 1], ys[j], ys[j + 1], round(mu, 4)))
    return tuple(Rect(a, b, c, d, mu) for a, b, c, d, mu in cells)


def all_patches(config: FloorConfig) -> tuple[Rect, ...]:
    """Explicit ``[[floor.patches]]`` first, then the generated ones; ``patch`` is the index."""
    rects = [Rect(p.x_min, p.x_max, p.y_min, p.y_max, p.mu) for p in config.patches]
    rects += list(generate_patches(config.generator))
    return tuple(
        Rect(r.x_min, r.x_max, r.y_min, r.y_max, r.mu, patch=i) for i, r in enumerate(rects)
    )


def floor_rectangles(config: FloorConfig) -> tuple[Rect, ...]:
    """The whole floor as non-overlapping rectangles: the patches, then the base around them.

    The base floor minus the patches is cut on the grid of every patch edge, the free cells
    are merged along x within a row, then rows with the same x span are merged along y.
    """
    patches = all_patches(config)
    x0, x1 = config.x_range
    y0, y1 = config.y_range
    xs = sorted({x0, x1, *(r.x_min for r in patches), *(r.x_max for r in patches)})
    ys = sorted({y0, y1, *(r.y_min for r in patches), *(r.y_max for r in patches)})
    xc = 0.5 * (np.asarray(xs[:-1]) + np.asarray(xs[1:]))
    yc = 0.5 * (np.asarray(ys[:-1]) + np.asarray(ys[1:]))
    free = np.ones((len(yc), len(xc)), dtype=bool)
    for r in patches:
        ix = (xc > r.x_min) & (xc < r.x_max)
        iy = (yc > r.y_min) & (yc < r.y_max)
        free[np.ix_(iy, ix)] = False
    # Row-wise runs of free cells: (x_start, x_end) per row.
    runs: list[list[tuple[int, int]]] = []
    for j in range(len(yc)):
        row: list[tuple[int, int]] = []
        i = 0
        while i < len(xc):
            if free[j, i]:
                k = i
                while k + 1 < len(xc) and free[j, k + 1]:
                    k += 1
                row.append((i, k + 1))
                i = k + 1
            else:
                i += 1
        runs.append(row)
    # Merge identical runs of consecutive rows.
    base: list[Rect] = []
    open_runs: dict[tuple[int, int], int] = {}  # run -> first row
    for j in range(len(yc) + 1):
        row_set = set(runs[j]) if j < len(yc) else set()
        for run in list(open_runs):
            if run not in row_set:
                start = open_runs.pop(run)
                base.append(Rect(xs[run[0]], xs[run[1]], ys[start], ys[j], config.mu, -1))
        for run in runs[j] if j < len(yc) else []:
            open_runs.setdefault(run, j)
    return (*patches, *sorted(base, key=lambda r: (r.y_min, r.x_min)))
