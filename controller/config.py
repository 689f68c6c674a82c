"""Configuration of the whole-body controller (section ``[controller]``).

Gains are per-axis second-order task gains: a task's desired acceleration is
``a_ff + kp * error + kd * error_rate``; weights are those of the tasks in the QP cost
(unitless relative priorities; the constraints are hard).
"""

from __future__ import annotations

from typing import Literal

from slipwalk.core.config import config_section, setting

__all__ = ["ContactConfig", "ControllerConfig", "QpConfig", "TaskGains"]


@config_section
class TaskGains:
    """Weight and PD gains of one task of the QP."""

    weight: float = setting(1.0, unit="1", doc="weight of the task in the QP cost", ge=0.0)
    kp: float = setting(100.0, unit="1/s^2", doc="proportional gain", ge=0.0)
    kd: float = setting(20.0, unit="1/s", doc="derivative gain", ge=0.0)


@config_section
class QpConfig:
    """ProxQP settings and the failure fallback."""

    eps_abs: float = setting(1e-6, unit="1", doc="absolute tolerance of ProxQP", gt=0.0)
    eps_rel: float = setting(0.0, unit="1", doc="relative tolerance of ProxQP", ge=0.0)
    max_iter: int = setting(
        50, unit="1", doc="ProxQP outer iteration limit (bounds the cost of a failing solve)", ge=1
    )
    max_iter_in: int = setting(
        20,
        unit="1",
        doc="ProxQP inner iterations per outer one (its default, 1500, let one infeasible solve "
        "run for seconds)",
        ge=1,
    )
    warm_start: bool = setting(True, unit="-", doc="warm-start from the previous solution")
    equality_first: bool = setting(
        True,
        unit="-",
        doc="first solve the QP without its inequalities (a reduced KKT system, exact); keep "
        "that solution when it satisfies every inequality within eps_abs, else call ProxQP. "
        "Needs force_weight > 0",
    )
    backend: Literal["primal_ldlt", "primal_dual_ldlt"] = setting(
        "primal_ldlt",
        unit="-",
        doc="ProxQP dense backend; primal_ldlt is faster when inequalities outnumber variables",
    )
    preconditioner: bool = setting(
        False,
        unit="-",
        doc="Ruiz equilibration at each cold start (the force scaling already conditions the "
        "problem; the preconditioner costs 0.3-0.7 ms); warm solves never recompute it",
    )
    force_scale: float = setting(
        100.0, unit="N", doc="contact forces are solved for in units of this (conditioning)", gt=0.0
    )
    fallback_hold_ticks: int = setting(
        50,
        unit="ticks",
        doc="after a failed solve, hold the last good torques for this many ticks, then fall "
        "back to gravity compensation with joint damping",
        ge=0,
    )


@config_section
class ContactConfig:
    """When a foot is a stance foot of the QP (the walker's contact decision)."""

    contact_force: float = setting(
        50.0,
        unit="N",
        doc="ankle sensor load above which a foot is in contact (and counts in the measured ZMP)",
        gt=0.0,
    )
    touchdown_timeout: float = setting(
        0.15,
        unit="s",
        doc="a foot planned on the ground is a stance foot after this long even unloaded",
        ge=0.0,
    )
    early_touchdown: float = setting(
        0.85,
        unit="1",
        doc="share of a swing after which a loaded swing foot is accepted as a stance foot",
        ge=0.0,
        le=1.0,
    )
    landing_speed: float = setting(
        0.05, unit="m/s", doc="descent of a foot that is late to touch down", gt=0.0
    )


@config_section
class ControllerConfig:
    """Whole-body inverse-dynamics QP and its tasks."""

    base_state: Literal["estimated", "com_filter", "ground_truth"] = setting(
        "estimated",
        unit="-",
        doc='base pose and twist: "estimated", the IMU attitude and leg odometry; '
        '"com_filter", x and y from the paper\'s CoM adaptive Kalman filter (section 4.3.2, '
        'Eqs. 39-40) on that attitude and odometry; or "ground_truth" from the simulator (a '
        "development option)",
    )
    log_com_filter: bool = setting(
        False,
        unit="-",
        doc="run the CoM filter beside the odometry and log it (it always runs with base_state "
        '= "com_filter"); it costs about as much as the odometry itself',
    )
    slip_aware_odometry: bool = setting(
        False,
        unit="-",
        doc="a stance foot whose slip detector fires stops anchoring the odometry and is "
        "anchored again where it comes to rest",
    )
    heading_time_constant: float = setting(
        0.0,
        unit="s",
        doc="time constant with which the anchored stance soles' yaw pulls the gyro's heading "
        "back (a gyro bias b then leaves an error of b times this, not b t); 0: the gyro alone",
        ge=0.0,
    )
    cone_facets: int = setting(
        8,
        unit="1",
        doc="facets of the linearized friction cone at each sole corner (inner approximation)",
        ge=3,
    )
    min_corner_force: float = setting(
        1.0, unit="N", doc="lower bound of each stance corner's normal force", ge=0.0
    )
    stance_damping: float = setting(
        20.0,
        unit="1/s",
        doc="stance feet: desired acceleration -stance_damping * velocity (zero at rest)",
        ge=0.0,
    )
    com: TaskGains = setting(
        default_factory=lambda: TaskGains(weight=100.0, kp=100.0, kd=20.0),
        unit="-",
        doc="CoM task (preview reference plus feedback; kp, kd act on the height only, the "
        "horizontal feedback is the DCM law)",
    )
    swing: TaskGains = setting(
        default_factory=lambda: TaskGains(weight=50.0, kp=400.0, kd=40.0),
        unit="-",
        doc="swing-foot pose task",
    )
    trunk: TaskGains = setting(
        default_factory=lambda: TaskGains(weight=20.0, kp=200.0, kd=30.0),
        unit="-",
        doc="trunk orientation task",
    )
    posture: TaskGains = setting(
        default_factory=lambda: TaskGains(weight=0.5, kp=50.0, kd=14.0),
        unit="-",
        doc="joint posture regularization",
    )
    force_weight: float = setting(
        1e-3, unit="1/(force_scale)^2", doc="regularization of the contact forces", ge=0.0
    )
    acceleration_weight: float = setting(
        1e-4, unit="s^4/rad^2", doc="regularization of all accelerations", gt=0.0
    )
    dcm_gain: float = setting(
        8.0,
        unit="1/s",
        doc="horizontal CoM by DCM feedback: ZMP command p_ref + (1 + dcm_gain/omega)"
        "(xi - xi_ref), the DCM error decays at this rate",
        gt=0.0,
    )
    qp: QpConfig = setting(default_factory=QpConfig, unit="-", doc="solver settings")
    contact: ContactConfig = setting(
        default_factory=ContactConfig, unit="-", doc="the walker's contact decision"
    )
