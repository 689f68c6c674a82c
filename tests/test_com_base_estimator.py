"""The base state estimators in the loop: the odometry's slip gate and the CoM filter
(controller/state_estimator.py, controller/com_base_estimator.py), and the settings that
they share with the simulator."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from slipwalk.closed_loop import robot_model_of
from slipwalk.controller.robot_model import RobotModel
from slipwalk.controller.sensor_checks_config import SensorChecksConfig
from slipwalk.controller.state_estimator import BaseStateEstimator
from slipwalk.core.config import load_config
from slipwalk.core.errors import ConfigError
from slipwalk.estimation.attitude import AttitudeEstimator
from slipwalk.estimation.state_config import AttitudeConfig
from slipwalk.settings import Settings
from slipwalk.sim.robot import RobotDescription

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def standing(biped: RobotDescription) -> tuple[RobotModel, np.ndarray]:
    d = biped
    model = robot_model_of(d)
    return model, np.array(d.standing_joint_positions)


def _odometry(model: RobotModel, *, track_com: bool = True, **settings: Any) -> BaseStateEstimator:
    """The odometry on the default attitude filter, from the origin, with ``settings``."""
    return BaseStateEstimator(
        model,
        AttitudeEstimator.from_config(AttitudeConfig()),
        initial_base_position_in_world=(0.0, 0.0, 0.0),
        track_com=track_com,
        **settings,
    )


def test_a_slipping_foot_stops_anchoring_and_is_anchored_again_where_it_rests(
    standing: tuple[RobotModel, np.ndarray],
) -> None:
    """Standing still on both feet, the odometry holds both anchors. The left foot's joints
    then swing it forward (0.06 rad of hip pitch) while it is named as slipping: it anchors
    nothing, the right foot alone holds the base, and once the left is no longer named it is
    anchored where the kinematics put it, ahead of its first anchor."""
    model, q_stand = standing
    odo = _odometry(model)
    gyro, accel = np.zeros(3), np.array([0.0, 0.0, 9.81])
    loads = np.array([500.0, 500.0])
    both = ("left", "right")
    zeros = np.zeros(model.n_joints)
    for _ in range(5):
        base = odo.update(gyro, accel, q_stand, zeros, both, loads)
    assert odo.anchored_feet == 2
    first_left = odo.anchors["left"].copy()
    held = base.position_in_world.copy()
    # Slide the left sole forward through its hip pitch (the right leg, and so the base, fixed).
    names = list(model.joint_names)
    q_slid = q_stand.copy()
    hip = names.index("left_hip_pitch")
    q_slid[hip] -= 0.06
    base = odo.update(gyro, accel, q_slid, zeros, both, loads, slipping=("left",))
    assert odo.anchored_feet == 1 and "left" not in odo.anchors
    np.testing.assert_allclose(base.position_in_world, held, atol=1e-9)  # the right foot holds
    odo.update(gyro, accel, q_slid, zeros, both, loads)
    moved = odo.anchors["left"] - first_left
    assert 0.02 < moved[0] < 0.1 and abs(moved[1]) < 0.01  # forward, where the joints put it
    # Re-anchoring moves the base not at all in the floor plane (the new anchor sits on the
    # floor, z = 0, although the swung sole rose a little: the height may shift by that).
    np.testing.assert_allclose(odo.position[:2], held[:2], atol=1e-9)


def test_two_gravities_are_rejected_with_the_key_and_the_reference() -> None:
    scenario = ROOT / "configs" / "scenarios" / "default.toml"
    with pytest.raises(ConfigError, match=r"attitude\.gravity.*sim\.gravity"):
        load_config(Settings, scenario, ["attitude.gravity=9.8"])
    with pytest.raises(ConfigError, match=r"com_estimator\.com_height.*gait\.com_height"):
        load_config(
            Settings, scenario, ["com_estimator.com_height=0.6", "controller.log_com_filter=true"]
        )
    # Without the filter in the walk the height is not read (older run folders hold 0.6).
    load_config(Settings, scenario, ["com_estimator.com_height=0.6"])
    with pytest.raises(ConfigError, match=r"com_estimator\.dt.*sim\.dt_physics"):
        load_config(Settings, scenario, ["com_estimator.dt=0.002"])


def _yaw(rotation: np.ndarray) -> float:
    return float(np.arctan2(rotation[1, 0], rotation[0, 0]))


def test_the_stance_soles_bound_the_heading_drift_of_a_biased_gyro(
    standing: tuple[RobotModel, np.ndarray],
) -> None:
    """Standing still on both feet for 20 s with a gyro that reads 1 mrad/s of yaw rate that
    is not there: the gyro alone turns the heading by the bias times the time (20 mrad; the
    attitude filter cannot see a yaw bias); with the soles' heading at a time constant tau
    of 0.5 s the first-order loop leaves the bias times tau (0.5 mrad), whatever the
    time. Roll, pitch and position are untouched by the correction."""
    model, q_stand = standing
    bias, tau, dt, duration = 1e-3, 0.5, 0.001, 20.0
    gyro, accel = np.array([0.0, 0.0, bias]), np.array([0.0, 0.0, 9.81])
    loads, both, zeros = np.array([500.0, 500.0]), ("left", "right"), np.zeros(model.n_joints)
    estimators = {
        t: _odometry(model, track_com=False, dt=dt, heading_time_constant=t) for t in (0.0, tau)
    }
    for _ in range(round(duration / dt)):
        for odo in estimators.values():
            odo.update(gyro, accel, q_stand, zeros, both, loads)
    gyro_alone, corrected = estimators[0.0], estimators[tau]
    assert _yaw(gyro_alone.rotation) == pytest.approx(bias * duration, rel=0.05)
    assert _yaw(corrected.rotation) == pytest.approx(bias * tau, rel=0.05)
    assert gyro_alone.heading_offset == 0.0
    np.testing.assert_allclose(corrected.rotation[2], gyro_alone.rotation[2], atol=1e-9)
    np.testing.assert_allclose(corrected.position[:2], 0.0, atol=1e-3)


def test_the_heading_is_handed_from_sole_to_sole_not_re_read_from_the_gyro(
    standing: tuple[RobotModel, np.ndarray],
) -> None:
    """Walking in place as the odometry sees it: the stance set cycles through both feet,
    the right alone, both, the left alone (0.25 s each, 80 re-anchorings in 20 s) under the
    same 1 mrad/s gyro bias. Each new sole takes the heading of the sole that stands, so the
    error stays at the bias times tau (0.5 mrad); anchoring each new sole at the estimate's
    own heading would add up to b tau per re-anchoring (11 mrad measured)."""
    model, q_stand = standing
    bias, tau, dt = 1e-3, 0.5, 0.001
    odo = _odometry(model, track_com=False, dt=dt, heading_time_constant=tau)
    gyro, accel = np.array([0.0, 0.0, bias]), np.array([0.0, 0.0, 9.81])
    loads, zeros = np.array([500.0, 500.0]), np.zeros(model.n_joints)
    cycle = (("left", "right"), ("right",), ("left", "right"), ("left",))
    for k in range(20_000):
        odo.update(gyro, accel, q_stand, zeros, cycle[(k // 250) % 4], loads)
    assert abs(_yaw(odo.rotation)) < 2 * bias * tau


def test_a_stuck_gyro_is_replaced_by_the_stance_kinematics(
    standing: tuple[RobotModel, np.ndarray],
) -> None:
    """Standing still on both feet, the trunk gyro freezes at 0.3 rad/s of pitch rate for
    0.5 s (noisy before, as a live gyro is). Integrated as it reads, the pitch turns at 0.3
    rad/s against stage 1's accelerometer correction (time constant tau about 1 s): by the
    end of the 0.5 s, 0.3 tau (1 - exp(-0.5 / tau)) = 0.12 rad (above 0.08 for any tau above
    0.6 s). With the sensor checks the stuck gyro is found after ``stuck_time`` (0.05 s) and
    the anchored soles, which do not turn, give the trunk's rate instead: the tilt stays
    within what those 0.05 s of the stuck reading turn it, 0.015 rad."""
    model, q_stand = standing
    dt = 0.001
    rng = np.random.default_rng(11)
    loads, both, zeros = np.array([500.0, 500.0]), ("left", "right"), np.zeros(model.n_joints)
    accel = np.array([0.0, 0.0, 9.81])

    def pitch_after(checks: SensorChecksConfig | None) -> float:
        odo = _odometry(model, track_com=False, dt=dt, sensor_checks=checks)
        stuck = np.array([0.0, 0.3, 0.0])
        for k in range(1000):  # to the end of the stuck interval
            t = k * dt
            live = rng.normal(0.0, 0.002, 3)
            gyro = stuck if 0.5 <= t < 1.0 else live
            odo.update(gyro, accel + rng.normal(0.0, 0.02, 3), q_stand, zeros, both, loads)
        r = odo.rotation
        return float(np.arctan2(-r[2, 0], np.hypot(r[2, 1], r[2, 2])))

    assert abs(pitch_after(None)) > 0.08
    assert abs(pitch_after(SensorChecksConfig())) < 0.015
