"""``slipwalk tune --storage postgresql://...``: a real PostgreSQL server (started here with
initdb/pg_ctl) holds one study that two workers share: N complete trials, none counted twice,
none lost; a trial whose worker stopped beating is failed and retried once; bad or unreachable
storages are one-line user errors that never show the password."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import optuna
import pytest
from services import free_port, postgres_server
from test_tune import PATCH, SPACE, Walks, _tune, walks  # noqa: F401 - the fixture

from slipwalk.cli import main
from slipwalk.core.errors import UserError
from slipwalk.study_storage import check_storage_url, shown_url, sqlalchemy_url
from slipwalk.tune import TuneSetup
from slipwalk.tune import study as tune_module
from slipwalk.tune.study import _work

COMPLETE = optuna.trial.TrialState.COMPLETE


@pytest.fixture(scope="module")
def database() -> Iterator[str]:
    with postgres_server() as url:
        yield url


def _study(url: str, name: str) -> optuna.Study:
    return optuna.load_study(study_name=name, storage=sqlalchemy_url(url))


def _setup(out: Path, database: str, study: str, trials: int, sampler: str) -> TuneSetup:
    """A worker's view of a study on the patch course, seeds 0 and 1."""
    return TuneSetup(
        out=str(out),
        study_name=study,
        courses=(PATCH,),
        seeds=(0, 1),
        overrides=('reactions.mode="slip_aware"',),
        space=SPACE,
        trials=trials,
        jobs=0,
        sampler=sampler,
        sampler_seed=0,
        storage=database,
    )


def test_two_workers_share_one_postgresql_study(
    database: str,
    tmp_path: Path,
    walks: Walks,  # noqa: F811
) -> None:
    out = tmp_path / "t"
    _tune(out, trials=1, holdout_courses=[], storage=database, study_name="shared")
    setup = _setup(out, database, "shared", trials=8, sampler="tpe")
    workers = [threading.Thread(target=_work, args=(setup, i)) for i in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    trials = _study(database, "shared").trials
    complete = [t for t in trials if t.state == COMPLETE]
    assert 8 <= len(complete) <= 9  # 9: two trials started in the same instant
    assert len({t.number for t in trials}) == len(trials)  # no trial twice
    # Every complete trial walked its 2 walks once, and no walk ran for a trial not recorded.
    assert len(walks.ran) == 2 * len(complete)
    assert not (out / "study.db").exists()


def test_a_trial_that_stopped_beating_is_retried_once(
    database: str,
    tmp_path: Path,
    walks: Walks,  # noqa: F811
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(tune_module, "_HEARTBEAT_S", 1)
    monkeypatch.setattr(tune_module, "_GRACE_S", 1)
    out = tmp_path / "t"
    _tune(out, trials=2, holdout_courses=[], storage=database, study_name="stale")
    setup = _setup(out, database, "stale", trials=2, sampler="random")
    # A worker that starts a trial, beats once and dies (no Python left to mark it failed).
    storage = tune_module._storage(setup)
    study = optuna.load_study(study_name="stale", storage=storage)
    with pytest.warns(UserWarning, match="Heartbeat"):  # ask() without optimize()
        dead = study.ask(
            {"reactions.governor.sigma_min": optuna.distributions.FloatDistribution(0.2, 0.8)}
        )
        storage.record_heartbeat(dead._trial_id)
    time.sleep(2.5)
    result = _tune(out, trials=3, holdout_courses=[], storage=database, study_name="stale")
    trials = _study(database, "stale").trials
    assert trials[dead.number].state == optuna.trial.TrialState.FAIL
    retries = [t for t in trials if t.system_attrs.get("failed_trial") == dead.number]
    assert len(retries) == 1 and retries[0].state == COMPLETE
    assert (
        retries[0].params["reactions.governor.sigma_min"]
        == dead.params["reactions.governor.sigma_min"]
    )
    assert result.complete == 3


def test_bad_storages_are_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for url in ("mysql://u@h/db", "postgresql://", "postgresql://h:port/db", "sqlite://"):
        with pytest.raises(UserError, match="expected sqlite:///PATH"):
            check_storage_url(url)
    assert shown_url("postgresql://me:s3cret@db:5432/x") == "postgresql://me:***@db:5432/x"
    base = ["tune", "--trials", "1", "--jobs", "0", "--no-holdout", "-q"]
    assert main([*base, "--out", str(tmp_path / "a"), "--storage", "mysql://x/y"]) == 2
    err = capsys.readouterr().err
    assert "--storage" in err and "postgresql://USER" in err and err.count("\n") == 1
    unreachable = f"postgresql://me:s3cret@127.0.0.1:{free_port()}/study"
    assert main([*base, "--out", str(tmp_path / "b"), "--storage", unreachable]) == 2
    err = capsys.readouterr().err
    assert "cannot open the study's database" in err and err.count("\n") == 1, err
    assert "s3cret" not in err and "Traceback" not in err
