"""Meshcat replay of a logged walk (``slipwalk view DIR``).

The scene, all on meshcat's animation timeline (one clip, ``rate_hz`` frames per second,
sampled from the 1 kHz log of ``DIR/log/``):

* the robot: the visual geometry of its URDF (``DIR/urdf/``), loaded by pinocchio's
  :class:`~pinocchio.visualize.MeshcatVisualizer` and placed every frame by pinocchio's
  kinematics at the logged (ground-truth) base pose and joint positions;
* the floor: every rectangle of :func:`slipwalk.sim.floor_layout.floor_rectangles` (patches and the
  base floor around them) as a box whose top face is at z = 0, coloured by its friction
  coefficient with :func:`mu_color` (pale ice blue at mu = 0, through blue and grey, to brown
  at mu >= 1);
* each sole, overlaid with a box coloured by the predictor's state: green ``no_slip``, orange
  ``tends_to_slip``, red ``slipping`` (the worst state logged since the previous frame, so a
  slip shorter than a frame still shows);
* the QP contact force of each stance foot (``<foot>.qp_force``, world frame) as a dark blue
  arrow from the sole centre, ``force_scale`` metres per newton long;
* the friction cone the QP used at each stance foot: apex at the sole centre, axis the floor
  normal (+z), half-angle ``atan(mu_qp)``, drawn ``cone_height`` metres high (so its rim radius
  is ``mu_qp * cone_height``), translucent purple. A force arrow inside the cone is a force
  the QP kept within friction;
* a legend (a picture of these colours and scales) fixed to the camera, in the lower left
  corner of the view. The view follows the base along the floor: meshcat's camera always
  orbits about the world origin, so the scene (``/meshcat``) is shifted by minus the base's
  (x, y) every frame instead (meshcat's own world frame is then not the walk's).

Meshcat keeps a scene as a tree of commands. :class:`OfflineWindow` is a stand-in for
meshcat's server connection that keeps that tree in memory, so that
``meshcat.Visualizer(window=OfflineWindow()).static_html()`` gives the same self-contained
HTML page as meshcat's server would (its JavaScript inlined, the scene and the animation as
embedded commands), without a server. :class:`MeshcatServer` starts meshcat's own server
(ZeroMQ and a web server) in a subprocess and :meth:`OfflineWindow.forward` sends it the
recorded scene.
"""

from __future__ import annotations

import io
import itertools
import logging
import math
import os
import subprocess
import sys
import tempfile
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.core.errors import FieldError, InputFileError, UserError
from slipwalk.settings import Settings

__all__ = [
    "STATE_COLORS",
    "STATE_NAMES",
    "FootFrames",
    "MeshcatServer",
    "OfflineWindow",
    "ReplayFrames",
    "SceneSummary",
    "ViewOptions",
    "WalkReplay",
    "arrow_pose",
    "build_scene",
    "cone_scale",
    "frame_ticks",
    "load_walk",
    "mu_color",
    "sample_frames",
    "worst_state_per_frame",
    "write_view_html",
]

logger = logging.getLogger(__name__)

#: Predictor states in the order of the ``<foot>.state`` codes 0, 1, 2.
STATE_NAMES = ("no_slip", "tends_to_slip", "slipping")
#: RGB (0-1) of each predictor state: green, orange, red.
STATE_COLORS: dict[str, tuple[float, float, float]] = {
    "no_slip": (0.13, 0.70, 0.25),
    "tends_to_slip": (1.00, 0.55, 0.00),
    "slipping": (0.86, 0.08, 0.08),
}
#: Colour scale of the floor: (mu, RGB) anchors, linear in between, clamped outside.
MU_COLOR_ANCHORS: tuple[tuple[float, tuple[float, float, float]], ...] = (
    (0.0, (0.86, 0.95, 1.00)),
    (0.3, (0.42, 0.68, 0.90)),
    (0.6, (0.56, 0.53, 0.47)),
    (1.0, (0.45, 0.31, 0.19)),
)
#: RGB (0-1) of the QP force arrows: dark blue.
ARROW_COLOR = (0.10, 0.18, 0.75)
#: RGB (0-1) and opacity (1) of the QP friction cones: translucent purple.
CONE_COLOR = (0.60, 0.35, 0.90)
CONE_OPACITY = 0.3
#: Where the camera looks from, relative to the point it looks at (m, world): front right.
CAMERA_OFFSET = (1.2, -2.0, 0.5)
#: Height above the floor of the point the camera looks at (m).
CAMERA_TARGET_HEIGHT = 0.45
#: Size of the legend picture (inches at 100 dpi).
LEGEND_SIZE = (4.8, 2.9)

_REQUIRED = ("t", "base_position", "base_orientation", "joint_positions")
_FOOT_REQUIRED = ("sole_position", "state", "qp_force", "mu_qp", "stance")
_TINY = 1e-4  # m, the scale of a drawn element of zero size (a degenerate matrix breaks three.js)


@dataclass(frozen=True)
class ViewOptions:
    """How a walk is drawn.

    Attributes:
        rate_hz: Animation frames per second of replayed time (Hz); the log (1 kHz) is sampled
            at this rate.
        force_scale: Length of a force arrow per newton (m/N): 5e-4 draws 1000 N as 0.5 m.
        cone_height: Height of a drawn friction cone (m); its rim radius is mu * cone_height.
        min_force: Forces below this are not drawn (N).
        follow_camera: The camera's orbit centre follows the base (x, y) during the replay.
        autoplay: The animation starts playing when the page loads.
    """

    rate_hz: float = 30.0
    force_scale: float = 5e-4
    cone_height: float = 0.25
    min_force: float = 1.0
    follow_camera: bool = True
    autoplay: bool = True

    def __post_init__(self) -> None:
        checks = (
            ("rate_hz", self.rate_hz, 0.1, 1000.0, "Hz"),
            ("force_scale", self.force_scale, 1e-6, 1.0, "m/N"),
            ("cone_height", self.cone_height, 1e-3, 10.0, "m"),
            ("min_force", self.min_force, 0.0, 1e4, "N"),
        )
        for name, value, lo, hi, unit in checks:
            if not (math.isfinite(value) and lo <= value <= hi):
                raise FieldError(name, value, f"a number in [{lo:g}, {hi:g}] {unit}")


# --------------------------------------------------------------------------------------------
# Pure helpers: colours, geometry, sampling
# --------------------------------------------------------------------------------------------


def mu_color(mu: float) -> tuple[float, float, float]:
    """Colour (RGB in [0, 1]) of a floor of friction coefficient ``mu`` (1).

    Linear between the anchors of :data:`MU_COLOR_ANCHORS` (0 ice, 0.3 blue, 0.6 grey,
    1 brown), clamped below 0 and above 1.
    """
    anchors = MU_COLOR_ANCHORS
    if not mu > anchors[0][0]:
        return anchors[0][1]
    for (m0, c0), (m1, c1) in itertools.pairwise(anchors):
        if mu <= m1:
            s = (mu - m0) / (m1 - m0)
            r, g, b = (a + s * (c - a) for a, c in zip(c0, c1, strict=True))
            return (r, g, b)
    return anchors[-1][1]


def _hex(rgb: Sequence[float]) -> int:
    """RGB in [0, 1] as meshcat's 0xRRGGBB integer."""
    r, g, b = (min(255, max(0, round(255 * float(c)))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def cone_scale(mu: float, height: float) -> tuple[float, float, float]:
    """Scale (x, y, z) of the unit cone (apex at the origin, rim of radius 1 at z = 1).

    The drawn cone is ``height`` (m) high with a rim radius ``mu * height`` (m): its
    half-angle is ``atan(mu)``, the Coulomb cone of coefficient ``mu`` around +z.
    """
    r = float(mu) * height
    r = r if math.isfinite(r) and r > _TINY else _TINY
    return (r, r, height)


def arrow_pose(
    force: npt.ArrayLike, scale: float, min_force: float = 0.0
) -> tuple[bool, float, tuple[float, float, float, float]]:
    """How to draw a force (N, world) as an arrow along the +z axis of its group.

    Returns:
        (drawn, length in m = |force| * scale (m/N), quaternion (x, y, z, w) rotating +z onto
        the force's direction). ``drawn`` is False for a force below ``min_force`` (N) or not
        finite; the quaternion is then the identity.
    """
    f = np.asarray(force, dtype=np.float64).reshape(3)
    norm = float(np.linalg.norm(f))
    if not math.isfinite(norm) or norm < max(min_force, 1e-12):
        return False, 0.0, (0.0, 0.0, 0.0, 1.0)
    d = f / norm
    # Shortest rotation from z = (0, 0, 1) onto d: (z x d, 1 + z . d), normalised (accurate
    # also near d = -z, where the half-angle formula loses its digits).
    x, y, w = -float(d[1]), float(d[0]), 1.0 + float(d[2])
    size = math.sqrt(x * x + y * y + w * w)
    if size < 1e-12:  # d = -z: half a turn about x
        return True, norm * scale, (1.0, 0.0, 0.0, 0.0)
    return True, norm * scale, (x / size, y / size, 0.0, w / size)


def frame_ticks(t: npt.ArrayLike, rate_hz: float) -> npt.NDArray[np.int64]:
    """Log row shown in each animation frame.

    Frame k is at ``t[0] + k / rate_hz`` (s) and shows the last row logged at or before that
    time; there are ``floor((t[-1] - t[0]) * rate_hz) + 1`` frames.

    Raises:
        ValueError: an empty log, or a rate that is not positive.
    """
    times = np.asarray(t, dtype=np.float64)
    if times.size == 0:
        raise ValueError("an empty log has no frames")
    if not rate_hz > 0.0:
        raise ValueError(f"rate_hz = {rate_hz!r}: must be > 0 Hz")
    span = float(times[-1] - times[0])
    n_frames = math.floor(span * rate_hz + 1e-9) + 1
    targets = times[0] + np.arange(n_frames) / rate_hz
    rows = np.searchsorted(times, targets + 1e-9, side="right") - 1
    return np.clip(rows, 0, times.size - 1).astype(np.int64)


def worst_state_per_frame(
    state: npt.ArrayLike, ticks: npt.NDArray[np.int64]
) -> npt.NDArray[np.int8]:
    """Highest state code (0 no_slip, 1 tends_to_slip, 2 slipping) of the rows since the
    previous frame's row (exclusive) up to each frame's row (inclusive)."""
    codes = np.asarray(state)
    out = np.empty(len(ticks), dtype=np.int8)
    start = 0
    for k, row in enumerate(ticks):
        stop = int(row) + 1
        out[k] = codes[start:stop].max() if stop > start else codes[row]
        start = max(start, stop)
    return out


# --------------------------------------------------------------------------------------------
# The walk: configuration, robot, log
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WalkReplay:
    """A walk output folder, read.

    Attributes:
        folder: The folder (``slipwalk walk --out DIR``).
        settings: Its configuration (``DIR/config.toml``).
        urdf_path: The robot's URDF (in ``DIR/urdf/``).
        joint_names: Order of ``joint_positions`` in the log.
        sole_size: Sole (length, width) (m).
        foot_frames: Names of the (left, right) sole frames in the URDF.
        feet: Foot names, the prefixes of the log's foot columns.
        log: Column name -> per-row array.
    """

    folder: Path
    settings: Settings
    urdf_path: Path
    joint_names: tuple[str, ...]
    sole_size: tuple[float, float]
    foot_frames: tuple[str, str]
    feet: tuple[str, str]
    log: dict[str, npt.NDArray[Any]]


def load_walk(
    folder: str | Path, config: str | Path | None = None, overrides: Sequence[str] = ()
) -> WalkReplay:
    """Read a walk output folder: ``config.toml``, ``log/`` and the robot.

    Args:
        folder: The walk's output folder.
        config: Configuration to use instead of ``folder/config.toml``.
        overrides: ``section.key=value`` overrides applied to it.

    Raises:
        InputFileError: the folder, its configuration or its log is missing; a log chunk is
            truncated or corrupt (naming the chunk); the log lacks a column the replay needs
            or has no rows.
        ConfigError: the configuration is invalid.
    """
    from slipwalk.core.config import load_config
    from slipwalk.core.feet import FOOT_NAMES
    from slipwalk.runlog import SCHEMA, read_run_log
    from slipwalk.sim.robot import describe_robot

    root = Path(folder)
    if not root.is_dir():
        raise InputFileError(
            str(root), "no such walk output folder (write one with `slipwalk walk --out DIR`)"
        )
    config_path = Path(config) if config is not None else root / "config.toml"
    if not config_path.is_file():
        raise InputFileError(
            str(config_path), "missing: a walk output folder holds config.toml beside log/"
        )
    settings = load_config(Settings, config_path, list(overrides))
    log_dir = root / "log"
    if not log_dir.is_dir():
        raise InputFileError(str(log_dir), "missing: the walk's per-tick log folder")
    log = read_run_log(log_dir)
    needed = list(_REQUIRED) + [f"{f}.{c}" for f in FOOT_NAMES for c in _FOOT_REQUIRED]
    missing = [name for name in needed if name not in log]
    if missing:
        raise InputFileError(
            str(log_dir / SCHEMA),
            f"the log lacks column(s) {', '.join(missing)} that the replay needs "
            "(written by `slipwalk walk` since joint positions are logged; run the walk again)",
        )
    if len(log["t"]) == 0:
        raise InputFileError(str(log_dir), "the log has no complete chunk (no rows to replay)")
    robot = describe_robot(settings.robot, root / "urdf")
    width = log["joint_positions"].shape[1]
    if width != robot.n_joints:
        raise InputFileError(
            str(log_dir / SCHEMA),
            f"joint_positions has {width} columns but the robot of {config_path} has "
            f"{robot.n_joints} joints: the log and the configuration are of different robots",
        )
    return WalkReplay(
        folder=root,
        settings=settings,
        urdf_path=robot.urdf_path,
        joint_names=robot.joint_names,
        sole_size=robot.sole_size,
        foot_frames=robot.foot_frames,
        feet=(FOOT_NAMES[0], FOOT_NAMES[1]),
        log=log,
    )


@dataclass(frozen=True)
class FootFrames:
    """One foot, per animation frame (world frame).

    Attributes:
        state: Worst predictor state code since the previous frame (0, 1, 2).
        stance: The QP treated the foot as in contact.
        qp_force: QP contact force (N).
        mu_qp: Friction coefficient the QP used (1).
        sole_position: Sole centre (m).
    """

    state: npt.NDArray[np.int8]
    stance: npt.NDArray[np.bool_]
    qp_force: npt.NDArray[np.float64]
    mu_qp: npt.NDArray[np.float64]
    sole_position: npt.NDArray[np.float64]


@dataclass(frozen=True)
class ReplayFrames:
    """The log sampled at the animation rate.

    Attributes:
        rate_hz: Frames per second of replayed time (Hz).
        ticks: Log row of each frame.
        time: Log time of each frame's row (s).
        base_position: Root frame origin (m, world).
        base_orientation: Root frame quaternion (x, y, z, w).
        joint_positions: Joint positions (rad), in the robot's joint order.
        feet: Foot name -> its frames.
    """

    rate_hz: float
    ticks: npt.NDArray[np.int64]
    time: npt.NDArray[np.float64]
    base_position: npt.NDArray[np.float64]
    base_orientation: npt.NDArray[np.float64]
    joint_positions: npt.NDArray[np.float64]
    feet: dict[str, FootFrames]

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return len(self.ticks)


def sample_frames(
    log: dict[str, npt.NDArray[Any]], feet: Sequence[str], rate_hz: float
) -> ReplayFrames:
    """Sample the log at ``rate_hz`` (Hz).

    Rows as :func:`frame_ticks` picks them; the predictor's state as
    :func:`worst_state_per_frame`.
    """
    ticks = frame_ticks(log["t"], rate_hz)

    def col(name: str) -> npt.NDArray[np.float64]:
        return np.asarray(log[name][ticks], dtype=np.float64)

    foot_frames = {
        f: FootFrames(
            state=worst_state_per_frame(log[f"{f}.state"], ticks),
            stance=np.asarray(log[f"{f}.stance"][ticks], dtype=bool),
            qp_force=col(f"{f}.qp_force"),
            mu_qp=col(f"{f}.mu_qp"),
            sole_position=col(f"{f}.sole_position"),
        )
        for f in feet
    }
    return ReplayFrames(
        rate_hz=rate_hz,
        ticks=ticks,
        time=col("t"),
        base_position=col("base_position"),
        base_orientation=col("base_orientation"),
        joint_positions=col("joint_positions"),
        feet=foot_frames,
    )


# --------------------------------------------------------------------------------------------
# Meshcat: an in-memory scene tree and meshcat's server
# --------------------------------------------------------------------------------------------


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
        return _PAGE.format(mainminjs=main_js, commands="".join(parts))

    def forward(self, server: MeshcatServer) -> None:
        """Send every recorded command, in order, to a running meshcat server."""
        for frames in self.commands:
            server.send_frames(frames)


# The page of meshcat's server (meshcat.servers.zmqserver, "get_scene"), character for character.
_PAGE = (
    textwrap.indent(
        """
<!DOCTYPE html>
<html>
    <head> <meta charset=utf-8> <title>MeshCat</title> </head>
    <body>
        <div id="meshcat-pane">
        </div>
        <script>
            {mainminjs}
        </script>
        <script>
            var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
            {commands}
        </script>
         <style>
            body {{margin: 0; }}
            #meshcat-pane {{
                width: 100vw;
                height: 100vh;
                overflow: hidden;
            }}
        </style>
        <script id="embedded-json"></script>
    </body>
</html>
""",
        " " * 16,
    )
    + " " * 12
)

# Run in a subprocess: meshcat's ZeroMQ-to-websocket bridge on a chosen web port (meshcat's own
# `meshcat-server` script cannot choose it). It stops when its parent (argv[2]) is gone, so
# a killed `slipwalk view` leaves no server behind.
_BRIDGE_SCRIPT = """
import os
import sys

import tornado.ioloop
from meshcat.servers.zmqserver import ZMQWebSocketBridge

port, parent = int(sys.argv[1]), int(sys.argv[2])
bridge = ZMQWebSocketBridge(port=port if port > 0 else None)
print("zmq_url=" + bridge.zmq_url, flush=True)
print("web_url=" + bridge.web_url, flush=True)


def watch_parent():
    if os.getppid() != parent:
        bridge.ioloop.stop()


tornado.ioloop.PeriodicCallback(watch_parent, 500).start()
try:
    bridge.run()
except KeyboardInterrupt:
    pass
"""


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
            [sys.executable, "-u", "-c", _BRIDGE_SCRIPT, str(port or 0), str(os.getpid())],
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


# --------------------------------------------------------------------------------------------
# The scene
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SceneSummary:
    """What :func:`build_scene` drew.

    Attributes:
        n_frames: Animation frames.
        rate_hz: Frames per second of replayed time (Hz).
        duration: Replayed time (s).
        n_floor_boxes: Floor rectangles drawn.
        robot_nodes: Meshcat paths of the robot's visual geometry (relative to the root).
        animation: The meshcat animation (``meshcat.animation.Animation``).
    """

    n_frames: int
    rate_hz: float
    duration: float
    n_floor_boxes: int
    robot_nodes: tuple[str, ...]
    animation: Any


def _plane_class() -> Any:
    import meshcat.geometry as mg

    class Plane(mg.Geometry):
        """three.js PlaneGeometry (in the xy plane, facing +z); meshcat 0.3 has none."""

        def __init__(self, width: float, height: float) -> None:
            super().__init__()
            self.width = width
            self.height = height

        def lower(self, object_data: Any) -> dict[str, Any]:
            return {
                "uuid": self.uuid,
                "type": "PlaneGeometry",
                "width": self.width,
                "height": self.height,
                "widthSegments": 1,
                "heightSegments": 1,
            }

    return Plane


def _transform(
    position: Sequence[float] = (0.0, 0.0, 0.0), rot_x: float = 0.0
) -> npt.NDArray[np.float64]:
    """Homogeneous transform: a rotation of ``rot_x`` (rad) about x, then a translation (m)."""
    c, s = math.cos(rot_x), math.sin(rot_x)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    T[:3, 3] = position
    return T


def legend_png(
    mu_values: Sequence[float], options: ViewOptions, title: str, robot_weight: float
) -> bytes:
    """The legend picture (PNG): floor colour scale, foot states, arrow and cone scales.

    Args:
        mu_values: Coefficients of the floor, marked on the colour scale (1).
        options: The drawing scales.
        title: First line (the walk's folder).
        robot_weight: The robot's weight (N), to give the arrow scale a familiar length.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    fig = Figure(figsize=LEGEND_SIZE, dpi=100)
    FigureCanvasAgg(fig)
    fig.patch.set_facecolor((1.0, 1.0, 1.0))
    fig.patch.set_alpha(0.85)
    ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
    ax.set_xlim(0.0, LEGEND_SIZE[0])
    ax.set_ylim(0.0, LEGEND_SIZE[1])
    ax.axis("off")
    ax.text(0.12, 2.68, title, fontsize=10, weight="bold", va="center")
    # Floor colour bar, mu 0 to 1.
    ax.text(0.12, 2.36, "floor friction coefficient mu", fontsize=9, va="center")
    x0, x1, y0, y1 = 0.15, 4.55, 1.9, 2.15
    n = 100
    for i in range(n):
        mu = i / (n - 1)
        ax.add_patch(
            Rectangle(
                (x0 + (x1 - x0) * i / n, y0), (x1 - x0) / n + 0.005, y1 - y0, color=mu_color(mu)
            )
        )
    for mu in (0.0, 0.2, 0.4, 0.6, 0.8, 1.0):
        x = x0 + (x1 - x0) * mu
        ax.plot([x, x], [y0 - 0.06, y0], color="black", linewidth=0.8)
        label = f"{mu:.1f}" if mu < 1.0 else "\u2265 1.0"
        ax.text(x, y0 - 0.16, label, fontsize=8, ha="center", va="center")
    for mu in sorted(set(mu_values)):
        x = x0 + (x1 - x0) * min(max(mu, 0.0), 1.0)
        ax.plot([x], [y1 + 0.06], marker="v", color="black", markersize=5)
    # Foot states.
    ax.text(0.12, 1.42, "sole: predicted state", fontsize=9, va="center")
    for i, name in enumerate(STATE_NAMES):
        x = 0.15 + 1.5 * i
        ax.add_patch(Rectangle((x, 1.08), 0.3, 0.18, color=STATE_COLORS[name]))
        ax.text(x + 0.38, 1.17, name, fontsize=8.5, va="center")
    # Force arrow and cone.
    weight_m = robot_weight * options.force_scale
    ax.annotate(
        "",
        xy=(0.6, 0.72),
        xytext=(0.15, 0.72),
        arrowprops={"arrowstyle": "-|>", "color": ARROW_COLOR, "lw": 2.0},
    )
    ax.text(
        0.7,
        0.72,
        f"QP contact force: {options.force_scale * 1000:g} mm/N "
        f"(robot weight {robot_weight:.0f} N = {weight_m:.2f} m)",
        fontsize=8.5,
        va="center",
    )
    ax.fill([0.38, 0.15, 0.6], [0.12, 0.42, 0.42], color=CONE_COLOR, alpha=0.5)
    ax.text(
        0.7,
        0.27,
        f"QP friction cone: half-angle atan(mu_qp), {options.cone_height:g} m high",
        fontsize=8.5,
        va="center",
    )
    buf = io.BytesIO()
    fig.savefig(buf, format="png", facecolor=fig.get_facecolor())
    return buf.getvalue()


def _robot_model(urdf_path: Path) -> tuple[Any, Any]:
    """(pinocchio model with a free-flyer root, visual geometry model) of a URDF."""
    import pinocchio as pin

    try:
        model, visual_model = pin.buildModelsFromUrdf(
            str(urdf_path),
            package_dirs=[str(urdf_path.parent)],
            root_joint=pin.JointModelFreeFlyer(),
            geometry_types=pin.GeometryType.VISUAL,
        )
    except (RuntimeError, ValueError) as exc:
        raise InputFileError(str(urdf_path), f"pinocchio cannot read the URDF: {exc}") from None
    return model, visual_model


def _configurations(
    model: Any, frames: ReplayFrames, joint_names: Sequence[str], urdf_path: Path
) -> npt.NDArray[np.float64]:
    """pinocchio configurations (free-flyer first) of every frame."""
    import pinocchio as pin

    q = np.tile(pin.neutral(model), (frames.n_frames, 1))
    q[:, 0:3] = frames.base_position
    quat = frames.base_orientation
    norms = np.linalg.norm(quat, axis=1, keepdims=True)
    q[:, 3:7] = np.where(norms > 0.0, quat / np.where(norms > 0.0, norms, 1.0), [0, 0, 0, 1])
    for j, name in enumerate(joint_names):
        if not model.existJointName(name):
            raise InputFileError(str(urdf_path), f"no joint {name!r} (a joint of the log)")
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 1:
            q[:, joint.idx_q] = frames.joint_positions[:, j]
        elif joint.nq == 2:  # continuous joint: (cos, sin)
            q[:, joint.idx_q] = np.cos(frames.joint_positions[:, j])
            q[:, joint.idx_q + 1] = np.sin(frames.joint_positions[:, j])
    return q


def _bool_keys(values: npt.NDArray[np.bool_]) -> tuple[list[int], list[bool]]:
    """Frames and values of a discrete track: the first frame, every change and the last."""
    frames = [0, *(np.flatnonzero(values[1:] != values[:-1]) + 1).tolist()]
    if len(values) - 1 > frames[-1]:
        frames.append(len(values) - 1)
    return frames, [bool(values[k]) for k in frames]


class _Tracks:
    """Animated properties of the scene, written as meshcat clips and as the still scene.

    Every property also gets its first frame's value as a plain property, so that the scene is
    right before the animation plays (or with it paused at the start).
    """

    def __init__(self, n_frames: int) -> None:
        self.n_frames = n_frames
        self.tracks: dict[tuple[str, str], tuple[str, list[int], list[Any]]] = {}

    def vectors(self, path: str, prop: str, jstype: str, values: npt.ArrayLike) -> None:
        """One value per frame: ``values`` of shape (n_frames, size)."""
        rows = np.asarray(values, dtype=np.float64).reshape(self.n_frames, -1).tolist()
        self.tracks[(path, prop)] = (jstype, list(range(self.n_frames)), rows)

    def visible(self, path: str, shown: npt.NDArray[np.bool_]) -> None:
        """Visibility per frame (a discrete track: keys only where it changes)."""
        frames, values = _bool_keys(np.asarray(shown, dtype=bool))
        self.tracks[(path, "visible")] = ("boolean", frames, values)

    def write(self, vis: Any, animation: Any) -> None:
        """Set the first frame's values on ``vis`` and put the tracks in ``animation``."""
        from meshcat.animation import AnimationTrack

        for (path, prop), (jstype, frames, values) in self.tracks.items():
            node = vis[path] if path else vis
            node.set_property(prop, values[0])
            at = animation.at_frame(vis, 0)
            clip = (at[path] if path else at).get_clip()
            clip.tracks[prop] = AnimationTrack(prop, jstype, frames, values)


def build_scene(vis: Any, walk: WalkReplay, options: ViewOptions) -> SceneSummary:
    """Draw the replay of ``walk`` into the meshcat visualizer ``vis`` (see the module doc).

    Paths under ``vis``: ``floor/*``, ``robot/visuals/*`` (pinocchio's), ``feet/<foot>/<state>``,
    ``forces/<foot>``, ``cones/<foot>``; the legend is under the camera,
    ``/Cameras/default/rotated/<object>/legend``.

    Args:
        vis: A ``meshcat.Visualizer`` (on a server or an :class:`OfflineWindow`).
        walk: The walk (:func:`load_walk`).
        options: Rates and scales.

    Returns:
        What was drawn, with the animation.
    """
    from meshcat.animation import Animation

    frames = sample_frames(walk.log, walk.feet, options.rate_hz)
    tracks = _Tracks(frames.n_frames)
    # Viewer defaults: the floor replaces the grid; a light background.
    vis["/Grid"].set_property("visible", False)
    vis["/Axes"].set_property("visible", False)
    vis["/Background"].set_property("top_color", [0.98, 0.98, 1.0])
    vis["/Background"].set_property("bottom_color", [0.85, 0.86, 0.9])
    mu_values = _draw_floor(vis, walk)
    nodes, sole_poses, weight = _draw_robot(vis, walk, frames, tracks)
    _draw_soles(vis, walk, frames, sole_poses, tracks)
    _draw_contacts(vis, walk, frames, options, tracks)
    _draw_camera(vis, frames, options, tracks)
    _draw_legend(vis, walk, options, mu_values, weight)
    anim = Animation(default_framerate=options.rate_hz)
    tracks.write(vis, anim)
    vis.set_animation(anim, play=options.autoplay, repetitions=1)
    return SceneSummary(
        n_frames=frames.n_frames,
        rate_hz=options.rate_hz,
        duration=float(frames.time[-1] - frames.time[0]),
        n_floor_boxes=len(mu_values),
        robot_nodes=tuple(nodes),
        animation=anim,
    )


def _draw_floor(vis: Any, walk: WalkReplay) -> list[float]:
    """Every floor rectangle as a box, top face at z = 0; returns their mu."""
    import meshcat.geometry as mg

    from slipwalk.sim.floor_layout import floor_rectangles

    floor = walk.settings.floor
    rects = floor_rectangles(floor)
    for i, r in enumerate(rects):
        node = vis[f"floor/{'patch' if r.patch >= 0 else 'base'}_{i:03d}"]
        node.set_object(
            mg.Box([r.x_max - r.x_min, r.y_max - r.y_min, floor.thickness]),
            mg.MeshLambertMaterial(color=_hex(mu_color(r.mu))),
        )
        centre = (0.5 * (r.x_min + r.x_max), 0.5 * (r.y_min + r.y_max), -0.5 * floor.thickness)
        node.set_transform(_transform(centre))
    return [r.mu for r in rects]


def _draw_robot(
    vis: Any, walk: WalkReplay, frames: ReplayFrames, tracks: _Tracks
) -> tuple[list[str], npt.NDArray[np.float64], float]:
    """The robot's visual geometry (pinocchio's meshcat loader), placed every frame.

    Returns:
        (meshcat paths of the geometry, sole poses per foot and frame (position (m),
        quaternion (x, y, z, w)) of shape (2, n_frames, 7), the robot's weight (N)).
    """
    import pinocchio as pin
    from pinocchio.visualize import MeshcatVisualizer

    model, visual_model = _robot_model(walk.urdf_path)
    viz = MeshcatVisualizer(model, None, visual_model)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName="robot")
    q = _configurations(model, frames, walk.joint_names, walk.urdf_path)
    viz.display(q[0])
    data, visual_data = viz.data, viz.visual_data
    geometry = visual_model.geometryObjects
    nodes = [viz.getViewerNodeName(g, pin.GeometryType.VISUAL) for g in geometry]
    n = frames.n_frames
    poses = np.zeros((len(nodes), n, 7))
    sole_ids = [model.getFrameId(name) for name in walk.foot_frames]
    sole_poses = np.zeros((len(sole_ids), n, 7))
    for k in range(n):
        pin.forwardKinematics(model, data, q[k])
        pin.updateGeometryPlacements(model, data, visual_model, visual_data)
        pin.updateFramePlacements(model, data)
        for g in range(len(nodes)):
            M = visual_data.oMg[g]
            poses[g, k, :3] = M.translation
            poses[g, k, 3:] = _quat(M.rotation)
        for i, fid in enumerate(sole_ids):
            M = data.oMf[fid]
            sole_poses[i, k, :3] = M.translation
            sole_poses[i, k, 3:] = _quat(M.rotation)
    for g, path in enumerate(nodes):
        tracks.vectors(path, "position", "vector3", poses[g, :, :3])
        tracks.vectors(path, "quaternion", "quaternion", poses[g, :, 3:])
    return nodes, sole_poses, _robot_weight(model)


def _draw_soles(
    vis: Any,
    walk: WalkReplay,
    frames: ReplayFrames,
    sole_poses: npt.NDArray[np.float64],
    tracks: _Tracks,
) -> None:
    """A box over each sole per predictor state, shown while it is the frame's state."""
    import meshcat.geometry as mg

    length, width = walk.sole_size
    # m: the pad sticks out of the sole by `margin` all round (visible around a foot mesh)
    pad_height, margin = 0.02, 0.02
    for i, foot in enumerate(walk.feet):
        base = f"feet/{foot}"
        for code, name in enumerate(STATE_NAMES):
            node = vis[f"{base}/{name}"]
            node.set_object(
                mg.Box([length + 2.0 * margin, width + 2.0 * margin, pad_height]),
                mg.MeshLambertMaterial(color=_hex(STATE_COLORS[name])),
            )
            node.set_transform(_transform((0.0, 0.0, 0.5 * pad_height - 0.002)))
            tracks.visible(f"{base}/{name}", frames.feet[foot].state == code)
        tracks.vectors(base, "position", "vector3", sole_poses[i, :, :3])
        tracks.vectors(base, "quaternion", "quaternion", sole_poses[i, :, 3:])


def _draw_contacts(
    vis: Any, walk: WalkReplay, frames: ReplayFrames, options: ViewOptions, tracks: _Tracks
) -> None:
    """QP force arrows and QP friction cones at the stance feet."""
    import meshcat.geometry as mg

    shaft_radius, head_length, head_radius = 0.012, 0.06, 0.03  # m
    arrow_material = mg.MeshLambertMaterial(color=_hex(ARROW_COLOR))
    cone_material = mg.MeshLambertMaterial(
        color=_hex(CONE_COLOR), transparent=True, opacity=CONE_OPACITY
    )
    up = 0.5 * math.pi  # meshcat's cylinders lie along y: a quarter turn about x puts them on z
    n = frames.n_frames
    for foot in walk.feet:
        ff = frames.feet[foot]
        arrow, cone = f"forces/{foot}", f"cones/{foot}"
        # Arrow along +z of its group: a shaft scaled to length, the head at its end.
        vis[f"{arrow}/shaft/geom"].set_object(mg.Cylinder(1.0, shaft_radius), arrow_material)
        vis[f"{arrow}/shaft/geom"].set_transform(_transform((0.0, 0.0, 0.5), up))
        vis[f"{arrow}/head/geom"].set_object(
            mg.Cylinder(head_length, radiusTop=0.0, radiusBottom=head_radius), arrow_material
        )
        vis[f"{arrow}/head/geom"].set_transform(_transform((0.0, 0.0, 0.5 * head_length), up))
        # Unit cone: apex at the origin, rim of radius 1 at z = 1; scaled per frame.
        vis[f"{cone}/geom"].set_object(
            mg.Cylinder(1.0, radiusTop=1.0, radiusBottom=0.0), cone_material
        )
        vis[f"{cone}/geom"].set_transform(_transform((0.0, 0.0, 0.5), up))
        drawn = np.zeros(n, dtype=bool)
        quats = np.zeros((n, 4))
        shafts = np.zeros(n)
        for k in range(n):
            shown, arrow_length, quats[k] = arrow_pose(
                ff.qp_force[k], options.force_scale, options.min_force
            )
            drawn[k] = shown and bool(ff.stance[k])
            shafts[k] = max(arrow_length - head_length, _TINY)
        ones, zeros = np.ones(n), np.zeros(n)
        tracks.vectors(arrow, "position", "vector3", ff.sole_position)
        tracks.vectors(arrow, "quaternion", "quaternion", quats)
        tracks.vectors(f"{arrow}/shaft", "scale", "vector3", np.column_stack([ones, ones, shafts]))
        tracks.vectors(
            f"{arrow}/head", "position", "vector3", np.column_stack([zeros, zeros, shafts])
        )
        tracks.visible(arrow, drawn)
        scales = [cone_scale(mu, options.cone_height) for mu in ff.mu_qp]
        tracks.vectors(cone, "position", "vector3", ff.sole_position)
        tracks.vectors(cone, "scale", "vector3", scales)
        tracks.visible(cone, ff.stance & np.isfinite(ff.mu_qp))


def _draw_camera(vis: Any, frames: ReplayFrames, options: ViewOptions, tracks: _Tracks) -> None:
    """Where the camera looks from, and the scene's shift that makes it follow the robot.

    Meshcat's camera orbits about the world origin whatever is done to its frame: to follow
    the robot, the scene ("/meshcat") moves instead, so that the base (x, y) and a point
    :data:`CAMERA_TARGET_HEIGHT` above the floor stay at the origin. A fixed camera looks at
    the centre of the base's path.
    """
    n = frames.n_frames
    if options.follow_camera:
        centre = frames.base_position[:, :2]
    else:
        centre = np.tile(_path_centre(frames.base_position), (n, 1))
    shift = np.column_stack([-centre, np.full(n, -CAMERA_TARGET_HEIGHT)])
    tracks.vectors("", "position", "vector3", shift)
    # The camera's own frame ("rotated") has y up: world offset (dx, dy, dz) -> (dx, dz, -dy).
    dx, dy, dz = CAMERA_OFFSET
    vis["/Cameras/default/rotated/<object>"].set_property("position", [dx, dz, -dy])


def _draw_legend(
    vis: Any, walk: WalkReplay, options: ViewOptions, mu_values: list[float], weight: float
) -> None:
    """The legend picture, fixed to the camera (camera frame: x right, y up, looking along -z)."""
    import meshcat.geometry as mg

    png = legend_png(mu_values, options, f"slipwalk view: {walk.folder.name}", weight)
    Plane = _plane_class()
    legend = vis["/Cameras/default/rotated/<object>/legend"]
    distance, width = 0.5, 0.36  # m, in front of the camera
    height = width * LEGEND_SIZE[1] / LEGEND_SIZE[0]
    legend.set_object(
        Plane(width, height),
        mg.MeshBasicMaterial(map=mg.ImageTexture(image=mg.PngImage(png)), transparent=True),
    )
    # meshcat's camera has a vertical field of view of 75 degrees: the legend's lower left
    # corner near the view's (of a 4:3 view).
    half_height = distance * math.tan(math.radians(75.0 / 2.0))
    corner = (-4.0 / 3.0 * half_height + 0.01, -half_height + 0.01)
    legend.set_transform(_transform((corner[0] + 0.5 * width, corner[1] + 0.5 * height, -distance)))


def _path_centre(base_position: npt.NDArray[np.float64]) -> tuple[float, float]:
    """Centre (x, y) of the base's bounding box over the walk (m, world)."""
    lo = base_position[:, :2].min(axis=0)
    hi = base_position[:, :2].max(axis=0)
    x, y = (0.5 * (lo + hi)).tolist()
    return float(x), float(y)


def _robot_weight(model: Any) -> float:
    """Weight of a pinocchio model (N)."""
    return float(sum(inertia.mass for inertia in model.inertias)) * 9.81


def _quat(rotation: npt.NDArray[np.float64]) -> list[float]:
    """Quaternion (x, y, z, w) of a rotation matrix."""
    import pinocchio as pin

    coeffs: list[float] = pin.Quaternion(rotation).coeffs().tolist()
    return coeffs


def write_view_html(
    walk: WalkReplay, options: ViewOptions, path: str | Path
) -> tuple[OfflineWindow, SceneSummary]:
    """Build the scene in an :class:`OfflineWindow` and write its static HTML page to ``path``.

    Returns:
        (the window, holding the scene's commands for a server; what was drawn).
    """
    import meshcat

    window = OfflineWindow()
    vis = meshcat.Visualizer(window=window)
    summary = build_scene(vis, walk, options)
    target = Path(path)
    tmp = target.with_name(f".{target.name}.tmp")
    try:
        tmp.write_text(vis.static_html())
        os.replace(tmp, target)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise InputFileError(str(target), f"cannot write the page: {exc.strerror}") from None
    logger.info("wrote %s (%d frames at %g Hz)", target, summary.n_frames, summary.rate_hz)
    return window, summary
