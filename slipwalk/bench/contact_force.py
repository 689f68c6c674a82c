"""The ``contact_force`` suite of ``slipwalk bench``: the paper's contact forces from the
dynamic model (section 4.3, Eqs. 10-13 through the filtered model of Eqs. 41-50) on a walk
of the scenario, against the contact forces PyBullet applied.

Three inputs are compared: the simulator's true state (the method's own error: model,
discretization, the J-dagger share of single support), the controller's estimated state
(what a robot without ground truth gets), and the estimated state with the base's linear
acceleration from the trunk IMU (``estimator.model_base_acceleration = "imu"``, the paper's
measured base acceleration). The true net force is passed through the same
filter Z(s); the stance foot's force in single support is compared with the unfiltered
truth, lag included. Times are per sample: from (q, v) with pinocchio's CRBA and RNEA, and
from the terms the controller has already computed (the in-loop cost).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from slipwalk.core.feet import FOOT_NAMES
from slipwalk.estimation.contact_force_model import ContactForceModel
from slipwalk.estimation.filtered_dynamics import FirstOrderFilter
from slipwalk.settings import Settings

__all__ = ["CONTACT_FORCE_CUTOFF", "CONTACT_FORCE_SECONDS", "bench_contact_force"]

CONTACT_FORCE_SECONDS = 6.0  # s of the walk (five steps of the default gait)
CONTACT_FORCE_CUTOFF = 60.0  # rad/s, the filter's lambda (K_F = lambda)
SETTLE_SECONDS = 0.2  # s ignored at the start (the filter's transient, the first landing)


def _stats(errors: list[np.ndarray]) -> dict[str, list[float]]:
    e = np.array(errors)
    if not len(e):
        return {"median_xyz_n": [math.nan] * 3, "p99_xyz_n": [math.nan] * 3}
    return {
        "median_xyz_n": np.median(e, axis=0).tolist(),
        "p99_xyz_n": np.percentile(e, 99, axis=0).tolist(),
    }


def bench_contact_force(
    settings: Settings, urdf_dir: Path, seconds: float = CONTACT_FORCE_SECONDS
) -> dict[str, Any]:
    """Walk ``seconds`` of the scenario and compare the model's contact forces with the truth."""
    from slipwalk.closed_loop import ClosedLoop, pack_true_state, robot_model_of

    loop = ClosedLoop(settings, urdf_dir=urdf_dir)
    loop.stack.track_base_acceleration = True  # read below for the IMU version
    try:
        d = loop.description
        model = robot_model_of(d)
        dt = settings.gait.dt_control
        from_truth = ContactForceModel(model.model, dt, CONTACT_FORCE_CUTOFF)
        from_estimate = ContactForceModel(model.model, dt, CONTACT_FORCE_CUTOFF)
        from_imu = ContactForceModel(
            model.model, dt, CONTACT_FORCE_CUTOFF, measured_base_acceleration=True
        )
        truth_filter = FirstOrderFilter(3, dt, CONTACT_FORCE_CUTOFF)
        weight = pin.computeTotalMass(model.model) * model.gravity
        net_truth, net_estimate, foot_truth, foot_estimate = [], [], [], []
        net_imu: list[np.ndarray] = []
        foot_imu: list[np.ndarray] = []
        tangential: list[float] = []
        us_full, us_terms = [], []
        truth = loop.truth
        n = max(1, round(seconds / dt))
        settle = round(SETTLE_SECONDS / dt)
        for k in range(n):
            q, v = pack_true_state(model, truth)
            t0 = time.perf_counter()
            f_truth_state = from_truth.update(q, v)
            us_full.append((time.perf_counter() - t0) * 1e6)
            # The controller's model holds the estimated state and its M, h of this tick.
            wm = loop.stack.walker.model
            t0 = time.perf_counter()
            f_estimated_state = from_estimate.update_from_terms(wm.q, wm.M[:3], wm.h[:3], wm.v)
            us_terms.append((time.perf_counter() - t0) * 1e6)
            f_imu = from_imu.update_from_terms(
                wm.q, wm.M[:3], wm.h[:3], wm.v, loop.stack.base_acceleration_in_world
            )
            f_true = truth_filter.update(
                truth.feet[0].force_in_world + truth.feet[1].force_in_world
            )
            stance = [f for f, ft in zip(FOOT_NAMES, truth.feet, strict=True) if ft.in_contact]
            if k >= settle:
                net_truth.append(np.abs(f_truth_state - f_true))
                net_estimate.append(np.abs(f_estimated_state - f_true))
                net_imu.append(np.abs(f_imu - f_true))
                if len(stance) == 1:
                    true_foot = truth.feet[FOOT_NAMES.index(stance[0])].force_in_world
                    foot_truth.append(np.abs(f_truth_state - true_foot))
                    foot_estimate.append(np.abs(f_estimated_state - true_foot))
                    foot_imu.append(np.abs(f_imu - true_foot))
                    tangential.append(float(np.hypot(true_foot[0], true_foot[1])))
            _, truth, _ = loop.tick()
            if truth.fallen:
                break
    finally:
        loop.close()
    return {
        "walk_s": n * dt,
        "cutoff_rad_s": CONTACT_FORCE_CUTOFF,
        "weight_n": weight,
        "net_force_error_true_state": _stats(net_truth),
        "net_force_error_estimated_state": _stats(net_estimate),
        "single_support_foot_error_true_state": _stats(foot_truth),
        "single_support_foot_error_estimated_state": _stats(foot_estimate),
        "net_force_error_estimated_state_imu": _stats(net_imu),
        "single_support_foot_error_estimated_state_imu": _stats(foot_imu),
        "single_support_true_tangential_force_median_n": (
            float(np.median(tangential)) if tangential else math.nan
        ),
        "update_us_median_from_q_v": float(np.median(us_full)),
        "update_us_median_from_controller_terms": float(np.median(us_terms)),
    }
