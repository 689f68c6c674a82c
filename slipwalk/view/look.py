"""How the replay looks: the predictor's state colours, the floor's friction colours, the
force arrows and cones, and the frames sampled from the 1 kHz log."""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from slipwalk.core.errors import FieldError

__all__ = [
    "ARROW_COLOR",
    "CAMERA_OFFSET",
    "CAMERA_TARGET_HEIGHT",
    "CONE_COLOR",
    "CONE_OPACITY",
    "LEGEND_SIZE",
    "MU_COLOR_ANCHORS",
    "STATE_COLORS",
    "STATE_NAMES",
    "TINY_SIZE",
    "ViewOptions",
    "arrow_pose",
    "cone_scale",
    "frame_ticks",
    "hex_color",
    "mu_color",
    "worst_state_per_frame",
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

TINY_SIZE = (
    1e-4  # m, the scale of a drawn element of zero size (a degenerate matrix breaks three.js)
)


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


def hex_color(rgb: Sequence[float]) -> int:
    """RGB in [0, 1] as meshcat's 0xRRGGBB integer."""
    r, g, b = (min(255, max(0, round(255 * float(c)))) for c in rgb[:3])
    return (r << 16) | (g << 8) | b


def cone_scale(mu: float, height: float) -> tuple[float, float, float]:
    """Scale (x, y, z) of the unit cone (apex at the origin, rim of radius 1 at z = 1).

    The drawn cone is ``height`` (m) high with a rim radius ``mu * height`` (m): its
    half-angle is ``atan(mu)``, the Coulomb cone of coefficient ``mu`` around +z.
    """
    r = float(mu) * height
    r = r if math.isfinite(r) and r > TINY_SIZE else TINY_SIZE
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
