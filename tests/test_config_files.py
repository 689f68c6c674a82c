"""The shipped configurations are found by name from any folder; paths keep working."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from slipwalk.cli import main
from slipwalk.core.config_files import find_config, shipped_config_dir, shipped_configs
from slipwalk.core.errors import InputFileError

ROOT = Path(__file__).resolve().parent.parent


def test_the_shipped_configurations_are_the_repositorys() -> None:
    assert shipped_config_dir().resolve() == (ROOT / "configs").resolve()
    shipped = shipped_configs()
    on_disk = {
        folder.name: sorted(p.stem for p in folder.glob("*.toml"))
        for folder in (ROOT / "configs").iterdir()
        if folder.is_dir()
    }
    assert shipped == on_disk


@pytest.mark.parametrize(
    ("text", "kind", "expected"),
    [
        ("patch_course", "scenarios", "scenarios/patch_course.toml"),
        ("patch_course.toml", "scenarios", "scenarios/patch_course.toml"),
        ("configs/scenarios/default.toml", "scenarios", "scenarios/default.toml"),
        ("reactions/oracle", "scenarios", "reactions/oracle.toml"),
        ("talos", "robots", "robots/talos.toml"),
        ("default", "tune", "tune/default.toml"),
    ],
)
def test_names_and_root_paths_find_the_shipped_file_from_any_folder(
    text: str, kind: str, expected: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    found = find_config(text, kind)
    assert found.resolve() == (ROOT / "configs" / expected).resolve()


def test_an_existing_file_wins_over_a_shipped_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "patch_course").write_text("[run]\nduration = 1.0\n")
    assert find_config("patch_course", "scenarios") == Path("patch_course")


def test_an_unknown_name_lists_what_ships(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputFileError) as info:
        find_config("patch_corse", "scenarios")
    message = str(info.value)
    assert message.startswith("patch_corse: ")
    assert "patch_course" in message and "\n" not in message


def test_the_commands_find_configs_from_another_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["config"]) == 0  # no --config: the defaults
    assert "goal_distance = 4.5" not in capsys.readouterr().out
    assert main(["config", "--config", "patch_course"]) == 0
    assert "goal_distance = 4.5" in capsys.readouterr().out
    assert main(["config", "--list"]) == 0
    listed = capsys.readouterr().out
    assert "scenarios: " in listed and "patch_course" in listed
    assert main(["config", "--config", "no_such_scenario"]) == 2
    assert "no_such_scenario" in capsys.readouterr().err


def test_one_import_name() -> None:
    """The libraries are beneath slipwalk; their directory names are not import names."""
    for lib in ("sim", "controller", "estimation"):
        assert importlib.util.find_spec(f"slipwalk.{lib}") is not None
    for name in ("sim", "controller", "estimation"):
        assert importlib.util.find_spec(name) is None, name
