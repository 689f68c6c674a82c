"""The friction probe's state machine (controller/friction_probe.py) on scripted ticks."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np
import pytest

from slipwalk.controller.friction_probe import FrictionProbe
from slipwalk.controller.reactions_config import ProbeConfig

DT = 1e-3
CFG = ProbeConfig(enabled=True, ratio=0.2, settle_time=0.03, ramp_time=0.02, hold_time=0.01)


@dataclass
class Det:
    slip_detected: bool = False


def run(
    probe: FrictionProbe,
    ticks: int,
    t0: float,
    stance,
    loads,
    slip_at=None,
    *,
    mu_left: float = 0.8,
    left_slip_at=None,
):
    """Tick the probe (the right foot lands on 0.05, the left stands on ``mu_left``; each
    foot's detector fires from its ``*slip_at`` on); returns per tick the time, the pair's
    magnitude, the right foot's mu, the pair, whether the probe acts and the left foot's mu."""
    out = []
    for k in range(ticks):
        t = t0 + k * DT
        det = {
            "left": Det(left_slip_at is not None and t >= left_slip_at - 1e-12),
            "right": Det(slip_at is not None and t >= slip_at - 1e-12),
        }
        mu = {"left": mu_left, "right": 0.05}
        pair = probe.update(t, stance, np.asarray(loads, dtype=float), det, mu)
        out.append(
            (t, 0.0 if pair is None else pair[1], mu["right"], pair, probe.active, mu["left"])
        )
    return out


def test_a_new_foot_is_pushed_to_the_ratio_then_released() -> None:
    probe = FrictionProbe(CFG)
    run(probe, 5, 0.0, ("left",), (1000.0, 0.0))  # single support: nothing
    ticks = run(probe, 200, 0.005, ("left", "right"), (500.0, 400.0))
    t = np.array([x[0] for x in ticks]) - 0.005
    mag = np.array([x[1] for x in ticks])
    # Nothing during the settle time, a linear rise over ramp_time to ratio * load of the
    # new foot (the right, 400 N), the hold, a linear fall, nothing after.
    assert np.all(mag[t < CFG.settle_time - 1e-9] == 0.0)
    assert mag.max() == pytest.approx(CFG.ratio * 400.0)
    start = t[np.argmax(mag > 0.0)] - DT  # the tick the rise starts from (at level 0)
    assert CFG.settle_time - 1e-9 <= start <= CFG.settle_time + DT + 1e-9
    rising = (t > start) & (t < start + CFG.ramp_time - 1e-9)
    np.testing.assert_allclose(
        mag[rising], CFG.ratio * 400.0 * (t[rising] - start) / CFG.ramp_time, atol=1e-6
    )
    end = CFG.settle_time + 2 * CFG.ramp_time + CFG.hold_time
    assert np.all(mag[t > end + 2 * DT] == 0.0)
    assert all(x[3] is None or x[3][0] == "right" for x in ticks)
    # The couple follows the same level: cop_shift times the smaller of the two loads.
    for _, m, _, pair, *_ in ticks:
        if pair is not None:
            level = m / (CFG.ratio * 400.0)
            assert pair[2] == pytest.approx(level * CFG.cop_shift * 400.0)
    # While the pair is on, the new foot's cone is opened to cone_headroom * ratio.
    on = mag > 0.0
    assert np.all(np.array([x[2] for x in ticks])[on] >= CFG.cone_headroom * CFG.ratio - 1e-12)
    assert [r.outcome for r in probe.records] == ["held"]
    assert probe.records[0].ratio_reached == pytest.approx(CFG.ratio)


def test_a_detected_slip_ends_the_probe_at_once() -> None:
    probe = FrictionProbe(CFG)
    run(probe, 2, 0.0, ("left",), (1000.0, 0.0))
    ticks = run(probe, 100, 0.002, ("left", "right"), (500.0, 400.0), slip_at=0.045)
    t = np.array([x[0] for x in ticks])
    mag = np.array([x[1] for x in ticks])
    assert mag[t < 0.045 - 1e-9].max() > 0.0
    assert np.all(mag[t >= 0.045 - 1e-12] == 0.0)
    (record,) = probe.records
    assert record.outcome == "slipped"
    assert 0.0 < record.ratio_reached < CFG.ratio


def test_after_a_slip_the_pair_stays_at_its_level_for_the_slip_hold_time() -> None:
    cfg = replace(CFG, slip_hold_time=0.005)
    probe = FrictionProbe(cfg)
    run(probe, 2, 0.0, ("left",), (1000.0, 0.0))
    ticks = run(probe, 100, 0.002, ("left", "right"), (500.0, 400.0), slip_at=0.045)
    t = np.array([x[0] for x in ticks])
    mag = np.array([x[1] for x in ticks])
    before = mag[np.searchsorted(t, 0.045 - 1e-9) - 1]
    assert before > 0.0
    # From the detection until slip_hold_time later the pair keeps the level it had (the
    # loads do not change here, so the same force), then it lets go at once.
    held = (t >= 0.045 - 1e-12) & (t < 0.045 + cfg.slip_hold_time - 1e-9)
    assert held.sum() == 5
    np.testing.assert_allclose(mag[held], before)
    assert np.all(mag[t >= 0.045 + cfg.slip_hold_time - 1e-9] == 0.0)
    (record,) = probe.records
    assert record.outcome == "slipped"


def test_the_other_foot_is_never_asked_beyond_its_share_of_its_cone() -> None:
    cfg = replace(CFG, other_share=0.5)
    probe = FrictionProbe(cfg)
    run(probe, 2, 0.0, ("left",), (1000.0, 0.0))
    # The old foot (left, mu 0.8 in these ticks) carries only 160 N: at most 0.5 * 0.8 * 160
    # = 64 N, below the 0.2 * 900 N the new foot would take.
    ticks = run(probe, 100, 0.002, ("left", "right"), (160.0, 900.0))
    assert max(x[1] for x in ticks) == pytest.approx(64.0)
    assert probe.records[0].ratio_reached == pytest.approx(64.0 / 900.0)


def test_with_the_new_foot_limit_the_other_foot_is_asked_a_share_of_the_new_foots_ratio() -> None:
    cfg = replace(CFG, other_limit="new_foot", other_share=0.5)
    # The other foot is asked at most other_share times the larger of its estimate and the
    # new foot's ratio: on a low estimate (0.05) the ratio's bound, on 0.8 its own.
    for mu_other in (0.8, 0.05):
        probe = FrictionProbe(cfg)
        run(probe, 2, 0.0, ("left",), (1000.0, 0.0), mu_left=mu_other)
        ticks = run(probe, 100, 0.002, ("left", "right"), (600.0, 400.0), mu_left=mu_other)
        mags = [x[1] for x in ticks]
        mus_other = [(x[4], x[5]) for x in ticks]
        # The new foot (400 N) would take 0.2 * 400 = 80 N; the other (600 N) may carry a
        # ratio of 0.5 * max(mu_other, 0.2): 240 N on 0.8, 60 N on 0.05.
        bound = 0.5 * max(mu_other, 0.2) * 600.0
        assert max(mags) == pytest.approx(min(0.2 * 400.0, bound))
        # While the probe acts, the other foot's cone is opened to cone_headroom times the
        # ratio it may be asked, and never lowered.
        for on, m in mus_other:
            expected = max(mu_other, cfg.cone_headroom * 0.5 * 0.2) if on else mu_other
            assert m == pytest.approx(expected)


def test_with_the_new_foot_limit_a_slip_of_the_other_foot_lets_go_at_once() -> None:
    cfg = replace(CFG, other_limit="new_foot")
    probe = FrictionProbe(cfg)
    run(probe, 2, 0.0, ("left",), (1000.0, 0.0))
    ticks = run(probe, 100, 0.002, ("left", "right"), (500.0, 400.0), left_slip_at=0.045)
    mags = [(x[0], x[1]) for x in ticks]
    assert max(m for t, m in mags if t < 0.045 - 1e-9) > 0.0
    assert all(m == 0.0 for t, m in mags if t >= 0.045 - 1e-12)
    (record,) = probe.records
    assert record.outcome == "cut"
    # Under the cone limit the same slip of the other foot is not the probe's business.
    probe = FrictionProbe(CFG)
    run(probe, 2, 0.0, ("left",), (1000.0, 0.0))
    run(probe, 100, 0.002, ("left", "right"), (500.0, 400.0), left_slip_at=0.045)
    assert [r.outcome for r in probe.records] == ["held"]


def test_no_probe_without_a_landing_or_below_the_load() -> None:
    probe = FrictionProbe(CFG)
    # Both feet down from the start: no foot is new.
    assert all(x[3] is None for x in run(probe, 100, 0.0, ("left", "right"), (500.0, 500.0)))
    probe = FrictionProbe(CFG)
    run(probe, 2, 0.0, ("left",), (1000.0, 0.0))
    # The new foot never carries min_load: no pair.
    ticks = run(probe, 100, 0.002, ("left", "right"), (1000.0, CFG.min_load - 1.0))
    assert all(x[3] is None for x in ticks)
    assert probe.records == []


def test_a_bouncing_sole_is_probed_once_its_load_settles_again() -> None:
    probe = FrictionProbe(CFG)
    run(probe, 2, 0.0, ("left",), (1000.0, 0.0))
    # The new foot lands; a bounce 1 ms into the rise drops its load below min_load for
    # 2 ms, then the double support goes on. The pair lets go, and once both loads have
    # held min_load for settle_time again it starts over and holds the full ratio.
    t_land = 0.002
    t_rise = t_land + CFG.settle_time
    ticks = []
    for k in range(300):
        t = t_land + k * DT
        bounce = t_rise + 0.5 * DT < t < t_rise + 3.5 * DT
        loads = np.array([500.0, 10.0 if bounce else 400.0])
        mu = {"left": 0.8, "right": 0.05}
        det = {"left": Det(), "right": Det()}
        ticks.append(probe.update(t, ("left", "right"), loads, det, mu))
    outcomes = [r.outcome for r in probe.records]
    assert outcomes == ["cut", "held"]
    first, second = probe.records
    assert first.ratio_reached < CFG.ratio
    # The second probe starts a settle time after the last tick of the bounce (plus the
    # first pair's fall), and reaches the full ratio.
    assert second.t_start >= t_rise + 3 * DT + CFG.settle_time - 1e-9
    assert second.ratio_reached == pytest.approx(CFG.ratio)


def test_a_probe_let_go_at_the_end_of_the_double_support_does_not_start_again() -> None:
    probe = FrictionProbe(CFG)
    run(probe, 2, 0.0, ("left",), (1000.0, 0.0))
    run(probe, 40, 0.002, ("left", "right"), (500.0, 400.0))  # settle, then the rise
    # The old foot unloads for lift-off before the pair is held: cut, and no new pair while
    # the double support lasts with the old foot below min_load.
    ticks = run(probe, 100, 0.042, ("left", "right"), (CFG.min_load - 1.0, 800.0))
    assert [r.outcome for r in probe.records] == ["cut"]
    mags = [x[1] for x in ticks]
    assert mags[-1] == 0.0
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(mags))  # only the fall
