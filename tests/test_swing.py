"""Swing-foot trajectories: endpoints, rest at both ends, apex, flat landing, derivatives
against finite differences, C2 retargeting."""

from __future__ import annotations

import math

import numpy as np
import pytest

from slipwalk.controller.footsteps import Footstep
from slipwalk.controller.swing import SwingError, SwingSample, SwingTrajectory

T0, T1 = 1.0, 1.72  # s, lift-off and touch-down
CLEARANCE = 0.05  # m


def _random_swing(rng: np.random.Generator) -> SwingTrajectory:
    start = Footstep("left", *rng.uniform(-1.0, 1.0, 2), rng.uniform(-math.pi, math.pi))
    end = Footstep("left", *(start.position_in_world + rng.uniform(-0.4, 0.4, 2)), 0.0)
    end = end.with_pose(end.x_in_world, end.y_in_world, rng.uniform(-math.pi, math.pi))
    return SwingTrajectory(start, end, T0, T1, CLEARANCE, ground_height=rng.uniform(-0.1, 0.1))


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _state(sample: SwingSample) -> np.ndarray:
    """(x, y, z, yaw) and their first and second derivatives, (3, 4)."""
    return np.array(
        [
            [*sample.position_in_world, sample.yaw_in_world],
            [*sample.linear_velocity_in_world, sample.angular_velocity_in_world[2]],
            [*sample.linear_acceleration_in_world, sample.angular_acceleration_in_world[2]],
        ]
    )


def test_endpoints_rest_and_apex() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        swing = _random_swing(rng)
        ground = swing.evaluate(T0 - 1.0).position_in_world[2]
        start = swing.evaluate(T0)
        end = swing.evaluate(T1)
        assert start.position_in_world[:2] == pytest.approx(swing.liftoff.position_in_world)
        assert end.position_in_world[:2] == pytest.approx(swing.landing.position_in_world)
        # the polynomials themselves have zero rate and acceleration at both ends
        for t in (T0, T1):
            _, rate, acceleration = swing.horizontal_state_at(t)
            assert np.abs(rate).max() < 1e-12 and np.abs(acceleration).max() < 1e-10
        # just inside the swing: velocity O(eps^2), acceleration O(eps) (quintic, triple root)
        eps = 1e-4
        for t in (T0 + eps, T1 - eps):
            state = _state(swing.evaluate(t))
            assert np.abs(state[1]).max() < 1e-5 and np.abs(state[2]).max() < 0.05
        # the apex is the clearance, at mid-swing, and z stays above the ground
        times = np.linspace(T0, T1, 2001)
        z = np.array([swing.evaluate(t).position_in_world[2] for t in times])
        assert z.max() == pytest.approx(ground + CLEARANCE, abs=1e-15)
        assert times[np.argmax(z)] == pytest.approx(0.5 * (T0 + T1), abs=1e-9)
        assert z.min() >= ground


def test_flat_and_yaw_the_short_way() -> None:
    start = Footstep("right", 0.0, -0.1, 3.1)
    end = Footstep("right", 0.2, -0.1, -3.1)
    swing = SwingTrajectory(start, end, T0, T1, CLEARANCE)
    yaws = [swing.evaluate(t).yaw_in_world for t in np.linspace(T0, T1 - 1e-9, 50)]
    assert max(yaws) - min(yaws) == pytest.approx(2 * math.pi - 6.2, abs=1e-9)
    assert _wrap(swing.evaluate(T1).yaw_in_world - yaws[-1]) == pytest.approx(0.0, abs=1e-9)
    for t in np.linspace(T0, T1, 50):
        sample = swing.evaluate(t)
        assert sample.angular_velocity_in_world[:2].tolist() == [0.0, 0.0]  # roll, pitch rates
        assert sample.angular_acceleration_in_world[:2].tolist() == [0.0, 0.0]
    landed = swing.evaluate(T1 + 0.5)
    assert landed.position_in_world[2] == 0.0 and landed.progress == 1.0
    assert np.all(landed.linear_velocity_in_world == 0.0)


def test_derivatives_match_finite_differences() -> None:
    """Central differences with h = 1e-5 s: truncation h^2/6 |f'''| < 1e-8 for these
    polynomials (|f'''| < 500 m/s^3), rounding 1e-16 / h = 1e-11: tolerance 1e-7."""
    rng = np.random.default_rng(2)
    h = 1e-5
    for _ in range(10):
        swing = _random_swing(rng)
        for t in rng.uniform(T0 + 0.01, T1 - 0.01, 20):
            before, now, after = (_state(swing.evaluate(t + d)) for d in (-h, 0.0, h))
            assert (after[0] - before[0]) / (2 * h) == pytest.approx(now[1], abs=1e-7)
            assert (after[1] - before[1]) / (2 * h) == pytest.approx(now[2], abs=1e-7)


def test_retarget_is_c2_and_lands_on_the_new_target() -> None:
    rng = np.random.default_rng(3)
    for _ in range(10):
        swing = _random_swing(rng)
        t_r = rng.uniform(T0 + 0.05, T1 - 0.2)
        before = _state(swing.evaluate(t_r))
        target = swing.landing.with_pose(
            swing.landing.x_in_world + rng.uniform(-0.05, 0.05),
            swing.landing.y_in_world + rng.uniform(-0.05, 0.05),
            swing.landing.yaw_in_world + rng.uniform(-0.2, 0.2),
        )
        swing.retarget(t_r, target)
        after = _state(swing.evaluate(t_r))
        assert np.abs(after - before).max() < 1e-9  # position, velocity, acceleration
        assert swing.evaluate(T1).position_in_world[:2] == pytest.approx(
            target.position_in_world, abs=1e-12
        )
        yaw_error = _wrap(swing.evaluate(T1 - 1e-9).yaw_in_world - target.yaw_in_world)
        assert yaw_error == pytest.approx(0.0, abs=1e-9)
        _, rate, acceleration = swing.horizontal_state_at(T1)
        assert np.abs(rate).max() < 1e-9 and np.abs(acceleration).max() < 1e-6
        # the time before the retarget keeps the old polynomial
        assert swing.evaluate(t_r - 0.01).progress < swing.evaluate(t_r).progress


def test_bad_input_raises() -> None:
    left = Footstep("left", 0.0, 0.1, 0.0)
    right = Footstep("right", 0.0, -0.1, 0.0)
    with pytest.raises(SwingError, match="differ"):
        SwingTrajectory(left, right, T0, T1, CLEARANCE)
    with pytest.raises(SwingError, match="later"):
        SwingTrajectory(left, left, T1, T0, CLEARANCE)
    with pytest.raises(SwingError, match="clearance"):
        SwingTrajectory(left, left, T0, T1, 0.0)
    swing = SwingTrajectory(left, left, T0, T1, CLEARANCE)
    with pytest.raises(SwingError, match="too late"):
        swing.retarget(T1, left)


def test_horizontal_share_lands_vertically() -> None:
    """With horizontal_share < 1, x, y and yaw reach the landing pose at that share of the
    swing and stay there (zero horizontal velocity and acceleration) while z comes down."""
    a = Footstep("left", 0.0, 0.1, 0.0)
    b = Footstep("left", 0.3, 0.1, 0.2)
    traj = SwingTrajectory(a, b, 1.0, 2.0, 0.05, 0.0, horizontal_share=0.8)
    mid = traj.evaluate(1.79)
    assert mid.linear_velocity_in_world[0] > 0.0
    for t in (1.8, 1.85, 1.95, 1.999):
        s = traj.evaluate(t)
        np.testing.assert_allclose(s.position_in_world[:2], [0.3, 0.1], atol=1e-12)
        assert s.yaw_in_world == pytest.approx(0.2, abs=1e-12)
        np.testing.assert_allclose(s.linear_velocity_in_world[:2], 0.0, atol=1e-9)
        np.testing.assert_allclose(s.linear_acceleration_in_world[:2], 0.0, atol=1e-9)
    assert traj.evaluate(1.9).position_in_world[2] > 0.0  # still coming down
