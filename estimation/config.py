"""Configuration of the slip predictor (section ``[estimator]``).

The defaults reproduce the paper (Hashlamon et al. 2015): two independent axes x and y in the
foot frame, estimates in newtons, slip detected by the foot accelerometer against Tr.
"""

from __future__ import annotations

from typing import Literal

from slipwalk.core.config import config_section, setting
from slipwalk.core.errors import FieldError

__all__ = ["EstimatorConfig", "FrictionPrior", "LogColumns", "LogConfig"]

Axes = Literal["xy", "norm"]
Domain = Literal["force", "coefficient"]
Detector = Literal["accelerometer", "sole_force"]
ForceSource = Literal["ankle", "dynamic_model"]


@config_section
class FrictionPrior:
    """Initial values of Step 1 (section 5.2) and the safety margin of Eq. 51.

    The unit is newtons in the force domain and 1 (a friction coefficient) in the coefficient
    domain: ``[estimator.force]`` and ``[estimator.coefficient]`` hold one each.

    With ``static >= coulomb`` (the default) the prior is a floor: until the first slip,
    F_c is the larger of the prior and the largest force carried so far, a lower
    bound of the true friction. With ``static = 0`` it starts from the first sample instead.
    """

    coulomb: float = setting(
        20.0, unit="N or 1", doc="initial Coulomb estimate F_c(0) (Step 1)", ge=0.0
    )
    static: float = setting(
        20.0, unit="N or 1", doc="initial static estimate F_s(0) (Eq. 54)", ge=0.0
    )
    stribeck: float = setting(
        0.0, unit="N or 1", doc="initial Stribeck estimate F_st(0) (Eq. 60)", ge=0.0
    )
    margin: float = setting(
        5.0, unit="N or 1", doc="safety margin F_ms: F_suf = F_c - F_ms (Eqs. 57, 61)", ge=0.0
    )
    margin_share: float = setting(
        1.0,
        unit="1",
        doc="extension: the safety margin is at most this share of the estimate, F_suf = F_c - "
        "min(F_ms, margin_share F_c): the tends-to-slip band F_suf < |F_t| < F_c (Eq. 51) is "
        "no wider than that share of F_c where F_c is low (1: the paper's F_suf = max(F_c - "
        "F_ms, 0))",
        ge=0.0,
        le=1.0,
    )

    def _check(self) -> None:
        if self.margin > self.coulomb:
            raise FieldError(
                "margin",
                self.margin,
                f"a number <= coulomb = {self.coulomb:g}, the initial estimate it is "
                "subtracted from (F_suf = F_c - F_ms >= 0, Eq. 57)",
            )


@config_section
class EstimatorConfig:
    """Friction estimator and slip predictor, per foot (sections 4.1, 4.2 and 5)."""

    axes: Axes = setting(
        "xy",
        unit="-",
        doc='"xy": two independent estimators on x and y (paper); "norm": one on |F_t| (cone)',
    )
    domain: Domain = setting(
        "force",
        unit="-",
        doc='"force": estimates in N (paper); "coefficient": divided by F_N, estimates mu',
    )
    detector: Detector = setting(
        "accelerometer",
        unit="-",
        doc='slip detector of Step 3: "accelerometer" (sec. 4.1) or "sole_force" (sec. 4.2)',
    )
    force_source: ForceSource = setting(
        "ankle",
        unit="-",
        doc='in a walk, where F_t and F_N come from: "ankle", the ankle F/T sensor (sec. 4.1, '
        '4.2); "dynamic_model", the floating-base model through the filtered dynamic model '
        "(sec. 4.3, Eqs. 10-13 and 41-50), shared equally by the feet whose sole sensors are "
        'loaded. A log replay reads the forces from the log and accepts only "ankle"',
    )
    model_force_cutoff: float = setting(
        60.0,
        unit="rad/s",
        doc="force_source = dynamic_model: lambda of the filter Z(s) = lambda / (s + lambda) "
        "(Eq. 41 with K_F = lambda)",
        gt=0.0,
    )
    model_base_acceleration: Literal["by_parts", "imu"] = setting(
        "imu",
        unit="-",
        doc='force_source = dynamic_model: the base\'s linear acceleration in Eq. 13 "by_parts" '
        "(all velocities through Eqs. 44-47: the derivative of the estimated base velocity) or "
        'from the "imu" (the paper\'s measured base acceleration: the accelerometer, Eq. 23 '
        "with the lever arm to the base origin; a foot sliding under the leg odometry does not "
        "hide it; measured: half the error of by_parts, a ninth of its p99 on a 0.08 patch)",
    )
    contact_threshold: float = setting(
        30.0, unit="N", doc="normal force above which the foot is in contact (Step 2)", gt=0.0
    )
    foot_mass: float = setting(
        2.0, unit="kg", doc="foot mass m_f below the ankle sensor (Eqs. 4-5)", gt=0.0
    )
    accel_threshold: float = setting(
        0.9,
        unit="m/s^2",
        doc="Tr: slip detected when |foot acceleration - bias| >= Tr (sec. 4.1)",
        gt=0.0,
    )
    accel_bias: tuple[float, float] = setting(
        (0.0, 0.0),
        unit="m/s^2",
        doc="accelerometer reading (x, y) of a still foot, removed before the Tr test",
    )
    sole_force_threshold: float = setting(
        2.0,
        unit="N",
        doc="sole_force detector: slip when |F_t - F_f,measured| >= this (Eq. 3)",
        gt=0.0,
    )
    min_normal_force: float = setting(
        -300.0,
        unit="N",
        doc="a normal force below this is a sensor fault: the sample is invalid",
        lt=0.0,
    )
    contact_settle_time: float = setting(
        0.0,
        unit="s",
        doc="extension: a touch-down counts as contact only after the load has stayed above "
        "contact_threshold this long (impacts and touch-down skids are ignored; 0: the paper)",
        ge=0.0,
    )
    detection_time: float = setting(
        0.0,
        unit="s",
        doc="extension: the detector must fire this long without a break before a slip is "
        "declared (rejects the jolt of the other foot's touch-down; 0: the paper, one sample)",
        ge=0.0,
    )
    flag_hold: float = setting(
        0.0,
        unit="s",
        doc="extension: the foot's state stays at least tends_to_slip this long after the last "
        "flagged sample of a stance (merges the flicker of a force at the band's edge into "
        "one flag; the axes' states are not held; 0: the paper, per sample)",
        ge=0.0,
    )
    slip_statistic: Literal["min", "median", "quantile"] = setting(
        "min",
        unit="-",
        doc='Step 5 with "min": every slipping sample lowers F_c (Eq. 58, the paper); with '
        '"median": once per detected slip, with the median friction force of that slip (a foot '
        "that rocks without sliding fires the accelerometer too, and its static-friction "
        'samples drag the minimum down); with "quantile": the same with the slip_quantile '
        "quantile (Coulomb: no sample's |F_f| exceeds mu F_N, so the slip's upper forces are "
        "the ones that reach the cone)",
    )
    slip_merge_time: float = setting(
        0.0,
        unit="s",
        doc='extension, with slip_statistic "median" or "quantile": runs of detections less '
        "than this apart are one slip episode; each run still takes Step 5 at once, and when "
        "the episode ends F_c is raised to the statistic of all its samples where Eq. 58's "
        "minimum over the runs left it lower (never above F_c before the episode): an "
        "accelerometer flickers about Tr while a sole slides, and the lowest run is often the "
        "sole catching as it stops; 0: no episodes",
        ge=0.0,
    )
    slip_min_duration: float = setting(
        0.0,
        unit="s",
        doc='extension, with slip_statistic "median" or "quantile": a detected slip (or, with '
        "slip_merge_time, a slip episode) shorter than this takes no Step 5: the flag is "
        "raised at once, but the estimate waits for the sole to slide; a sole that rocks or "
        "rings under an impact fires the accelerometer for a few ms without sliding, and its "
        "force reads below the floor's; 0: every detected slip (the paper)",
        ge=0.0,
    )
    slip_episode_measures: bool = setting(
        False,
        unit="-",
        doc="extension, with slip_merge_time > 0: when a slip episode ends, F_c is set to the "
        "statistic of all its samples, above F_c before the episode too: a sliding sole is on "
        "its limit surface, so its friction measures the floor, where Eq. 58's minimum keeps "
        "the lowest slide for ever and F_c can rise again only by Eq. 56 (false: never above "
        "F_c before the episode)",
    )
    slip_quantile: float = setting(
        0.5,
        unit="1",
        doc="the quantile of a slip's friction forces that Step 5 takes with slip_statistic = "
        '"quantile"',
        gt=0.0,
        le=1.0,
    )
    torsion_radius: float = setting(
        0.0,
        unit="m",
        doc="extension (axes = norm): the sole's torsion about its centre of pressure enters "
        "the tangential magnitude as sqrt(F_x^2 + F_y^2 + (M_z / rho)^2), an ellipsoidal limit "
        "surface (Goyal, Ruina and Papadopoulos 1991; Howe and Cutkosky 1996): a sole that "
        "turns while it slides spends friction on the torsion and its |F_t| / F_N falls below "
        "mu; rho is the sole's torsional friction radius (with torsion_radius_model = "
        '"sole_corners": its floor); 0: the paper, forces only',
        ge=0.0,
    )
    torsion_radius_model: Literal["fixed", "sole_corners"] = setting(
        "fixed",
        unit="-",
        doc='extension, with torsion_radius > 0: "fixed" takes rho = torsion_radius; '
        '"sole_corners" takes each sample\'s rho from its centre of pressure, the load-weighted '
        "distance of the sole's four corners loaded bilinearly "
        "(slipwalk.estimation.torsion.corner_torsion_radius; the walker gives it from its "
        "sole size), floored at torsion_radius",
    )
    static_reset_on_slip: bool = setting(
        False,
        unit="-",
        doc="extension: after a detected slip, F_s restarts from the largest force the foot "
        "carried in that stance before it (this floor's break-away) instead of the all-time "
        "peak (Eq. 59 holds it); F_st is then this floor's Stribeck drop and Eq. 56 raises F_c "
        "again when the foot sticks under larger forces on a better floor",
    )
    sticking_at_rest: bool = setting(
        False,
        unit="-",
        doc="extension: Step 4 (Eq. 53, F_f = F_t) takes only samples at which the detector's "
        "signal is below its threshold (the foot accelerometer under Tr, or the sole's friction "
        "force within sole_force_threshold of F_t): a sample at which the foot accelerates, too "
        "briefly for detection_time to call it a slip, is an impact, and its ankle force is not "
        "the friction the floor holds (the paper: every sample not detected)",
    )
    recovery_rate: float = setting(
        0.0,
        unit="N/s or 1/s",
        doc="extension against lock-in: while in contact with no slip detected, F_c rises "
        "back towards its prior at this rate (0: the paper, F_c never rises by itself)",
        ge=0.0,
    )
    recovery_delay: float = setting(
        0.5,
        unit="s",
        doc="no recovery until this long after the last detected slip of the foot",
        ge=0.0,
    )
    sample_period: float = setting(
        0.001, unit="s", doc="time between samples (used only by the recovery)", gt=0.0
    )
    force: FrictionPrior = setting(
        default_factory=FrictionPrior,
        unit="N",
        doc="initial values and margin in the force domain",
    )
    coefficient: FrictionPrior = setting(
        default_factory=lambda: FrictionPrior(coulomb=0.1, static=0.1, stribeck=0.0, margin=0.03),
        unit="1",
        doc="initial values and margin in the coefficient domain",
    )

    def _check(self) -> None:
        if self.slip_min_duration > 0.0 and self.slip_statistic == "min":
            raise FieldError(
                "slip_min_duration",
                self.slip_min_duration,
                '0 with slip_statistic = "min" (Step 5 then runs on every detected sample, '
                'before a slip has a duration; "median" or "quantile" take one per slip)',
            )
        if self.slip_episode_measures and self.slip_merge_time <= 0.0:
            raise FieldError(
                "slip_episode_measures",
                self.slip_episode_measures,
                "false with slip_merge_time = 0 (it acts at the end of a slip episode)",
            )
        if self.torsion_radius > 0.0 and self.axes != "norm":
            raise FieldError(
                "torsion_radius",
                self.torsion_radius,
                '0 with axes = "xy" (the torsion enters the one tangential magnitude of axes = '
                '"norm")',
            )
        if self.torsion_radius_model == "sole_corners" and self.torsion_radius <= 0.0:
            raise FieldError(
                "torsion_radius",
                self.torsion_radius,
                '> 0 with torsion_radius_model = "sole_corners" (the floor of the radius: a '
                "centre of pressure at a corner leaves the sole no torsional friction)",
            )

    @property
    def prior(self) -> FrictionPrior:
        """The prior of the active domain."""
        return self.force if self.domain == "force" else self.coefficient


@config_section
class LogColumns:
    """Names of the log's columns for each known signal (``[log.columns]``).

    The defaults are the names themselves; a robot's log with other names maps them here,
    for example ``fx = "Fx_right"``.
    """

    t: str = setting("t", unit="s", doc="time column")
    fx: str = setting("fx", unit="N", doc="tangential force on the foot, foot x")
    fy: str = setting("fy", unit="N", doc="tangential force on the foot, foot y")
    fz: str = setting("fz", unit="N", doc="normal load on the foot, > 0 when loaded")
    ax: str = setting("ax", unit="m/s^2", doc="foot accelerometer, foot x")
    ay: str = setting("ay", unit="m/s^2", doc="foot accelerometer, foot y")
    az: str = setting("az", unit="m/s^2", doc="foot accelerometer, foot z (optional)")
    ffx: str = setting("ffx", unit="N", doc="sole friction force, foot x (section 4.2, optional)")
    ffy: str = setting("ffy", unit="N", doc="sole friction force, foot y (section 4.2, optional)")
    label: str = setting("label", unit="-", doc="ground-truth state per sample (optional)")


@config_section
class LogConfig:
    """How a recorded log maps onto the estimator's inputs (``[log]``).

    The estimator's convention is the paper's: ``fx, fy`` is the tangential force applied
    to the foot through the ankle and ``ax, ay`` the foot's acceleration, on the same axes,
    so that ``F_t - m_f * a`` is the friction force (Eq. 5); ``fz`` is the normal load,
    positive when the foot is loaded. A sensor that reports the foot's reaction on the leg
    maps with ``force_sign = [-1, -1, 1]``.
    """

    columns: LogColumns = setting(
        default_factory=LogColumns, unit="-", doc="column name of each signal"
    )
    rate: float = setting(
        0.0, unit="Hz", doc="sample rate of a log without a t column (0: use the t column)", ge=0.0
    )
    time_scale: float = setting(1.0, unit="s per unit", doc="multiplies the t column", gt=0.0)
    force_scale: float = setting(
        1.0, unit="N per unit", doc="multiplies fx, fy, fz, ffx, ffy", gt=0.0
    )
    accel_scale: float = setting(
        1.0, unit="m/s^2 per unit", doc="multiplies ax, ay, az (9.80665 for a log in g)", gt=0.0
    )
    force_sign: tuple[float, float, float] = setting(
        (1.0, 1.0, 1.0), unit="1", doc="sign applied to fx, fy, fz (and ffx, ffy for x, y)"
    )
    accel_sign: tuple[float, float, float] = setting(
        (1.0, 1.0, 1.0), unit="1", doc="sign applied to ax, ay, az"
    )

    def _check(self) -> None:
        for name in ("force_sign", "accel_sign"):
            values = getattr(self, name)
            if any(v not in (-1.0, 1.0) for v in values):
                raise FieldError(name, list(values), "three signs, each 1 or -1")
