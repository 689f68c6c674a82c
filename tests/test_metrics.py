"""Walk metrics (slipwalk.metrics) on synthetic logs whose answers are known by construction.

* Known answers: slip events, recall, precision, lead times, utilization, the friction
  estimate error and the lower-bound share, the walking figures with a fall.
* A slow tick-by-tick transcription of the definitions is compared with the vectorized
  implementation on seeded random logs.
* Bad input raises LogFormatError naming the column; a 60 s log at 1 kHz is fast.

Tolerances: times come from ``t = k * 1e-3`` and durations from sums of its differences, so
values agree to a few ulps of the largest time (~1e-15 s); 1e-12 is used throughout.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from slipwalk.core.config import from_mapping
from slipwalk.core.errors import ConfigError, FieldError, LogFormatError
from slipwalk.core.feet import FOOT_NAMES
from slipwalk.metrics import (
    REQUIRED_COLUMNS,
    TIME_TOLERANCE,
    MetricsConfig,
    compute_metrics,
    walking_metrics,
)

DT = 1e-3  # s, control tick
TOL = 1e-12
Log = dict[str, npt.NDArray[Any]]
Intervals = list[tuple[int, int]]


def make_log(
    n: int,
    stances: dict[str, Intervals] | None = None,
    *,
    seed: int = 0,
    true_mu: float = 0.5,
    normal_force: float = 400.0,
) -> Log:
    """A log of ``n`` ticks: feet in stance on the given tick intervals [start, end).

    Sliding speeds are seeded noise below the 0.02 m/s threshold, states 0, estimates 0.3
    (a valid lower bound of the true 0.5), patch -1; the base walks at 0.3 m/s along x.
    """
    rng = np.random.default_rng(seed)
    stances = {"left": [(0, n)], "right": []} if stances is None else stances
    t = np.arange(n) * DT
    base = np.column_stack((0.3 * t, np.zeros(n), np.full(n, 0.8)))
    log: Log = {"t": t, "fell": np.zeros(n, dtype=bool), "base_position": base}
    log["com_position"] = base.copy()
    for foot in FOOT_NAMES:
        stance = np.zeros(n, dtype=bool)
        for lo, hi in stances.get(foot, []):
            stance[lo:hi] = True
        log[f"{foot}.stance"] = stance
        log[f"{foot}.true_contact"] = stance.copy()
        log[f"{foot}.sliding_speed"] = rng.uniform(0.0, 0.019, n)
        log[f"{foot}.true_mu"] = np.where(stance, true_mu, np.nan)
        log[f"{foot}.true_normal_force"] = np.where(stance, normal_force, 0.0)
        log[f"{foot}.true_tangential_force"] = np.zeros(n)
        log[f"{foot}.state"] = np.zeros(n, dtype=np.int8)
        log[f"{foot}.slip_detected"] = np.zeros(n, dtype=bool)
        log[f"{foot}.mu_estimate"] = np.full(n, 0.3)
        log[f"{foot}.mu_qp"] = np.full(n, 0.3)
        log[f"{foot}.patch"] = np.full(n, -1, dtype=np.int16)
    return log


def check_json_ready(value: Any, where: str = "metrics") -> None:
    """Only JSON types, finite floats, string keys."""
    if isinstance(value, dict):
        for k, v in value.items():
            assert isinstance(k, str), f"{where}: key {k!r} is not a string"
            check_json_ready(v, f"{where}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            check_json_ready(v, f"{where}[{i}]")
    elif isinstance(value, float):
        assert math.isfinite(value), f"{where} = {value}"
    else:
        assert value is None or type(value) in (bool, int, str), f"{where}: {type(value)}"


# ---------------------------------------------------------------------------------------------
# Slip events
# ---------------------------------------------------------------------------------------------


def test_single_event_distance_peak_and_times() -> None:
    log = make_log(1000)
    speed = log["left.sliding_speed"]
    speed[100:150] = 0.1
    speed[120] = 0.3
    m = compute_metrics(log)
    assert m["slip_events"] == 1 and m["left"]["slip_events"] == 1
    assert m["right"]["slip_events"] == 0
    (event,) = m["events"]
    assert event["foot"] == "left" and event["stance_index"] == 0 and event["patch"] == -1
    assert event["start_s"] == pytest.approx(0.100, abs=TOL)
    assert event["end_s"] == pytest.approx(0.150, abs=TOL)
    assert event["duration_s"] == pytest.approx(0.050, abs=TOL)
    # 49 ticks at 0.1 m/s and one at 0.3 m/s, 1 ms each.
    assert event["distance_m"] == pytest.approx(49 * 0.1e-3 + 0.3e-3, abs=TOL)
    assert m["slip_distance_m"] == pytest.approx(0.0052, abs=TOL)
    assert m["peak_slip_speed_mps"] == 0.3
    assert m["slip_time_s"] == pytest.approx(0.05, abs=TOL)
    assert m["left"]["peak_slip_speed_mps"] == 0.3
    assert m["right"]["peak_slip_speed_mps"] is None


def test_short_slips_swing_slips_and_stance_boundary() -> None:
    log = make_log(1000, {"left": [(0, 600)], "right": [(0, 300)]})
    left = log["left.sliding_speed"]
    left[300:304] = 0.1  # 4 ms < 5 ms: not an event
    left[100:105] = 0.1  # 5 ms, though t[105] - t[100] rounds to < 0.005: an event
    left[590:620] = 0.1  # cut by the end of the stance at tick 600: 10 ms
    log["right.sliding_speed"][400:500] = 0.5  # in swing: not an event
    m = compute_metrics(log)
    assert m["slip_events"] == 2
    assert [e["duration_s"] for e in m["events"]] == pytest.approx([0.005, 0.010], abs=TOL)
    assert m["events"][1]["end_s"] == pytest.approx(0.600, abs=TOL)
    assert m["right"]["slip_events"] == 0
    # A longer minimum duration drops the 5 ms one; the speed threshold is strict.
    assert compute_metrics(log, MetricsConfig(slip_min_duration=0.006))["slip_events"] == 1
    assert compute_metrics(log, MetricsConfig(slip_speed=0.1))["slip_events"] == 0


def test_two_events_in_one_stance() -> None:
    log = make_log(1000)
    speed = log["left.sliding_speed"]
    speed[100:120] = 0.05
    speed[300:350] = 0.2
    m = compute_metrics(log)
    assert m["slip_events"] == 2
    assert [e["stance_index"] for e in m["events"]] == [0, 0]
    assert m["slip_distance_m"] == pytest.approx(20 * 0.05e-3 + 50 * 0.2e-3, abs=TOL)
    assert m["slip_time_s"] == pytest.approx(0.070, abs=TOL)
    assert m["peak_slip_speed_mps"] == 0.2


def test_nan_speed_is_not_sliding_and_float32_columns() -> None:
    log = make_log(500)
    log["left.sliding_speed"][:] = np.nan
    log["left.sliding_speed"][100:110] = 0.25
    for foot in FOOT_NAMES:  # the logger writes f4 and i1/i2 columns
        for name in ("sliding_speed", "true_mu", "true_normal_force", "mu_estimate"):
            log[f"{foot}.{name}"] = log[f"{foot}.{name}"].astype(np.float32)
    m = compute_metrics(log)
    assert m["slip_events"] == 1
    assert m["slip_distance_m"] == pytest.approx(10 * float(np.float32(0.25)) * DT, abs=TOL)


# ---------------------------------------------------------------------------------------------
# Prediction quality
# ---------------------------------------------------------------------------------------------


def test_recall_counts_only_flags_of_the_same_stance() -> None:
    log = make_log(1000, {"left": [(0, 400), (500, 900)], "right": [(0, 900)]})
    left_state = log["left.state"]
    left_state[100:120] = 1  # warns of the slip at 200 (same stance)
    left_state[380:400] = 1  # end of stance 0: must not count for the slip at 700
    log["right.state"][650:700] = 2  # the other foot's flag: must not count either
    speed = log["left.sliding_speed"]
    speed[200:260] = 0.1  # stance 0
    speed[700:760] = 0.1  # stance 1
    m = compute_metrics(log)
    assert [e["predicted"] for e in m["events"]] == [True, False]
    assert m["recall"] == 0.5 and m["left"]["recall"] == 0.5
    assert m["right"]["recall"] is None
    assert m["predicted_events"] == 1
    assert m["lead_times_s"] == pytest.approx([0.100], abs=TOL)
    assert m["events"][1]["lead_time_s"] is None
    # Flag runs: [100, 120) true (slip 80 ms later); [380, 400) false (the next slip is in
    # the next stance); the right foot's run false (no slip of the right foot).
    assert (m["flag_runs"], m["true_flag_runs"], m["false_alarms"]) == (3, 1, 2)
    assert m["precision"] == pytest.approx(1 / 3)
    assert m["steps"] == 3 and m["left"]["steps"] == 2
    assert m["false_alarms_per_step"] == pytest.approx(2 / 3)
    assert m["left"]["precision"] == 0.5 and m["right"]["precision"] == 0.0


@pytest.mark.parametrize(
    ("flagged", "predicted", "leads"),
    [
        ((50, 60), [True, False], [0.050]),  # before the first slip only
        ((50, 200), [True, True], [0.050, 0.250]),  # lasts past the first slip's end (150)
        ((100, 150), [True, False], [0.0]),  # during the first slip only: at its onset
        ((420, 430), [False, False], []),  # after the second onset
    ],
)
def test_each_slip_of_a_stance_needs_its_own_warning(
    flagged: tuple[int, int], predicted: list[bool], leads: list[float]
) -> None:
    log = make_log(1000)
    log["left.state"][flagged[0] : flagged[1]] = 1
    log["left.sliding_speed"][100:150] = 0.1
    log["left.sliding_speed"][400:450] = 0.1
    m = compute_metrics(log)
    assert [e["predicted"] for e in m["events"]] == predicted
    assert m["lead_times_s"] == pytest.approx(leads, abs=TOL)


def test_precision_window() -> None:
    log = make_log(2000, {"left": [(0, 2000)], "right": [(0, 2000)]})
    for foot, onset in (("left", 500), ("right", 900)):
        log[f"{foot}.state"][100:200] = 1  # the run ends at t = 0.2 s
        log[f"{foot}.sliding_speed"][onset : onset + 20] = 0.1
    m = compute_metrics(log)  # 0.3 s <= 0.5 s: true; 0.7 s > 0.5 s: false
    assert (m["left"]["precision"], m["right"]["precision"], m["precision"]) == (1.0, 0.0, 0.5)
    assert m["false_alarms_per_step"] == 0.5
    # Recall has no window: both slips were flagged earlier in their stance.
    assert m["recall"] == 1.0
    assert m["lead_times_s"] == pytest.approx([0.4, 0.8], abs=TOL)
    assert compute_metrics(log, MetricsConfig(precision_window=0.8))["precision"] == 1.0
    # The window is inclusive: 0.3 s after the run's end (to 1e-9 s).
    assert compute_metrics(log, MetricsConfig(precision_window=0.3))["precision"] == 0.5
    assert compute_metrics(log, MetricsConfig(precision_window=0.299))["precision"] == 0.0


def test_precision_overlapping_and_late_runs() -> None:
    log = make_log(2000)
    state = log["left.state"]
    state[300:330] = 2  # inside the slip [300, 400): overlaps, true
    state[390:410] = 2  # overlaps its end, true
    state[1500:1510] = 1  # after the stance's last slip: false
    log["left.sliding_speed"][300:400] = 0.1
    m = compute_metrics(log)
    assert (m["flag_runs"], m["true_flag_runs"], m["false_alarms"]) == (3, 2, 1)
    assert m["precision"] == pytest.approx(2 / 3)
    assert m["false_alarms_per_step"] == 1.0  # one stance
    assert m["lead_times_s"] == [0.0]


def test_lead_time_median_and_list() -> None:
    stances = {"left": [(0, 1000), (1100, 2000), (2100, 3000)]}
    log = make_log(3000, stances)
    state, speed = log["left.state"], log["left.sliding_speed"]
    for stance_start, flag_lead_ticks in ((0, 0), (1100, 250), (2100, 400)):
        onset = stance_start + 500
        state[onset - flag_lead_ticks : onset + 1] = 1
        speed[onset : onset + 10] = 0.1
    m = compute_metrics(log)
    assert m["lead_times_s"] == pytest.approx([0.0, 0.25, 0.4], abs=TOL)
    assert m["lead_time_s_median"] == pytest.approx(0.25, abs=TOL)
    assert m["left"]["lead_time_s_median"] == pytest.approx(0.25, abs=TOL)
    assert m["right"]["lead_time_s_median"] is None and m["right"]["lead_times_s"] == []


def test_controller_utilization() -> None:
    log = make_log(1000, {"left": [(0, 1000)], "right": [(0, 500)]})
    left = log["left.state"]
    left[0:300] = 1
    left[400:600] = 2
    left[700:740] = 1  # 540 flagged ticks of 1000
    log["right.state"][100:200] = 1  # 100 of 500
    log["right.state"][600:700] = 1  # out of stance: ignored
    m = compute_metrics(log)
    assert m["left"]["controller_utilization"] == pytest.approx(0.54, abs=TOL)
    assert m["right"]["controller_utilization"] == pytest.approx(0.2, abs=TOL)
    assert m["controller_utilization"] == pytest.approx(640 / 1500, abs=TOL)
    assert m["stance_time_s"] == pytest.approx(1.5, abs=TOL)
    assert m["flagged_time_s"] == pytest.approx(0.64, abs=TOL)


# ---------------------------------------------------------------------------------------------
# Friction estimate
# ---------------------------------------------------------------------------------------------


def test_mu_error_on_one_floor_and_across_two() -> None:
    """A stance on one floor (its true mu constant) counts in the one-floor error; a stance
    whose true mu moves (the sole across a patch edge) counts only in the pooled one."""
    n = 1100
    log = make_log(n, {"left": [(0, 500), (600, 1100)], "right": []}, true_mu=0.08)
    log["left.patch"][:] = 0
    log["left.sliding_speed"][100:150] = 0.1  # stance 0: a slip on one floor
    log["left.mu_estimate"][:] = 0.09  # error +0.01
    log["left.sliding_speed"][700:750] = 0.1  # stance 1: a slip across the edge
    log["left.true_mu"][600:800] = 0.8
    m = compute_metrics(log)
    one, mixed = m["mu_errors"]
    assert one["one_floor"] is True and mixed["one_floor"] is False
    assert one["error"] == pytest.approx(0.01, abs=TOL)
    assert m["mu_error_mae_patches_one_floor"] == pytest.approx(0.01, abs=TOL)
    assert m["mu_error_mae_patches"] == pytest.approx((0.01 + abs(mixed["error"])) / 2, abs=TOL)
    assert m["mu_error_patch_stances_mixed"] == 1


def test_mu_error_where_slipped_and_lower_bound_elsewhere() -> None:
    n = 1100
    log = make_log(n, {"left": [(0, 500), (600, 1100)], "right": [(0, 1100)]})
    # Left: stance 0 on patch 0 with a slip; its true mu is 0.2 under 100 N, then 0.4 under
    # 300 N: force-weighted 0.35. The estimate ends the stance at 0.33: error -0.02.
    log["left.patch"][0:500] = 0
    log["left.sliding_speed"][200:250] = 0.1
    log["left.true_mu"][0:250] = 0.2
    log["left.true_normal_force"][0:250] = 100.0
    log["left.true_mu"][250:500] = 0.4
    log["left.true_normal_force"][250:500] = 300.0
    log["left.mu_estimate"][0:200] = 0.1
    log["left.mu_estimate"][200:] = 0.33
    # Left, stance 1 on the base floor (-1), no slip: 0.33 <= 0.5, a valid bound.
    # Right: never slipped; patch 1 then patch 0 (where only the left foot slipped).
    log["right.patch"][0:600] = 1
    log["right.patch"][600:] = 0
    log["right.mu_estimate"][0:150] = 0.6  # > 0.5 + 0.02: not a lower bound
    log["right.mu_estimate"][150:200] = 0.515  # within the tolerance
    m = compute_metrics(log)

    assert m["mu_error_count"] == 1 and m["left"]["mu_error_count"] == 1
    (err,) = m["mu_errors"]
    assert (err["foot"], err["patch"], err["stance_index"]) == ("left", 0, 0)
    assert err["time_s"] == pytest.approx(0.499, abs=TOL)
    assert err["true_mu"] == pytest.approx(0.35, abs=TOL)
    assert err["error"] == pytest.approx(-0.02, abs=TOL)
    assert m["mu_error_mae"] == pytest.approx(0.02, abs=TOL)
    assert m["mu_error_mean"] == pytest.approx(-0.02, abs=TOL)
    assert m["mu_error_by_patch"].keys() == {"0"}
    assert m["mu_error_by_patch"]["0"] == pytest.approx(0.02, abs=TOL)
    assert m["mu_error_mae_patches"] == pytest.approx(0.02, abs=TOL)  # a patch, not the base
    # Its true mu moved (0.2, then 0.4): a sole across two floors, not a floor of one mu.
    assert err["one_floor"] is False
    assert m["mu_error_mae_patches_one_floor"] is None
    assert m["mu_error_patch_stances_mixed"] == 1
    assert m["right"]["mu_error_mae"] is None and m["right"]["mu_error_by_patch"] == {}

    assert m["left"]["lower_bound_ok_share_by_patch"] == {"-1": 1.0}
    assert m["right"]["lower_bound_ok_share_by_patch"] == {"0": 1.0, "1": 0.75}
    assert m["lower_bound_ok_share_by_patch"] == {"-1": 1.0, "0": 1.0, "1": 0.75}
    assert m["lower_bound_samples"] == 500 + 1100
    assert m["lower_bound_ok_share"] == (500 + 500 + 450) / 1600
    # A tighter tolerance rejects the 0.515 ticks too.
    tight = compute_metrics(log, MetricsConfig(lower_bound_tolerance=0.01))
    assert tight["lower_bound_ok_share_by_patch"]["1"] == 400 / 600


# ---------------------------------------------------------------------------------------------
# Walking figures
# ---------------------------------------------------------------------------------------------


def test_distance_speed_and_goal_with_a_fall() -> None:
    n = 3000
    log = make_log(n)
    t = log["t"]
    log["base_position"][:, 0] = 0.4 * t
    log["base_position"][:, 1] = 0.1 * t
    log["fell"][2000:] = True
    log["base_position"][2000:, 0] += 1.0  # after the fall: not walked
    log["left.sliding_speed"][1990:2100] = 0.1  # cut by the fall at tick 2000
    log["left.sliding_speed"][2500:2600] = 0.5  # after the fall: ignored
    m = compute_metrics(log, goal_distance=0.5001)
    assert m["fell"] is True
    assert m["fall_time_s"] == pytest.approx(2.0, abs=TOL)
    assert m["duration_s"] == pytest.approx(2.0, abs=TOL)
    assert m["distance_m"] == pytest.approx(0.8 + 1.0, abs=TOL)  # at the fall tick itself
    assert m["samples"] == n and m["samples_analysed"] == 2000
    assert m["slip_events"] == 1
    assert m["events"][0]["duration_s"] == pytest.approx(0.010, abs=TOL)

    # Without the jump at the fall tick the figures are those of a 0.4 m/s walk.
    log["base_position"][2000:, 0] -= 1.0
    m = compute_metrics(log, goal_distance=0.5001)
    assert m["distance_m"] == pytest.approx(0.8, abs=TOL)
    assert m["mean_speed_mps"] == pytest.approx(0.4, abs=TOL)
    assert m["time_to_goal_s"] == pytest.approx(1.251, abs=TOL)  # first x >= 0.5001
    assert m["goal_distance_m"] == 0.5001
    assert compute_metrics(log, goal_distance=1.0)["time_to_goal_s"] is None  # fell first
    assert compute_metrics(log)["time_to_goal_s"] is None
    along_y = compute_metrics(log, path_direction=(0.0, 2.0))  # normalized
    assert along_y["distance_m"] == pytest.approx(0.2, abs=TOL)
    diagonal = walking_metrics(
        log["t"], log["base_position"], log["fell"], path_direction=(1.0, 1.0)
    )
    assert diagonal["distance_m"] == pytest.approx(1.0 / math.sqrt(2.0), abs=TOL)
    assert diagonal["mean_speed_mps"] == pytest.approx(0.5 / math.sqrt(2.0), abs=TOL)


def test_no_fall_walks_to_the_end() -> None:
    m = compute_metrics(make_log(2001), goal_distance=0.3)
    assert m["fell"] is False and m["fall_time_s"] is None
    assert m["duration_s"] == pytest.approx(2.0, abs=TOL)
    assert m["distance_m"] == pytest.approx(0.6, abs=TOL)
    assert m["mean_speed_mps"] == pytest.approx(0.3, abs=TOL)
    assert m["time_to_goal_s"] == pytest.approx(1.0, abs=TOL)  # 0.3 * t[1000] = 0.3 exactly


# ---------------------------------------------------------------------------------------------
# Undefined figures, JSON, errors
# ---------------------------------------------------------------------------------------------


def test_no_events_gives_none_not_zero_or_nan() -> None:
    m = compute_metrics(make_log(1000))
    assert m["slip_events"] == 0 and m["slip_distance_m"] == 0.0
    for key in ("recall", "precision", "lead_time_s_median", "peak_slip_speed_mps"):
        assert m[key] is None, key
    assert m["mu_error_mae"] is None and m["mu_error_mean"] is None
    assert m["lead_times_s"] == [] and m["events"] == [] and m["mu_error_by_patch"] == {}
    assert m["false_alarms_per_step"] == 0.0 and m["controller_utilization"] == 0.0
    assert m["right"]["steps"] == 0
    assert m["right"]["false_alarms_per_step"] is None
    assert m["right"]["controller_utilization"] is None
    assert m["right"]["lower_bound_ok_share"] is None
    check_json_ready(m)
    json.dumps(m, allow_nan=False)


def test_fall_at_the_first_tick() -> None:
    log = make_log(100)
    log["fell"][:] = True
    m = compute_metrics(log)
    assert m["samples_analysed"] == 0 and m["steps"] == 0 and m["slip_events"] == 0
    assert m["fall_time_s"] == 0.0 and m["duration_s"] == 0.0 and m["mean_speed_mps"] is None
    check_json_ready(m)


def _bad(log: Log, name: str, value: Any) -> Log:
    out = dict(log)
    if value is None:
        del out[name]
    else:
        out[name] = value
    return out


@pytest.mark.parametrize(
    ("column", "make_bad", "words"),
    [
        ("right.state", lambda a: None, "missing"),
        ("left.mu_estimate", lambda a: a[:-1], "shape (99,)"),
        ("base_position", lambda a: a[:, :2], "shape (100, 2)"),
        ("base_position", lambda a: np.where(np.arange(100)[:, None] == 7, np.nan, a), "tick 7"),
        ("t", lambda a: np.concatenate((a[:50], a[49:99])), "increase strictly"),
        ("t", lambda a: a[:0], "non-empty"),
        ("left.state", lambda a: np.where(np.arange(100) == 3, 3, a), "0 to 2"),
        ("right.patch", lambda a: a + 0.5, "integers"),
        ("left.stance", lambda a: np.full(100, 0.5), "booleans"),
        ("fell", lambda a: np.array(["no"] * 100), "dtype"),
        ("left.sliding_speed", lambda a: np.where(np.arange(100) == 9, np.inf, a), "tick 9"),
    ],
)
def test_bad_input_names_the_column(column: str, make_bad: Any, words: str) -> None:
    log = make_log(100)
    bad = _bad(log, column, make_bad(log[column]))
    with pytest.raises(LogFormatError) as info:
        compute_metrics(bad, source="run/log.npz")
    assert info.value.column == column
    message = str(info.value)
    assert message.startswith("run/log.npz:") and repr(column) in message and words in message


def test_bad_arguments_and_config() -> None:
    log = make_log(10)
    with pytest.raises(ValueError, match="path_direction"):
        compute_metrics(log, path_direction=(0.0, 0.0))
    with pytest.raises(ValueError, match="path_direction"):
        compute_metrics(log, path_direction=(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="goal_distance"):
        compute_metrics(log, goal_distance=-1.0)
    with pytest.raises(FieldError, match="slip_speed"):
        MetricsConfig(slip_speed=0.0)
    with pytest.raises(ConfigError, match="did you mean 'slip_speed'"):
        from_mapping(MetricsConfig, {"slip_sped": 0.1})
    assert "slip_min_duration = 0.005  [s]" in (MetricsConfig.__doc__ or "")
    assert set(REQUIRED_COLUMNS) <= set(log)


# ---------------------------------------------------------------------------------------------
# The vectorized code against a tick-by-tick transcription of the definitions
# ---------------------------------------------------------------------------------------------


def reference_foot(
    t: npt.NDArray[np.float64],
    stance: npt.NDArray[np.bool_],
    speed: npt.NDArray[np.float64],
    state: npt.NDArray[np.int8],
    cfg: MetricsConfig,
) -> dict[str, Any]:
    """The module's definitions for one foot, one tick at a time."""
    n = len(t)
    dt = [t[k + 1] - t[k] for k in range(n - 1)] + [t[-1] - t[-2]]
    stance_of = []
    sid = -1
    for k in range(n):
        if stance[k] and (k == 0 or not stance[k - 1]):
            sid += 1
        stance_of.append(sid if stance[k] else -1)
    sliding = [bool(stance[k] and speed[k] > cfg.slip_speed) for k in range(n)]
    flag = [bool(stance[k] and state[k] >= 1) for k in range(n)]

    def runs(mask: list[bool]) -> list[tuple[int, int]]:
        out, k = [], 0
        while k < n:
            if mask[k]:
                j = k
                while j < n and mask[j]:
                    j += 1
                out.append((k, j))
                k = j
            else:
                k += 1
        return out

    events = [
        (i, j) for i, j in runs(sliding) if sum(dt[i:j]) >= cfg.slip_min_duration - TIME_TOLERANCE
    ]
    rows = []
    for e, (i, j) in enumerate(events):
        previous = events[e - 1] if e > 0 and stance_of[events[e - 1][0]] == stance_of[i] else None
        lo = previous[1] if previous else stance_of.index(stance_of[i])
        first = next((k for k in range(lo, i + 1) if flag[k]), None)
        rows.append(
            (
                t[i],
                sum(dt[i:j]),
                sum(speed[k] * dt[k] for k in range(i, j)),
                max(speed[i:j]),
                first is not None,
                None if first is None else t[i] - t[first],
            )
        )
    true_runs = 0
    for a, b in runs(flag):
        run_end = t[b - 1] + dt[b - 1]
        for i, j in events:
            if stance_of[i] != stance_of[a]:
                continue
            overlaps = i < b and j > a
            follows = i >= b and t[i] - run_end <= cfg.precision_window + TIME_TOLERANCE
            if overlaps or follows:
                true_runs += 1
                break
    flagged_time = sum(dt[k] for k in range(n) if flag[k])
    stance_time = sum(dt[k] for k in range(n) if stance[k])
    return {
        "events": rows,
        "flag_runs": len(runs(flag)),
        "true_flag_runs": true_runs,
        "utilization": flagged_time / stance_time,
    }


def random_log(n: int, seed: int) -> Log:
    """Alternating stances of random length, bursts of sliding and flags of random length."""
    rng = np.random.default_rng(seed)
    log = make_log(n, {}, seed=seed)
    for foot in FOOT_NAMES:
        stance = np.zeros(n, dtype=bool)
        k = int(rng.integers(0, 50))
        while k < n:
            length = int(rng.integers(200, 700))
            stance[k : k + length] = True
            k += length + int(rng.integers(1, 400))
        log[f"{foot}.stance"] = stance
        speed = log[f"{foot}.sliding_speed"]
        state = log[f"{foot}.state"]
        for _ in range(n // 150):
            k = int(rng.integers(0, n))
            speed[k : k + int(rng.integers(1, 40))] = rng.uniform(0.021, 0.5)
        for _ in range(n // 200):
            k = int(rng.integers(0, n))
            state[k : k + int(rng.integers(1, 150))] = rng.integers(1, 3)
    return log


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_vectorized_matches_tick_by_tick_reference(seed: int) -> None:
    log = random_log(6000, seed)
    cfg = MetricsConfig(precision_window=0.2)
    m = compute_metrics(log, cfg)
    for foot in FOOT_NAMES:
        ref = reference_foot(
            log["t"], log[f"{foot}.stance"], log[f"{foot}.sliding_speed"], log[f"{foot}.state"], cfg
        )
        got = [
            (
                e["start_s"],
                e["duration_s"],
                e["distance_m"],
                e["peak_speed_mps"],
                e["predicted"],
                e["lead_time_s"],
            )
            for e in m["events"]
            if e["foot"] == foot
        ]
        assert len(got) == len(ref["events"]) > 10, foot
        for g, r in zip(got, ref["events"], strict=True):
            assert g[4] == r[4] and (g[5] is None) == (r[5] is None), (foot, g, r)
            assert g[:4] == pytest.approx(r[:4], abs=1e-9), (foot, g, r)
            if r[5] is not None:
                assert g[5] == pytest.approx(r[5], abs=1e-9), (foot, g, r)
        assert m[foot]["flag_runs"] == ref["flag_runs"] > 10, foot
        assert m[foot]["true_flag_runs"] == ref["true_flag_runs"], foot
        assert m[foot]["controller_utilization"] == pytest.approx(ref["utilization"], abs=1e-12)
    check_json_ready(m)
