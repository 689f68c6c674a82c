"""Closed-loop walks in PyBullet on sensors only (controller, estimators, simulator together).

The default suite runs one short walk (4 steps and a stop, with sensor noise and 2 % model
error); the acceptance runs of issue 4 (20 steps, 10 seeds; a 90-degree turn; side steps)
are marked slow: ``pytest -m slow tests/test_walk.py``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

from slipwalk.cli import main
from slipwalk.closed_loop import ClosedLoop
from slipwalk.controller.footsteps import FootstepPlan
from slipwalk.core.config import load_config
from slipwalk.core.feet import FOOT_NAMES
from slipwalk.runlog import read_run_log
from slipwalk.settings import Settings
from slipwalk.walk_run import (
    base_velocity_errors,
    friction_use,
    run_walk,
    slide_friction_reading,
    slip_reaction_latencies,
)

SCENARIOS = Path(__file__).resolve().parent.parent / "configs" / "scenarios"


def _walk(tmp: Path, scenario: str, *overrides: str) -> tuple[dict, dict, Settings]:
    settings = load_config(Settings, SCENARIOS / scenario, ["run.progress=false", *overrides])
    metrics = run_walk(settings, tmp)
    return metrics, read_run_log(tmp / "log"), settings


def _final_midpoint(settings: Settings, log: dict) -> np.ndarray:
    """Where the plan puts the midpoint of the feet at the end, from the logged start."""
    left = log["left.sole_position"][0]
    right = log["right.sole_position"][0]
    from slipwalk.controller.footsteps import Footstep

    plan = FootstepPlan.from_gait(
        settings.gait,
        Footstep("left", float(left[0]), float(left[1]), 0.0),
        Footstep("right", float(right[0]), float(right[1]), 0.0),
    )
    fl, fr = plan.final_foot("left"), plan.final_foot("right")
    return np.array([(fl.x_in_world + fr.x_in_world) / 2, (fl.y_in_world + fr.y_in_world) / 2])


@pytest.fixture(scope="module")
def short_walk(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict, Settings, Path]:
    out = tmp_path_factory.mktemp("walk")
    metrics, log, settings = _walk(
        out,
        "stop.toml",
        "run.mass_perturbation=0.02",
        "run.seed=3",
        "controller.log_com_filter=true",  # logged beside the odometry; the walk is the same
    )
    return metrics, log, settings, out


def test_short_walk_arrives_where_planned(short_walk) -> None:
    metrics, log, settings, _ = short_walk
    assert not metrics["fell"]
    assert metrics["qp_failures"] == 0
    # The robot ends over the planned final feet: the CoM within 3 cm of their midpoint
    # (the sole tracking errors and the CoM's offset from the feet centre are ~1 cm).
    target = _final_midpoint(settings, log)
    np.testing.assert_allclose(log["com_position"][-1, :2], target, atol=0.03)
    # On a mu = 0.8 floor, nothing slips.
    assert metrics["slip_events"] == 0


def test_the_com_filter_follows_the_walk_as_closely_as_its_measurement(short_walk) -> None:
    """The CoM filter (logged beside the odometry) against the truth, once it has started:
    its CoM within the kinematic CoM's error plus the measurement's standard deviation
    (sqrt(r0_com): it is measured by that CoM on a walk that does not slip), and its base
    velocity of the same order as the odometry's (within a factor 2: a wrong frame or sign
    would be off by the walking speed, ten times more)."""
    _, log, settings, _ = short_walk
    started = np.isfinite(log["com_filter_position"][:, 0])
    assert started.mean() > 0.9
    true_com = log["com_position"][started, :2]
    rms = lambda e: float(np.sqrt(np.mean(np.sum(e**2, axis=1))))  # noqa: E731
    filtered = rms(log["com_filter_position"][started] - true_com)
    kinematic = rms(log["est_com_position"][started, :2] - true_com)
    assert filtered <= kinematic + math.sqrt(settings.com_estimator.r0_com)
    true_v = log["base_velocity"][started, :2]
    filter_v = rms(log["com_filter_base_velocity"][started, :2] - true_v)
    odometry_v = rms(log["odometry_base_velocity"][started, :2] - true_v)
    assert filter_v < 2.0 * odometry_v


def test_qp_forces_stay_in_their_cones(short_walk) -> None:
    """Every logged QP contact force satisfies the cone with the mu the QP was given."""
    metrics, log, _, _ = short_walk
    for foot in FOOT_NAMES:
        margin = log[f"{foot}.qp_cone_margin"]
        stance = log[f"{foot}.stance"]
        assert np.all(np.isfinite(margin[stance]))
        # ProxQP's absolute tolerance (1e-6 in units of 100 N) allows 1e-4 N.
        assert np.all(margin[stance] >= -1e-3), margin[stance].min()
    assert metrics["qp_cone_violations"] == 0
    # The simulator's applied forces may leave the cone only where the foot's load is in
    # transition; report, not assert 0 (see the README).
    assert metrics["sim_force_outside_cone_share"] is not None


def test_measured_zmp_inside_support_in_single_support(short_walk) -> None:
    metrics, log, _, _ = short_walk
    single = (log["stance_count"] == 1) & np.isfinite(log["support_distance"])
    assert single.sum() > 1000
    assert np.all(log["support_distance"][single] > 0.0)
    assert metrics["zmp_error_m_rms_single"] < 0.05  # reported in the README


def test_outputs_and_resolved_config(short_walk) -> None:
    _, _, settings, out = short_walk
    written = json.loads((out / "metrics.json").read_text())
    for key in (
        "fell",
        "fall_time_s",
        "distance_m",
        "duration_s",
        "mean_speed_mps",
        "slip_events",
        "slip_distance_m",
        "qp_failures",
        "tick_us_median",
        "tick_us_p99",
        "real_time_factor",
    ):
        assert key in written, key
    assert load_config(Settings, out / "config.toml") == settings


def test_interrupted_walk_keeps_what_it_logged(tmp_path: Path, monkeypatch) -> None:
    settings = load_config(
        Settings, SCENARIOS / "default.toml", ["run.progress=false", "run.flush_every=100"]
    )
    real_tick = ClosedLoop.tick
    calls = {"n": 0}

    def tick(self: ClosedLoop):
        calls["n"] += 1
        if calls["n"] == 351:
            raise KeyboardInterrupt
        return real_tick(self)

    monkeypatch.setattr(ClosedLoop, "tick", tick)
    with pytest.raises(KeyboardInterrupt):
        run_walk(settings, tmp_path)
    log = read_run_log(tmp_path / "log")
    assert len(log["t"]) == 350  # every tick that ran, including the partial last chunk
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["interrupted"] is True and metrics["ticks"] == 350


def test_walk_bad_configuration_is_exit_2(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("include = ['%s']\n[gait]\nstep_lenght = 0.3\n" % (SCENARIOS / "default.toml"))
    assert main(["walk", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'gait.step_lenght'" in err and "did you mean 'gait.step_length'" in err


# --------------------------------------------------------------------------------------------
# Issue 4's acceptance, measured (slow)
# --------------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_twenty_steps_straight_noise_and_model_error(tmp_path: Path, seed: int) -> None:
    metrics, _, settings = _walk(
        tmp_path, "default.toml", f"run.seed={seed}", "run.mass_perturbation=0.02"
    )
    assert settings.gait.n_steps == 20
    assert not metrics["fell"]
    step = settings.gait.single_support_duration / (1 - settings.gait.double_support_ratio)
    assert settings.gait.step_length / step >= 0.2  # the nominal speed asked for
    assert metrics["walking_speed_mps"] >= 0.2
    assert metrics["qp_cone_violations"] == 0


@pytest.mark.slow
def test_turns_ninety_degrees_in_place(tmp_path: Path) -> None:
    metrics, log, _ = _walk(tmp_path, "turn.toml", "run.mass_perturbation=0.02")
    assert not metrics["fell"]
    x, y, z, w = log["base_orientation"][-1]
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    assert abs(math.degrees(yaw) - 90.0) < 5.0
    assert np.linalg.norm(log["com_position"][-1, :2] - log["com_position"][0, :2]) < 0.1


@pytest.mark.slow
def test_side_steps(tmp_path: Path) -> None:
    metrics, log, settings = _walk(tmp_path, "lateral.toml", "run.mass_perturbation=0.02")
    assert not metrics["fell"]
    target = _final_midpoint(settings, log)
    np.testing.assert_allclose(log["com_position"][-1, :2], target, atol=0.03)


@pytest.mark.parametrize("detector", ["accelerometer", "sole_force"])
def test_the_predictor_gets_its_detector_inputs_in_the_loop(tmp_path: Path, detector: str) -> None:
    """Each detector of Step 3 is fed in the closed loop: the accelerometer (section 4.1) or
    the sole contact-force sensors (section 4.2); a stance foot's samples are valid."""
    settings = load_config(
        Settings, "configs/scenarios/default.toml", [f"estimator.detector={detector}"]
    )
    loop = ClosedLoop(settings, urdf_dir=tmp_path)
    contact = [0, 0]
    try:
        for _ in range(1500):
            loop.tick()
            for i, p in enumerate(loop.stack.predictors):
                contact[i] += p.valid and p.contact
    finally:
        loop.close()
    for i, p in enumerate(loop.stack.predictors):
        assert p.samples == 1500
        # Only the sensors' own faults (dropouts, spikes to NaN) may invalidate a sample.
        assert p.invalid_count < 0.02 * p.samples
        assert contact[i] > 700  # each foot stands through most of the first 1.5 s


@pytest.mark.parametrize("base_acceleration", ["by_parts", "imu"])
def test_section_4_3_forces_from_the_model_stand_in_for_the_ankle_sensor(
    tmp_path: Path, base_acceleration: str
) -> None:
    """estimator.force_source = dynamic_model: the predictor's forces come from the
    floating-base model on the estimated state (the base's acceleration by parts, or from
    the trunk IMU); in single support they match the ankle sensor's reading to a few per
    cent of the weight."""
    settings = load_config(
        Settings,
        "configs/scenarios/default.toml",
        [
            "estimator.force_source=dynamic_model",
            f"estimator.model_base_acceleration={base_acceleration}",
        ],
    )
    loop = ClosedLoop(settings, urdf_dir=tmp_path)
    weight = loop.model.mass * loop.model.gravity
    normal, tangential = [], []
    try:
        for k in range(2500):
            _, truth, _ = loop.tick()
            loaded = [ft.in_contact for ft in truth.feet]
            if k > 300 and sum(loaded) == 1:
                i = loaded.index(True)
                model = loop.stack.predictor_wrenches[i]
                sensor = loop.reading.ankle_wrench_in_foot[i]
                normal.append(abs(model[2] - sensor[2]))
                tangential.append(float(np.hypot(*(model[:2] - sensor[:2]))))
    finally:
        loop.close()
    assert len(normal) > 300
    assert np.median(normal) < 0.03 * weight
    assert np.median(tangential) < 0.03 * weight
    for p in loop.stack.predictors:
        assert p.invalid_count < 0.02 * p.samples


def test_a_log_replay_refuses_the_model_force_source(tmp_path: Path, capsys) -> None:
    status = main(
        [
            "estimate",
            "examples/synthetic_foot.csv",
            "--out",
            str(tmp_path / "o"),
            "--set",
            "estimator.force_source=dynamic_model",
        ]
    )
    assert status == 2
    assert "force_source" in capsys.readouterr().err


def test_slip_reaction_latency_counts_from_onset_to_a_ratio_within_the_estimate() -> None:
    """A scripted log: a stance of 100 ticks on the left foot, a detected slip at ticks 20-29
    while the QP asks a ratio of 0.3 against an estimate that drops to 0.1 at tick 30; the
    ratio comes down to 0.08 at tick 35: latency 15 ms. A second slip at tick 90 that is
    never answered before lift-off at tick 100 is counted as unreached."""
    n = 120
    t = np.arange(n) * 1e-3
    stance = np.zeros(n, dtype=bool)
    stance[0:100] = True
    detected = np.zeros(n, dtype=bool)
    detected[20:30] = True
    detected[90:95] = True
    ratio = np.full(n, 0.3)
    ratio[35:90] = 0.08
    mu = np.where(np.arange(n) < 30, 0.8, 0.1)
    force = np.stack([ratio * 500.0, np.zeros(n), np.full(n, 500.0)], axis=1)
    quiet = {
        "right.stance": np.zeros(n, dtype=bool),
        "right.slip_detected": np.zeros(n, dtype=bool),
        "right.qp_force": np.zeros((n, 3)),
        "right.mu_estimate": np.full(n, 0.8),
    }
    log = {
        "t": t,
        "left.stance": stance,
        "left.slip_detected": detected,
        "left.qp_force": force,
        "left.mu_estimate": mu,
        **quiet,
    }
    latencies, unreached = slip_reaction_latencies(log)
    np.testing.assert_allclose(latencies, [0.015], atol=1e-12)
    assert unreached == 1


def test_base_velocity_errors_are_horizontal_and_split_by_the_slides() -> None:
    """A scripted log: the odometry 0.1 m/s off in x while the left stance foot slides (ticks
    10-19 of 40), exact elsewhere; the CoM filter 0.03 off in y throughout and not started
    for the first 5 ticks (NaN); a vertical error counts for nothing."""
    n = 40
    true_v = np.zeros((n, 3))
    true_v[:, 0] = 0.2
    odometry = true_v.copy()
    odometry[10:20, 0] += 0.1
    odometry[:, 2] += 0.5  # vertical: not counted
    com_filter = true_v.copy()
    com_filter[:, 1] += 0.03
    com_filter[:5] = np.nan
    sliding = np.zeros(n, dtype=np.float32)
    sliding[10:20] = 0.05
    log = {
        "base_velocity": true_v,
        "est_base_velocity": odometry,
        "odometry_base_velocity": odometry,
        "com_filter_base_velocity": com_filter,
        "left.stance": np.ones(n, dtype=bool),
        "right.stance": np.zeros(n, dtype=bool),
        "left.sliding_speed": sliding,
        "right.sliding_speed": np.zeros(n, dtype=np.float32),
    }
    e = base_velocity_errors(log, slip_speed=0.02)
    assert e["odometry_velocity_error_rms_mps"] == pytest.approx(0.1 * math.sqrt(10 / 40))
    assert e["odometry_velocity_error_rms_mps_sliding"] == pytest.approx(0.1)
    assert e["odometry_velocity_error_max_mps_sliding"] == pytest.approx(0.1)
    assert e["base_velocity_error_rms_mps"] == e["odometry_velocity_error_rms_mps"]
    assert e["com_filter_velocity_error_rms_mps"] == pytest.approx(0.03)
    assert e["com_filter_velocity_error_max_mps_sliding"] == pytest.approx(0.03)


def test_invalid_sensor_samples_are_counted_per_channel(short_walk, tmp_path: Path) -> None:
    """A fault-free walk counts no invalid sample; with 10 % dropouts on the rate gyro alone
    (0.5 s, 500 ticks) the gyro's count is that rate within five binomial sigmas and every
    other channel's stays zero."""
    metrics = short_walk[0]
    assert metrics["invalid_samples_total"] == 0
    assert set(metrics["invalid_samples"]) >= {"imu_gyro", "imu_accel", "ankle_wrench"}
    faulty, _, _ = _walk(
        tmp_path,
        "default.toml",
        "run.duration=0.5",
        "sensors.imu_gyro.faults.dropout_probability=0.1",
    )
    counts = faulty["invalid_samples"]
    ticks = faulty["ticks"]
    expected, sigma = 0.1 * ticks, math.sqrt(ticks * 0.1 * 0.9)
    assert abs(counts["imu_gyro"] - expected) < 5 * sigma
    assert all(n == 0 for channel, n in counts.items() if channel != "imu_gyro"), counts


@pytest.mark.parametrize(
    ("overrides", "off"),
    [
        ((), False),  # the default walk: 20 steps of 0.2 m on a floor to x = 8 m
        (("gait.n_steps=70",), True),  # 70 steps: 14 m, off the floor's end
        (("gait.n_steps=70", "run.duration=20"), False),  # cut before the end
        (("gait.n_steps=70", "run.goal_distance=4"), False),  # stops at the goal
        (("floor.y_range=[-2.0, 0.05]",), True),  # the left sole hangs over the side
    ],
)
def test_a_plan_that_leaves_the_floor_is_found(overrides: tuple[str, ...], off: bool) -> None:
    """The first planned step whose sole lands partly off the floor, among those the run
    reaches (its duration, its goal)."""
    from slipwalk.controller.footsteps import Footstep
    from slipwalk.walk_run import first_step_off_floor

    settings = load_config(Settings, SCENARIOS / "default.toml", list(overrides))
    plan = FootstepPlan.from_gait(
        settings.gait, Footstep("left", 0.0, 0.095, 0.0), Footstep("right", 0.0, -0.095, 0.0)
    )
    duration = settings.run.duration or plan.t_end
    step = first_step_off_floor(settings, plan, duration, (0.24, 0.15))
    assert (step is not None) == off
    if step is not None and "gait.n_steps=70" in overrides:
        assert step.landing.x_in_world + 0.12 > settings.floor.x_range[1]


def test_friction_use_is_the_lone_foot_ratio_before_the_fall() -> None:
    """A scripted log of 10 ticks: the left foot alone at ratios 0.1-0.5 (ticks 0-4), both
    feet down (5-6: not single support), the right foot alone at 0.9 below the load threshold
    (7), the right foot alone at 0.6 (8), then the fall (9: left out whatever it says)."""
    n = 10
    left_contact = np.zeros(n, dtype=bool)
    left_contact[:7] = True
    right_contact = np.zeros(n, dtype=bool)
    right_contact[5:] = True
    left_fn = np.full(n, 1000.0)
    right_fn = np.full(n, 1000.0)
    right_fn[7] = 10.0
    left_ft = np.zeros(n)
    left_ft[:5] = [100.0, 200.0, 300.0, 400.0, 500.0]
    left_ft[5:7] = 790.0  # double support: not counted
    right_ft = np.full(n, 790.0)
    right_ft[7] = 9.0
    right_ft[8] = 600.0
    fell = np.zeros(n, dtype=bool)
    fell[9] = True
    log = {
        "t": np.arange(n) * 0.001,
        "fell": fell,
        "left.true_contact": left_contact,
        "right.true_contact": right_contact,
        "left.true_normal_force": left_fn.astype(np.float32),
        "right.true_normal_force": right_fn.astype(np.float32),
        "left.true_tangential_force": left_ft.astype(np.float32),
        "right.true_tangential_force": right_ft.astype(np.float32),
    }
    use = friction_use(log)
    ratios = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    assert use["friction_ratio_single_support_ticks"] == 6
    assert use["friction_ratio_single_support_median"] == pytest.approx(np.median(ratios))
    assert use["friction_ratio_single_support_p95"] == pytest.approx(np.percentile(ratios, 95))
    assert use["friction_ratio_single_support_max"] == pytest.approx(0.6)
    none = friction_use({**log, "fell": np.ones(n, dtype=bool)})
    assert none["friction_ratio_single_support_ticks"] == 0
    assert none["friction_ratio_single_support_p95"] is None


@pytest.mark.parametrize(
    ("radius", "model"), [(0.0, "fixed"), (0.1, "fixed"), (0.04, "sole_corners")]
)
def test_slide_reading_is_what_the_predictor_takes_from_a_slide(radius: float, model: str) -> None:
    """On scripted sliding ticks of a lone foot (seeded wrenches and foot accelerations, an
    ankle sensor 0.124 m above a sole centred 1 cm behind it), the reading over the floor's mu
    is, tick by tick, the Coulomb estimate that the slip predictor itself takes from a one-tick
    slip of that sample (Step 5, Eq. 58, from a prior above it), divided by mu; ticks in double
    support, unloaded, not sliding or after the fall are left out."""
    from slipwalk.estimation.config import EstimatorConfig, FrictionPrior
    from slipwalk.estimation.slip_predictor import FootSlipPredictor
    from slipwalk.estimation.torsion import corner_torsion_radius, sole_torsion

    rng = np.random.default_rng(17)
    n, mu = 40, 0.08
    masses = (2.0, 2.5)
    ankle = ((0.01, 0.0, 0.124), (0.01, 0.0, 0.124))
    sole = (0.24, 0.15)
    wrench = np.zeros((n, 6))
    fz = rng.uniform(400.0, 1200.0, n)
    wrench[:, 0:2] = rng.uniform(-0.06, 0.06, (n, 2)) * fz[:, None]
    wrench[:, 2] = fz
    cop = rng.uniform([-0.1, -0.06], [0.1, 0.06], (n, 2)) - [0.01, 0.0]  # from the ankle
    h = 0.124
    wrench[:, 3] = cop[:, 1] * fz + h * wrench[:, 1]
    wrench[:, 4] = -cop[:, 0] * fz - h * wrench[:, 0]
    wrench[:, 5] = rng.uniform(-8.0, 8.0, n) + cop[:, 0] * wrench[:, 1] - cop[:, 1] * wrench[:, 0]
    accel = np.zeros((n, 3))
    accel[:, :2] = rng.uniform(-3.0, 3.0, (n, 2))
    sliding = np.full(n, 0.1)
    sliding[3] = 0.0  # sticks
    contact_left = np.ones(n, dtype=bool)
    contact_right = np.zeros(n, dtype=bool)
    contact_right[5] = True  # double support
    normal = fz.copy()
    normal[7] = 100.0  # unloaded
    fell = np.zeros(n, dtype=bool)
    fell[35:] = True
    log = {
        "t": np.arange(n) * 0.001,
        "fell": fell,
        "left.true_contact": contact_left,
        "right.true_contact": contact_right,
        "right.true_normal_force": np.zeros(n),
        "right.true_mu": np.full(n, mu),
        "right.sliding_speed": np.zeros(n),
        "right.wrench": np.zeros((n, 6)),
        "right.foot_accel": np.zeros((n, 3)),
        "left.true_normal_force": normal,
        "left.true_mu": np.full(n, mu),
        "left.sliding_speed": sliding,
        "left.wrench": wrench,
        "left.foot_accel": accel,
    }
    got = slide_friction_reading(
        log,
        foot_masses=masses,
        ankle_in_sole=ankle,
        sole_size=sole,
        torsion_radius=radius,
        torsion_radius_model=model,
        slip_speed=0.02,
    )
    cfg = EstimatorConfig(
        axes="norm",
        domain="coefficient",
        torsion_radius=radius,
        torsion_radius_model=model,  # type: ignore[arg-type]
        foot_mass=masses[0],
        accel_threshold=0.01,
        detection_time=0.0,
        contact_settle_time=0.0,
        coefficient=FrictionPrior(coulomb=5.0, static=5.0, stribeck=0.0, margin=0.02),
    )
    expected = []
    for k in sorted(set(range(35)) - {3, 5, 7}):
        p = FootSlipPredictor(cfg)
        w = wrench[k]
        for _ in range(60):  # settled contact, sticking
            p.update(0.0, 0.0, w[2], 0.0, 0.0, mz=0.0)
        torsion = sole_torsion(*w, h)
        rho = corner_torsion_radius(cop[k, 0] + 0.01, cop[k, 1], 0.12, 0.075)
        # the detector fires (|a| over its threshold): the slip's friction is F_t - m_f a
        p.update(-w[0], -w[1], w[2], accel[k, 0], accel[k, 1], mz=torsion, rho=rho)
        expected.append(p.axes[0].f_c / mu)
    assert got["slide_reading_ticks"] == len(expected)
    assert got["slide_reading_over_mu_median"] == pytest.approx(np.median(expected), rel=1e-9)
    assert got["slide_reading_over_mu_p25"] == pytest.approx(np.percentile(expected, 25), rel=1e-9)


def test_the_lone_foot_carries_the_ratio_of_the_com_motion(short_walk) -> None:
    """Newton on the whole robot: with one foot on the ground, its force is m (c'' + g), so its
    tangential-to-normal ratio is |c''_xy| / (g + c''_z) of the true CoM (twice
    differentiated, Savitzky-Golay over 31 ms). Measured: within 0.001 at the median on the
    brisk and slow gaits; a force of the other foot, a wrong frame or a missing component is
    off by more than the ratio itself (0.02-0.08)."""
    metrics, log, settings, _ = short_walk
    acc = scipy.signal.savgol_filter(
        log["com_position"].astype(np.float64),
        31,
        3,
        deriv=2,
        delta=settings.sim.dt_physics,
        axis=0,
    )
    from_com = np.hypot(acc[:, 0], acc[:, 1]) / (settings.sim.gravity + acc[:, 2])
    diffs, ratios, newton = [], [], []
    for f, other in (("left", "right"), ("right", "left")):
        fn = log[f"{f}.true_normal_force"].astype(np.float64)
        alone = log[f"{f}.true_contact"] & ~log[f"{other}.true_contact"] & (fn > 30.0)
        alone[:50] = alone[-50:] = False  # the filter's ends
        ratio = log[f"{f}.true_tangential_force"][alone] / fn[alone]
        ratios.append(ratio)
        newton.append(from_com[alone])
        diffs.append(np.abs(ratio - from_com[alone]))
    assert metrics["friction_ratio_single_support_ticks"] > 0
    assert np.median(np.concatenate(ratios)) > 0.01  # the CoM does accelerate on the foot
    assert np.median(np.concatenate(diffs)) < 0.005
    median_from_com = float(np.median(np.concatenate(newton)))
    assert abs(metrics["friction_ratio_single_support_median"] - median_from_com) < 0.005
