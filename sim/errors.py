"""Exceptions of the simulator.

Configuration mistakes are :class:`slipwalk.core.errors.FieldError` / ``ConfigError`` (raised by
the ``[robot]``, ``[floor]``, ``[sensors]`` and ``[sim]`` sections themselves); these are the
errors of using or running a world.
"""

from __future__ import annotations

from slipwalk.core.errors import SlipwalkError

__all__ = ["SimulationError", "TorqueInputError", "UnknownLinkError", "WorldClosedError"]


class SimulationError(SlipwalkError):
    """The physics engine did not do what was asked (a setting did not take, a link is missing)."""


class TorqueInputError(SimulationError, ValueError):
    """The joint torques given to :meth:`slipwalk.sim.world.World.step` are malformed.

    Attributes:
        expected: Number of actuated joints.
        got: Shape of what was given.
    """

    def __init__(self, expected: int, got: tuple[int, ...], detail: str = "") -> None:
        self.expected = expected
        self.got = got
        extra = f"; {detail}" if detail else ""
        super().__init__(
            f"joint torques must be {expected} finite numbers (N m), one per "
            f"RobotDescription.joint_names; got shape {got}{extra}"
        )


class WorldClosedError(SimulationError):
    """The world was used after :meth:`slipwalk.sim.world.World.close`."""


class UnknownLinkError(SimulationError, KeyError):
    """A link name that the robot does not have.

    Attributes:
        name: The name asked for.
        known: The robot's links.
    """

    def __init__(self, name: str, known: list[str]) -> None:
        self.name = name
        self.known = known
        super().__init__(f"the robot has no link {name!r} (links: {', '.join(known)})")

    def __str__(self) -> str:
        return str(self.args[0])
