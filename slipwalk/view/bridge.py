"""Meshcat's ZeroMQ-to-websocket bridge on a chosen web port.

Run as ``python -m slipwalk.view.bridge PORT PARENT_PID`` by
:class:`~slipwalk.view.meshcat_server.MeshcatServer` (meshcat's own ``meshcat-server``
script cannot choose the port; PORT 0 takes the first free one). It prints ``zmq_url=...``
and ``web_url=...`` on stdout, then serves until its parent is gone, so a killed ``slipwalk
view`` leaves no server behind.
"""

from __future__ import annotations

import contextlib
import os
import sys

__all__ = ["main"]


def main(argv: list[str]) -> None:
    """Serve on port ``argv[0]`` while process ``argv[1]`` is this one's parent."""
    import tornado.ioloop
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    port, parent = int(argv[0]), int(argv[1])
    bridge = ZMQWebSocketBridge(port=port if port > 0 else None)
    # The parent reads the two URLs from stdout (the protocol, not logging).
    print("zmq_url=" + bridge.zmq_url, flush=True)  # noqa: T201
    print("web_url=" + bridge.web_url, flush=True)  # noqa: T201

    def watch_parent() -> None:
        if os.getppid() != parent:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(watch_parent, 500).start()
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()


if __name__ == "__main__":
    main(sys.argv[1:])
