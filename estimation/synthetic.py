r"""A synthetic foot under a known friction law: ground truth for the slip predictor.

A foot of mass :math:`m_f` is loaded by a normal force :math:`F_N(t)` during each stance and
pulled along a fixed direction through the ankle by a spring and damper towards a reference
that rises and falls (a half-sine squared), so that the ankle force :math:`F_t` of a sticking
foot peaks at a value chosen per stance, and a sliding foot relieves it. The floor's friction
law is the one of the paper's Fig. 2 without the viscous term:

.. math::
    F_f(v) = \operatorname{sign}(v)\,\big(F_c + (F_s - F_c)\,e^{-(v/v_s)^2}\big),
    \qquad F_s = \mu_s F_N,\; F_c = \mu_c F_N,

and the foot sticks while :math:`|F_t| \le F_s`. The foot's tangential dynamics
:math:`m_f \ddot p = F_t - F_f` (Eq. 3 with Eq. 4) are integrated at ``dt``. Between stances
the foot swings: no normal load, the ankle sensor sees the foot's weight and the swing
inertia, the accelerometer sees the swing motion.

The generated signals follow the estimator's input convention (see ``slipwalk.estimation.replay``):
``fx, fy`` the tangential force applied to the foot through the ankle, ``fz`` the normal load
(positive when loaded), ``ax, ay, az`` the foot accelerometer (specific force; the foot is
flat, so gravity appears on z only), ``ffx, ffy`` the sole's friction force (section 4.2),
and ``label`` the true state: ``swing``, ``no_slip`` (sticking) or ``slipping``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["SyntheticFoot", "simulate_foot"]

_G = 9.80665


@dataclass(frozen=True)
class SyntheticFoot:
    """Parameters of a synthetic foot log.

    Attributes:
        dt: Sample period (s).
        foot_mass: m_f (kg).
        mu_static: mu_s of the floor (1).
        mu_coulomb: mu_c of the floor (1), <= mu_static.
        stribeck_velocity: v_s (m/s).
        normal_loads: Normal load of each stance at mid-stance (N); its length is the number
            of stances.
        peak_ratios: Peak ankle tangential force of each stance, as a multiple of that
            stance's static limit mu_s * F_N (same length as normal_loads); > 1 slips.
        direction: Direction of the tangential force in the foot's x-y plane (rad).
        stance_duration: Duration of a stance (s).
        swing_duration: Duration of a swing (s).
        load_ramp: Share of the stance spent loading (and again unloading) the foot.
        swing_accel: Amplitude of the swing's horizontal acceleration (m/s^2).
        ankle_stiffness: Stiffness of the leg pulling the foot (N/m): a sliding foot relieves
            the force that made it slide, as on a real leg.
        ankle_damping: Damping of the same coupling (N s/m).
        force_noise: Standard deviation of the force readings (N).
        accel_noise: Standard deviation of the accelerometer readings (m/s^2).
        seed: Seed of the noise.
    """

    dt: float = 0.001
    foot_mass: float = 2.0
    mu_static: float = 0.45
    mu_coulomb: float = 0.3
    stribeck_velocity: float = 0.01
    normal_loads: tuple[float, ...] = (550.0,) * 8
    peak_ratios: tuple[float, ...] = (0.5, 0.7, 0.85, 0.95, 1.15, 1.25, 0.8, 1.2)
    direction: float = 0.0
    stance_duration: float = 0.8
    swing_duration: float = 0.4
    load_ramp: float = 0.1
    swing_accel: float = 6.0
    ankle_stiffness: float = 2.0e4
    ankle_damping: float = 200.0
    force_noise: float = 1.0
    accel_noise: float = 0.05
    seed: int = 0

    def __post_init__(self) -> None:
        if len(self.normal_loads) != len(self.peak_ratios):
            raise ValueError("normal_loads and peak_ratios must have the same length")
        if not 0.0 < self.mu_coulomb <= self.mu_static:
            raise ValueError("need 0 < mu_coulomb <= mu_static")


def simulate_foot(spec: SyntheticFoot) -> dict[str, npt.NDArray[np.float64] | list[str]]:
    """Generate the log of ``spec``: columns t, fx, fy, fz, ax, ay, az, ffx, ffy, label.

    Also returned, as ground truth: ``true_fs`` and ``true_fc`` (the static and Coulomb limits
    mu_s F_N and mu_c F_N at each sample, 0 in swing), ``true_slip_velocity`` (m/s).
    """
    rng = np.random.default_rng(spec.seed)
    dt = spec.dt
    n_stance = round(spec.stance_duration / dt)
    n_swing = round(spec.swing_duration / dt)
    n = len(spec.normal_loads) * (n_stance + n_swing)
    ux, uy = math.cos(spec.direction), math.sin(spec.direction)
    m_f = spec.foot_mass
    v_s = spec.stribeck_velocity

    f_t = np.zeros(n)  # ankle tangential force along the direction (N)
    f_n = np.zeros(n)  # normal load (N)
    f_fric = np.zeros(n)  # friction force along the direction (N), sign as F_t
    acc = np.zeros(n)  # tangential acceleration along the direction (m/s^2)
    acc_swing = np.zeros((n, 2))
    vel = np.zeros(n)
    fs = np.zeros(n)
    fc = np.zeros(n)
    labels: list[str] = []

    k_a, b_a = spec.ankle_stiffness, spec.ankle_damping
    k = 0
    ramp = max(1, round(spec.load_ramp * n_stance))
    for load, ratio in zip(spec.normal_loads, spec.peak_ratios, strict=True):
        peak = ratio * spec.mu_static * load
        x = v = 0.0  # foot displacement and velocity along the direction (m, m/s)
        for i in range(n_stance):
            s = (i + 0.5) / n_stance
            shape = min(1.0, (i + 1) / ramp, (n_stance - i) / ramp)
            normal = load * shape
            # The leg pulls the foot towards x_ref through the ankle's spring and damper,
            # as hard as the foot is loaded (the pull fades while the foot is unloaded).
            x_ref = peak / k_a * math.sin(math.pi * s) ** 2
            applied = shape * (k_a * (x_ref - x) - b_a * v)
            lim_s = spec.mu_static * normal
            lim_c = spec.mu_coulomb * normal
            if v == 0.0 and abs(applied) <= lim_s:
                a = 0.0
                fric = applied
                label = "no_slip"
            else:
                sign = math.copysign(1.0, v if v != 0.0 else applied)
                fric = sign * (lim_c + (lim_s - lim_c) * math.exp(-((v / v_s) ** 2)))
                a = (applied - fric) / m_f
                v_new = v + a * dt
                if v != 0.0 and v_new * v <= 0.0:
                    # The foot comes to rest within this sample; it sticks if it can.
                    a = -v / dt
                    v_new = 0.0
                    fric = applied - m_f * a
                x += 0.5 * (v + v_new) * dt
                v = v_new
                label = "slipping"
            f_t[k], f_n[k], f_fric[k], acc[k], vel[k] = applied, normal, fric, a, v
            fs[k], fc[k] = lim_s, lim_c
            labels.append(label)
            k += 1
        for i in range(n_swing):
            s = (i + 0.5) / n_swing
            # Swing: a horizontal acceleration-deceleration pulse, no ground contact.
            acc_swing[k] = spec.swing_accel * math.sin(2.0 * math.pi * s) * np.array([ux, uy])
            labels.append("swing")
            k += 1

    t = np.arange(n) * dt
    swing = f_n == 0.0
    ax_true = acc * ux + acc_swing[:, 0]
    ay_true = acc * uy + acc_swing[:, 1]
    # The ankle carries the foot's weight in swing (fz = -m_f g) and the swing inertia.
    fz_true = np.where(swing, -m_f * _G, f_n)
    fx_true = np.where(swing, m_f * ax_true, f_t * ux)
    fy_true = np.where(swing, m_f * ay_true, f_t * uy)
    noise = rng.normal(size=(7, n))
    return {
        "t": t,
        "fx": fx_true + spec.force_noise * noise[0],
        "fy": fy_true + spec.force_noise * noise[1],
        "fz": fz_true + spec.force_noise * noise[2],
        "ax": ax_true + spec.accel_noise * noise[3],
        "ay": ay_true + spec.accel_noise * noise[4],
        "az": _G + spec.accel_noise * noise[5],
        "ffx": f_fric * ux + spec.force_noise * noise[6],
        "ffy": f_fric * uy + spec.force_noise * rng.normal(size=n),
        "label": labels,
        "true_fs": fs,
        "true_fc": fc,
        "true_slip_velocity": np.abs(vel),
    }
