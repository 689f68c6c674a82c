"""Meshcat replay of a logged walk (``slipwalk view DIR``).

The package: how the replay looks (:mod:`.look`), the walk it replays (:mod:`.replay`), the
scene (:mod:`.scene`), meshcat's page without a server (:mod:`.offline_window`) and with one
(:mod:`.meshcat_server`, its bridge :mod:`.bridge`).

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

from slipwalk.view.look import (
    STATE_COLORS,
    STATE_NAMES,
    ViewOptions,
    arrow_pose,
    cone_scale,
    frame_ticks,
    mu_color,
    worst_state_per_frame,
)
from slipwalk.view.meshcat_server import MeshcatServer
from slipwalk.view.offline_window import OfflineWindow
from slipwalk.view.replay import FootFrames, ReplayFrames, WalkReplay, load_walk, sample_frames
from slipwalk.view.scene import SceneSummary, build_scene, write_view_html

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
