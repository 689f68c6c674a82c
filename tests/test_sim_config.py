"""Configuration of the simulator: shipped files load, bad floors are clear errors, the floor
decomposition is a flush, non-overlapping cover."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import pytest

from slipwalk.core.config import config_section, load_config, setting
from slipwalk.core.errors import ConfigError, FieldError
from slipwalk.sim.config import (
    BipedConfig,
    FloorConfig,
    FloorGeneratorConfig,
    PatchConfig,
    RobotConfig,
    SensorsConfig,
    SimConfig,
)
from slipwalk.sim.floor_layout import all_patches, floor_rectangles, generate_patches

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


@config_section
class _Root:
    """A root with the simulator's sections, as the lead's Settings will have them."""

    robot: RobotConfig = setting(default_factory=RobotConfig, unit="-", doc="robot")
    floor: FloorConfig = setting(default_factory=FloorConfig, unit="-", doc="floor")
    sensors: SensorsConfig = setting(default_factory=SensorsConfig, unit="-", doc="sensors")
    sim: SimConfig = setting(default_factory=SimConfig, unit="-", doc="sim")


SHIPPED = sorted(
    p for sub in ("robots", "floors", "sensors", "sim") for p in (CONFIGS / sub).glob("*.toml")
)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_shipped_configs_load(path: Path) -> None:
    load_config(_Root, path)


def test_default_sensor_file_equals_code_defaults() -> None:
    assert load_config(_Root, CONFIGS / "sensors" / "default.toml").sensors == SensorsConfig()


def test_suralp_file_is_table_one() -> None:
    b = load_config(_Root, CONFIGS / "robots" / "suralp.toml").robot.biped
    assert (b.upper_leg_length, b.lower_leg_length, b.sole_to_ankle) == (0.280, 0.270, 0.124)
    assert (b.foot_length, b.foot_width, b.total_mass) == (0.240, 0.150, 114.0)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "floor.toml"
    path.write_text(text)
    return path


PATCH = "[[floor.patches]]\nx_min = {0}\nx_max = {1}\ny_min = {2}\ny_max = {3}\nmu = {4}\n"


@pytest.mark.parametrize(
    ("patches", "key", "words"),
    [
        (
            [(0.0, 1.0, -1.0, 1.0, 0.1), (0.5, 1.5, -0.5, 0.5, 0.3)],
            "floor.patches[1]",
            "does not overlap patches[0]",
        ),
        ([(0.0, 1.0, -1.0, 1.0, -0.1)], "floor.patches[0].mu", ">= 0"),
        ([(0.0, 9.0, -1.0, 1.0, 0.1)], "floor.patches[0].x_max", "inside the floor"),
        ([(0.0, 1.0, -3.0, 1.0, 0.1)], "floor.patches[0].y_min", "inside the floor"),
        ([(1.0, 1.0, -1.0, 1.0, 0.1)], "floor.patches[0].x_max", "must not be empty"),
        ([(0.0, 1.0, 0.5, 0.2, 0.1)], "floor.patches[0].y_max", "must not be empty"),
    ],
    ids=["overlap", "negative-mu", "outside-x", "outside-y", "empty-x", "empty-y"],
)
def test_bad_floor_is_a_clear_error(
    tmp_path: Path, patches: list[tuple[float, ...]], key: str, words: str
) -> None:
    text = "[floor]\nmu = 0.8\n" + "".join(PATCH.format(*p) for p in patches)
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(_Root, path)
    msg = str(info.value)
    assert info.value.key == key, msg
    assert msg.startswith(str(path)), msg  # names the file
    assert key in msg and words in msg, msg


def test_touching_patches_are_allowed() -> None:
    FloorConfig(
        patches=(
            PatchConfig(x_min=0.0, x_max=1.0, y_min=-1.0, y_max=1.0, mu=0.1),
            PatchConfig(x_min=1.0, x_max=2.0, y_min=-1.0, y_max=1.0, mu=0.3),
        )
    )


def test_patch_over_the_generated_region_is_an_error() -> None:
    with pytest.raises(FieldError) as info:
        FloorConfig(
            patches=(PatchConfig(x_min=1.0, x_max=2.0, y_min=-0.5, y_max=0.5, mu=0.1),),
            generator=FloorGeneratorConfig(kind="stripes"),
        )
    assert info.value.key == "patches[0]"


def test_sensor_tuple_of_wrong_length_names_the_channel() -> None:
    from slipwalk.core.config import from_mapping

    with pytest.raises(ConfigError) as info:
        from_mapping(
            SensorsConfig,
            {"ankle_ft": {"noise_std": [1.0, 2.0]}},
            prefix="sensors.",
            fallback_source="s.toml",
        )
    assert info.value.key == "sensors.ankle_ft.noise_std"
    assert "6 (one per axis)" in str(info.value)


def test_robot_checks() -> None:
    with pytest.raises(FieldError) as info:
        BipedConfig(total_mass=30.0)
    assert info.value.key == "total_mass"
    with pytest.raises(FieldError) as info:
        BipedConfig(standing_pose=(0.0, 0.0, -0.35, -0.2, -0.35, 0.0))
    assert info.value.key == "standing_pose[3]"
    with pytest.raises(FieldError) as info:
        RobotConfig(kind="urdf")
    assert info.value.key == "urdf.path"


def test_trunk_takes_the_remaining_mass() -> None:
    b = BipedConfig()
    assert b.trunk_mass + 2 * b.leg_links_mass + b.frame_link_mass == pytest.approx(
        114.0, abs=1e-12
    )


# ---- floor decomposition ---------------------------------------------------------------------

FLOORS = {
    name: load_config(_Root, CONFIGS / "floors" / f"{name}.toml").floor
    for name in ("uniform", "low_patch", "stripes", "checkerboard", "patchwork")
}


@pytest.mark.parametrize("name", sorted(FLOORS))
def test_floor_rectangles_cover_without_overlap(name: str) -> None:
    floor = FLOORS[name]
    rects = floor_rectangles(floor)
    area = (floor.x_range[1] - floor.x_range[0]) * (floor.y_range[1] - floor.y_range[0])
    # Exact cover: the areas add up (1e-9 m^2: float sums) and no two rectangles overlap.
    assert sum(r.area for r in rects) == pytest.approx(area, abs=1e-9)
    for a, b in itertools.combinations(rects, 2):
        overlap_x = min(a.x_max, b.x_max) - max(a.x_min, b.x_min)
        overlap_y = min(a.y_max, b.y_max) - max(a.y_min, b.y_min)
        assert overlap_x <= 1e-12 or overlap_y <= 1e-12, (a, b)
    patches = all_patches(floor)
    assert [r for r in rects if r.patch >= 0] == list(patches)
    assert all(r.mu == floor.mu for r in rects if r.patch < 0)


def test_generators() -> None:
    stripes = generate_patches(FLOORS["stripes"].generator)
    assert len(stripes) == 11 and [r.mu for r in stripes[:3]] == [0.3, 0.8, 0.3]
    board = generate_patches(FLOORS["checkerboard"].generator)
    first_row = [r for r in board if r.y_min == -1.2]
    assert [r.mu for r in first_row[:3]] == [0.2, 0.8, 0.2]
    # Neighbours along y alternate too.
    first_col = [r for r in board if r.x_min == 0.5]
    assert [r.mu for r in first_col[:2]] == [0.2, 0.8]
    g = FLOORS["patchwork"].generator
    a, b = generate_patches(g), generate_patches(g)
    assert a == b  # seeded
    other = generate_patches(dataclasses.replace(g, seed=g.seed + 1))
    assert other != a
    assert all(g.mu_range[0] <= r.mu <= g.mu_range[1] for r in a)


def test_ideal_sensor_file_equals_ideal() -> None:
    assert load_config(_Root, CONFIGS / "sensors" / "ideal.toml").sensors == SensorsConfig.ideal()
