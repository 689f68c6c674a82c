"""``slipwalk view``: the replay scene (colours, cones, arrows, frames), its HTML page rendered in
headless Chromium, meshcat's server, and bad input as clear errors.

The walk is synthetic: 2 s of a 1 kHz log of the generated robot standing on its standing pose
and drifting forward, the left foot going no_slip -> tends_to_slip -> slipping -> no_slip,
on a floor of mu 0.8 with a patch of mu 0.1. The Chromium test needs ``/usr/bin/chromium``
(Debian: ``apt-get install -y chromium``) and is skipped without it.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import shutil
import signal
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from slipwalk.cli import main
from slipwalk.core.config import dump_toml, to_mapping
from slipwalk.core.errors import FieldError, InputFileError
from slipwalk.runlog import RunLogWriter
from slipwalk.settings import Settings
from slipwalk.sim.config import FloorConfig, PatchConfig, RobotConfig
from slipwalk.sim.robot import describe_robot
from slipwalk.view import (
    STATE_COLORS,
    MeshcatServer,
    OfflineWindow,
    ViewOptions,
    arrow_pose,
    build_scene,
    cone_scale,
    frame_ticks,
    load_walk,
    mu_color,
    worst_state_per_frame,
)
from slipwalk.walk_run import log_columns

DT = 1e-3  # s, the log's tick
DURATION = 2.0  # s
MU_QP = {"left": 0.3, "right": 0.8}
FORCE = {"left": (40.0, -10.0, 500.0), "right": (0.0, 0.0, 560.0)}  # N, world
PATCH_MU = 0.1
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def _left_state(t: float) -> int:
    """0 no_slip, then 1 tends_to_slip on [0.5, 1.0) s, 2 slipping on [1.0, 1.5) s."""
    return 0 if t < 0.5 or t >= 1.5 else (1 if t < 1.0 else 2)


def write_synthetic_walk(folder: Path) -> Path:
    """A walk output folder (config.toml, urdf/, log/) of the generated robot, standing."""
    import pinocchio as pin

    folder.mkdir(parents=True)
    patch = PatchConfig(x_min=0.3, x_max=0.9, y_min=-2.0, y_max=2.0, mu=PATCH_MU)
    settings = Settings(floor=FloorConfig(patches=(patch,)))
    (folder / "config.toml").write_text(dump_toml(to_mapping(settings)))
    robot = describe_robot(RobotConfig(), folder / "urdf")
    # Base height that puts the soles on the floor in the standing pose.
    model = pin.buildModelFromUrdf(str(robot.urdf_path), pin.JointModelFreeFlyer())
    data = model.createData()
    q = pin.neutral(model)
    for name, value in zip(robot.joint_names, robot.standing_joint_positions, strict=True):
        q[model.joints[model.getJointId(name)].idx_q] = value
    pin.framesForwardKinematics(model, data, q)
    soles = {
        foot: data.oMf[model.getFrameId(frame)].translation.copy()
        for foot, frame in zip(("left", "right"), robot.foot_frames, strict=True)
    }
    base_z = -soles["left"][2]
    columns = log_columns(n_axes=1, n_joints=robot.n_joints)
    with RunLogWriter(folder / "log", columns, flush_every=500) as log:
        b = log.buffers
        for k in range(round(DURATION / DT)):
            i, t = log.index, k * DT
            x = 0.1 * t  # m, a slow drift forward
            b["t"][i] = t
            b["base_position"][i] = (x, 0.0, base_z)
            b["base_orientation"][i] = (0.0, 0.0, 0.0, 1.0)
            b["joint_positions"][i] = robot.standing_joint_positions
            for foot in ("left", "right"):
                b[f"{foot}.stance"][i] = True
                b[f"{foot}.mu_qp"][i] = MU_QP[foot]
                b[f"{foot}.qp_force"][i] = FORCE[foot]
                b[f"{foot}.true_force"][i] = FORCE[foot]
                b[f"{foot}.sole_position"][i] = soles[foot] + (x, 0.0, base_z)
                b[f"{foot}.state"][i] = _left_state(t) if foot == "left" else 0
            log.commit()
    return folder


@pytest.fixture(scope="module")
def walk_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_walk(tmp_path_factory.mktemp("view") / "walk")


def _unpack(window: OfflineWindow, kind: bytes) -> dict[str, dict[str, Any]]:
    import umsgpack

    return {p.decode(): umsgpack.unpackb(d) for k, p, d in window.commands if k == kind}


def _clips(animation: Any) -> dict[str, Any]:
    return {path.lower(): clip for path, clip in animation.clips.items()}


def _frame_rows(n_frames: int, rate: float) -> np.ndarray:
    """Log rows of the frames: the last row at or before k / rate."""
    return np.floor(np.arange(n_frames) / rate / DT + 1e-6).astype(int)


def _hex(rgb: tuple[float, float, float]) -> int:
    r, g, b = (round(255 * c) for c in rgb)
    return (r << 16) | (g << 8) | b


# ------------------------------------------------------------------------------------------
# Pure helpers
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("rate", "n_frames"), [(30.0, 60), (50.0, 100), (1.0, 2)])
def test_frames_are_sampled_at_the_rate(rate: float, n_frames: int) -> None:
    t = np.arange(round(DURATION / DT)) * DT
    ticks = frame_ticks(t, rate)
    assert len(ticks) == n_frames == math.floor((t[-1] - t[0]) * rate) + 1
    # Frame k shows the last row at or before k / rate.
    np.testing.assert_array_equal(ticks, _frame_rows(n_frames, rate), err_msg=f"rate {rate} Hz")
    assert len(frame_ticks(np.array([0.0]), 30.0)) == 1
    with pytest.raises(ValueError, match="empty"):
        frame_ticks(np.array([]), 30.0)


def test_a_slip_shorter_than_a_frame_still_shows() -> None:
    state = np.zeros(100, dtype=np.int8)
    state[41] = 2  # one tick slipping, between frames at rows 33 and 66
    state[70:72] = 1
    frames = worst_state_per_frame(state, np.array([0, 33, 66, 99]))
    np.testing.assert_array_equal(frames, [0, 0, 2, 1])


def test_mu_colour_scale_is_monotone_from_ice_to_brown() -> None:
    mus = np.linspace(0.0, 1.0, 21)
    brightness = [sum(mu_color(mu)) for mu in mus]
    assert all(a >= b for a, b in itertools.pairwise(brightness))
    assert mu_color(-1.0) == mu_color(0.0) and mu_color(5.0) == mu_color(1.0)
    assert mu_color(0.1) != mu_color(0.8)


@pytest.mark.parametrize("mu", [0.0, 0.05, 0.3, 0.8, 1.5])
def test_cone_half_angle_is_atan_mu(mu: float) -> None:
    h = 0.25
    rx, ry, rz = cone_scale(mu, h)
    assert rz == h and rx == ry
    assert math.atan2(rx, rz) == pytest.approx(math.atan(mu), abs=1e-3), f"mu {mu}"


def test_cone_of_an_unknown_mu_is_a_point_and_bad_options_are_refused() -> None:
    assert cone_scale(math.nan, 0.25)[0] < 1e-3
    with pytest.raises(FieldError, match="rate_hz"):
        ViewOptions(rate_hz=0.0)
    assert main(["view", "unused", "--rate", "0", "--no-serve"]) == 2


def _rotate_z(q: tuple[float, float, float, float]) -> np.ndarray:
    x, y, z, w = q
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def test_arrow_points_along_the_force_and_scales_with_it() -> None:
    rng = np.random.default_rng(6)
    forces = [*rng.normal(0.0, 300.0, (50, 3)), (0, 0, 500.0), (0, 0, -500.0), (1e-3, 0, -9.0)]
    for f in forces:
        drawn, length, q = arrow_pose(f, 5e-4)
        norm = float(np.linalg.norm(f))
        assert drawn and length == pytest.approx(norm * 5e-4, rel=1e-12), f"force {f}"
        assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-9), f"force {f}"
        np.testing.assert_allclose(_rotate_z(q), np.asarray(f) / norm, atol=1e-9)
    assert arrow_pose((0.1, 0.0, 0.5), 5e-4, min_force=1.0)[0] is False
    assert arrow_pose((math.nan, 0.0, 0.5), 5e-4)[0] is False


# ------------------------------------------------------------------------------------------
# The scene, without a browser
# ------------------------------------------------------------------------------------------


def test_scene_colours_cones_arrows_and_frames(walk_dir: Path) -> None:
    import meshcat

    options = ViewOptions(rate_hz=30.0, force_scale=1e-3, cone_height=0.2)
    walk = load_walk(walk_dir)
    window = OfflineWindow()
    summary = build_scene(meshcat.Visualizer(window=window), walk, options)
    assert summary.n_frames == 60 and summary.rate_hz == 30.0
    assert summary.duration == pytest.approx(59 / 30, abs=DT)
    assert summary.n_floor_boxes >= 2  # the patch and the base floor around it
    objects = _unpack(window, b"set_object")

    def colour(path: str) -> int:
        return int(objects[f"/meshcat/{path}"]["object"]["materials"][0]["color"])

    # Soles: one box per state in its colour.
    for foot in ("left", "right"):
        for state, rgb in STATE_COLORS.items():
            assert colour(f"feet/{foot}/{state}") == _hex(rgb), f"{foot} {state}"
    # Floor: the patch in the colour of mu 0.1, the rest in the colour of mu 0.8.
    floor = {p: colour(p[len("/meshcat/") :]) for p in objects if p.startswith("/meshcat/floor/")}
    assert {c for p, c in floor.items() if "/patch_" in p} == {_hex(mu_color(PATCH_MU))}
    assert {c for p, c in floor.items() if "/base_" in p} == {_hex(mu_color(0.8))}
    # Robot: pinocchio's visual geometry, one animated node each.
    clips = _clips(summary.animation)
    assert len(summary.robot_nodes) >= 13
    for node in summary.robot_nodes:
        track = clips[f"/meshcat/{node}"].tracks["position"]
        assert len(track.frames) == summary.n_frames, node
    # The left sole shows each state in its time span (frame k at k / 30 s).
    rows = _frame_rows(summary.n_frames, 30.0)
    worst = [
        max(_left_state(row * DT) for row in range(start, stop + 1))
        for start, stop in zip(np.r_[0, rows[:-1] + 1], rows, strict=True)
    ]
    for code, state in enumerate(STATE_COLORS):
        track = clips[f"/meshcat/feet/left/{state}"].tracks["visible"]
        shown = np.zeros(summary.n_frames, dtype=bool)
        for k, (frame, value) in enumerate(zip(track.frames, track.values, strict=True)):
            end = track.frames[k + 1] if k + 1 < len(track.frames) else summary.n_frames
            shown[frame:end] = value
        expected = np.array([w == code for w in worst])  # the worst since the last frame
        np.testing.assert_array_equal(shown, expected, err_msg=state)
    right_slipping = clips["/meshcat/feet/right/slipping"].tracks["visible"]
    assert not any(right_slipping.values)
    # Cones: half-angle atan(mu_qp), apex at the sole; arrows |F| * scale long.
    for foot, mu in MU_QP.items():
        scale = clips[f"/meshcat/cones/{foot}"].tracks["scale"].values
        np.testing.assert_allclose(scale, [[mu * 0.2, mu * 0.2, 0.2]] * summary.n_frames)
        apex = np.asarray(clips[f"/meshcat/cones/{foot}"].tracks["position"].values)
        np.testing.assert_allclose(apex, walk.log[f"{foot}.sole_position"][_frame_rows(60, 30.0)])
        shaft = np.asarray(clips[f"/meshcat/forces/{foot}/shaft"].tracks["scale"].values)
        head = 0.06  # m, the arrow head's length
        length = float(np.linalg.norm(FORCE[foot])) * 1e-3
        np.testing.assert_allclose(shaft[:, 2], length - head, rtol=1e-6, err_msg=foot)
        assert clips[f"/meshcat/forces/{foot}"].tracks["visible"].values == [True, True]


# ------------------------------------------------------------------------------------------
# Bad input
# ------------------------------------------------------------------------------------------


def test_missing_folder_log_or_chunk_is_a_clear_error(
    walk_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(InputFileError) as err:
        load_walk(tmp_path / "nowhere")
    assert err.value.path == str(tmp_path / "nowhere")

    no_log = tmp_path / "no_log"
    no_log.mkdir()
    shutil.copy(walk_dir / "config.toml", no_log / "config.toml")
    with pytest.raises(InputFileError) as err:
        load_walk(no_log)
    assert err.value.path == str(no_log / "log")

    empty = tmp_path / "empty"
    shutil.copytree(walk_dir, empty)
    for part in (empty / "log").glob("part-*.npz"):
        part.unlink()
    with pytest.raises(InputFileError, match="no complete chunk") as err:
        load_walk(empty)
    assert err.value.path == str(empty / "log")

    truncated = tmp_path / "truncated"
    shutil.copytree(walk_dir, truncated)
    chunk = truncated / "log" / "part-000002.npz"
    chunk.write_bytes(chunk.read_bytes()[:1000])
    with pytest.raises(InputFileError) as err:
        load_walk(truncated)
    assert err.value.path == str(chunk)
    assert main(["view", str(truncated), "--no-serve"]) == 2
    message = capsys.readouterr().err
    assert str(chunk) in message and "truncated" in message

    old = tmp_path / "old_log"
    shutil.copytree(walk_dir, old)
    schema = old / "log" / "schema.json"
    data = json.loads(schema.read_text())
    data["columns"] = [c for c in data["columns"] if c["name"] != "joint_positions"]
    schema.write_text(json.dumps(data))
    with pytest.raises(InputFileError, match="joint_positions") as err:
        load_walk(old)
    assert err.value.path == str(schema)


# ------------------------------------------------------------------------------------------
# The page in a browser, and meshcat's server
# ------------------------------------------------------------------------------------------


def _screenshot(page: Path, shot: Path, profile: Path, timeout: float = 45.0) -> str:
    """Render ``page`` in headless Chromium to ``shot`` (800 x 600); returns its stderr.

    Chromium runs in its own process group, killed whole if it takes longer than ``timeout``
    (s).
    """
    command = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--use-angle=swiftshader",  # software WebGL, asked for: no longer a silent fallback
        "--enable-unsafe-swiftshader",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        f"--screenshot={shot}",
        "--window-size=800,600",
        "--virtual-time-budget=5000",
        page.as_uri(),
    ]
    proc = subprocess.Popen(
        command,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
        err = f"{err} (killed after {timeout:g} s)"
    return str(err)


def test_view_html_renders_robot_and_floor_in_chromium(
    walk_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["view", str(walk_dir), "--no-serve"]) == 0
    page = walk_dir / "view.html"
    out = capsys.readouterr().out
    assert str(page) in out and "60 frames at 30 Hz" in out
    html = page.read_text()
    assert "MeshCat.Viewer" in html and html.count("handle_command_bytearray") > 30
    if not Path(CHROMIUM).is_file():
        pytest.skip(f"{CHROMIUM} is not installed (Debian: apt-get install -y chromium)")
    shot = tmp_path / "view.png"
    stderr = ""
    for attempt in range(3):  # headless Chromium hangs now and then (twice in a row seen)
        shot.unlink(missing_ok=True)
        stderr = _screenshot(page, shot, tmp_path / f"chromium-profile-{attempt}")
        if shot.is_file():
            break
    assert shot.is_file(), f"no screenshot; chromium said: {stderr[-2000:]}"
    from PIL import Image

    with Image.open(shot) as image:
        pixels = np.asarray(image.convert("RGB"), dtype=np.float64)
    assert pixels.shape[:2] == (600, 800)
    grey = pixels.mean(axis=2)
    # A blank or failed WebGL page is one flat colour; the scene has a floor, a robot, a legend.
    assert grey.std() > 20.0, f"screenshot {shot} looks blank (std {grey.std():.1f})"
    colours = np.unique((pixels // 16).reshape(-1, 3), axis=0)
    assert len(colours) > 40, f"screenshot {shot}: only {len(colours)} colour bins"
    # The floor: a large share of the view is brownish (mu 0.8: red > green > blue).
    r, g, b = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    brown = (r > g + 10) & (g > b + 5) & (r < 200)
    assert brown.mean() > 0.15, f"screenshot {shot}: little floor ({brown.mean():.0%})"
    # The robot's grey-blue trunk near the middle of the view (above the floor).
    middle = pixels[100:300, 300:500]
    trunk = (middle[..., 2] > middle[..., 0] + 15) & (middle[..., 2] > 120)
    assert trunk.mean() > 0.05, f"screenshot {shot}: no robot in the middle"


def test_served_scene_is_the_written_page(walk_dir: Path) -> None:
    import meshcat

    window = OfflineWindow()
    vis = meshcat.Visualizer(window=window)
    build_scene(vis, load_walk(walk_dir), ViewOptions(rate_hz=5.0))
    with MeshcatServer() as server:
        window.forward(server)
        assert server.static_html() == vis.static_html()
        assert server.web_url.startswith("http://127.0.0.1:")
    assert not server.alive
