"""The tick's fast paths against the slow, obvious ones they replace, bit for bit.

Each fast path of the closed loop (scalar Python where NumPy's per-call cost dominates, fewer
wrapper calls, buffers reused) must give the same floats as its reference: the walk log's
digest (``tests/test_log_digest.py``) checks one walk, these check each path on random and
edge-case inputs.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import numpy.typing as npt
import pinocchio as pin
import pytest

from slipwalk.closed_loop import robot_model_of
from slipwalk.controller.config import TaskGains
from slipwalk.controller.polygon import (
    convex_hull,
    convex_hull_xy,
    signed_distance_inside_polygon,
    signed_distance_inside_polygon_xy,
)
from slipwalk.controller.robot_model import FrameTerms, RobotModel
from slipwalk.controller.sensor_guard import SensorGuard
from slipwalk.controller.task_laws import (
    dcm_com_acceleration,
    dcm_com_acceleration_reference,
    posture_acceleration,
    posture_acceleration_reference,
    swing_acceleration,
    swing_acceleration_reference,
    trunk_acceleration,
    trunk_acceleration_reference,
)
from slipwalk.controller.wbc import _damped_rest, _scaled_difference
from slipwalk.runlog import Column, RunLogWriter, read_run_log
from slipwalk.sim.robot import RobotDescription
from slipwalk.walk_run import _support_distance

FloatArray = npt.NDArray[np.float64]


@pytest.fixture(scope="module")
def model(biped: RobotDescription) -> RobotModel:
    return robot_model_of(biped)


def _random_state(m: RobotModel, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
    """A random (q, v) about the standing posture: base anywhere, tilted, joints moved."""
    q = m.q.copy()
    q[:3] = rng.normal(0.0, 0.5, 3)
    quat = rng.normal(0.0, 1.0, 4) * [0.2, 0.2, 1.0, 1.0]
    q[3:7] = quat / np.linalg.norm(quat)
    q[7:] = rng.normal(0.0, 0.3, m.nq - 7)
    return q, rng.normal(0.0, 1.0, m.nv)


def _same_bits(a: float, b: float) -> bool:
    return np.float64(a).tobytes() == np.float64(b).tobytes()


def _sole_points(rng: np.random.Generator, feet: int) -> FloatArray:
    """The corners of ``feet`` random sole rectangles (m), shape (4 feet, 2)."""
    half = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]]) * [0.11, 0.065]
    points = []
    for _ in range(feet):
        yaw = rng.uniform(-np.pi, np.pi)
        c, s = np.cos(yaw), np.sin(yaw)
        points.append(rng.normal(0.0, 0.15, 2) + half @ np.array([[c, -s], [s, c]]).T)
    return np.concatenate(points)


def test_polygon_xy_forms_give_the_array_forms_floats() -> None:
    """Hull and signed distance on (x, y) lists against the array forms, bit for bit: random
    points, soles, duplicates, collinear points, two points and one."""
    rng = np.random.default_rng(3)
    cases: list[FloatArray] = []
    for _ in range(300):
        cases.append(rng.normal(0.0, 0.2, (int(rng.integers(3, 10)), 2)))
        cases.append(_sole_points(rng, int(rng.integers(1, 3))))
    cases.append(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 1.0], [1.0, 1.0]]))
    cases.append(np.array([[0.0, 0.0], [1.0, 1.0]]))
    cases.append(np.array([[0.3, -0.2]]))
    for points in cases:
        hull = convex_hull(points)
        hull_xy = convex_hull_xy(points.tolist())
        assert np.array_equal(np.array(hull_xy), hull)
        if len(hull_xy) < 3:
            continue
        for z in rng.normal(0.0, 0.2, (5, 2)):
            reference = signed_distance_inside_polygon(z, hull)
            fast = signed_distance_inside_polygon_xy(float(z[0]), float(z[1]), hull_xy)
            assert _same_bits(fast, reference), (points, z, fast, reference)


def test_support_distance_is_the_hull_of_the_array_forms(model: RobotModel) -> None:
    """The log's ``support_distance`` against the array forms of the same corners, bit for
    bit, in single and double support, over random states."""
    rng = np.random.default_rng(11)
    for _ in range(100):
        model.update(*_random_state(model, rng))
        for stance in (("left",), ("right",), ("left", "right")):
            corners = [
                model.frames[f].position_in_world[:2]
                + model.corners_in_foot[:, :2] @ model.frames[f].rotation_to_world[:2, :2].T
                for f in stance
            ]
            zmp = np.mean(np.concatenate(corners), axis=0) + rng.normal(0.0, 0.1, 2)
            reference = signed_distance_inside_polygon(zmp, convex_hull(np.concatenate(corners)))
            assert _same_bits(_support_distance(model, stance, zmp), reference)


def test_model_update_gives_the_reference_terms(biped: RobotDescription) -> None:
    """:meth:`RobotModel.update` against :meth:`RobotModel.update_reference` on two models
    of the same robot, every term bit for bit, over random states."""
    fast, slow = robot_model_of(biped), robot_model_of(biped)
    rng = np.random.default_rng(5)
    for _ in range(50):
        q, v = _random_state(fast, rng)
        fast.update(q, v)
        slow.update_reference(q.copy(), v.copy())
        for name in ("M", "h", "com", "com_velocity", "com_jacobian", "com_drift"):
            assert getattr(fast, name).tobytes() == getattr(slow, name).tobytes(), name
        for key, terms in fast.frames.items():
            for name in ("position_in_world", "rotation_to_world", "jacobian", "drift", "velocity"):
                a, b = getattr(terms, name), getattr(slow.frames[key], name)
                assert a.tobytes() == b.tobytes(), (key, name)


class _HoldLastValidReference:
    """The plain form of an ungated :class:`SensorGuard`: NumPy's finite test on every
    sample, a non-finite element held at its last finite value."""

    def __init__(self, shape: int | tuple[int, ...]) -> None:
        self.value = np.zeros(shape)
        self.invalid_count = 0

    def __call__(self, sample: FloatArray) -> FloatArray:
        x = np.asarray(sample, dtype=np.float64)
        ok = np.isfinite(x)
        if ok.all():
            self.value[...] = x
        else:
            self.invalid_count += 1
            self.value[ok] = x[ok]
        return self.value


def test_the_sensor_guard_holds_as_the_reference_does() -> None:
    """Held values and counts against the plain form, on samples with NaN, infinities, huge
    finite values (whose sum overflows) and non-contiguous arrays."""
    rng = np.random.default_rng(2)
    for shape in (3, (2, 6)):
        fast, slow = SensorGuard(shape), _HoldLastValidReference(shape)
        for _ in range(400):
            x = rng.normal(0.0, 1.0, shape)
            bad = rng.random(shape) < 0.1
            x[bad] = rng.choice([np.nan, np.inf, -np.inf, 1e308], size=int(bad.sum()))
            if rng.random() < 0.2:
                x = np.asfortranarray(x)
            assert fast(x).tobytes() == slow(x).tobytes()
            assert fast.invalid_count == slow.invalid_count


def test_pack_state_gives_the_plain_formulas(model: RobotModel) -> None:
    """(q, v) of :meth:`RobotModel.pack_state` against the formulas written plainly (index
    arrays, the rotation from the quaternion's elements), bit for bit."""
    rng = np.random.default_rng(8)
    n = model.n_joints
    for _ in range(50):
        quat = rng.normal(0.0, 1.0, 4)
        quat /= np.linalg.norm(quat)
        base = [rng.normal(0.0, 1.0, 3) for _ in range(3)]
        joints = rng.normal(0.0, 1.0, n), rng.normal(0.0, 1.0, n)
        q, v = model.pack_state(base[0], quat, base[1], base[2], *joints)
        rot = pin.Quaternion(
            float(quat[3]), float(quat[0]), float(quat[1]), float(quat[2])
        ).toRotationMatrix()
        q_ref, v_ref = np.zeros(model.nq), np.zeros(model.nv)
        q_ref[:3], q_ref[3:7], q_ref[model.joint_q_index] = base[0], quat, joints[0]
        v_ref[:3], v_ref[3:6] = rot.T @ base[1], rot.T @ base[2]
        v_ref[model.joint_v_index] = joints[1]
        assert q.tobytes() == q_ref.tobytes() and v.tobytes() == v_ref.tobytes()


def test_a_row_given_whole_logs_what_its_columns_would(tmp_path: Path) -> None:
    """:meth:`RunLogWriter.commit_row` against filling each column's buffer and
    :meth:`RunLogWriter.commit`: the same log, bit for bit, for every dtype of the walk log
    (NaN, infinities, negative zero, values that round in float32, bools, small ints),
    across chunk boundaries and a partial last chunk."""
    columns = [
        Column("t", (), "f8", "s", ""),
        Column("flag", (), "?", "-", ""),
        Column("code", (), "i1", "-", ""),
        Column("count", (), "i2", "1", ""),
        Column("x32", (), "f4", "m", ""),
        Column("v64", (3,), "f8", "m", ""),
        Column("v32", (2, 3), "f4", "N", ""),
    ]
    rng = np.random.default_rng(4)
    special = [np.nan, np.inf, -np.inf, -0.0, 0.0, 1e-40, 1e30, 0.1]
    by_column = RunLogWriter(tmp_path / "columns", columns, flush_every=7)
    by_row = RunLogWriter(tmp_path / "rows", columns, flush_every=7)
    assert by_row.row_width == 1 + 1 + 1 + 1 + 1 + 3 + 6
    for _ in range(30):
        values: dict[str, object] = {
            "t": float(rng.normal()),
            "flag": bool(rng.random() < 0.5),
            "code": int(rng.integers(-3, 3)),
            "count": int(rng.integers(0, 3000)),
            "x32": float(rng.choice([*special, float(rng.normal())])),
            "v64": rng.choice(special, 3) * rng.normal(1.0, 1.0, 3),
            "v32": rng.choice(special, (2, 3)) * rng.normal(1.0, 1.0, (2, 3)),
        }
        row: list[float] = [0.0] * by_row.row_width
        for name, value in values.items():
            by_column.buffers[name][by_column.index] = value
            s = by_row.row_slices[name]
            row[s] = np.ravel(np.asarray(value, dtype=np.float64)).tolist()
        by_column.commit()
        by_row.commit_row(row)
    by_column.close()
    by_row.close()
    a, b = read_run_log(tmp_path / "columns"), read_run_log(tmp_path / "rows")
    for c in columns:
        assert a[c.name].dtype == b[c.name].dtype and a[c.name].shape == b[c.name].shape
        assert a[c.name].tobytes() == b[c.name].tobytes(), c.name
    with pytest.raises(ValueError, match="the same way"):
        by_row.commit()


def test_task_laws_give_the_array_forms_floats() -> None:
    """The DCM feedback, the trunk, swing and posture laws on Python floats against their
    array forms, bit for bit, on random states, references and gains."""
    rng = np.random.default_rng(9)

    def vec(n: int) -> FloatArray:
        return rng.normal(0.0, 1.0, n)

    for _ in range(200):
        gains = TaskGains(kp=float(rng.uniform(0, 400)), kd=float(rng.uniform(0, 40)))
        rot = pin.exp3(vec(3))
        frame = FrameTerms(vec(3), rot, np.zeros((6, 18)), vec(6), vec(6))
        target = SimpleNamespace(
            position_in_world=vec(3),
            linear_velocity_in_world=vec(3),
            linear_acceleration_in_world=vec(3),
            angular_velocity_in_world=vec(3),
            angular_acceleration_in_world=vec(3),
            yaw_in_world=float(rng.uniform(-4, 4)),
        )
        sample = SimpleNamespace(
            com_position_in_world=vec(3),
            com_velocity_in_world=vec(3),
            com_acceleration_in_world=vec(3),
            zmp_model_in_world=vec(2),
        )
        fast, slow = np.zeros(6), np.zeros(6)
        swing_acceleration(frame, target, gains, fast)  # type: ignore[arg-type]
        swing_acceleration_reference(frame, target, gains, slow)  # type: ignore[arg-type]
        assert fast.tobytes() == slow.tobytes()
        yaw = target.yaw_in_world
        assert (
            trunk_acceleration(frame, yaw, gains).tobytes()
            == trunk_acceleration_reference(frame, yaw, gains).tobytes()
        )
        omega, k_dcm = float(rng.uniform(2, 5)), float(rng.uniform(0, 5))
        zmp_fast, acc_fast, zmp_slow, acc_slow = np.zeros(2), np.zeros(3), np.zeros(2), np.zeros(3)
        com, com_velocity = vec(3), vec(3)
        args = (com, com_velocity, sample, omega, k_dcm, gains)
        dcm_com_acceleration(*args, zmp_fast, acc_fast)  # type: ignore[arg-type]
        dcm_com_acceleration_reference(*args, zmp_slow, acc_slow)  # type: ignore[arg-type]
        assert zmp_fast.tobytes() == zmp_slow.tobytes()
        assert acc_fast.tobytes() == acc_slow.tobytes()
        posture = vec(12), vec(12), vec(12)
        assert (
            posture_acceleration(*posture, gains).tobytes()
            == posture_acceleration_reference(*posture, gains).tobytes()
        )


def test_qp_targets_on_floats_give_the_array_forms_floats() -> None:
    """The QP's task targets ``(acc - drift) sqrt(w)`` and stance targets ``-k_d v - drift``
    on Python floats against NumPy's, bit for bit."""
    rng = np.random.default_rng(12)
    for _ in range(300):
        a, b = rng.normal(0.0, 10.0, 6), rng.normal(0.0, 10.0, 6)
        scale = float(np.sqrt(rng.uniform(0.0, 1000.0)))
        assert np.array(_scaled_difference(a, b, scale)).tobytes() == ((a - b) * scale).tobytes()
        terms = FrameTerms(np.zeros(3), np.eye(3), np.zeros((6, 18)), b, a)
        damping = float(rng.uniform(0.0, 50.0))
        reference = -damping * terms.velocity - terms.drift
        assert np.array(_damped_rest(terms, damping)).tobytes() == reference.tobytes()


def test_saturation_by_clip_is_a_minimum_then_a_maximum() -> None:
    """The sensor bank's one ``np.clip`` against ``np.minimum`` then ``np.maximum`` with its
    limits (``+-sat``, infinite where a channel does not saturate), bit for bit, NaN,
    infinities and signed zeros included."""
    rng = np.random.default_rng(6)
    for _ in range(200):
        sat = np.where(rng.random(40) < 0.3, np.inf, rng.uniform(0.1, 5.0, 40))
        y = rng.normal(0.0, 4.0, 40)
        y[rng.random(40) < 0.1] = rng.choice([np.nan, np.inf, -np.inf, -0.0, 0.0])
        reference = np.maximum(np.minimum(y, sat), -sat)
        clipped = y.copy()
        np.clip(clipped, -sat, sat, out=clipped)
        assert clipped.tobytes() == reference.tobytes()


def test_element_wise_forms_on_floats_give_numpys() -> None:
    """The world's torque-limit flags, the walker's finite-load test and the odometry's
    velocity filter, written on Python floats, against their NumPy forms, bit for bit."""
    rng = np.random.default_rng(13)
    for _ in range(300):
        tau = rng.normal(0.0, 100.0, 12)
        tau[rng.random(12) < 0.1] = rng.choice([np.inf, -np.inf, -0.0, 0.0, 150.0])
        limits = rng.uniform(50.0, 200.0, 12)
        limits[rng.random(12) < 0.2] = 150.0
        over = [abs(f) > lim for f, lim in zip(tau.tolist(), limits.tolist(), strict=True)]
        assert np.array(over, dtype=bool).tobytes() == (np.abs(tau) > limits).tobytes()
        loads = rng.normal(300.0, 200.0, 2)
        loads[rng.random(2) < 0.3] = rng.choice([np.nan, np.inf, -np.inf])
        assert all(map(math.isfinite, loads.tolist())) == bool(np.isfinite(loads).all())
        velocity, target = rng.normal(0.0, 1.0, 3), rng.normal(0.0, 1.0, 3)
        alpha = float(rng.uniform(0.0, 1.0))
        reference = velocity.copy()
        reference += alpha * (target - reference)
        pairs = zip(velocity.tolist(), target.tolist(), strict=True)
        fast = [v0 + alpha * (v1 - v0) for v0, v1 in pairs]
        assert np.array(fast).tobytes() == reference.tobytes()
