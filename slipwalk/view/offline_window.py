"""Meshcat's scene tree in memory: the HTML page of a scene without a server.

:class:`OfflineWindow` stands in for meshcat's server connection; ``meshcat.Visualizer(
window=OfflineWindow()).static_html()`` gives the page meshcat's server would
(``meshcat_page.html``, its page character for character)."""

from __future__ import annotations

import importlib.resources
import logging
from pathlib import Path
from typing import Any

from slipwalk.view.meshcat_server import MeshcatServer

__all__ = [
    "OfflineWindow",
]

logger = logging.getLogger(__name__)


def _page() -> str:
    """Meshcat's server page ("get_scene" of meshcat.servers.zmqserver), character for
    character, with ``{mainminjs}`` and ``{commands}`` to fill in."""
    return (importlib.resources.files("slipwalk.view") / "meshcat_page.html").read_text()


class OfflineWindow:
    """Stand-in for meshcat's ``ViewerWindow``: keeps the scene in memory, needs no server.

    It keeps the commands it is sent the way meshcat's server does (a tree: the last object,
    transform and animation per path, every property), so :meth:`get_scene` (what
    ``Visualizer.static_html()`` calls) returns the page meshcat's server would. It also
    keeps every command in order, for :meth:`forward` to a running server.
    """

    web_url = ""

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree: Any = SceneTree()
        self.commands: list[tuple[bytes, bytes, bytes]] = []

    def send(self, command: Any) -> None:
        """Record one meshcat command (``SetObject``, ``SetTransform``, ...)."""
        import umsgpack
        from meshcat.servers.tree import find_node

        data = command.lower()
        kind = str(data["type"])
        path_text = str(data["path"])
        packed = umsgpack.packb(data)
        self.commands.append((kind.encode(), path_text.encode(), packed))
        node = find_node(self.tree, [p for p in path_text.split("/") if p])
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed
        elif kind == "delete":
            raise NotImplementedError("OfflineWindow does not record deletions")

    def get_scene(self) -> str:
        """The scene as one self-contained HTML page (meshcat's JavaScript inlined)."""
        from meshcat.servers.tree import walk
        from meshcat.servers.zmqserver import VIEWER_ROOT, create_command

        parts: list[str] = []
        for node in walk(self.tree):
            if node.object is not None:
                parts.append(create_command(node.object))
            parts.extend(create_command(p) for p in node.properties)
            if node.transform is not None:
                parts.append(create_command(node.transform))
            if node.animation is not None:
                parts.append(create_command(node.animation))
        main_js = (Path(VIEWER_ROOT) / "main.min.js").read_text()
        return _page().format(mainminjs=main_js, commands="".join(parts))

    def forward(self, server: MeshcatServer) -> None:
        """Send every recorded command, in order, to a running meshcat server."""
        for frames in self.commands:
            server.send_frames(frames)
