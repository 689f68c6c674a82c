"""The sensor guard: dropouts bridged, spikes gated, stuck sensors found, faults counted.

Each property is checked on seeded signals against what the sample stream makes true: a
clean signal whose changes stay within the gate comes out bit for bit, an isolated spike is
removed, a real step passes one tick late, a sensor that stops changing is stuck.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from slipwalk.controller.sensor_guard import SensorGuard


def _smooth(rng: np.random.Generator, n: int, axes: int, noise: float) -> np.ndarray:
    t = np.arange(n) * 1e-3
    phase = rng.uniform(0, 2 * np.pi, axes)
    return np.sin(2 * np.pi * 1.5 * t[:, None] + phase) + noise * rng.standard_normal((n, axes))


def test_a_clean_signal_within_the_gate_passes_bit_for_bit() -> None:
    rng = np.random.default_rng(1)
    x = _smooth(rng, 2000, 3, 0.01)
    # Largest change per tick: 2 pi 1.5 Hz * 1 ms + 2 * 4 sigma of the noise, < 0.1.
    guard = SensorGuard(3, gate=0.1, stuck_time=0.05)
    for row in x:
        np.testing.assert_array_equal(guard(row), row)
    assert guard.counts == {"invalid": 0, "gated": 0, "bridged": 0, "stuck": 0}
    assert guard.row_valid.all()


def test_an_isolated_spike_is_removed_and_counted() -> None:
    rng = np.random.default_rng(2)
    x = _smooth(rng, 500, 3, 0.01)
    spiked = x.copy()
    spiked[100, 1] += 50.0
    spiked[300, 0] -= 50.0
    guard = SensorGuard(3, gate=0.1)
    out = np.array([guard(row).copy() for row in spiked])
    # The spiked element holds its previous value for the one tick; nothing else changes.
    np.testing.assert_array_equal(out[100], [x[100, 0], x[99, 1], x[100, 2]])
    np.testing.assert_array_equal(out[300], [x[299, 0], x[300, 1], x[300, 2]])
    keep = np.ones(500, dtype=bool)
    keep[[100, 300]] = False
    np.testing.assert_array_equal(out[keep], x[keep])
    assert guard.gated_count == 2 and guard.bridged_count == 2 and guard.invalid_count == 0


def test_a_real_step_passes_one_tick_late() -> None:
    guard = SensorGuard(2, gate=1.0)
    values = [[0.0, 0.0]] * 5 + [[10.0, 0.0], [10.01, 0.0], [10.02, 0.0]]
    out = [guard(np.array(v)).copy() for v in values]
    assert out[5][0] == 0.0  # the jump is held once ...
    assert out[6][0] == 10.01 and out[7][0] == 10.02  # ... and confirmed by the next sample
    assert guard.gated_count == 1


def test_a_spike_held_by_a_slower_sensor_is_not_its_own_confirmation() -> None:
    """A 500 Hz sensor read at 1 kHz repeats each sample once: a spike repeated is still one."""
    guard = SensorGuard(1, gate=1.0)
    samples = [0.0, 0.0, 0.1, 0.1, 50.0, 50.0, 0.2, 0.2]
    out = [float(guard(np.array([v]))[0]) for v in samples]
    assert out == [0.0, 0.0, 0.1, 0.1, 0.1, 0.1, 0.2, 0.2]


def test_dropouts_are_bridged_then_the_row_is_invalid() -> None:
    guard = SensorGuard((2, 3), gate=math.inf, dt=0.001, bridge_time=0.005)
    good = np.arange(6.0).reshape(2, 3)
    guard(good)
    lost = good.copy()
    lost[1] = np.nan
    for k in range(10):
        out = guard(lost)
        np.testing.assert_array_equal(out, good)
        assert guard.row_valid[0]
        assert guard.row_valid[1] == (k + 1 <= 5)
    assert guard.invalid_count == 10 and guard.bridged_count == 10
    guard(good + 0.5)
    assert guard.row_valid.all()


def test_a_stuck_row_is_found_and_released() -> None:
    rng = np.random.default_rng(3)
    x = _smooth(rng, 400, 6, 0.01).reshape(400, 2, 3)
    x[100:300, 0] = x[99, 0]  # the left sensor freezes for 0.2 s
    guard = SensorGuard((2, 3), gate=0.2, dt=0.001, stuck_time=0.02)
    stuck_ticks = []
    for k, row in enumerate(x):
        guard(row)
        if not guard.row_valid[0]:
            stuck_ticks.append(k)
        assert guard.row_valid[1]
    # Repeating from tick 100, stuck once 20 repeats have been seen, free at the first change.
    assert stuck_ticks == list(range(119, 300))
    assert guard.stuck_count == len(stuck_ticks)


def test_a_sensor_without_noise_is_not_stuck_when_stuck_time_is_0() -> None:
    guard = SensorGuard(3, gate=1.0, stuck_time=0.0)
    for _ in range(1000):
        guard(np.zeros(3))
    assert guard.row_valid.all() and guard.stuck_count == 0


def test_the_first_finite_sample_is_taken_as_it_is() -> None:
    guard = SensorGuard(2, gate=0.1)
    np.testing.assert_array_equal(guard(np.array([np.nan, 5.0])), [0.0, 5.0])
    np.testing.assert_array_equal(guard(np.array([7.0, 5.01])), [7.0, 5.01])
    assert guard.gated_count == 0 and guard.invalid_count == 1


def test_gates_must_be_positive() -> None:
    with pytest.raises(ValueError, match="gate"):
        SensorGuard(3, gate=0.0)


def test_a_prediction_gates_what_the_last_value_cannot() -> None:
    """A joint velocity that changes by 8 rad/s in a tick (an impact) is real when the
    encoders' difference says so, and a spike of 10 rad/s is not, though both exceed a 2
    rad/s gate on the change: against the prediction the first passes and the second is
    replaced by the prediction."""
    guard = SensorGuard(1, gate=20.0, prediction_gate=2.0)
    guard(np.array([0.0]), [0.0])
    assert float(guard(np.array([8.0]), [7.9])[0]) == 8.0
    assert float(guard(np.array([18.0]), [8.1])[0]) == 8.1
    assert float(guard(np.array([8.2]), [8.2])[0]) == 8.2
    assert guard.gated_count == 1 and guard.bridged_count == 1


def test_a_frozen_sensor_that_drops_samples_is_still_stuck() -> None:
    """The simulator freezes a stuck sensor before its dropouts: lost samples between the
    repeats must not reset the count."""
    rng = np.random.default_rng(5)
    guard = SensorGuard(3, gate=math.inf, dt=0.001, stuck_time=0.02)
    frozen = rng.normal(size=3)
    for _ in range(10):
        guard(rng.normal(size=3))
    stuck_at = None
    for k in range(100):
        sample = np.full(3, np.nan) if rng.random() < 0.3 else frozen
        guard(sample)
        if stuck_at is None and not guard.row_valid[0]:
            stuck_at = k
    # 20 repeats of the frozen sample are needed; with 30 % of the ticks lost, they take
    # about 29 ticks, and certainly fewer than the 100 here.
    assert stuck_at is not None and stuck_at >= 20


def test_a_first_sample_confirmed_by_samples_at_rest_is_kept_bit_for_bit() -> None:
    rng = np.random.default_rng(11)
    state = rng.uniform(-1.0, 1.0, 6)
    samples = state + 1e-3 * rng.standard_normal((3, 6))
    guard = SensorGuard(6, gate=0.05)
    guard.start(samples[0], list(samples[1:]))
    np.testing.assert_array_equal(guard(samples[0]), samples[0])
    assert guard.counts == {"invalid": 0, "gated": 0, "bridged": 0, "stuck": 0}


def test_a_spiked_or_lost_first_sample_takes_the_median_of_the_samples_at_rest() -> None:
    rng = np.random.default_rng(12)
    state = rng.uniform(-1.0, 1.0, 6)
    samples = state + 1e-3 * rng.standard_normal((3, 6))
    first = samples[0].copy()
    first[2] += 0.5  # a spike in the first sample: no history to gate it against
    first[4] = math.nan  # and a lost element
    guard = SensorGuard(6, gate=0.05)
    guard.start(first, list(samples[1:]))
    out = guard(first).copy()
    keep = [0, 1, 3, 5]
    np.testing.assert_array_equal(out[keep], first[keep])
    for k in (2, 4):
        assert out[k] == pytest.approx(np.nanmedian(np.stack([first, *samples[1:]])[:, k]))
        assert abs(out[k] - state[k]) < 5e-3
    assert guard.counts["gated"] == 1  # the spike, held at the confirmed value
    # The next clean sample is taken as it comes (the spike is not pending confirmation).
    nxt = state + 1e-3 * rng.standard_normal(6)
    np.testing.assert_array_equal(guard(nxt), nxt)


def test_without_a_gate_start_keeps_the_first_sample() -> None:
    guard = SensorGuard(2)
    guard.start([1.0, 2.0], [[5.0, 2.0], [5.0, 2.0]])
    np.testing.assert_array_equal(guard.value, [1.0, 2.0])
