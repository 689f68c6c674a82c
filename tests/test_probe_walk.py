"""The friction probe in closed-loop walks (PyBullet, sensors only).

On a good floor every probe holds and nothing slides. On the patch course (mu = 0.8, then a
patch of mu = 0.05) the first foot that lands on the patch slips under its probe while the
other foot, still on the good floor, holds the robot: the probe lets go, the predictor's
Coulomb estimate for that foot falls below what the single support needs and never below
the patch's coefficient (Step 5, Eqs. 58-61; PyBullet's friction is plain Coulomb), the sole
slides a few millimetres at most, and the governor slows the walk at once.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from slipwalk.closed_loop import ClosedLoop
from slipwalk.core.config import load_config
from slipwalk.course import apply_mu
from slipwalk.settings import Settings

SCENARIOS = Path(__file__).resolve().parent.parent / "configs" / "scenarios"
PROBED = ["reactions.mode=slip_aware", "reactions.probe.enabled=true", "run.progress=false"]


def _tick(loop: ClosedLoop, seconds: float) -> float:
    """Tick the loop; returns how far the probed soles slid while their pair was on (m)."""
    dt = loop.settings.sim.dt_physics
    slid = 0.0
    for _ in range(round(seconds / dt)):
        _, truth, out = loop.tick()
        pair = out.internal_force
        if pair is not None:
            slid += truth.feet[0 if pair[0] == "left" else 1].sliding_speed * dt
    return slid


def test_on_a_good_floor_every_probe_holds(tmp_path: Path) -> None:
    settings = load_config(Settings, SCENARIOS / "stop.toml", PROBED)
    loop = ClosedLoop(settings, urdf_dir=tmp_path)
    try:
        slid = _tick(loop, 2.2)
        assert (
            loop.stack.walker.reactions is not None
            and loop.stack.walker.reactions.probe is not None
        )
        records = loop.stack.walker.reactions.probe.records
        assert records, "no probe in the first steps"
        assert all(r.outcome == "held" for r in records), records
        ratio = settings.reactions.probe.ratio
        assert all(r.ratio_reached == pytest.approx(ratio) for r in records)
        assert slid < 1e-3
        assert loop.stack.walker.reactions.sigma == 1.0
    finally:
        loop.close()


def test_the_first_foot_on_a_slippery_patch_slips_under_its_probe(tmp_path: Path) -> None:
    mu_patch = 0.05
    settings = apply_mu(
        load_config(Settings, SCENARIOS / "patch_course.toml", PROBED), mu_patch, seed=3
    )
    loop = ClosedLoop(settings, urdf_dir=tmp_path)
    try:
        slid = _tick(loop, 3.5)  # the first foothold on the patch is taken at about 3.65 s
        reactions = loop.stack.walker.reactions
        assert reactions is not None and reactions.probe is not None
        # The Coulomb estimate of each foot, tick by tick, from 3.5 to 3.9 s.
        estimates = []
        for _ in range(40):
            slid += _tick(loop, 0.01)
            estimates.append([min(a.f_c for a in p.axes) for p in loop.stack.predictors])
        records = reactions.probe.records
        on_good_floor = [r for r in records if r.t_start < 3.5]
        on_patch = [r for r in records if r.t_start >= 3.5]
        assert on_good_floor and all(r.outcome == "held" for r in on_good_floor)
        assert on_patch and on_patch[0].outcome == "slipped", records
        ratio = settings.reactions.probe.ratio
        # Step 5 once the slip has ended (its lowest value: afterwards the sole, across the
        # patch's edge, holds larger ratios on its heel and Eq. 56 raises the estimate).
        foot = 0 if on_patch[0].foot == "left" else 1
        mu_c = min(e[foot] for e in estimates)
        assert mu_patch - 0.01 <= mu_c < ratio, mu_c
        assert slid < 0.01
        assert reactions.sigma < 1.0  # slowed at once, before the foot is alone
    finally:
        loop.close()
