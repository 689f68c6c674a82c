"""Meshcat's own server (ZeroMQ commands in, a web viewer out) in a subprocess, on 127.0.0.1
(its bridge: :mod:`slipwalk.view.bridge`)."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import tempfile
from types import TracebackType

from slipwalk.core.errors import UserError

__all__ = [
    "MeshcatServer",
]

logger = logging.getLogger(__name__)


class MeshcatServer:
    """Meshcat's server (ZeroMQ commands in, a web viewer out) in a subprocess, on 127.0.0.1.

    Use as a context manager: the subprocess is ended on exit.

    Args:
        port: Web port (the viewer's URL); None for the first free one from 7000.
        timeout: Longest wait for the server to answer (s).

    Raises:
        UserError: the server did not start (the port is taken, ...).
    """

    def __init__(self, port: int | None = None, timeout: float = 20.0) -> None:
        import zmq

        self.port = port
        # The server logs every browser connection on stderr: a file, not a pipe nobody reads.
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 - closed by close()
        self._proc = subprocess.Popen(
            [sys.executable, "-u", "-m", "slipwalk.view.bridge", str(port or 0), str(os.getpid())],
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            start_new_session=True,  # Ctrl-C in the terminal reaches us, not the server
        )
        urls: dict[str, str] = {}
        stdout = self._proc.stdout
        while len(urls) < 2:
            raw = stdout.readline() if stdout is not None else b""
            if not raw:  # the server exited before giving its URLs
                self._proc.wait()
                err = self._stderr_tail()
                self.close()
                where = f"--port {port}" if port else "meshcat server"
                raise UserError(f"{where}: the meshcat server did not start: {err}")
            key, _, value = raw.decode("utf-8", "replace").strip().partition("=")
            if key in ("zmq_url", "web_url"):
                urls[key] = value
        self.zmq_url = urls["zmq_url"]
        self.web_url = urls["web_url"]
        self._context = zmq.Context()
        self._socket = self._context.socket(zmq.REQ)
        self._socket.setsockopt(zmq.RCVTIMEO, round(timeout * 1000))
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.connect(self.zmq_url)

    def _stderr_tail(self) -> str:
        """Last line the server wrote on stderr, once it has exited."""
        if self._proc.poll() is None:
            return "no answer"
        self._stderr.seek(0)
        lines = self._stderr.read().decode("utf-8", "replace").strip().splitlines()
        return lines[-1] if lines else f"exit status {self._proc.returncode}"

    def send_frames(self, frames: tuple[bytes, bytes, bytes]) -> None:
        """Send one packed command (type, path, msgpack data) and wait for its ``ok``."""
        import zmq

        self._socket.send_multipart(list(frames))
        try:
            reply = self._socket.recv()
        except zmq.Again:
            raise UserError(f"meshcat server: no answer ({self._stderr_tail()})") from None
        if reply != b"ok":
            raise UserError(f"meshcat server: {reply.decode('utf-8', 'replace')}")

    def static_html(self) -> str:
        """The server's page of its scene (what ``meshcat.Visualizer.static_html`` returns)."""
        import zmq

        self._socket.send(b"get_scene")
        try:
            return bytes(self._socket.recv()).decode("utf-8")
        except zmq.Again:
            raise UserError(f"meshcat server: no answer ({self._stderr_tail()})") from None

    @property
    def alive(self) -> bool:
        """The subprocess is running."""
        return self._proc.poll() is None

    def close(self) -> None:
        """End the subprocess and the connection."""
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        if self._proc.stdout is not None:
            self._proc.stdout.close()
        self._stderr.close()
        if hasattr(self, "_socket"):
            self._socket.close()
            self._context.term()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
