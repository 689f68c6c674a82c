"""Configuration: typed, frozen, validated; errors name the file, the key, the value and
what is allowed."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import pytest

from slipwalk.core.config import (
    describe_keys,
    dump_toml,
    from_mapping,
    load_config,
    parse_override,
    to_mapping,
)
from slipwalk.core.errors import ConfigError, FieldError, InputFileError
from slipwalk.estimation.config import EstimatorConfig, FrictionPrior
from slipwalk.settings import Settings

CONFIGS = Path(__file__).resolve().parent.parent / "configs"


def write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_defaults_are_frozen_and_valid() -> None:
    s = Settings()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.estimator.foot_mass = 3.0  # type: ignore[misc]
    assert s.estimator.prior is s.estimator.force


def test_every_key_documented_with_unit_and_default() -> None:
    rows = describe_keys(Settings)
    assert len(rows) > 20
    for key, default, unit, doc in rows:
        assert unit and doc and default, key
    # The docstring of each section lists its keys with their units.
    for f in dataclasses.fields(EstimatorConfig):
        assert f"{f.name} = " in (EstimatorConfig.__doc__ or "")


def test_unknown_key_suggests_the_closest(tmp_path: Path) -> None:
    p = write(tmp_path, "[estimator]\naccel_treshold = 1.0\n")
    with pytest.raises(ConfigError) as e:
        load_config(Settings, p)
    msg = str(e.value)
    assert str(p) in msg and "estimator.accel_treshold" in msg
    assert "did you mean 'estimator.accel_threshold'" in msg
    assert e.value.key == "estimator.accel_treshold"


def test_unknown_section(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="did you mean 'estimator'"):
        load_config(Settings, write(tmp_path, "[estimatr]\naxes = 'xy'\n"))


@pytest.mark.parametrize(
    ("text", "key", "allowed"),
    [
        ("[estimator]\nfoot_mass = -1.0\n", "estimator.foot_mass", "> 0, in kg"),
        ("[estimator]\naccel_threshold = nan\n", "estimator.accel_threshold", "finite"),
        ("[estimator]\ncontact_threshold = 'high'\n", "estimator.contact_threshold", "number"),
        ("[estimator]\naxes = 'cone'\n", "estimator.axes", "one of 'xy', 'norm'"),
        ("[estimator]\naccel_bias = [0.1]\n", "estimator.accel_bias", "2 numbers"),
        ("[estimator.force]\nmargin = 50.0\n", "estimator.force.margin", "<= coulomb = 20"),
        ("[estimator.coefficient]\ncoulomb = -0.2\n", "estimator.coefficient.coulomb", ">= 0"),
        ("[log]\nforce_sign = [1, 2, 1]\n", "log.force_sign", "each 1 or -1"),
        ("[estimator]\nforce = 3\n", "estimator.force", "table"),
    ],
)
def test_bad_values_name_file_key_value_and_allowed(
    tmp_path: Path, text: str, key: str, allowed: str
) -> None:
    p = write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        load_config(Settings, p)
    msg = str(e.value)
    assert msg.startswith(str(p)), msg
    assert key in msg and allowed in msg, msg


def test_override_errors_name_set(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as e:
        load_config(Settings, write(tmp_path, ""), ["estimator.accel_threshold=nan"])
    assert str(e.value).startswith("--set:") and "estimator.accel_threshold = nan" in str(e.value)
    with pytest.raises(ConfigError, match=r"expected section\.key=value"):
        load_config(Settings, None, ["estimator.axes"])


def test_overrides_and_includes_merge_in_order(tmp_path: Path) -> None:
    write(tmp_path, "[estimator]\naxes = 'norm'\nfoot_mass = 3.0\n", "base.toml")
    p = write(
        tmp_path,
        "include = ['base.toml']\n[estimator]\nfoot_mass = 4.0\n"
        "[estimator.coefficient]\nmargin = 0.05\n",
    )
    s = load_config(Settings, p, ["estimator.domain=coefficient", "estimator.force.margin=2"])
    assert s.estimator.axes == "norm"  # from the include
    assert s.estimator.foot_mass == 4.0  # the including file wins
    assert s.estimator.domain == "coefficient"  # bare string override
    assert s.estimator.force.margin == 2.0
    # A partial nested table keeps its parent's defaults, not the class defaults.
    assert s.estimator.coefficient == FrictionPrior(
        coulomb=0.1, static=0.1, stribeck=0.0, margin=0.05
    )


def test_errors_in_included_files_name_that_file(tmp_path: Path) -> None:
    inc = write(tmp_path, "[estimator]\nfoot_mass = 0\n", "inc.toml")
    p = write(tmp_path, "include = ['inc.toml']\n")
    with pytest.raises(ConfigError) as e:
        load_config(Settings, p)
    assert str(e.value).startswith(str(inc))


def test_missing_and_broken_files(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="not found"):
        load_config(Settings, tmp_path / "nope.toml")
    with pytest.raises(InputFileError, match="not found"):
        load_config(Settings, write(tmp_path, "include = ['gone.toml']\n"))
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(Settings, write(tmp_path, "[estimator\n"))
    p = write(tmp_path, "include = ['c.toml']\n")
    with pytest.raises(ConfigError, match="circular include"):
        load_config(Settings, p)


def test_resolved_config_round_trips(tmp_path: Path) -> None:
    s = load_config(Settings, None, ["estimator.axes=norm", "log.force_sign=[-1,-1,1]"])
    text = dump_toml(to_mapping(s), header="resolved")
    p = write(tmp_path, text)
    assert load_config(Settings, p) == s
    assert tomllib.loads(text)["estimator"]["axes"] == "norm"


def test_shipped_configs_load() -> None:
    files = sorted(CONFIGS.glob("estimator/*.toml"))
    assert files
    for f in files:
        load_config(Settings, f)


def test_field_error_in_python_construction() -> None:
    with pytest.raises(FieldError, match="margin"):
        FrictionPrior(coulomb=1.0, margin=2.0)
    with pytest.raises(FieldError):
        EstimatorConfig(accel_threshold=math.inf)
    assert from_mapping(EstimatorConfig, {"foot_mass": 3}).foot_mass == 3.0


def test_parse_override_values() -> None:
    assert parse_override("a.b=1.5") == (["a", "b"], 1.5)
    assert parse_override("a.b=[1, 2]") == (["a", "b"], [1, 2])
    assert parse_override("a.b=norm") == (["a", "b"], "norm")
    assert parse_override("a.b=true") == (["a", "b"], True)
    _, v = parse_override("a.b=nan")
    assert math.isnan(v)


def test_docs_configuration_table_is_up_to_date() -> None:
    from slipwalk.commands.config_cmd import keys_markdown

    doc = Path(__file__).resolve().parent.parent / "docs" / "configuration.md"
    assert doc.read_text() == keys_markdown() + "\n", (
        "docs/configuration.md is stale: run `slipwalk config --keys > docs/configuration.md`"
    )
