"""The friction estimator and slip predictor (paper, Eqs. 3-5 and 51-62).

* A slow, line-by-line transcription of section 5.2 (Steps 1-7) is compared sample by sample
  with the fast implementation on seeded random signals.
* Known answers: a synthetic foot under a generating friction law (static peak mu_s F_N,
  Coulomb level mu_c F_N, Stribeck decay, sensor noise) against the estimates.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from slipwalk.core.errors import FieldError
from slipwalk.estimation.config import EstimatorConfig, FrictionPrior
from slipwalk.estimation.friction_estimator import AxisFrictionEstimator, SlipState, classify
from slipwalk.estimation.slip_predictor import FootSlipPredictor, predict_batch
from slipwalk.estimation.synthetic import SyntheticFoot, simulate_foot

NO, TENDS, SLIP = (int(s) for s in SlipState)


# ---------------------------------------------------------------------------------------------
# Slow reference: the paper's steps written out literally, one sample, one axis.
# ---------------------------------------------------------------------------------------------


def reference_axis(samples, prior: FrictionPrior):
    """Steps 1-7 of section 5.2 for one axis.

    ``samples`` yields (in_contact, slipping, F_t, F_f) per sample k; returns per sample the
    state of Eq. 51 (with section 6.2's rule) and (F_c, F_s, F_st, F_suf) after the update.
    """
    # Step 1
    Fc_prev = prior.coulomb
    Fs_prev = prior.static
    Fst_prev = prior.stribeck
    Fms = prior.margin
    Fsuf_prev = max(Fc_prev - Fms, 0.0)
    out = []
    for in_contact, slipping, F_t, F_f_measured in samples:
        # Step 2
        if not in_contact:
            Fc, Fs, Fst, Fsuf = Fc_prev, Fs_prev, Fst_prev, Fsuf_prev  # Eq. 52
            state = NO
        else:
            # Eq. 51 and section 6.2 with the thresholds of k-1
            if slipping:  # noqa: SIM114 - written as the paper states it
                state = SLIP
            elif abs(F_t) >= Fc_prev:
                state = SLIP
            elif Fsuf_prev < abs(F_t) < Fc_prev:
                state = TENDS
            else:
                state = NO
            # Step 3
            if not slipping:
                # Step 4
                F_f = F_t  # Eq. 53
                Fs = max(abs(F_f), abs(Fs_prev))  # Eq. 54
                Fc = min(Fs, Fc_prev)  # Eq. 55
                if abs(F_f) > Fc + Fst_prev:
                    Fc = abs(abs(F_f) - Fst_prev)  # Eq. 56
                Fst = Fst_prev
                Fsuf = Fc - Fms  # Eq. 57
                if Fsuf < 0:
                    Fsuf = 0.0
            else:
                # Step 5
                F_f = F_f_measured
                Fc = min(abs(F_f), abs(Fc_prev))  # Eq. 58
                Fs = Fs_prev  # Eq. 59
                Fst = Fs_prev - Fc  # Eq. 60
                if Fst < 0:
                    Fst = 0.0
                Fsuf = Fc - Fms  # Eq. 61
                if Fsuf < 0:
                    Fsuf = 0.0
        out.append((state, Fc, Fs, Fst, Fsuf))
        # Step 6 (Eq. 62), then Step 7: next sample
        Fc_prev, Fs_prev, Fst_prev, Fsuf_prev = Fc, Fs, Fst, Fsuf
    return out


def reference_foot(cfg: EstimatorConfig, sig):
    """The reference per axis, with the detector of section 4.1 (Eqs. 4-5) or 4.2 (Eq. 3)."""
    n = len(sig["fx"])
    in_contact = [sig["fz"][k] >= cfg.contact_threshold for k in range(n)]
    per_axis = []
    if cfg.axes == "xy":
        axes = [("fx", "ax", "ffx", cfg.accel_bias[0]), ("fy", "ay", "ffy", cfg.accel_bias[1])]
        for fk, ak, ffk, bias in axes:
            rows = []
            for k in range(n):
                a = sig[ak][k] - bias
                if cfg.detector == "accelerometer":
                    slipping = abs(a) >= cfg.accel_threshold
                    F_f = sig[fk][k] - cfg.foot_mass * a  # Eq. 5
                else:
                    F_f = sig[ffk][k]
                    slipping = abs(sig[fk][k] - F_f) >= cfg.sole_force_threshold  # Eq. 3
                scale = 1.0 / sig["fz"][k] if cfg.domain == "coefficient" else 1.0
                rows.append((in_contact[k], slipping, sig[fk][k] * scale, F_f * scale))
            per_axis.append(reference_axis(rows, cfg.prior))
    else:
        rows = []
        for k in range(n):
            ax = sig["ax"][k] - cfg.accel_bias[0]
            ay = sig["ay"][k] - cfg.accel_bias[1]
            fx, fy = sig["fx"][k], sig["fy"][k]
            if cfg.detector == "accelerometer":
                slipping = math.hypot(ax, ay) >= cfg.accel_threshold
                ffx, ffy = fx - cfg.foot_mass * ax, fy - cfg.foot_mass * ay
            else:
                ffx, ffy = sig["ffx"][k], sig["ffy"][k]
                slipping = math.hypot(fx - ffx, fy - ffy) >= cfg.sole_force_threshold
            scale = 1.0 / sig["fz"][k] if cfg.domain == "coefficient" else 1.0
            rows.append(
                (in_contact[k], slipping, math.hypot(fx, fy) * scale, math.hypot(ffx, ffy) * scale)
            )
        per_axis.append(reference_axis(rows, cfg.prior))
    return per_axis


def random_signals(seed: int, n: int = 3000):
    """Seeded signals that visit every branch: contact on/off, slips, large and small forces."""
    rng = np.random.default_rng(seed)
    fz = np.where(rng.random(n) < 0.15, rng.uniform(-20, 25, n), rng.uniform(25, 600, n))
    # Piecewise-constant regimes so that maxima and minima persist for a while.
    regime = np.repeat(rng.uniform(0.2, 3.0, n // 50 + 1), 50)[:n]
    sig = {
        "fx": rng.normal(0, 40, n) * regime,
        "fy": rng.normal(0, 25, n) * regime,
        "fz": fz,
        "ax": rng.normal(0, 0.8, n) * (rng.random(n) < 0.3),
        "ay": rng.normal(0, 0.8, n) * (rng.random(n) < 0.3),
    }
    sig["ffx"] = sig["fx"] - rng.normal(0, 3, n) * (rng.random(n) < 0.2)
    sig["ffy"] = sig["fy"] - rng.normal(0, 3, n) * (rng.random(n) < 0.2)
    return sig


CONFIGS = {
    "paper": EstimatorConfig(),
    "paper_zero_prior": EstimatorConfig(
        force=FrictionPrior(coulomb=30.0, static=0.0, stribeck=0.0, margin=5.0)
    ),
    "norm": EstimatorConfig(axes="norm"),
    "coefficient": EstimatorConfig(domain="coefficient"),
    "norm_coefficient": EstimatorConfig(axes="norm", domain="coefficient"),
    "sole_force": EstimatorConfig(detector="sole_force"),
    "norm_sole_bias": EstimatorConfig(axes="norm", detector="sole_force", accel_bias=(0.1, -0.2)),
    "bias": EstimatorConfig(accel_bias=(0.3, -0.1), accel_threshold=0.5),
}


@pytest.mark.parametrize("name", list(CONFIGS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_matches_line_by_line_reference(name: str, seed: int) -> None:
    cfg = CONFIGS[name]
    sig = random_signals(seed)
    fast = predict_batch(cfg, sig)
    ref = reference_foot(cfg, sig)
    # Every branch must have been visited, or the comparison proves little.
    assert fast.slip_detected.any() and (~fast.contact).any()
    assert {NO, TENDS, SLIP} <= set(fast.state.tolist())
    for i, rows in enumerate(ref):
        r = np.array(rows)
        np.testing.assert_array_equal(fast.axis_state[:, i], r[:, 0].astype(int), err_msg=name)
        # The same equations; only the rounding of the magnitude (sqrt vs hypot) differs.
        for j, q in enumerate(("F_c", "F_s", "F_st", "F_suf")):
            est = (fast.f_c, fast.f_s, fast.f_st, fast.f_suf)[j][:, i]
            np.testing.assert_allclose(est, r[:, j + 1], rtol=1e-12, atol=1e-12, err_msg=q)
    np.testing.assert_array_equal(fast.state, np.max(fast.axis_state, axis=1))


def test_batch_equals_per_sample_update() -> None:
    cfg = EstimatorConfig(axes="norm", domain="coefficient")
    sig = random_signals(7, n=500)
    batch = predict_batch(cfg, sig)
    p = FootSlipPredictor(cfg)
    for k in range(500):
        s = p.update(sig["fx"][k], sig["fy"][k], sig["fz"][k], sig["ax"][k], sig["ay"][k])
        assert s == batch.state[k]
        assert p.axes[0].f_c == batch.f_c[k, 0]


# ---------------------------------------------------------------------------------------------
# Known answers on a synthetic foot
# ---------------------------------------------------------------------------------------------


def _stance_ids(labels: list[str]) -> np.ndarray:
    ids = np.zeros(len(labels), dtype=int)
    current = -1
    previous = "swing"
    for k, lab in enumerate(labels):
        if lab != "swing" and previous == "swing":
            current += 1
        ids[k] = current if lab != "swing" else -1
        previous = lab
    return ids


def test_force_domain_converges_to_generating_friction() -> None:
    """Constant load: F_s -> mu_s F_N, F_c -> mu_c F_N, F_st -> their difference.

    Tolerances: the readings carry 1 N of noise on the force and 0.05 m/s^2 on the 2 kg
    foot's accelerometer, so F_f = F_t - m_f a has sigma ~ 1.005 N. F_s is a maximum and F_c a
    minimum over a few hundred samples: each is biased by up to ~4 sigma. F_s also rises by
    the force ramp during the few milliseconds between break-away and detection: the ankle
    spring (2e4 N/m) and a 2 kg foot reach Tr within ~3 ms, at < 1.5 N/ms.
    """
    spec = SyntheticFoot(seed=3)
    data = simulate_foot(spec)
    cfg = EstimatorConfig()
    log = predict_batch(cfg, data)
    load = spec.normal_loads[0]
    fs_true, fc_true = spec.mu_static * load, spec.mu_coulomb * load
    sigma = math.hypot(spec.force_noise, spec.foot_mass * spec.accel_noise)
    f_c, f_s, f_st = log.f_c[-1, 0], log.f_s[-1, 0], log.f_st[-1, 0]
    assert fc_true - 5 * sigma <= f_c <= fc_true + 0.5, (f_c, fc_true)
    assert fs_true - 0.5 <= f_s <= fs_true + 5 * sigma + 5.0, (f_s, fs_true)
    assert abs(f_st - (fs_true - fc_true)) <= 10 * sigma + 5.0, (f_st, fs_true - fc_true)
    # Before the first slip, F_c is a lower bound of the true Coulomb level (never above
    # the static limit) and rises with the largest force carried.
    labels = np.array(data["label"])
    first_slip = int(np.argmax(labels == "slipping"))
    assert np.all(log.f_c[:first_slip, 0] <= fs_true + 5 * sigma)


def test_estimates_hold_during_swing() -> None:
    """Eq. 52: out of contact nothing changes, however large the swing acceleration."""
    data = simulate_foot(SyntheticFoot(seed=4, swing_accel=25.0))
    log = predict_batch(EstimatorConfig(), data)
    labels = np.array(data["label"])
    swing = ~log.contact  # swing, and the lightly loaded ends of each stance
    assert swing[labels == "swing"].all()
    idx = np.flatnonzero(swing[1:] & swing[:-1]) + 1
    for est in (log.f_c, log.f_s, log.f_st, log.f_suf):
        np.testing.assert_array_equal(est[idx], est[idx - 1])
    assert not log.slip_detected[swing].any()
    assert np.all(log.state[swing] == NO)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_sufficient_and_stribeck_never_negative(name: str) -> None:
    """Eqs. 57, 60, 61 clamp at zero, and F_suf + F_ms = F_c whenever F_c >= F_ms."""
    cfg = CONFIGS[name]
    log = predict_batch(cfg, random_signals(11))
    assert np.all(log.f_suf >= 0.0) and np.all(log.f_st >= 0.0)
    margin = cfg.prior.margin
    above = log.f_c >= margin
    np.testing.assert_allclose(log.f_suf[above] + margin, log.f_c[above], rtol=0, atol=1e-12)
    assert np.all(log.f_suf[~above] == 0.0)


def test_three_bands_of_eq51() -> None:
    """With F_c(k-1) = 100 and F_ms = 10: no_slip up to 90, tends_to_slip in (90, 100),
    slipping from 100 (section 6.2) or whenever the detector fires."""
    assert classify(50.0, 100.0, 90.0, False) == NO
    assert classify(90.0, 100.0, 90.0, False) == NO
    assert classify(90.5, 100.0, 90.0, False) == TENDS
    assert classify(99.9, 100.0, 90.0, False) == TENDS
    assert classify(100.0, 100.0, 90.0, False) == SLIP
    assert classify(10.0, 100.0, 90.0, True) == SLIP

    # Through the predictor: the thresholds of sample k-1 classify sample k.
    prior = FrictionPrior(coulomb=100.0, static=100.0, stribeck=0.0, margin=10.0)
    p = FootSlipPredictor(EstimatorConfig(axes="norm", force=prior))
    assert p.update(50.0, 0.0, 500.0, 0.0, 0.0) == NO
    assert p.update(95.0, 0.0, 500.0, 0.0, 0.0) == TENDS
    # 120 N sticking: classified against F_c(k-1) = 100, then Eq. 56 raises F_c to 120.
    assert p.update(120.0, 0.0, 500.0, 0.0, 0.0) == SLIP
    assert p.axes[0].f_c == 120.0
    assert p.update(115.0, 0.0, 500.0, 0.0, 0.0) == TENDS
    # A detected slip (|a| >= Tr) is slipping whatever the force, and Eq. 58 lowers F_c to
    # the friction force F_t - m_f a.
    a = 2.0
    assert p.update(60.0, 0.0, 500.0, a, 0.0) == SLIP
    assert p.axes[0].f_c == pytest.approx(60.0 - 2.0 * a)
    assert p.axes[0].f_st == pytest.approx(120.0 - (60.0 - 2.0 * a))  # Eq. 60


def test_coefficient_domain_recovers_mu_under_varying_load() -> None:
    """Loads from 200 N to 1000 N (a factor of 5): the coefficient estimates recover mu_s and
    mu_c, while the force-domain F_c is dragged to the lightest slipping stance.

    Tolerance: the force noise (1 N) divided by the lightest load (200 N) is 0.005 per
    sample; a maximum/minimum over many samples shifts by ~4 of those, plus the ramp during
    detection (as in the force test, scaled by the load): 0.03 on mu_s, 0.02 on mu_c.
    """
    loads = (1000.0, 200.0, 600.0, 400.0, 1000.0, 300.0, 800.0, 200.0, 500.0, 1000.0)
    ratios = (0.7, 0.8, 1.2, 0.9, 1.15, 1.2, 0.95, 1.3, 1.2, 1.1)
    spec = SyntheticFoot(normal_loads=loads, peak_ratios=ratios, seed=5)
    data = simulate_foot(spec)
    log = predict_batch(EstimatorConfig(domain="coefficient", axes="norm"), data)
    mu_c, mu_s = log.f_c[-1, 0], log.f_s[-1, 0]
    assert abs(mu_c - spec.mu_coulomb) <= 0.02, mu_c
    assert abs(mu_s - spec.mu_static) <= 0.03, mu_s
    force = predict_batch(EstimatorConfig(axes="norm"), data)
    # In newtons the estimate is that of the lightest stance that slipped (200 N).
    assert force.f_c[-1, 0] < spec.mu_coulomb * 300.0


def test_norm_axes_see_a_diagonal_push_as_one_cone() -> None:
    """A push at 45 degrees: the norm estimator recovers mu_s F_N on the magnitude; each
    paper axis sees only cos(45) of it."""
    spec = SyntheticFoot(direction=math.pi / 4, seed=6)
    data = simulate_foot(spec)
    norm = predict_batch(EstimatorConfig(axes="norm"), data)
    xy = predict_batch(EstimatorConfig(), data)
    fs_true = spec.mu_static * spec.normal_loads[0]
    assert abs(norm.f_s[-1, 0] - fs_true) <= 10.0
    for i in range(2):
        assert abs(xy.f_s[-1, i] - fs_true / math.sqrt(2)) <= 10.0


def test_sole_force_detector_sees_the_slips() -> None:
    """Section 4.2: with the sole's friction force measured, every true slip of more than a
    few samples is detected. With 1 N of noise on each force, F_t - F_f has sigma sqrt(2) N
    while sticking, so a 5 N threshold (3.5 sigma) fires on ~0.05 % of the sticking samples;
    the foot's own inertia (2 kg times its small accelerations) adds a little more. We bound
    false detections at 1 % of the sticking samples."""
    data = simulate_foot(SyntheticFoot(seed=8))
    cfg = EstimatorConfig(axes="norm", detector="sole_force", sole_force_threshold=5.0)
    log = predict_batch(cfg, data)
    labels = np.array(data["label"])
    ids = _stance_ids(list(labels))
    for stance in set(ids[labels == "slipping"]):
        slipped = (ids == stance) & (labels == "slipping")
        if slipped.sum() >= 5:
            assert log.slip_detected[slipped].any(), f"stance {stance} slip not detected"
    sticking = labels == "no_slip"
    assert log.slip_detected[sticking].mean() <= 0.01


# ---------------------------------------------------------------------------------------------
# Bad samples
# ---------------------------------------------------------------------------------------------


def test_invalid_samples_are_held_and_counted() -> None:
    cfg = EstimatorConfig(axes="norm")
    p = FootSlipPredictor(cfg)
    p.update(50.0, 0.0, 500.0, 0.0, 0.0)
    before = (p.axes[0].f_c, p.axes[0].f_s, p.state)
    bad_samples = [
        (math.nan, 0.0, 500.0, 0.0, 0.0),
        (10.0, math.inf, 500.0, 0.0, 0.0),
        (10.0, 0.0, -1000.0, 0.0, 0.0),  # a normal force no foot weight explains
        (10.0, 0.0, 500.0, None, 0.0),  # a missing field
        (10.0, 0.0, 500.0, 0.0, "x"),
    ]
    for sample in bad_samples:
        p.update(*sample)  # type: ignore[arg-type]
        assert not p.valid
    assert p.invalid_count == len(bad_samples)
    assert (p.axes[0].f_c, p.axes[0].f_s, p.state) == before
    p.update(60.0, 0.0, 500.0, 0.0, 0.0)
    assert p.valid and p.axes[0].f_s == 60.0


def test_batch_outputs_never_nan() -> None:
    sig = random_signals(9, n=1000)
    rng = np.random.default_rng(9)
    for key in ("fx", "fz", "ax"):
        sig[key][rng.integers(0, 1000, 30)] = np.nan
    log = predict_batch(EstimatorConfig(domain="coefficient"), sig)
    assert log.invalid_count >= 30
    for arr in (log.f_c, log.f_s, log.f_st, log.f_suf):
        assert np.all(np.isfinite(arr))


def test_axis_estimator_reset() -> None:
    prior = FrictionPrior()
    est = AxisFrictionEstimator(prior)
    est.update_sticking(80.0)
    est.update_slipping(30.0)
    est.reset(prior)
    assert (est.f_c, est.f_s, est.f_st) == (prior.coulomb, prior.static, prior.stribeck)


def test_recovery_extension_raises_fc_back_to_the_prior() -> None:
    """recovery_rate (not in the paper): after a slip, F_c rises at the configured rate once
    recovery_delay has passed without a slip, up to the prior, and F_st and F_suf follow."""
    prior = FrictionPrior(coulomb=0.8, static=0.8, stribeck=0.0, margin=0.05)
    cfg = EstimatorConfig(
        axes="norm",
        domain="coefficient",
        coefficient=prior,
        recovery_rate=0.5,
        recovery_delay=0.1,
        sample_period=0.001,
    )
    p = FootSlipPredictor(cfg)
    # A slip on a mu = 0.1 floor: F_f / F_N = 0.1 while the accelerometer fires.
    p.update(50.0 + 2.0 * 2.0, 0.0, 500.0, 2.0, 0.0)
    assert p.axes[0].f_c == pytest.approx(0.1)
    for _ in range(100):  # the delay: nothing moves
        p.update(10.0, 0.0, 500.0, 0.0, 0.0)
    assert p.axes[0].f_c == pytest.approx(0.1)
    for _ in range(200):  # 0.2 s at 0.5 /s: +0.1
        p.update(10.0, 0.0, 500.0, 0.0, 0.0)
    est = p.axes[0]
    assert est.f_c == pytest.approx(0.2, abs=1e-9)
    assert est.f_suf == pytest.approx(0.15, abs=1e-9)
    assert est.f_st == pytest.approx(0.8 - 0.2, abs=1e-9)
    for _ in range(5000):
        p.update(10.0, 0.0, 500.0, 0.0, 0.0)
    assert p.axes[0].f_c == 0.8  # capped at the prior


def test_settle_and_persistence_extensions_reject_touchdown_transients() -> None:
    """contact_settle_time ignores the first samples of a touch-down (an impact skid);
    detection_time rejects a detector burst shorter than itself (the jolt of the other
    foot's touch-down); a real, sustained slip is still detected and lowers F_c."""
    prior = FrictionPrior(coulomb=0.8, static=0.8, stribeck=0.0, margin=0.05)
    cfg = EstimatorConfig(
        axes="norm",
        domain="coefficient",
        coefficient=prior,
        contact_settle_time=0.02,
        detection_time=0.005,
        sample_period=0.001,
    )
    p = FootSlipPredictor(cfg)
    # Touch-down: 10 ms of impact (60 m/s^2, a low ratio) while the load builds up.
    for _ in range(10):
        p.update(20.0, 0.0, 300.0, 60.0, 0.0)
        assert not p.contact and not p.slip_detected
    for _ in range(15):
        p.update(20.0, 0.0, 500.0, 0.0, 0.0)
    assert p.contact and p.axes[0].f_c == 0.8
    # A 3 ms jolt (shorter than detection_time) does not count as a slip.
    for _ in range(3):
        p.update(20.0, 0.0, 500.0, 20.0, 0.0)
        assert not p.slip_detected
    p.update(20.0, 0.0, 500.0, 0.0, 0.0)
    assert p.axes[0].f_c == 0.8
    # A sustained slip on mu = 0.1: detected from its 5th sample on, F_c -> 0.1.
    for k in range(30):
        p.update(50.0 + 2.0 * 3.0, 0.0, 500.0, 3.0, 0.0)
        assert p.slip_detected == (k >= 4)
    assert p.axes[0].f_c == pytest.approx(0.1)
    # With the paper's settings, the touch-down impact alone had collapsed F_c.
    paper = FootSlipPredictor(replace(cfg, contact_settle_time=0.0, detection_time=0.0))
    paper.update(20.0, 0.0, 300.0, 60.0, 0.0)
    # |F_t - m_f a| / F_N = |20 - 2 * 60| / 300
    assert paper.slip_detected and paper.axes[0].f_c == pytest.approx(100.0 / 300.0)


def test_median_slip_statistic_resists_static_samples_inside_a_slip() -> None:
    """A detected slip whose samples are mostly the kinetic friction (0.08 F_N) with a few
    static ones (a rocking foot, 0.01 F_N): the paper's minimum (Eq. 58) takes 0.01; the
    median extension takes 0.08, once, when the slip ends."""
    prior = FrictionPrior(coulomb=0.8, static=0.8, stribeck=0.0, margin=0.05)
    base = EstimatorConfig(axes="norm", domain="coefficient", coefficient=prior)
    ratios = [0.08] * 40 + [0.01] * 5 + [0.08] * 40
    results = {}
    for statistic in ("min", "median"):
        p = FootSlipPredictor(replace(base, slip_statistic=statistic))
        a = 2.0  # m/s^2: the detector fires (Tr = 0.9)
        for r in ratios:
            # F_t chosen so that F_f = F_t - m_f a = r F_N, with m_f = 2 kg and F_N = 1000 N.
            p.update(r * 1000.0 + 2.0 * a, 0.0, 1000.0, a, 0.0)
        if statistic == "median":
            assert p.axes[0].f_c == 0.8  # nothing applied while the slip lasts
        p.update(10.0, 0.0, 1000.0, 0.0, 0.0)  # the slip ends
        results[statistic] = p.axes[0].f_c
    assert results["min"] == pytest.approx(0.01)
    assert results["median"] == pytest.approx(0.08)


def test_static_reset_lets_eq56_raise_fc_on_a_better_floor() -> None:
    """With the prior F_s = 0.8 held for ever (Eq. 59), a slip at 0.08 leaves F_st = 0.72 and
    Eq. 56 cannot raise F_c until the foot carries 0.8. With static_reset_on_slip, F_s
    restarts from the stance's break-away (0.09): on a better floor, a foot sticking under
    0.15 raises F_c to 0.15 - F_st at once."""
    prior = FrictionPrior(coulomb=0.8, static=0.8, stribeck=0.0, margin=0.02)
    base = EstimatorConfig(axes="norm", domain="coefficient", coefficient=prior)
    out = {}
    for reset in (False, True):
        p = FootSlipPredictor(replace(base, static_reset_on_slip=reset))
        for r in np.linspace(0.0, 0.09, 50):  # loading up to break-away, sticking
            p.update(r * 1000.0, 0.0, 1000.0, 0.0, 0.0)
        for _ in range(20):  # slipping at 0.08
            p.update(0.08 * 1000.0 + 2.0 * 2.0, 0.0, 1000.0, 2.0, 0.0)
        p.update(0.05 * 1000.0, 0.0, 1000.0, 0.0, 0.0)
        p.update(0.0, 0.0, 0.0, 0.0, 0.0)  # swing
        for _ in range(5):  # next stance, a better floor: sticking at 0.15
            p.update(0.15 * 1000.0, 0.0, 1000.0, 0.0, 0.0)
        out[reset] = (p.axes[0].f_c, p.axes[0].f_s)
    assert out[False][0] == pytest.approx(0.08) and out[False][1] == 0.8
    f_c, f_s = out[True]
    assert f_s == pytest.approx(0.15)
    assert f_c == pytest.approx(0.15 - (0.09 - 0.08), abs=1e-9)


def test_recovery_is_not_capped_by_the_forces_carried() -> None:
    """The lock-in: a walker whose cones follow the estimate carries forces below it. With the
    recovery, F_c still climbs at its rate while the foot sticks under a constant 0.1 (Eq. 55
    alone would hold it at the largest force carried)."""
    prior = FrictionPrior(coulomb=0.8, static=0.8, stribeck=0.0, margin=0.02)
    cfg = EstimatorConfig(
        axes="norm",
        domain="coefficient",
        coefficient=prior,
        recovery_rate=0.1,
        recovery_delay=0.5,
        static_reset_on_slip=True,
        slip_statistic="median",
    )
    p = FootSlipPredictor(cfg)
    for _ in range(40):  # a slip at 0.05
        p.update(50.0 + 2.0 * 2.0, 0.0, 1000.0, 2.0, 0.0)
    p.update(10.0, 0.0, 1000.0, 0.0, 0.0)
    assert p.axes[0].f_c == pytest.approx(0.05)
    for _ in range(2500):  # 2.5 s sticking under 0.1: 0.5 s delay, then 2 s at 0.1 /s
        p.update(100.0, 0.0, 1000.0, 0.0, 0.0)
    assert p.axes[0].f_c == pytest.approx(0.1 + 0.2, abs=0.01)


@pytest.mark.parametrize(("statistic", "q"), [("median", 0.5), ("quantile", 0.9), ("min", 0.5)])
def test_step5_once_per_slip_with_its_statistic(statistic: str, q: float) -> None:
    """A detected slip of 41 samples whose friction ratio F_f / F_N spreads over [0.04, 0.08]
    (seeded): with "median" or "quantile" Step 5 runs once, when the slip ends, with that
    statistic of the slip's magnitudes (numpy's quantile); with "min" (Eq. 58) every sample
    lowers F_c, to the smallest."""
    cfg = EstimatorConfig(
        axes="norm",
        domain="coefficient",
        slip_statistic=statistic,  # type: ignore[arg-type]
        slip_quantile=q,
        sample_period=0.001,
    )
    p = FootSlipPredictor(cfg)
    rng = np.random.default_rng(3)
    ratios = rng.uniform(0.04, 0.08, 41)
    fz, accel, m_f = 600.0, 2.0, cfg.foot_mass
    for _ in range(50):  # sticking, settled contact
        p.update(10.0, 0.0, fz, 0.0, 0.0)
    for r in ratios:  # F_f = F_t - m_f a (Eq. 5): F_t = r F_N + m_f a
        p.update(r * fz + m_f * accel, 0.0, fz, accel, 0.0)
        assert p.slip_detected
    if statistic != "min":
        assert p.axes[0].f_c == pytest.approx(cfg.coefficient.coulomb)  # not before the end
    p.update(10.0, 0.0, fz, 0.0, 0.0)
    expected = ratios.min() if statistic == "min" else np.quantile(ratios, q)
    assert p.axes[0].f_c == pytest.approx(expected, rel=1e-9)


def test_flag_hold_extends_each_flag_and_never_outlives_the_contact() -> None:
    """With ``flag_hold`` = H samples the foot's state is the per-sample one where that is
    flagged, tends_to_slip for the H samples after the last flagged one of a stance, and
    no_slip otherwise (the obvious rule, applied to the run without the hold); the axes and
    the estimates are those of the run without it."""
    dt = 0.001
    hold = 7
    base = replace(EstimatorConfig(axes="norm", domain="coefficient"), sample_period=dt)
    held_cfg = replace(base, flag_hold=hold * dt)
    sig = random_signals(11, n=3000)
    raw, held = FootSlipPredictor(base), FootSlipPredictor(held_cfg)
    last = -(10**9)
    flicker = 0
    for k in range(3000):
        args = (sig["fx"][k], sig["fy"][k], sig["fz"][k], sig["ax"][k], sig["ay"][k])
        s_raw, s_held = raw.update(*args), held.update(*args)
        assert held.axis_states == raw.axis_states
        assert held.axes[0].f_c == raw.axes[0].f_c
        if not raw.contact:
            last = -(10**9)
            assert s_held == s_raw == SlipState.NO_SLIP
            continue
        if s_raw != SlipState.NO_SLIP:
            last = k
            assert s_held == s_raw
        elif k - last <= hold:
            assert s_held == SlipState.TENDS_TO_SLIP
            flicker += 1
        else:
            assert s_held == SlipState.NO_SLIP
    assert flicker > 0  # the signals do flicker, so the rule was exercised


def _walking_config(**settings: Any) -> EstimatorConfig:
    """One estimator on the tangential magnitude in the coefficient domain, the prior at 0.8
    (as the walker runs it), with ``settings``."""
    prior = FrictionPrior(coulomb=0.8, static=0.8, stribeck=0.0, margin=0.02)
    return EstimatorConfig(axes="norm", domain="coefficient", coefficient=prior, **settings)


def test_sticking_at_rest_keeps_an_impact_out_of_step_4() -> None:
    """A foot sticking at 0.05 on a floor measured at 0.08 takes a 2 ms impact: its ankle reads
    a tangential ratio of 0.45 while the foot accelerates at 40 m/s^2, too briefly for the
    5 ms detection_time to call it a slip. With Eq. 53 on every undetected sample, F_f = F_t
    and Eq. 56 takes F_c up to the impact's ratio; with sticking_at_rest the impact is not a
    sticking sample (the foot is not at rest, so F_t is not its friction) and F_c stays."""
    base = _walking_config(detection_time=0.005, static_reset_on_slip=True, slip_statistic="median")
    out = {}
    for at_rest in (False, True):
        p = FootSlipPredictor(replace(base, sticking_at_rest=at_rest))
        for _ in range(20):  # a slip at 0.08 sets the estimate
            p.update(80.0 + base.foot_mass * 2.0, 0.0, 1000.0, 2.0, 0.0)  # F_f = 80 N (Eq. 5)
        for _ in range(50):  # sticking at 0.05
            p.update(50.0, 0.0, 1000.0, 0.0, 0.0)
        assert p.axes[0].f_c == pytest.approx(0.08)
        for _ in range(2):  # the impact
            p.update(450.0, 0.0, 1000.0, 40.0, 0.0)
        for _ in range(50):
            p.update(50.0, 0.0, 1000.0, 0.0, 0.0)
        out[at_rest] = p.axes[0].f_c
    assert out[False] > 0.3  # Eq. 56: 0.45 - F_st
    assert out[True] == pytest.approx(0.08)


@pytest.mark.parametrize(("merge_time", "expected"), [(0.0, 0.05), (0.02, 0.08)])
def test_slip_merge_time_takes_one_statistic_over_a_flickering_slip(
    merge_time: float, expected: float
) -> None:
    """One slide at 0.08 whose detector flickers: runs of 20, 10 and 6 detected samples 8 ms
    apart, the last one the sole catching as it stops (reading 0.05). Per run, Step 5 takes
    each run's median at once and Eq. 58 keeps the lowest, the catch's 0.05; with the runs
    one episode (gaps under slip_merge_time), F_c ends at the median of all 36 samples, the
    slide's 0.08, once the episode is over, and each run still acted at once."""
    cfg = _walking_config(slip_statistic="median", slip_merge_time=merge_time)
    p = FootSlipPredictor(cfg)
    a = 2.0  # m/s^2, above the detector's threshold
    after_runs = []
    for ratio, n in ((0.08, 20), (0.08, 10), (0.05, 6)):
        for _ in range(n):
            p.update(ratio * 1000.0 + cfg.foot_mass * a, 0.0, 1000.0, a, 0.0)
        for _ in range(8):  # the detector falls silent for 8 ms, the foot still loaded
            p.update(30.0, 0.0, 1000.0, 0.0, 0.0)
        after_runs.append(p.axes[0].f_c)
    assert after_runs == pytest.approx([0.08, 0.08, 0.05])  # each run's Step 5 at once
    for _ in range(30):  # at rest: the episode ends
        p.update(30.0, 0.0, 1000.0, 0.0, 0.0)
    assert p.axes[0].f_c == pytest.approx(expected)
    assert p.axes[0].f_suf == pytest.approx(expected - 0.02)


@pytest.mark.parametrize(("measures", "expected"), [(False, 0.1), (True, 0.3)])
def test_a_slip_episode_raises_f_c_above_its_value_before_the_slip_only_if_it_measures(
    measures: bool, expected: float
) -> None:
    """An episode whose median (0.3) lies above the estimate it started from (0.1, from an
    earlier slip; its last run had taken F_c to 0.09). By default it ends at that 0.1: Eq.
    58 never takes F_c up. With slip_episode_measures it ends at the episode's 0.3: a sole
    that slides is on its limit surface, and the friction it carries is the floor's."""
    cfg = _walking_config(
        slip_statistic="median", slip_merge_time=0.02, slip_episode_measures=measures
    )
    p = FootSlipPredictor(cfg)
    a = 2.0
    for _ in range(10):  # an earlier slip at 0.1, its own episode
        p.update(100.0 + cfg.foot_mass * a, 0.0, 1000.0, a, 0.0)
    for _ in range(30):
        p.update(30.0, 0.0, 1000.0, 0.0, 0.0)
    assert p.axes[0].f_c == pytest.approx(0.1)
    for ratio in (0.3, 0.3, 0.3, 0.09):  # runs at 0.3 (above F_c) and one at 0.09
        for _ in range(6):
            p.update(ratio * 1000.0 + cfg.foot_mass * a, 0.0, 1000.0, a, 0.0)
        for _ in range(5):
            p.update(30.0, 0.0, 1000.0, 0.0, 0.0)
    for _ in range(30):
        p.update(30.0, 0.0, 1000.0, 0.0, 0.0)
    assert p.axes[0].f_c == pytest.approx(expected)


@pytest.mark.parametrize(("min_duration", "expected"), [(0.0, 0.05), (0.005, 0.08)])
def test_slip_min_duration_keeps_a_blip_of_the_detector_out_of_step_5(
    min_duration: float, expected: float
) -> None:
    """A foot measured at 0.08 by a 20 ms slide, then a blip of the detector: 3 detected
    samples reading 0.05 (a sole that rings, not one that slides). Step 5 takes the blip to
    0.05 (Eq. 58); with slip_min_duration = 5 ms it takes none, and F_c stays the slide's."""
    cfg = _walking_config(slip_statistic="median", slip_min_duration=min_duration)
    p = FootSlipPredictor(cfg)
    a = 2.0  # m/s^2, above the detector's threshold
    for ratio, n in ((0.08, 20), (0.05, 3)):
        for _ in range(n):
            p.update(ratio * 1000.0 + cfg.foot_mass * a, 0.0, 1000.0, a, 0.0)
            assert p.slip_detected  # the flag is raised at once either way
        for _ in range(10):
            p.update(30.0, 0.0, 1000.0, 0.0, 0.0)
    assert p.axes[0].f_c == pytest.approx(expected)


def test_slip_min_duration_takes_an_episode_of_short_runs_as_one_slide() -> None:
    """A slide at 0.06 under an estimate of 0.08 whose detector flickers in runs of 3 samples
    (each shorter than the 5 ms slip_min_duration), 4 ms apart: no run takes Step 5, the
    episode (12 samples) does when it ends, with its median."""
    cfg = _walking_config(slip_statistic="median", slip_min_duration=0.005, slip_merge_time=0.02)
    p = FootSlipPredictor(cfg)
    a = 2.0
    for _ in range(20):  # a slide measures 0.08
        p.update(80.0 + cfg.foot_mass * a, 0.0, 1000.0, a, 0.0)
    for _ in range(30):
        p.update(30.0, 0.0, 1000.0, 0.0, 0.0)
    assert p.axes[0].f_c == pytest.approx(0.08)
    for _ in range(4):
        for _ in range(3):
            p.update(60.0 + cfg.foot_mass * a, 0.0, 1000.0, a, 0.0)
        for _ in range(4):
            p.update(30.0, 0.0, 1000.0, 0.0, 0.0)
        assert p.axes[0].f_c == pytest.approx(0.08)  # no run alone is a slide
    for _ in range(30):
        p.update(30.0, 0.0, 1000.0, 0.0, 0.0)
    assert p.axes[0].f_c == pytest.approx(0.06)


@pytest.mark.parametrize(
    ("settings", "key"),
    [
        ({"slip_min_duration": 0.005}, "slip_min_duration"),  # with slip_statistic = "min"
        ({"slip_episode_measures": True, "slip_statistic": "median"}, "slip_episode_measures"),
    ],
)
def test_the_slip_extensions_refuse_what_they_cannot_act_on(
    settings: dict[str, Any], key: str
) -> None:
    with pytest.raises(FieldError) as caught:
        EstimatorConfig(**settings)
    assert caught.value.key == key


@pytest.mark.parametrize(("f_c", "f_suf"), [(0.8, 0.78), (0.3, 0.285), (0.08, 0.076)])
def test_margin_share_caps_the_tends_to_slip_band_at_a_share_of_the_estimate(
    f_c: float, f_suf: float
) -> None:
    """F_suf = F_c - min(F_ms, share F_c) (Eqs. 57, 61 with the cap): with F_ms = 0.02 and a
    share of 0.05 the band is the paper's 0.02 where 5 % of F_c is more, and 5 % of F_c
    below F_c = 0.4; a sample at 0.07 under F_c = 0.08 then no longer tends to slip."""
    prior = FrictionPrior(coulomb=f_c, static=f_c, stribeck=0.0, margin=0.02, margin_share=0.05)
    est = AxisFrictionEstimator(prior)
    assert est.f_suf == pytest.approx(f_suf)
    est.update_sticking(0.5 * f_c)  # Eq. 57 keeps it
    assert est.f_suf == pytest.approx(f_suf)
    est.update_slipping(f_c)  # and Eq. 61
    assert est.f_suf == pytest.approx(f_suf)
    if f_c == 0.08:
        assert classify(0.07, est.f_c, est.f_suf, False) == SlipState.NO_SLIP
        paper = AxisFrictionEstimator(replace(prior, margin_share=1.0))
        assert classify(0.07, paper.f_c, paper.f_suf, False) == SlipState.TENDS_TO_SLIP
