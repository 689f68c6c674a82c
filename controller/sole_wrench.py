"""The ankle wrench that a foot's sole force sensors imply: the stand-in for a failed ankle
F/T sensor.

The sole sensors report the floor's force on the sole at points :math:`p_i` of the sole
plane (sole frame); the ankle sensor reports the foot's wrench on the leg at the ankle point
:math:`a`, a height :math:`h` above the sole. For a massless foot the two are one wrench:

.. math:: F = \\sum_i f_i, \\qquad M = \\sum_i (p_i - a) \\times f_i .

The foot's own weight and inertia are what the two sensors disagree by: at rest the ankle
sensor reads :math:`m_f g` less normal force, and the moment of that weight about the ankle.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

__all__ = ["ankle_wrench_from_soles", "sole_lever_arms"]

FloatArray = npt.NDArray[np.float64]


def sole_lever_arms(
    points_in_sole: Sequence[tuple[float, float]], ankle_in_sole: Sequence[float]
) -> FloatArray:
    """The (n, 3) vectors from the ankle point to each sole sensor (sole frame, m)."""
    ax, ay, az = (float(v) for v in ankle_in_sole)
    return np.array([[x - ax, y - ay, -az] for x, y in points_in_sole], dtype=np.float64)


def ankle_wrench_from_soles(forces_in_sole: npt.ArrayLike, lever_arms: FloatArray) -> FloatArray:
    """The wrench (fx, fy, fz, mx, my, mz) at the ankle point, sole frame, of the (n, 3) sole
    forces (the floor's on the sole, N) with the ankle-to-point ``lever_arms`` (module
    docstring), in the ankle sensor's convention (the foot's wrench on the leg)."""
    f = np.asarray(forces_in_sole, dtype=np.float64).reshape(-1, 3)
    out = np.empty(6)
    out[:3] = f.sum(axis=0)
    out[3:] = np.cross(lever_arms, f).sum(axis=0)
    return out
