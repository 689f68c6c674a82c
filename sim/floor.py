"""A mixed-friction floor in PyBullet: flush static boxes, one coefficient each.

PyBullet's friction coefficient of a contact is the PRODUCT of the two bodies'
``lateralFriction``: the robot's links are set to 1.0 (:mod:`slipwalk.sim.world`) so that a floor
box's value is the true coefficient. The floor of :class:`~slipwalk.sim.config.FloorConfig` is cut
by :func:`~slipwalk.sim.floor_layout.floor_rectangles` into non-overlapping rectangles, each built
as a static box of thickness ``thickness`` whose top face is the plane z = 0: patches are flush
with the base and with each other, and a foot across two of them touches both. The boxes are
static rigid bodies (``useMaximalCoordinates``): about 20 % cheaper per step than static
multibodies for the same contacts.

Each box's friction is set in its own ``changeDynamics`` call and read back (a call setting
several properties at once has been seen to drop the friction).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import pybullet as pb

from slipwalk.sim.config import FloorConfig
from slipwalk.sim.errors import SimulationError
from slipwalk.sim.floor_layout import Rect, all_patches, floor_rectangles

__all__ = ["Floor", "build_floor", "set_lateral_friction"]

logger = logging.getLogger(__name__)


def set_lateral_friction(client: int, body: int, link: int, mu: float) -> None:
    """Set ``lateralFriction`` of one link in its own call and check that it took.

    Raises:
        SimulationError: the value read back differs.
    """
    pb.changeDynamics(body, link, lateralFriction=mu, physicsClientId=client)
    got = pb.getDynamicsInfo(body, link, physicsClientId=client)[1]
    if abs(got - mu) > 1e-6 * max(1.0, mu):
        raise SimulationError(
            f"lateralFriction of body {body} link {link}: set {mu}, read back {got}"
        )


def _colour(mu: float) -> list[float]:
    """Blue (slippery, mu -> 0) to sand (grippy, mu >= 1)."""
    s = max(0.0, min(1.0, mu))
    return [0.35 + 0.5 * s, 0.45 + 0.3 * s, 0.9 - 0.5 * s, 1.0]


@dataclass(frozen=True)
class Floor:
    """A floor built in one PyBullet client.

    Attributes:
        config: The ``[floor]`` section it was built from.
        rects: The rectangles (patches first, then the base), one box each.
        body_ids: PyBullet body of each rectangle, in the order of ``rects``.
        mu_by_body: Coefficient of each floor body.
        patches: Every patch (explicit, then generated), for :meth:`mu_at`.
    """

    config: FloorConfig
    rects: tuple[Rect, ...]
    body_ids: tuple[int, ...]
    mu_by_body: dict[int, float]
    patches: tuple[Rect, ...]

    def mu_at(self, x: float, y: float) -> float:
        """True (Coulomb) coefficient at world point (x, y); NaN outside the floor.

        On the border between two rectangles, the first one found (a patch before the base).
        """
        x0, x1 = self.config.x_range
        y0, y1 = self.config.y_range
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            return math.nan
        for r in self.patches:
            if r.contains(x, y):
                return r.mu
        return self.config.mu

    def is_floor(self, body: int) -> bool:
        """``body`` is one of the floor's boxes."""
        return body in self.mu_by_body


def build_floor(client: int, config: FloorConfig) -> Floor:
    """Create the floor's boxes in PyBullet client ``client``.

    Returns:
        The :class:`Floor`, with the body of every rectangle and its coefficient.
    """
    rects = floor_rectangles(config)
    half_t = 0.5 * config.thickness
    bodies = []
    mu_by_body: dict[int, float] = {}
    for r in rects:
        half = [0.5 * (r.x_max - r.x_min), 0.5 * (r.y_max - r.y_min), half_t]
        centre = [0.5 * (r.x_min + r.x_max), 0.5 * (r.y_min + r.y_max), -half_t]
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
        vis = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half, rgbaColor=_colour(r.mu), physicsClientId=client
        )
        body = pb.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=centre,
            useMaximalCoordinates=True,
            physicsClientId=client,
        )
        set_lateral_friction(client, body, -1, r.mu)
        pb.changeDynamics(body, -1, restitution=0.0, physicsClientId=client)
        pb.changeDynamics(body, -1, rollingFriction=0.0, physicsClientId=client)
        pb.changeDynamics(body, -1, spinningFriction=0.0, physicsClientId=client)
        bodies.append(body)
        mu_by_body[body] = r.mu
    logger.debug("floor: %d boxes (%d patches)", len(rects), sum(r.patch >= 0 for r in rects))
    return Floor(config, rects, tuple(bodies), mu_by_body, all_patches(config))
