r"""The sole's torsion and how much friction it spends (an extension of the paper's forces).

A sole that turns while it slides spends part of its friction on the yaw moment. The
paper's estimator (Hashlamon et al. 2015, Eqs. 52-62) sees only the tangential force
:math:`F_t`, so a torsional slide reads a coefficient below the floor's: on a 0.08 floor the
single-support slides of the brisk gait read |F_t| / F_N of 0.04-0.06 at a yaw moment of
6-9 N m about the centre of pressure. With an ellipsoidal limit surface (Goyal, Ruina and
Papadopoulos 1991; Howe and Cutkosky 1996) force and torsion together satisfy

.. math:: \left(\frac{|F_t|}{\mu F_N}\right)^2 + \left(\frac{M_z}{\mu F_N \rho}\right)^2 \le 1,

where :math:`\rho` is the sole's torsional friction radius: the yaw moment per unit of
friction force that the sole resists when it only turns about its centre of pressure,
:math:`\rho = \sum_i N_i |r_i - p| / \sum_i N_i` over the points :math:`r_i` that carry the
load :math:`N_i`. The estimator then takes :math:`\sqrt{F_t^2 + (M_z/\rho)^2}` as the
tangential magnitude (:class:`~slipwalk.estimation.slip_predictor.FootSlipPredictor`).

:math:`\rho` depends on where the load is. :func:`corner_torsion_radius` gives it for a
rectangular sole that touches the floor at its four corners (the contact model of the
simulator's box soles and of the whole-body QP), with the corner loads that put the centre
of pressure at :math:`p` bilinearly: :math:`\sqrt{a^2 + b^2}` at the centre of a sole of half
sizes :math:`a \times b`, :math:`b` at the middle of the toe edge, 0 at a corner.
"""

from __future__ import annotations

import math

__all__ = ["centre_of_pressure", "corner_torsion_radius", "sole_torsion"]


def centre_of_pressure(
    fx: float, fy: float, fz: float, mx: float, my: float, sensor_height: float
) -> tuple[float, float]:
    """Centre of pressure (m, sole frame) of a foot wrench measured ``sensor_height`` above
    the sole: the point of the sole plane about which the horizontal moment vanishes,
    :math:`p_x = -(m_y + h f_x) / f_z`, :math:`p_y = (m_x - h f_y) / f_z`. NaN when ``fz`` is
    0 or not finite."""
    if not (math.isfinite(fz) and fz != 0.0):
        return math.nan, math.nan
    h = sensor_height
    return -(my + h * fx) / fz, (mx - h * fy) / fz


def sole_torsion(
    fx: float, fy: float, fz: float, mx: float, my: float, mz: float, sensor_height: float
) -> float:
    """Yaw moment (N m) of a foot wrench about the sole's centre of pressure.

    The wrench ``(f, m)`` is measured at a sensor ``sensor_height`` above the sole, in the foot
    frame (any sign convention: the moment is transported, not interpreted). With the centre
    of pressure ``p`` (:func:`centre_of_pressure`) the yaw moment about it is
    :math:`m_z - p_x f_y + p_y f_x`. NaN when ``fz`` is 0 or not finite.
    """
    px, py = centre_of_pressure(fx, fy, fz, mx, my, sensor_height)
    if px != px:  # NaN
        return math.nan
    return mz - px * fy + py * fx


def corner_torsion_radius(
    cop_x: float, cop_y: float, half_length: float, half_width: float
) -> float:
    r"""Torsional friction radius (m) of a rectangular sole loaded at its four corners.

    The corners :math:`(\pm a, \pm b)` carry the bilinear loads that put the centre of
    pressure at ``(cop_x, cop_y)`` (clipped into the sole), :math:`w_{\pm\pm} = (1 \pm x/a)
    (1 \pm y/b) / 4`, and the radius is their load-weighted distance to it,
    :math:`\rho = \sum w_i |r_i - p|` (module docstring). NaN if the centre of pressure is
    not finite.

    Raises:
        ValueError: a half size that is not positive.
    """
    if not (half_length > 0.0 and half_width > 0.0):
        raise ValueError(f"sole half sizes {half_length!r} x {half_width!r}: must be > 0 m")
    if not (math.isfinite(cop_x) and math.isfinite(cop_y)):
        return math.nan
    a, b = half_length, half_width
    x = min(max(cop_x, -a), a)
    y = min(max(cop_y, -b), b)
    front, back = a - x, a + x  # distances along x to the toe and heel corners
    left, right = b - y, b + y
    u, v = x / a, y / b
    return 0.25 * (
        (1.0 + u) * (1.0 + v) * math.hypot(front, left)
        + (1.0 + u) * (1.0 - v) * math.hypot(front, right)
        + (1.0 - u) * (1.0 + v) * math.hypot(back, left)
        + (1.0 - u) * (1.0 - v) * math.hypot(back, right)
    )
