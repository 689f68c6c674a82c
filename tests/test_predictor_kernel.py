"""The compiled replay kernel against the per-sample Python predictor, bit for bit.

``predict_batch`` (``FootSlipPredictor.update_batch``, :mod:`slipwalk.estimation.predictor_kernel`)
must give the same bits as ``predict_batch_reference`` (``update`` sample by sample) in every
output array, and leave the predictor in the same state, over every configuration the
predictor supports: synthetic foot logs, seeded random signals with faults (NaN, inf, a normal
force below ``min_normal_force``, signed zeros), slips longer than the slip buffer, missing
optional signals, empty and one-sample inputs, replays split between the two paths, and
arbitrary floats (hypothesis, derandomized). Equality is of the bytes: ``np.array_equal`` on
the arrays viewed as bytes (NaN payloads and signed zeros included).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Mapping
from dataclasses import replace

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from slipwalk.estimation import predictor_kernel
from slipwalk.estimation.config import EstimatorConfig, FrictionPrior
from slipwalk.estimation.friction_estimator import AxisFrictionEstimator
from slipwalk.estimation.slip_predictor import (
    _MAX_SLIP_SAMPLES,
    FootSlipPredictor,
    PredictionLog,
    predict_batch,
    predict_batch_reference,
)
from slipwalk.estimation.synthetic import SyntheticFoot, simulate_foot

Signals = dict[str, npt.NDArray[np.float64]]

LOG_FIELDS = ("valid", "contact", "slip_detected", "state", "axis_state")
LOG_FIELDS += ("f_c", "f_s", "f_st", "f_suf")

_TORSION = {"axes": "norm", "torsion_radius": 0.04}
_CORNERS = {**_TORSION, "torsion_radius_model": "sole_corners"}
CONFIGS: dict[str, EstimatorConfig] = {
    "paper": EstimatorConfig(),
    "zero_static_prior": EstimatorConfig(
        force=FrictionPrior(coulomb=30.0, static=0.0, stribeck=2.0, margin=5.0)
    ),
    "norm": EstimatorConfig(axes="norm"),
    "coefficient": EstimatorConfig(domain="coefficient"),
    "norm_coefficient": EstimatorConfig(axes="norm", domain="coefficient"),
    "sole_force": EstimatorConfig(detector="sole_force"),
    "norm_sole_force": EstimatorConfig(axes="norm", detector="sole_force"),
    "bias": EstimatorConfig(accel_bias=(0.3, -0.1), accel_threshold=0.5),
    "detection_time": EstimatorConfig(detection_time=0.003),
    "norm_detection_time": EstimatorConfig(axes="norm", detection_time=0.004),
    "flag_hold": EstimatorConfig(flag_hold=0.02),
    "settle": EstimatorConfig(contact_settle_time=0.01),
    "recovery": EstimatorConfig(recovery_rate=20.0, recovery_delay=0.05),
    "recovery_no_delay": EstimatorConfig(axes="norm", recovery_rate=5.0, recovery_delay=0.0),
    "recovery_coefficient": EstimatorConfig(
        domain="coefficient", recovery_rate=0.05, recovery_delay=0.02
    ),
    "torsion_fixed": EstimatorConfig(**_TORSION),
    "torsion_sole_corners": EstimatorConfig(**_CORNERS),
    "torsion_corners_coefficient": EstimatorConfig(**_CORNERS, domain="coefficient"),
    "median": EstimatorConfig(slip_statistic="median"),
    "norm_median": EstimatorConfig(axes="norm", slip_statistic="median"),
    "quantile": EstimatorConfig(slip_statistic="quantile", slip_quantile=0.9),
    "quantile_low": EstimatorConfig(slip_statistic="quantile", slip_quantile=0.05),
    "quantile_top": EstimatorConfig(axes="norm", slip_statistic="quantile", slip_quantile=1.0),
    "static_reset": EstimatorConfig(static_reset_on_slip=True),
    "static_reset_median": EstimatorConfig(static_reset_on_slip=True, slip_statistic="median"),
    "min_normal_force": EstimatorConfig(min_normal_force=-5.0),
    "sticking_at_rest": EstimatorConfig(sticking_at_rest=True, detection_time=0.005),
    "merge": EstimatorConfig(slip_statistic="median", slip_merge_time=0.02),
    "merge_measures": EstimatorConfig(
        axes="norm", slip_statistic="median", slip_merge_time=0.02, slip_episode_measures=True
    ),
    "margin_share": EstimatorConfig(
        axes="norm",
        domain="coefficient",
        coefficient=FrictionPrior(
            coulomb=0.8, static=0.8, stribeck=0.0, margin=0.02, margin_share=0.05
        ),
        slip_statistic="median",
        recovery_rate=0.1,
        recovery_delay=0.03,
    ),
    "min_duration": EstimatorConfig(slip_statistic="median", slip_min_duration=0.003),
    "min_duration_merge": EstimatorConfig(
        axes="norm",
        slip_statistic="quantile",
        slip_quantile=0.75,
        slip_min_duration=0.004,
        slip_merge_time=0.01,
        slip_episode_measures=True,
        static_reset_on_slip=True,
    ),
    "merge_norm_static_reset": EstimatorConfig(
        axes="norm", slip_statistic="median", slip_merge_time=0.05, static_reset_on_slip=True
    ),
    "sticking_at_rest_norm_sole": EstimatorConfig(
        axes="norm", detector="sole_force", sticking_at_rest=True, detection_time=0.003
    ),
    "everything": EstimatorConfig(
        **_CORNERS,
        domain="coefficient",
        detector="sole_force",
        detection_time=0.002,
        flag_hold=0.01,
        contact_settle_time=0.005,
        recovery_rate=0.1,
        recovery_delay=0.03,
        slip_statistic="quantile",
        slip_quantile=0.75,
        static_reset_on_slip=True,
        sticking_at_rest=True,
        slip_merge_time=0.01,
    ),
}


# -- comparison --------------------------------------------------------------------------------


def _bytes(a: npt.ArrayLike) -> npt.NDArray[np.uint8]:
    return np.ascontiguousarray(a).reshape(-1).view(np.uint8)


def assert_bitwise_equal(a: npt.ArrayLike, b: npt.ArrayLike, what: str) -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, (what, a.dtype, b.dtype, a.shape, b.shape)
    assert np.array_equal(_bytes(a), _bytes(b)), (what, a, b)


def assert_same_log(fast: PredictionLog, slow: PredictionLog, what: str) -> None:
    assert fast.axis_names == slow.axis_names and fast.domain == slow.domain, what
    for field in LOG_FIELDS:
        assert_bitwise_equal(getattr(fast, field), getattr(slow, field), f"{what}: {field}")
    assert fast.invalid_count == slow.invalid_count, what


def predictor_state(p: FootSlipPredictor) -> dict[str, npt.NDArray[np.generic]]:
    """Every slot of the predictor and its estimators that changes with the samples."""
    state: dict[str, npt.NDArray[np.generic]] = {}
    for name in FootSlipPredictor.__slots__:
        value = getattr(p, name)
        if name in ("config", "_statistic"):
            continue
        if name == "axes":
            for i, est in enumerate(value):
                for slot in AxisFrictionEstimator.__slots__:
                    state[f"axes[{i}].{slot}"] = np.asarray(getattr(est, slot))
        elif name == "_slip_buffers":
            for i, values in enumerate(value):
                state[f"_slip_buffers[{i}]"] = np.asarray(values, dtype=np.float64)
        else:
            state[name] = np.asarray(value)
    return state


def assert_same_state(fast: FootSlipPredictor, slow: FootSlipPredictor, what: str) -> None:
    a, b = predictor_state(fast), predictor_state(slow)
    assert a.keys() == b.keys()
    for key in a:
        assert_bitwise_equal(a[key], b[key], f"{what}: state {key}")


def assert_kernel_matches_reference(cfg: EstimatorConfig, signals: Mapping, what: str) -> None:
    """Outputs and final state of update_batch and of update_batch_reference."""
    fast, slow = FootSlipPredictor(cfg), FootSlipPredictor(cfg)
    assert_same_log(fast.update_batch(signals), slow.update_batch_reference(signals), what)
    assert_same_state(fast, slow, what)


# -- signals -----------------------------------------------------------------------------------


def synthetic_signals(seed: int) -> Signals:
    """A synthetic foot log (stances, slips, swings), pulled along a seed-dependent direction,
    with a seeded torsion and torsion radius."""
    data = simulate_foot(SyntheticFoot(seed=seed, direction=0.4 * seed))
    sig: Signals = {c: np.asarray(data[c], dtype=np.float64) for c in _FORCES}
    rng = np.random.default_rng(1000 + seed)
    n = sig["fx"].shape[0]
    sig["mz"] = rng.normal(0.0, 4.0, n)
    sig["rho"] = rng.uniform(0.0, 0.12, n)
    return sig


_FORCES = ("fx", "fy", "fz", "ax", "ay", "ffx", "ffy")


def faulty_signals(seed: int, n: int = 3000) -> Signals:
    """Seeded random signals that visit every branch (contact on and off, slips, regimes of
    large and small forces), with faults: NaN, +-inf, a normal force below any
    ``min_normal_force``, NaN and infinite radii, and signed zeros."""
    rng = np.random.default_rng(seed)
    fz = np.where(rng.random(n) < 0.15, rng.uniform(-20, 25, n), rng.uniform(25, 600, n))
    regime = np.repeat(rng.uniform(0.2, 3.0, n // 50 + 1), 50)[:n]

    def bursts(scale: float) -> npt.NDArray[np.float64]:
        """Runs of 10 samples, 30 % of them firing a detector (long enough for
        detection_time), small noise elsewhere."""
        firing = np.repeat(rng.random(n // 10 + 1) < 0.3, 10)[:n]
        return rng.normal(0, 0.1 * scale, n) + firing * rng.normal(0, scale, n)

    sig: Signals = {
        "fx": rng.normal(0, 40, n) * regime,
        "fy": rng.normal(0, 25, n) * regime,
        "fz": fz,
        "ax": bursts(1.5),
        "ay": bursts(1.5),
        "mz": rng.normal(0, 5, n),
        "rho": rng.uniform(-0.02, 0.15, n),
    }
    sig["ffx"] = sig["fx"] - bursts(4.0)
    sig["ffy"] = sig["fy"] - bursts(4.0)
    for name, values in sig.items():
        for bad, share in ((math.nan, 0.01), (math.inf, 0.003), (-math.inf, 0.003)):
            values[rng.random(n) < share] = bad
        if name != "fz":
            values[rng.random(n) < 0.01] = 0.0
            values[rng.random(n) < 0.01] = -0.0
    sig["fz"][rng.random(n) < 0.01] = -400.0
    return sig


def long_slip_signals(seed: int, n_slip: int = 2 * _MAX_SLIP_SAMPLES + 300) -> Signals:
    """A stance that sticks under ~100 N, then slides for ``n_slip`` samples at a friction
    force of ~60 N (the accelerometer and the sole detector both fire: longer than the slip
    buffer), sticks again and lifts off."""
    rng = np.random.default_rng(seed)
    n_stick, n_after, n_swing = 200, 200, 50
    n = n_stick + n_slip + n_after + n_swing
    slide = slice(n_stick, n_stick + n_slip)
    ax = np.zeros(n)
    ax[slide] = 2.0 + rng.normal(0.0, 0.1, n_slip)
    fx = 100.0 + rng.normal(0.0, 2.0, n)
    fx[slide] = 60.0 + rng.normal(0.0, 3.0, n_slip) + 2.0 * ax[slide]  # F_f = F_t - m_f a
    fx[-n_swing:] = 0.0
    fz = 500.0 + rng.normal(0.0, 5.0, n)
    fz[-n_swing:] = -20.0
    return {
        "fx": fx,
        "fy": 0.3 * fx,
        "fz": fz,
        "ax": ax,
        "ay": 0.3 * ax,
        "ffx": fx - 2.0 * ax,
        "ffy": 0.3 * (fx - 2.0 * ax),
        "mz": rng.normal(0.0, 2.0, n),
        "rho": rng.uniform(0.0, 0.1, n),
    }


# -- the kernel against the reference ----------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("name", list(CONFIGS))
def test_synthetic_foot_logs_bit_identical(name: str, seed: int) -> None:
    assert_kernel_matches_reference(CONFIGS[name], synthetic_signals(seed), f"{name}, seed {seed}")


@pytest.mark.parametrize("seed", [3, 4])
@pytest.mark.parametrize("name", list(CONFIGS))
def test_faulty_signals_bit_identical(name: str, seed: int) -> None:
    cfg = CONFIGS[name]
    sig = faulty_signals(seed)
    assert_kernel_matches_reference(cfg, sig, f"{name}, seed {seed}")
    # The comparison proves something only if every branch was taken.
    log = predict_batch(cfg, sig)
    assert log.invalid_count > 0 and log.valid.any(), name
    assert log.contact.any() and (~log.contact).any() and log.slip_detected.any(), name


@pytest.mark.parametrize(
    "name", ["median", "norm_median", "quantile", "quantile_top", "static_reset_median"]
)
@pytest.mark.parametrize("detector", ["accelerometer", "sole_force"])
@pytest.mark.parametrize("domain", ["force", "coefficient"])
def test_slips_longer_than_the_buffer_bit_identical(name: str, detector: str, domain: str) -> None:
    cfg = replace(CONFIGS[name], detector=detector, domain=domain)
    sig = long_slip_signals(7)
    assert_kernel_matches_reference(cfg, sig, f"{name}, {detector}, {domain}")
    # The buffer filled: Step 5 ran in the middle of the slide, at its capacity.
    slow = predict_batch_reference(cfg, sig)
    assert slow.slip_detected[200 : 200 + 2 * _MAX_SLIP_SAMPLES].all()
    flush = 200 + _MAX_SLIP_SAMPLES - 1
    assert slow.f_c[flush, 0] < slow.f_c[flush - 1, 0], name


@pytest.mark.parametrize("name", list(CONFIGS))
def test_missing_optional_signals(name: str) -> None:
    """Without ffx, ffy (the sole_force detector: every sample invalid), mz (0) or rho
    (torsion_radius), or with only the forces."""
    sig = {k: v[:3000] for k, v in synthetic_signals(5).items()}
    for dropped in (("ffx", "ffy"), ("mz",), ("rho",), ("mz", "rho"), ("ax", "ay", "ffx", "ffy")):
        partial = {k: v for k, v in sig.items() if k not in dropped}
        assert_kernel_matches_reference(CONFIGS[name], partial, f"{name} without {dropped}")


@pytest.mark.parametrize("name", ["paper", "norm", "everything"])
def test_empty_and_one_sample_inputs(name: str) -> None:
    cfg = CONFIGS[name]
    empty = {k: np.empty(0) for k in ("fx", "fy", "fz", "ax", "ay")}
    assert_kernel_matches_reference(cfg, empty, "empty")
    log = predict_batch(cfg, empty)
    assert log.state.shape == (0,) and log.f_c.shape == (0, len(log.axis_names))
    for fz in (500.0, 10.0, math.nan, -1000.0):  # contact, no contact, invalid, invalid
        one = {"fx": [30.0], "fy": [-5.0], "fz": [fz], "ax": [2.0], "ay": [0.0]}
        one |= {"ffx": [25.0], "ffy": [-5.0], "mz": [1.0], "rho": [0.05]}
        assert_kernel_matches_reference(cfg, one, f"one sample, fz {fz}")


@pytest.mark.parametrize("name", ["paper", "median", "everything", "recovery_no_delay"])
@pytest.mark.parametrize("split", [0, 1, 350, 699, 700, 1000, 1200])
def test_replay_split_between_the_kernel_and_update(name: str, split: int) -> None:
    """The kernel takes the predictor's state and leaves it as update would: a replay that
    switches between the two paths at any sample (here in the middle of a buffered slip)
    is the per-sample replay."""
    cfg = CONFIGS[name]
    sig = long_slip_signals(11, n_slip=_MAX_SLIP_SAMPLES + 250)
    head = {k: v[:split] for k, v in sig.items()}
    tail = {k: v[split:] for k, v in sig.items()}
    slow = FootSlipPredictor(cfg)
    whole = slow.update_batch_reference(sig)
    for first, second in (("kernel", "update"), ("update", "kernel")):
        p = FootSlipPredictor(cfg)
        logs = [
            p.update_batch(part) if path == "kernel" else p.update_batch_reference(part)
            for part, path in ((head, first), (tail, second))
        ]
        for field in LOG_FIELDS:
            joined = np.concatenate([getattr(log, field) for log in logs])
            assert_bitwise_equal(joined, getattr(whole, field), f"{first}, {second}: {field}")
        assert_same_state(p, slow, f"{first} then {second} at {split}")


def test_array_layouts_and_types_share_one_compiled_kernel() -> None:
    """Lists, integers, strided views and read-only arrays: the reference's numbers, and one
    compiled signature for all of them."""
    sig = synthetic_signals(6)
    cfg = CONFIGS["everything"]
    expected = predict_batch_reference(cfg, {k: v[::2] for k, v in sig.items()})
    read_only = {k: v[::2].copy() for k, v in sig.items()}
    for v in read_only.values():
        v.flags.writeable = False
    for variant in (
        {k: v[::2] for k, v in sig.items()},
        {k: v[::2].tolist() for k, v in sig.items()},
        read_only,
    ):
        assert_same_log(predict_batch(cfg, variant), expected, "layout")
    ints = {k: np.round(v).astype(np.int64) for k, v in sig.items()}
    assert_same_log(predict_batch(cfg, ints), predict_batch_reference(cfg, ints), "integers")
    assert len(predictor_kernel._advance.signatures) == 1


def test_bad_signals_raise_in_both_paths() -> None:
    cfg = EstimatorConfig()
    for replay in (predict_batch, predict_batch_reference):
        with pytest.raises(ValueError, match="no signals"):
            replay(cfg, {})
        with pytest.raises(ValueError, match="'fy' must be 1-D and as long"):
            replay(cfg, {"fx": [1.0, 2.0], "fy": [1.0]})
        with pytest.raises(ValueError, match="'fx' must be 1-D"):
            replay(cfg, {"fx": [[1.0]]})


_EDGE_FLOATS = st.sampled_from([0.0, -0.0, 29.999, 30.0, 1e-300, 1e200, -1e200, 5e-324, -300.0])
_SAMPLE = st.one_of(
    st.floats(-700.0, 700.0),
    st.floats(allow_nan=True, allow_infinity=True),
    _EDGE_FLOATS,
)


@settings(derandomize=True, max_examples=200, deadline=None)
@given(
    name=st.sampled_from(sorted(CONFIGS)),
    columns=st.integers(0, 40).flatmap(
        lambda n: st.lists(st.lists(_SAMPLE, min_size=n, max_size=n), min_size=9, max_size=9)
    ),
)
def test_arbitrary_floats_bit_identical(name: str, columns: list[list[float]]) -> None:
    """Any floats, extremes included (overflow to inf, subnormals, signed zeros, NaN)."""
    names = ("fx", "fy", "fz", "ax", "ay", "ffx", "ffy", "mz", "rho")
    sig = dict(zip(names, (np.array(c, dtype=np.float64) for c in columns), strict=True))
    assert_kernel_matches_reference(CONFIGS[name], sig, name)


# -- compilation and import --------------------------------------------------------------------


def _run_python(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-W", "error", "-c", code],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, **env},
        timeout=600,
    )


def test_importing_the_predictor_does_not_import_numba() -> None:
    """The walking stack imports the predictor; numba comes with the first replay."""
    r = _run_python(
        "import sys; import slipwalk.estimation.slip_predictor; "
        "assert 'numba' not in sys.modules, 'numba imported'"
    )
    assert r.returncode == 0, r.stderr


_UNCACHED = """
import logging
from slipwalk.estimation.config import EstimatorConfig
from slipwalk.estimation.slip_predictor import FootSlipPredictor, predict_batch_reference

messages = []
handler = logging.Handler()
handler.emit = lambda record: messages.append(record.getMessage())
logger = logging.getLogger("slipwalk.estimation.predictor_kernel")
logger.addHandler(handler)
logger.setLevel(logging.INFO)
cfg = EstimatorConfig(slip_statistic="median")
sig = {"fx": [1.0, 50.0, 20.0], "fy": [0.0, 3.0, 1.0], "fz": [400.0, 400.0, 1.0],
       "ax": [0.0, 2.0, 0.0], "ay": [0.0, 0.0, 0.0]}
fast, slow = FootSlipPredictor(cfg).update_batch(sig), predict_batch_reference(cfg, sig)
assert (fast.f_c == slow.f_c).all() and (fast.state == slow.state).all()
assert any("compiled in memory" in m for m in messages), messages
"""

_SHORT_LOG = """
import sys
import numpy as np
from slipwalk.estimation.config import EstimatorConfig
from slipwalk.estimation.slip_predictor import (
    KERNEL_MIN_SAMPLES, predict_batch, predict_batch_reference,
)
from slipwalk.estimation.synthetic import SyntheticFoot, simulate_foot

data = simulate_foot(SyntheticFoot(seed=4))
sig = {c: np.asarray(data[c])[: KERNEL_MIN_SAMPLES - 1] for c in ("fx", "fy", "fz", "ax", "ay")}
short = predict_batch(EstimatorConfig(), sig)
assert "numba" not in sys.modules, "a short log loaded the kernel"
slow = predict_batch_reference(EstimatorConfig(), sig)
assert (short.f_c == slow.f_c).all() and (short.state == slow.state).all()
"""


def test_a_short_log_replays_without_starting_numba() -> None:
    """Below KERNEL_MIN_SAMPLES, with the kernel not loaded yet, predict_batch takes the
    Python loop (numba's start-up would cost more than the replay): the same bits."""
    r = _run_python(_SHORT_LOG)
    assert r.returncode == 0, r.stderr


def test_without_a_writable_cache_the_kernel_compiles_in_memory_quietly() -> None:
    """No cache directory numba can use (here: its only locator is IPython's, which finds
    none): the kernel compiles in memory, says so in the log at INFO, and nothing reaches
    stderr or stdout (warnings are errors in the child)."""
    r = _run_python(_UNCACHED, NUMBA_CACHE_LOCATOR_CLASSES="IPythonCacheLocator")
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""
