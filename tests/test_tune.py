"""slipwalk tune: Pareto front, trade-off, TOML export, holdout, resume, interrupts, workers.

Every walk is an analytic stand-in (monkeypatched ``slipwalk.parallel_runs.run_settings``,
run in the trial's process with ``jobs=0``): the orchestration is tested, not the walker.
"""

from __future__ import annotations

import csv
import json
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import pytest

from slipwalk import parallel_runs
from slipwalk.cli import main
from slipwalk.core.config import load_config
from slipwalk.core.errors import UserError
from slipwalk.outputs import prepare_out_dir, write_json
from slipwalk.settings import Settings
from slipwalk.tune import (
    CourseSpec,
    TuneSetup,
    aggregate,
    choose,
    course_speed,
    pareto_front,
    tune,
)
from slipwalk.tune.study import _work
from slipwalk.tune_config import TuneConfig, TuneParam, load_tune_config

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "configs" / "scenarios"
PATCH = CourseSpec("patch_course", str(SCENARIOS / "patch_course.toml"))
LOW_HIGH = CourseSpec("low_to_high", str(SCENARIOS / "low_to_high.toml"))

#: A small space: a cheap study that still has a trade-off (slip against speed).
SPACE = TuneConfig(
    false_alarms_limit=0.5,
    params=(
        TuneParam(key="reactions.governor.sigma_min", low=0.2, high=0.8),
        TuneParam(key="estimator.accel_threshold", low=0.3, high=5.0, log=True),
        TuneParam(
            key="reactions.governor.slip_attack_factor",
            low=0.5,
            high=1.0,
            relative_to="reactions.governor.attack_factor",
        ),
    ),
)


def fake_walk(settings: Any, out_dir: str) -> dict[str, Any]:
    """Deterministic: slower (low sigma_min) slips less; a low Tr raises false alarms."""
    s = settings.reactions.governor.sigma_min
    tr = settings.estimator.accel_threshold
    seed = settings.run.seed
    goal = settings.run.goal_distance
    fell = s > 0.7 and seed == 0
    speed = 0.1 + 0.4 * s
    metrics = {
        "fell": fell,
        "time_to_goal_s": None if fell else goal / speed,
        "distance_m": 1.0 if fell else goal,
        "duration_s": 5.0 if fell else goal / speed,
        "walking_speed_mps": speed,
        "slip_distance_m": 0.2 * s + 0.01 * seed,
        "false_alarms_per_step": 0.25 / tr,
        "mode": settings.reactions.mode,
        "slip_attack_factor": settings.reactions.governor.slip_attack_factor,
        "interrupted": False,
    }
    write_json(prepare_out_dir(out_dir) / "metrics.json", metrics)
    return metrics


class Walks:
    """The stand-in, counting the walks run; ``fail_at`` makes the n-th walk raise."""

    def __init__(self) -> None:
        self.ran: list[str] = []
        self.fail_at: int | None = None
        self.exc: Callable[[], BaseException] = KeyboardInterrupt
        self.lock = threading.Lock()

    def __call__(self, settings: Any, out_dir: str) -> dict[str, Any]:
        with self.lock:
            self.ran.append(out_dir)
            if self.fail_at is not None and len(self.ran) == self.fail_at:
                raise self.exc()
        return fake_walk(settings, out_dir)


@pytest.fixture
def walks(monkeypatch: pytest.MonkeyPatch) -> Walks:
    w = Walks()
    monkeypatch.setattr(parallel_runs, "run_settings", w)
    optuna.logging.set_verbosity(optuna.logging.ERROR)
    return w


def _tune(out: Path, **kwargs: Any) -> Any:
    args: dict[str, Any] = dict(
        courses=[PATCH],
        seeds=[0, 1],
        holdout_courses=[LOW_HIGH],
        holdout_seeds=[5],
        space=SPACE,
        trials=6,
        workers=1,
        jobs=0,
        progress=False,
    )
    args.update(kwargs)
    return tune(out, **args)


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def _study(out: Path) -> optuna.Study:
    return optuna.load_study(study_name="slipwalk", storage=f"sqlite:///{out / 'study.db'}")


def _complete(out: Path) -> list[optuna.trial.FrozenTrial]:
    return _study(out).get_trials(states=(optuna.trial.TrialState.COMPLETE,))


def test_pareto_front_is_the_non_dominated_set() -> None:
    rng = np.random.default_rng(0)
    entries = [
        {
            "trial": i,
            "falls": float(rng.integers(0, 3)) / 2,
            "slip_distance_m": float(rng.random()),
            "speed_mps": float(rng.random()),
        }
        for i in range(40)
    ]

    def dominates(a: dict[str, Any], b: dict[str, Any]) -> bool:
        ge = (
            a["falls"] <= b["falls"]
            and a["slip_distance_m"] <= b["slip_distance_m"]
            and a["speed_mps"] >= b["speed_mps"]
        )
        return ge and (a["falls"], a["slip_distance_m"], -a["speed_mps"]) != (
            b["falls"],
            b["slip_distance_m"],
            -b["speed_mps"],
        )

    front = pareto_front(entries)
    numbers = {e["trial"] for e in front}
    for e in entries:
        dominated = any(dominates(o, e) for o in entries)
        assert (e["trial"] in numbers) is not dominated, e
    best = choose(front)
    assert best is not None
    assert best["falls"] == min(e["falls"] for e in entries)
    same_falls = [e for e in front if e["falls"] == best["falls"]]
    assert best["slip_distance_m"] == min(e["slip_distance_m"] for e in same_falls)
    assert choose([]) is None
    tie = [
        {"trial": 3, "falls": 0.0, "slip_distance_m": 0.1, "speed_mps": 0.2},
        {"trial": 1, "falls": 0.0, "slip_distance_m": 0.1, "speed_mps": 0.3},
    ]
    assert choose(tie) == tie[1]
    close = [
        {"trial": 0, "falls": 0.0, "slip_distance_m": 0.100, "speed_mps": 0.2},
        {"trial": 1, "falls": 0.0, "slip_distance_m": 0.108, "speed_mps": 0.3},
        {"trial": 2, "falls": 0.0, "slip_distance_m": 0.200, "speed_mps": 0.5},
        {"trial": 3, "falls": 0.5, "slip_distance_m": 0.010, "speed_mps": 0.6},
    ]
    assert choose(close)["trial"] == 0  # type: ignore[index]
    assert choose(close, slip_tolerance=0.1)["trial"] == 1  # type: ignore[index]
    assert choose(close, slip_tolerance=1.0)["trial"] == 2  # type: ignore[index]


def test_course_speed() -> None:
    crossed = {"goal_distance_m": 3.5, "crossed": True, "time_to_goal_s": 7.0}
    assert course_speed(crossed) == pytest.approx(0.5)
    fell = {"goal_distance_m": 3.5, "crossed": False, "distance_m": 2.0, "time_limit_s": 40.0}
    assert course_speed(fell) == pytest.approx(0.05)
    assert course_speed({"goal_distance_m": 0.0, "walking_speed_mps": 0.3}) == 0.3
    rows: list[dict[str, Any]] = [
        {"status": "ok", "fell": True, "slip_distance_m": 0.2, "false_alarms_per_step": None},
        {"status": "ok", "fell": False, "slip_distance_m": 0.4, "false_alarms_per_step": 1.0},
        {"status": "error"},
    ]
    figures = aggregate(rows)
    assert figures["falls"] == 0.5 and figures["errors"] == 1
    assert figures["slip_distance_m"] == pytest.approx(0.3)
    assert figures["false_alarms_per_step"] == pytest.approx(0.5)


def test_tune_exports_and_holdout(tmp_path: Path, walks: Walks) -> None:
    out = tmp_path / "t"
    result = _tune(out)
    assert result.complete == 6 and result.failed == 0
    assert len(walks.ran) == 6 * 2 + 2  # 6 trials x 2 seeds, holdout 2 configs x 1 walk

    # Trial 0 is the configuration's own values (the baseline), in slip_aware mode.
    trials = _complete(out)
    base = load_config(Settings, PATCH.path, ['reactions.mode="slip_aware"'])
    first = trials[0].user_attrs["config_values"]
    assert trials[0].user_attrs.get("baseline") is True
    assert first["reactions.governor.sigma_min"] == base.reactions.governor.sigma_min
    assert (
        first["reactions.governor.slip_attack_factor"] == base.reactions.governor.slip_attack_factor
    )
    for t in trials:
        values = t.user_attrs["config_values"]
        a = base.reactions.governor.attack_factor
        assert values["reactions.governor.slip_attack_factor"] <= a
        assert t.values[0] == pytest.approx(
            0.5 if values["reactions.governor.sigma_min"] > 0.7 else 0.0
        )
        assert t.user_attrs["constraints"][0] == pytest.approx(
            0.25 / values["estimator.accel_threshold"] - 0.5
        )

    # pareto.csv: feasible, non-dominated, one chosen by the rule.
    front = _csv(out / "pareto.csv")
    assert front and all(r["feasible"] == "True" for r in front)
    assert sum(r["chosen"] == "True" for r in front) == 1
    feasible = [
        {
            "trial": t.number,
            "falls": t.values[0],
            "slip_distance_m": t.values[1],
            "speed_mps": t.values[2],
        }
        for t in trials
        if t.user_attrs["constraints"][0] <= 0
    ]
    assert {int(r["trial"]) for r in front} == {e["trial"] for e in pareto_front(feasible)}
    best = choose(pareto_front(feasible), SPACE.slip_tolerance)
    assert best is not None and result.chosen["trial"] == best["trial"]
    assert len(_csv(out / "trials.csv")) == 6
    assert (out / "pareto.png").stat().st_size > 1000

    # tuned.toml loads and is the chosen trial's configuration of the first course.
    tuned = load_config(Settings, out / "tuned.toml")
    values = result.chosen["values"]
    overrides = ['reactions.mode="slip_aware"'] + [f"{k}={v!r}" for k, v in values.items()]
    assert tuned == load_config(Settings, PATCH.path, overrides)
    assert "include" in (out / "tuned.toml").read_text()

    # holdout.json: the default and the tuned configuration on the held-out walk.
    h = json.loads((out / "holdout.json").read_text())
    assert h["courses"] == ["low_to_high"] and h["seeds"] == [5]
    assert h["default"]["runs"] == 1 == h["tuned"]["runs"]
    assert h["tuned"]["trial"] == result.chosen["trial"]
    assert h["tuned"]["values"] == values
    held = _csv(out / "holdout.csv")
    assert {r["config"] for r in held} == {"default", h["tuned"]["config"]}
    assert all(r["course"] == "low_to_high" and r["seed"] == "5" for r in held)


def test_tune_resumes_without_counting_twice(tmp_path: Path, walks: Walks) -> None:
    out = tmp_path / "t"
    _tune(out, trials=3)
    first = len(walks.ran)
    _tune(out, trials=3)
    assert len(walks.ran) == first  # nothing left: only the exports
    result = _tune(out, trials=5)
    assert result.complete == 5
    tuning = [w for w in walks.ran if "patch_course" in w]
    held = [w for w in walks.ran if "low_to_high" in w]
    assert len(tuning) == 5 * 2 and len(set(tuning)) == 10  # each trial's walks once
    assert len(set(held)) == len(held) <= 3  # the default's holdout walk is not run again
    numbers = [t.number for t in _study(out).trials]
    assert numbers == list(range(len(numbers)))


def test_interrupted_trial_fails_and_is_retried_with_its_walks(
    tmp_path: Path, walks: Walks
) -> None:
    out = tmp_path / "t"
    walks.fail_at = 6  # the 2nd walk of trial 2 (trials of 2 walks, no holdout yet)
    with pytest.raises(KeyboardInterrupt):
        _tune(out, trials=4)
    study = _study(out)
    states = [t.state for t in study.trials]
    assert states == [optuna.trial.TrialState.COMPLETE] * 2 + [optuna.trial.TrialState.FAIL]
    assert study.trials[2].user_attrs["failure"] == "interrupted"
    cut = study.trials[2]
    walks.fail_at = None
    ran = len(walks.ran)
    result = _tune(out, trials=4)
    assert result.complete == 4
    retry = next(t for t in _study(out).trials if t.user_attrs.get("retry_of") == 2)
    assert retry.params == cut.params and retry.state == optuna.trial.TrialState.COMPLETE
    # The retry re-ran the interrupted walk only; one more trial; the holdout's 2 walks.
    assert len(walks.ran) - ran == 1 + 2 + 2
    assert len([t for t in _study(out).trials if t.user_attrs.get("retry_of") == 2]) == 1


def test_crashed_walk_fails_its_trial_and_the_study_goes_on(tmp_path: Path, walks: Walks) -> None:
    out = tmp_path / "t"
    walks.fail_at = 3
    walks.exc = lambda: RuntimeError("boom")
    result = _tune(out, trials=3, holdout_courses=[])
    assert result.complete == 3 and result.failed == 1
    failed = [t for t in _study(out).trials if t.state == optuna.trial.TrialState.FAIL]
    assert failed[0].user_attrs["failure"] == "error"
    assert "RuntimeError: boom" in failed[0].user_attrs["error"]
    ran = len(walks.ran)
    _tune(out, trials=3, holdout_courses=[])  # not retried: a crash would crash again
    assert len(walks.ran) == ran


def test_no_feasible_trial_means_no_tuned_toml(
    tmp_path: Path, walks: Walks, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "t"
    space = TuneConfig(false_alarms_limit=0.0, params=SPACE.params)
    result = _tune(out, trials=2, space=space)
    assert result.chosen is None and result.holdout is None and result.pareto == []
    assert not (out / "tuned.toml").exists() and not (out / "holdout.json").exists()
    assert len(_csv(out / "trials.csv")) == 2


def test_workers_share_one_study(tmp_path: Path, walks: Walks) -> None:
    """Two workers (threads here, processes in use) on one storage: N trials, not 2N."""
    out = tmp_path / "t"
    _tune(out, trials=1, holdout_courses=[])
    setup = TuneSetup(
        out=str(out),
        study_name="slipwalk",
        courses=(PATCH,),
        seeds=(0, 1),
        overrides=('reactions.mode="slip_aware"',),
        space=SPACE,
        trials=7,
        jobs=0,
        sampler="tpe",
        sampler_seed=0,
    )
    threads = [threading.Thread(target=_work, args=(setup, i)) for i in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    complete = _complete(out)
    assert 7 <= len(complete) <= 8  # 8: two trials started in the same instant
    assert len(walks.ran) == 2 * len(complete)


def test_bad_inputs_are_user_errors(tmp_path: Path, walks: Walks) -> None:
    with pytest.raises(UserError, match="is also a tuning walk"):
        _tune(tmp_path / "a", holdout_courses=[PATCH], holdout_seeds=[1])
    bad = TuneConfig(params=(TuneParam(key="estimator.acel_threshold", low=1.0, high=2.0),))
    with pytest.raises(UserError, match=r"estimator\.accel_threshold"):
        _tune(tmp_path / "b", space=bad)
    _tune(tmp_path / "c", trials=1, holdout_courses=[])
    with pytest.raises(UserError, match="another seeds"):
        _tune(tmp_path / "c", trials=1, seeds=[0, 2], holdout_courses=[])
    assert walks.ran and all("/c/" in w for w in walks.ran)


def test_default_space_file_matches_the_code() -> None:
    assert load_tune_config(ROOT / "configs" / "tune" / "default.toml") == TuneConfig()
    base = load_config(Settings, PATCH.path, ['reactions.mode="slip_aware"'])
    from slipwalk.tune import baseline_params

    assert len(baseline_params(TuneConfig(), base)) == len(TuneConfig().params)


def test_cli_tune(tmp_path: Path, walks: Walks, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    space = tmp_path / "space.toml"
    space.write_text(
        "[tune]\nfalse_alarms_limit = 0.5\n"
        '[[tune.params]]\nkey = "reactions.governor.sigma_min"\nlow = 0.2\nhigh = 0.8\n'
    )
    argv = ["tune", "--out", str(out), "--trials", "3", "--jobs", "0", "--space", str(space)]
    argv += ["--holdout-courses", "low_to_high", "--holdout-seeds", "7", "-q"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "3 complete trials" in text and "chosen: trial" in text and "holdout" in text
    assert (out / "tuned.toml").is_file() and (out / "holdout.json").is_file()
    assert main([*argv, "--config", str(SCENARIOS / "default.toml")]) == 2
    assert "--courses" in capsys.readouterr().err
    assert main([*argv, "--courses", "patch_course:3"]) == 2
