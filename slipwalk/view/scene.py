"""The replay's meshcat scene: the robot, the floor, the soles, the contact forces and cones,
the camera and the legend, on meshcat's animation timeline."""

from __future__ import annotations

import io
import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from slipwalk.core.errors import InputFileError
from slipwalk.view.look import (
    ARROW_COLOR,
    CAMERA_OFFSET,
    CAMERA_TARGET_HEIGHT,
    CONE_COLOR,
    CONE_OPACITY,
    LEGEND_SIZE,
    STATE_COLORS,
    STATE_NAMES,
    TINY_SIZE,
    ViewOptions,
    arrow_pose,
    cone_scale,
    hex_color,
    mu_color,
)
from slipwalk.view.offline_window import OfflineWindow
from slipwalk.view.replay import ReplayFrames, WalkReplay, sample_frames

__all__ = [
    "SceneSummary",
    "build_scene",
    "legend_png",
    "write_view_html",
]

logger = logging.getLogger(__name__)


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
            mg.MeshLambertMaterial(color=hex_color(mu_color(r.mu))),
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
                mg.MeshLambertMaterial(color=hex_color(STATE_COLORS[name])),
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
    arrow_material = mg.MeshLambertMaterial(color=hex_color(ARROW_COLOR))
    cone_material = mg.MeshLambertMaterial(
        color=hex_color(CONE_COLOR), transparent=True, opacity=CONE_OPACITY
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
            shafts[k] = max(arrow_length - head_length, TINY_SIZE)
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
