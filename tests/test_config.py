"""Tests of mirl_env.config: shipped configs, error messages, overrides, zone validation."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import pydantic
import pytest
import yaml

from mirl_env.config import ConfigError, EnvConfig, load_config
from mirl_env.maps import config_dir
from mirl_env.world import world_model

HALLWAY_YAML = (config_dir() / "hallway-v0.yaml").read_text(encoding="utf-8")
W0 = "{moved: 1.0, turn_around@ends: 0.1, turn_around@other: -1.0}"


def _once(text: str, old: str, new: str) -> str:
    """Replace the first occurrence of ``old``, insisting that it is there."""
    assert old in text, f"{old!r} not in the shipped hallway-v0.yaml any more"
    return text.replace(old, new, 1)


def _write(tmp_path: Path, text: str, name: str = "variant.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _load_error(tmp_path: Path, text: str) -> tuple[Path, str]:
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    return path, str(info.value)


# --- shipped configs ---------------------------------------------------------------------


def test_hallway_config_loads() -> None:
    cfg = load_config("hallway-v0")
    assert isinstance(cfg, EnvConfig)
    assert cfg.name == "hallway-v0"
    assert cfg.max_steps == 400
    assert cfg.agent_names == ("patroller_0", "patroller_1")
    assert cfg.patrollers.success == pytest.approx(0.67)
    assert cfg.patrollers.discount == pytest.approx(0.95)
    assert cfg.patrollers.features == ["moved", "turn_around@ends", "turn_around@other"]
    assert cfg.patrollers.cells == ".G"
    assert cfg.patrollers.zones == {"ends": [[0, 7, 0, 8], [16, 7, 16, 8]]}
    w = cfg.patrollers.agents["patroller_0"].weights
    assert w == {"moved": 1.0, "turn_around@ends": 0.1, "turn_around@other": -1.0}
    assert cfg.interaction.enabled is True
    assert cfg.interaction.range == 2
    assert tuple(cfg.interaction.equilibrium) == ("stop", "sidestep")
    assert cfg.sensing.observability is None
    assert cfg.sensing.detection_radius == pytest.approx(3.0)
    assert cfg.sensing.fov_degrees == pytest.approx(90.0)
    assert cfg.subject.success == pytest.approx(0.95)


def test_office_config_loads() -> None:
    cfg = load_config("office-v0")
    assert cfg.name == "office-v0"
    assert len(cfg.agent_names) == 2
    assert {"enter_room", "in_room", "leave_room", "moved"} <= set(cfg.patrollers.features)
    for agent in cfg.patrollers.agents.values():
        assert set(agent.weights) == set(cfg.patrollers.features)


def test_load_by_path_equals_by_name(tmp_path: Path) -> None:
    by_name = load_config("hallway-v0")
    by_path = load_config(_write(tmp_path, HALLWAY_YAML))
    assert by_path == by_name
    assert EnvConfig.load("hallway-v0") == by_name


def test_from_dict_roundtrip() -> None:
    data = yaml.safe_load(HALLWAY_YAML)
    cfg = EnvConfig.from_dict(data, source="mine.yaml")
    assert cfg == load_config("hallway-v0")
    assert EnvConfig.from_dict(cfg.model_dump()) == cfg


def test_unknown_config_name() -> None:
    with pytest.raises(ConfigError, match="no_such_config"):
        load_config("no_such_config")


def test_config_error_is_value_error() -> None:
    assert issubclass(ConfigError, ValueError)


# --- errors name the file and the field --------------------------------------------------


def test_string_weight_names_dotted_field(tmp_path: Path) -> None:
    text = _once(HALLWAY_YAML, W0, W0.replace("moved: 1.0", "moved: fast"))
    path, msg = _load_error(tmp_path, text)
    assert str(path) in msg
    assert "patrollers.agents.patroller_0.weights" in msg
    assert "patrollers.agents.patroller_0.weights.moved" in msg
    assert "patroller_1" not in msg


def test_unknown_feature(tmp_path: Path) -> None:
    text = _once(HALLWAY_YAML, "features: [moved,", "features: [flying, moved,")
    path, msg = _load_error(tmp_path, text)
    assert str(path) in msg
    assert "patrollers.features" in msg
    assert "flying" in msg


def test_feature_names_undefined_zone(tmp_path: Path) -> None:
    text = _once(HALLWAY_YAML, "turn_around@ends, turn_around@other", "turn_around@middle, turn_around@other")
    text = text.replace("turn_around@ends: 0.1", "turn_around@middle: 0.1")
    path, msg = _load_error(tmp_path, text)
    assert str(path) in msg
    assert "patrollers" in msg
    assert "middle" in msg
    assert "zone" in msg


def test_weights_missing_a_feature(tmp_path: Path) -> None:
    text = _once(HALLWAY_YAML, W0, W0.replace(", turn_around@other: -1.0", ""))
    path, msg = _load_error(tmp_path, text)
    assert str(path) in msg
    assert "patroller_0" in msg
    assert "turn_around@other" in msg


def test_weights_with_an_unknown_feature(tmp_path: Path) -> None:
    text = _once(HALLWAY_YAML, W0, W0.replace("}", ", leave_room: 0.0}"))
    path, msg = _load_error(tmp_path, text)
    assert str(path) in msg
    assert "patroller_0" in msg
    assert "leave_room" in msg


@pytest.mark.parametrize("profile", ["[turn_left, turn_left]", "[stop, stop]", "[turn_around, turn_around]"])
def test_equilibrium_not_pure(tmp_path: Path, profile: str) -> None:
    text = _once(HALLWAY_YAML, "equilibrium: [stop, sidestep]", f"equilibrium: {profile}")
    path, msg = _load_error(tmp_path, text)
    assert str(path) in msg
    assert "interaction.equilibrium" in msg
    assert "equilibrium" in msg.split("interaction.equilibrium", 1)[1]


@pytest.mark.parametrize(
    "profile", ["[sidestep, sidestep]", "[sidestep, turn_around]", "[turn_around, sidestep]", "[sidestep, stop]"]
)
def test_other_pure_equilibria_accepted(tmp_path: Path, profile: str) -> None:
    text = _once(HALLWAY_YAML, "equilibrium: [stop, sidestep]", f"equilibrium: {profile}")
    cfg = load_config(_write(tmp_path, text))
    assert list(cfg.interaction.equilibrium) == yaml.safe_load(profile)


def test_unknown_strategy(tmp_path: Path) -> None:
    text = _once(HALLWAY_YAML, "equilibrium: [stop, sidestep]", "equilibrium: [stop, jump]")
    path, msg = _load_error(tmp_path, text)
    assert str(path) in msg
    assert "interaction.equilibrium" in msg
    assert "jump" in msg


@pytest.mark.parametrize(("extra", "field"), [("colour: red\n", "colour"), ("seed: 3\n", "seed")])
def test_unknown_top_level_field(tmp_path: Path, extra: str, field: str) -> None:
    path, msg = _load_error(tmp_path, HALLWAY_YAML + extra)
    assert str(path) in msg
    assert f": {field}:" in msg
    assert "xtra" in msg  # "Extra inputs are not permitted"


def test_unknown_nested_field(tmp_path: Path) -> None:
    text = _once(HALLWAY_YAML, "  fov_degrees: 90.0", "  fov_degrees: 90.0\n  colour: red")
    path, msg = _load_error(tmp_path, text)
    assert str(path) in msg
    assert "sensing.colour" in msg


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("observability: null", "observability: 1.5", "sensing.observability"),
        ("observability: null", "observability: -0.1", "sensing.observability"),
        ("  success: 0.67", "  success: 1.2", "patrollers.success"),
        ("  discount: 0.95", "  discount: 1.0", "patrollers.discount"),
        ("max_steps: 400", "max_steps: 0", "max_steps"),
        ("  range: 2", "  range: 0", "interaction.range"),
        ("  fov_degrees: 90.0", "  fov_degrees: 0.0", "sensing.fov_degrees"),
        ("  detection_radius: 3.0", "  detection_radius: -1.0", "sensing.detection_radius"),
    ],
)
def test_out_of_range_values(tmp_path: Path, old: str, new: str, field: str) -> None:
    path, msg = _load_error(tmp_path, _once(HALLWAY_YAML, old, new))
    assert str(path) in msg
    assert field in msg


def test_invalid_yaml_reports_line(tmp_path: Path) -> None:
    lines = HALLWAY_YAML.splitlines()
    idx = next(i for i, line in enumerate(lines) if line.strip().startswith("range:"))
    lines[idx] = "  range: 2: 3"
    path, msg = _load_error(tmp_path, "\n".join(lines) + "\n")
    assert str(path) in msg
    assert re.search(rf"\bline {idx + 1}\b", msg), msg
    assert "YAML" in msg


def test_unclosed_bracket_reports_a_line(tmp_path: Path) -> None:
    path, msg = _load_error(tmp_path, _once(HALLWAY_YAML, "equilibrium: [stop, sidestep]", "equilibrium: [stop,"))
    assert str(path) in msg
    assert re.search(r"\bline \d+\b", msg), msg


@pytest.mark.parametrize(("text", "kind"), [("- a\n- b\n", "list"), ("just a string\n", "str"), ("", "NoneType")])
def test_config_not_a_mapping(tmp_path: Path, text: str, kind: str) -> None:
    path, msg = _load_error(tmp_path, text)
    assert str(path) in msg
    assert "mapping" in msg
    assert kind in msg


def test_from_dict_names_source() -> None:
    data = yaml.safe_load(HALLWAY_YAML)
    data["sensing"]["observability"] = 2.0
    with pytest.raises(ConfigError, match=r"^mine\.yaml: sensing\.observability"):
        EnvConfig.from_dict(data, source="mine.yaml")
    with pytest.raises(ConfigError, match="mapping"):
        EnvConfig.from_dict([1, 2], source="mine.yaml")


def test_missing_required_field(tmp_path: Path) -> None:
    text = "\n".join(line for line in HALLWAY_YAML.splitlines() if not line.startswith("name:")) + "\n"
    path, msg = _load_error(tmp_path, text)
    assert str(path) in msg
    assert re.search(r"\bname\b", msg)


# --- overrides -----------------------------------------------------------------------------


def test_override_observability_shortcut() -> None:
    cfg = load_config("hallway-v0")
    new = cfg.with_overrides(observability=0.3)
    assert new.sensing.observability == pytest.approx(0.3)
    assert cfg.sensing.observability is None
    assert new.sensing.detection_radius == cfg.sensing.detection_radius
    assert new.patrollers == cfg.patrollers


def test_override_section_field() -> None:
    cfg = load_config("hallway-v0")
    new = cfg.with_overrides(sensing__detection_radius=2.0)
    assert new.sensing.detection_radius == pytest.approx(2.0)
    assert cfg.sensing.detection_radius == pytest.approx(3.0)


@pytest.mark.parametrize(
    ("overrides", "check"),
    [
        ({"max_steps": 50}, lambda c: c.max_steps == 50),
        ({"interactions": False}, lambda c: c.interaction.enabled is False),
        ({"equilibrium": ("sidestep", "stop")}, lambda c: tuple(c.interaction.equilibrium) == ("sidestep", "stop")),
        ({"subject__success": 0.8}, lambda c: c.subject.success == pytest.approx(0.8)),
        ({"observability": 0.5, "max_steps": 10}, lambda c: c.sensing.observability == 0.5 and c.max_steps == 10),
    ],
)
def test_other_overrides(overrides: dict[str, object], check: Callable[[EnvConfig], bool]) -> None:
    cfg = load_config("hallway-v0")
    assert check(cfg.with_overrides(**overrides))
    assert cfg == load_config("hallway-v0")


def test_config_is_frozen() -> None:
    cfg = load_config("hallway-v0")
    with pytest.raises(pydantic.ValidationError):
        cfg.max_steps = 3  # type: ignore[misc]
    with pytest.raises(pydantic.ValidationError):
        cfg.sensing.observability = 0.3  # type: ignore[misc]
    assert cfg.max_steps == 400
    assert cfg.sensing.observability is None


@pytest.mark.parametrize(
    ("overrides", "fragment"),
    [
        ({"colour": "red"}, "colour"),
        ({"nosection__x": 1}, "nosection"),
        ({"max_steps__x": 1}, "max_steps"),
        ({"sensing__bogus": 1}, "sensing.bogus"),
        ({"observability": 1.5}, "sensing.observability"),
        ({"equilibrium": ("turn_left", "turn_left")}, "interaction.equilibrium"),
    ],
)
def test_bad_overrides(overrides: dict[str, object], fragment: str) -> None:
    cfg = load_config("hallway-v0")
    with pytest.raises(ConfigError) as info:
        cfg.with_overrides(**overrides)
    assert fragment in str(info.value)


# --- zone validation in the compiled world ---------------------------------------------------


@pytest.mark.parametrize(
    ("zones", "bad"),
    [
        ({"ends": [[0, 7, 0, 8], [40, 0, 41, 1]]}, "ends"),  # a rectangle below the 17-row map
        ({"ends": [[0, 7, 0, 9]]}, "ends"),  # one column too far right (width 9)
        ({"ends": [[-1, 0, 0, 1]]}, "ends"),
        ({"ends": [[0, 7, 0, 8]], "far": [[20, 20]]}, "far"),
    ],
)
def test_zone_outside_map_names_zone(zones: dict[str, list[list[int]]], bad: str) -> None:
    cfg = load_config("hallway-v0").with_overrides(patrollers__zones=zones)
    with pytest.raises(ConfigError) as info:
        world_model(cfg)
    msg = str(info.value)
    assert f"zones.{bad}" in msg
    assert "patrollers" in msg


def test_zone_on_walls_only_names_zone() -> None:
    cfg = load_config("hallway-v0").with_overrides(patrollers__zones={"ends": [[0, 7, 0, 8]], "solid": [[2, 3, 3, 6]]})
    with pytest.raises(ConfigError, match=r"zones\.solid"):
        world_model(cfg)


@pytest.mark.parametrize("entry", [[1], [1, 2, 3], [1, 2, 3, 4, 5]])
def test_zone_entry_shape(tmp_path: Path, entry: list[int]) -> None:
    text = _once(HALLWAY_YAML, "ends: [[0, 7, 0, 8], [16, 7, 16, 8]]", f"ends: [[0, 7, 0, 8], {entry}]")
    path, msg = _load_error(tmp_path, text)
    assert str(path) in msg
    assert "patrollers.zones" in msg
    assert "ends" in msg


def test_reserved_zone_name(tmp_path: Path) -> None:
    text = _once(HALLWAY_YAML, "ends: [[0, 7, 0, 8], [16, 7, 16, 8]]", "ends: [[0, 7, 0, 8]]\n    other: [[1, 1]]")
    path, msg = _load_error(tmp_path, text)
    assert str(path) in msg
    assert "other" in msg
