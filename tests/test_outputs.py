"""Output folders: a run never mixes with another one, and summaries are written atomically."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from slipwalk.cli import main
from slipwalk.core.errors import OutputDirError
from slipwalk.outputs import claim_out_dir, detect_run, write_json, write_text_atomic

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "synthetic_foot.csv"


def fake_run(folder: Path, command: str) -> Path:
    """A folder as ``slipwalk command`` (and report, view) leaves it, plus a user's file."""
    folder.mkdir(parents=True, exist_ok=True)
    files = {
        "walk": ["metrics.json", "log/chunk_0000.npz", "urdf/robot.urdf"],
        "estimate": ["estimates.csv", "summary.json"],
        "course": ["course.json", "runs.csv", "course.png", "runs/none_mu0.100_s0/metrics.json"],
        "sweep": ["sweep.json", "sweep.csv", "summary.csv", "runs/a_s0/metrics.json"],
        "tune": ["study.db", "tune.json", "trials.csv", "walks/c/tuning.csv"],
        "bench": ["bench.json"],
    }[command]
    for name in [*files, "config.toml", "report/index.html", "view.html", "notes.txt"]:
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("x\n")
    (folder / "config.toml").write_text(f"# Resolved configuration of `slipwalk {command}` (...)\n")
    return folder


@pytest.mark.parametrize("command", ["walk", "estimate", "course", "sweep", "tune", "bench"])
def test_each_kind_of_folder_is_recognised(tmp_path: Path, command: str) -> None:
    assert detect_run(fake_run(tmp_path / command, command)) == command
    only_config = tmp_path / f"{command}-interrupted"
    only_config.mkdir()
    (only_config / "config.toml").write_text(f"# Resolved configuration of `slipwalk {command}`\n")
    assert detect_run(only_config) == command


def test_empty_missing_and_foreign_folders_are_free(tmp_path: Path) -> None:
    assert detect_run(tmp_path / "missing") is None
    assert detect_run(tmp_path) is None
    (tmp_path / "notes.txt").write_text("mine\n")
    assert claim_out_dir(tmp_path, "walk") == tmp_path
    assert (tmp_path / "notes.txt").read_text() == "mine\n"


@pytest.mark.parametrize(
    ("command", "found"),
    [("walk", "walk"), ("walk", "estimate"), ("estimate", "walk"), ("course", "sweep")],
)
def test_a_folder_with_another_run_is_refused(tmp_path: Path, command: str, found: str) -> None:
    folder = fake_run(tmp_path / "d", found)
    before = sorted(p.relative_to(folder) for p in folder.rglob("*"))
    with pytest.raises(OutputDirError) as info:
        claim_out_dir(folder, command)
    assert str(info.value).startswith(f"{folder}: holds the outputs of ")
    assert f"`slipwalk {found}` run" in str(info.value) and "--overwrite" in str(info.value)
    assert sorted(p.relative_to(folder) for p in folder.rglob("*")) == before


@pytest.mark.parametrize("command", ["course", "sweep", "tune", "bench"])
def test_resuming_commands_keep_their_own_run(tmp_path: Path, command: str) -> None:
    folder = fake_run(tmp_path / "d", command)
    before = sorted(p.relative_to(folder) for p in folder.rglob("*"))
    claim_out_dir(folder, command)
    assert sorted(p.relative_to(folder) for p in folder.rglob("*")) == before


@pytest.mark.parametrize("found", ["walk", "course", "tune"])
def test_overwrite_deletes_the_old_run_and_nothing_else(tmp_path: Path, found: str) -> None:
    folder = fake_run(tmp_path / "d", found)
    claim_out_dir(folder, "walk" if found != "course" else "course", overwrite=True)
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt"]


def test_estimate_cli_refuses_then_overwrites(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "est"
    assert main(["estimate", str(EXAMPLE), "--out", str(out), "-q"]) == 0
    (out / "report").mkdir()
    (out / "report" / "index.html").write_text("old report\n")
    capsys.readouterr()
    assert main(["estimate", str(EXAMPLE), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"slipwalk: error: {out}: holds the outputs of an earlier `slipwalk estimate` run; give "
        "a new or empty --out folder, or --overwrite to delete that run's outputs first\n"
    )
    assert main(["estimate", str(EXAMPLE), "--out", str(out), "--overwrite", "-q"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["config.toml", "estimates.csv", "summary.json"]


def test_walk_cli_refuses_an_existing_walk_before_simulating(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = fake_run(tmp_path / "w", "walk")
    assert main(["walk", "--duration", "0.1", "--out", str(folder)]) == 2
    assert "holds the outputs of an earlier `slipwalk walk` run" in capsys.readouterr().err
    assert (folder / "report" / "index.html").is_file() and (folder / "view.html").is_file()


def test_sweep_cli_refuses_a_walk_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = fake_run(tmp_path / "w", "walk")
    assert main(["sweep", "--out", str(folder), "--jobs", "0"]) == 2
    assert "holds the outputs of a `slipwalk walk` run" in capsys.readouterr().err


def test_atomic_writes_keep_the_old_file_on_failure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "summary.json"
    write_json(target, {"a": 1, "b": float("nan")})
    assert json.loads(target.read_text()) == {"a": 1, "b": None}

    def broken_replace(src: str, dst: str) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError, match="No space left"):
        write_text_atomic(target, "half")
    assert json.loads(target.read_text()) == {"a": 1, "b": None}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_resolved_config_leaves_no_temporary_file(tmp_path: Path) -> None:
    out = tmp_path / "o"
    assert main(["estimate", str(EXAMPLE), "--out", str(out), "-q"]) == 0
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]
    text = (out / "config.toml").read_text()
    assert text.startswith("# Resolved configuration of `slipwalk estimate`")
    assert oct((out / "config.toml").stat().st_mode & 0o777) == "0o644"
