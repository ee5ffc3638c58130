"""Inputs that must never be read silently wrong: what a config or map argument means
(a shipped name or a path, never a guess), strict config values, the map size limit, and
``mirl record``'s resume. Each case ends in one clear line naming the file, field or
argument (exit code 2 from the CLI), before any work; tests/test_envs.py and
tests/test_logs.py hold the envs' and the log reader's cases."""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import pytest

from mirl_env.config import ConfigError, EnvConfig, load_config
from mirl_env.logs import read_episode_log
from mirl_env.maps import MAX_MAP_CELLS, MapError, config_dir, load_map, map_from_text, office_floor
from mirl_env.names import NameNotice
from mirl_env.world import world_model
from mirl_learn.cli import main
from mirl_learn.cli.parser import build_parser

HALLWAY_V1 = (config_dir() / "hallway-v1.yaml").read_text(encoding="utf-8")
HALLWAY_MAP = load_map("hallway")
SHIPPED = sorted(p.stem for p in config_dir().glob("*.yaml"))


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)


def _once(text: str, old: str, new: str) -> str:
    assert old in text, f"{old!r} not in the shipped hallway-v1.yaml any more"
    return text.replace(old, new, 1)


# --- names and paths --------------------------------------------------------------------------------------


def test_every_shipped_config_loads_by_name_with_a_shipped_map() -> None:
    assert {"hallway-v0", "hallway-v1", "hallway-v2", "office-v0", "office-v1", "office-v2"} <= set(SHIPPED)
    for name in SHIPPED:
        cfg = load_config(name)
        assert load_map(cfg.map).name in ("hallway", "office"), name


def test_a_directory_named_like_a_config_does_not_shadow_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Before: `mirl record --out hallway` made `--config hallway` an IsADirectoryError."""
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, "record", "--config", "hallway-v0", "--steps", "2", "--out", "hallway", "--quiet")
    assert code == 0, err
    assert Path("hallway").is_dir()
    assert load_config("hallway-v0") == load_config(config_dir() / "hallway-v0.yaml")
    code, _, err = run(capsys, "record", "--config", "hallway-v0", "--steps", "2", "--out", "logs", "--quiet")
    assert code == 0, err
    assert read_episode_log(Path("logs/episode-00000.jsonl")).header["config"]["name"] == "hallway-v0"
    code, _, err = run(capsys, "record", "--config", "./hallway", "--steps", "2", "--out", "o", "--quiet")
    assert_one_line_error(code, err, "hallway: a directory, not a config file")
    assert not Path("o").exists()


def test_a_file_named_like_a_config_is_read_only_as_a_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    Path("hallway").write_text(_once(HALLWAY_V1, "name: hallway-v1", "name: mine"), encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NameNotice)
        assert load_config("hallway").name == "hallway-v2"  # the shipped alias, not the file
    assert load_config("./hallway").name == "mine"
    assert load_config(Path("hallway")).name == "mine"  # a pathlib.Path is always a path


def test_an_unknown_name_names_both_readings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError) as info:
        load_config("mine")
    assert "no shipped config 'mine'" in str(info.value)
    assert "hallway-v1" in str(info.value)  # the shipped names
    assert "./mine" not in str(info.value)
    Path("mine").write_text(HALLWAY_V1, encoding="utf-8")
    with pytest.raises(ConfigError, match=r"no shipped config 'mine'.*write \./mine"):
        load_config("mine")


@pytest.mark.parametrize(
    ("argument", "message"),
    [
        (
            "hallway.yaml",
            r"hallway\.yaml: no such config file \(the shipped config is named without the suffix: hallway\)",
        ),
        ("nowhere/x.yaml", r"nowhere/x\.yaml: no such config file$"),
        ("./hallway-v1", r"hallway-v1: no such config file$"),
    ],
)
def test_a_path_is_never_a_shipped_name(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, argument: str, message: str
) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=message):
        load_config(argument)


def test_a_config_map_path_is_relative_to_the_config_not_the_working_directory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "conf").mkdir()
    conf = tmp_path / "conf" / "mine.yaml"
    conf.write_text(_once(HALLWAY_V1, "map: hallway", "map: copy.txt"), encoding="utf-8")
    (tmp_path / "copy.txt").write_text(str(HALLWAY_MAP) + "\n", encoding="utf-8")  # in the cwd, not beside conf
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError) as info:
        load_config(conf)
    assert str(conf) in str(info.value)
    assert f"map: {tmp_path / 'conf' / 'copy.txt'}: no such map file" in str(info.value)
    code, _, err = run(capsys, "record", "--config", str(conf), "--out", "o", "--quiet")
    assert_one_line_error(code, err, "conf/copy.txt: no such map file")
    assert not Path("o").exists()


def test_map_and_extends_paths_follow_their_own_file_through_a_chain(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """derived/d.yaml extends ../base/b.yaml, whose map is m.txt beside b.yaml; a different
    m.txt beside d.yaml and in the working directory must not be the one read."""
    (tmp_path / "base").mkdir()
    (tmp_path / "derived").mkdir()
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "base" / "b.yaml").write_text(_once(HALLWAY_V1, "map: hallway", "map: m.txt"), encoding="utf-8")
    (tmp_path / "base" / "m.txt").write_text(str(HALLWAY_MAP) + "\n", encoding="utf-8")
    other = load_map("office")
    for where in ("derived", "elsewhere"):
        (tmp_path / where / "m.txt").write_text(str(other) + "\n", encoding="utf-8")
    (tmp_path / "derived" / "d.yaml").write_text("extends: ../base/b.yaml\nname: derived\n", encoding="utf-8")
    monkeypatch.chdir(tmp_path / "elsewhere")
    cfg = load_config(tmp_path / "derived" / "d.yaml")
    assert cfg.name == "derived"
    assert Path(cfg.map).resolve() == (tmp_path / "base" / "m.txt").resolve()
    assert world_model(cfg).grid_map.hash == HALLWAY_MAP.hash
    # an extends path in the working directory only is not found from the config's directory
    (tmp_path / "elsewhere" / "b.yaml").write_text(HALLWAY_V1, encoding="utf-8")
    (tmp_path / "derived" / "e.yaml").write_text("extends: b.yaml\nname: e\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"e\.yaml: extends: .*derived/b\.yaml: no such config file"):
        load_config(tmp_path / "derived" / "e.yaml")
    # and a bare name in extends is a shipped config, even beside a file of that name
    (tmp_path / "derived" / "hallway-v1").write_text("not: a config\n", encoding="utf-8")
    (tmp_path / "derived" / "f.yaml").write_text("extends: hallway-v1\nname: f\n", encoding="utf-8")
    assert load_config(tmp_path / "derived" / "f.yaml").patrollers == load_config("hallway-v1").patrollers


def test_map_names_and_paths(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    Path("hallway").mkdir()
    assert load_map("hallway") == HALLWAY_MAP  # not the directory
    with pytest.raises(MapError, match=r"^hallway: a directory, not a map file"):
        load_map("./hallway")
    Path("office").write_text(str(HALLWAY_MAP) + "\n", encoding="utf-8")
    assert load_map("office").name == "office"
    assert load_map("office").hash != HALLWAY_MAP.hash  # the shipped office, not the file
    assert load_map("./office").hash == HALLWAY_MAP.hash
    Path("mine").write_text(str(HALLWAY_MAP) + "\n", encoding="utf-8")
    with pytest.raises(FileNotFoundError, match=r"no shipped map 'mine'.*write \./mine"):
        load_map("mine")
    with pytest.raises(FileNotFoundError, match=r"hallway\.txt: no such map file \(the shipped map is named without"):
        load_map("hallway.txt")


def test_the_rule_is_in_the_help() -> None:
    text = build_parser()._subparsers._group_actions[0].choices["record"].format_help()  # type: ignore[union-attr]
    assert "always a shipped config" in " ".join(text.split())
    assert "./NAME" in text
    assert "relative to its own file" in " ".join(text.split())


# --- strict config values ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("old", "new", "field", "message"),
    [
        ("max_steps: 400", "max_steps: true", "max_steps", "valid integer"),
        ("max_steps: 400", "max_steps: 400.0", "max_steps", "valid integer"),
        ("max_steps: 400", 'max_steps: "400"', "max_steps", "valid integer"),
        ("discount: 0.99", "discount: .nan", "patrollers.discount", "finite number"),
        ("success: 0.9", "success: true", "patrollers.success", "valid number"),
        ("range: 2", "range: true", "interaction.range", "valid integer"),
        ("enabled: true", "enabled: 1", "interaction.enabled", "valid boolean"),
        ("[16, 4, 16, 5]]", "[16, 4, 16, true]]", "patrollers.zones.arm_middle.1.3", "valid integer"),
    ],
)
def test_config_values_are_strict(tmp_path: Path, old: str, new: str, field: str, message: str) -> None:
    path = tmp_path / "x.yaml"
    path.write_text(_once(HALLWAY_V1, old, new), encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert f"{path}: {field}: " in str(info.value)
    assert message in str(info.value)


@pytest.mark.parametrize("value", [".inf", "-.inf", ".nan", "1.0e+400"])
@pytest.mark.parametrize("field", ["detection_radius: 3.0", "goal_reward: 1.0", "moved: 1.0"])
def test_config_numbers_are_finite(tmp_path: Path, field: str, value: str) -> None:
    """Unbounded numbers took NaN and infinity and failed later without a file name."""
    name = field.split(":")[0]
    path = tmp_path / "x.yaml"
    path.write_text(_once(HALLWAY_V1, field, f"{name}: {value}"), encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert f"{name}: Input should be a finite number" in str(info.value)


def test_yaml_numbers_still_load(tmp_path: Path) -> None:
    text = _once(_once(HALLWAY_V1, "max_steps: 400", "max_steps: 50"), "detection_radius: 3.0", "detection_radius: 2")
    path = tmp_path / "x.yaml"
    path.write_text(text, encoding="utf-8")
    cfg = load_config(path)
    assert cfg.max_steps == 50
    assert cfg.sensing.detection_radius == 2.0
    assert isinstance(cfg.sensing.detection_radius, float)
    assert EnvConfig.from_dict(cfg.model_dump()) == cfg  # tuples and all
    assert EnvConfig.model_validate_json(cfg.model_dump_json()) == cfg


@pytest.mark.parametrize("override", [{"max_steps": True}, {"observability": float("nan")}, {"interactions": 1}])
def test_overrides_are_as_strict(override: dict) -> None:
    with pytest.raises(ConfigError, match=next(iter(override)).replace("interactions", "interaction.enabled")):
        load_config("hallway-v1").with_overrides(**override)


def test_a_repeated_key_names_the_key_and_both_lines(tmp_path: Path) -> None:
    path = tmp_path / "x.yaml"
    lines = HALLWAY_V1.splitlines()
    first = lines.index("max_steps: 400") + 1
    path.write_text(HALLWAY_V1 + "max_steps: 10\n", encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert str(info.value) == (
        f"{path}, line {len(lines) + 1}: key 'max_steps' repeats the one on line {first} (the second would win)"
    )
    nested = _once(HALLWAY_V1, 'cells: ".G"', 'cells: ".G"\n  discount: 0.5')
    path.write_text(nested, encoding="utf-8")
    with pytest.raises(ConfigError, match=r"line \d+: key 'discount' repeats the one on line \d+"):
        load_config(path)


def test_yaml_aliases_are_refused_in_configs(tmp_path: Path) -> None:
    path = tmp_path / "x.yaml"
    text = _once(HALLWAY_V1, "max_steps: 400", "max_steps: &n 400\nextra: *n")
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=r"line \d+: YAML aliases \(\*name\) are not allowed in a config"):
        load_config(path)


def test_config_errors_end_the_cli_before_any_work(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "x.yaml"
    bad.write_text(_once(HALLWAY_V1, "max_steps: 400", "max_steps: true"), encoding="utf-8")
    code, _, err = run(capsys, "record", "--config", str(bad), "--out", str(tmp_path / "o"), "--quiet")
    assert_one_line_error(code, err, "x.yaml: max_steps: ")
    bad.write_text(HALLWAY_V1 + "max_steps: 10\n", encoding="utf-8")
    code, _, err = run(capsys, "demo", "--config", str(bad), "--out", str(tmp_path / "o"))
    assert_one_line_error(code, err, "key 'max_steps' repeats")
    assert not (tmp_path / "o").exists()


# --- map size ---------------------------------------------------------------------------------------------


def _big_map(height: int, width: int) -> str:
    """A valid map: S and G on the first line, joined by hallway; walls elsewhere."""
    return "\n".join(["S" + "." * (width - 2) + "G", *(["#" * width] * (height - 1))]) + "\n"


def test_a_map_at_the_limit_is_read() -> None:
    assert MAX_MAP_CELLS == 100_000
    m = map_from_text(_big_map(250, 400))
    assert m.height * m.width == MAX_MAP_CELLS


def test_a_map_over_the_limit_is_refused_before_anything_else(tmp_path: Path) -> None:
    text = _big_map(1000, 1000).replace("#", "?", 1)  # an unknown character too: the size is named first
    t0 = time.perf_counter()
    with pytest.raises(MapError, match=r"big: 1000 lines x 1000 columns = 1,000,000 cells; a map has at most 100,000"):
        map_from_text(text, source="big")
    assert time.perf_counter() - t0 < 1.0
    path = tmp_path / "big.txt"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(MapError, match=r"big\.txt: 1,001,000 bytes; a map has at most 100,000 cells"):
        load_map(path)
    with pytest.raises(MapError, match=r"251 lines x 400 columns"):
        map_from_text(_big_map(251, 400))
    with pytest.raises(ValueError, match="at most MAX_MAP_CELLS"):
        office_floor(400, 400)


def test_a_config_on_a_map_over_the_limit_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "big.txt").write_text(_big_map(400, 400), encoding="utf-8")
    conf = tmp_path / "big.yaml"
    conf.write_text(_once(HALLWAY_V1, "map: hallway", "map: big.txt"), encoding="utf-8")
    code, _, err = run(capsys, "record", "--config", str(conf), "--out", str(tmp_path / "o"), "--quiet")
    assert_one_line_error(code, err, "big.txt: 400 lines x 400 columns = 160,000 cells")
    assert not (tmp_path / "o").exists()


# --- mirl record's resume ---------------------------------------------------------------------------------

RECORD = {"--config": "hallway-v1", "--episodes": "2", "--steps": "5", "--seed": "0"}


def _record(capsys: pytest.CaptureFixture[str], out: Path, *changes: str) -> tuple[int, str, str]:
    """``mirl record`` with :data:`RECORD`'s options, changed by ``changes`` (pairs of option
    and value, or ``--overwrite``)."""
    options, switches = dict(RECORD), []
    items = list(changes)
    while items:
        flag = items.pop(0)
        if flag == "--overwrite":
            switches.append(flag)
        else:
            options[flag] = items.pop(0)
    argv = [a for pair in options.items() for a in pair]
    return run(capsys, "record", *argv, *switches, "--quiet", "--out", str(out))


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (["--steps", "6"], "5 steps, timeout (now 6 steps)"),
        (["--steps", "4"], "5 steps, timeout (now 4 steps)"),
        (["--seed", "1"], ": episode 0 of --seed 1)"),
        (["--observability", "0.5"], "observability None (now 0.5)"),
        (["--config", "hallway-v0"], "config fields name, patrollers."),
    ],
)
def test_record_refuses_a_log_recorded_with_other_arguments(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: list[str], needle: str
) -> None:
    out = tmp_path / "logs"
    code, _, err = _record(capsys, out)
    assert code == 0, err
    before = {p.name: p.read_bytes() for p in out.glob("*.jsonl")}
    code, _, err = _record(capsys, out, *change, "--episodes", "3")
    assert_one_line_error(code, err, f"{out / 'episode-00000.jsonl'} was recorded with other arguments", needle)
    assert "--overwrite" in err
    assert {p.name: p.read_bytes() for p in out.glob("*.jsonl")} == before  # nothing written, not even episode 2
    code, stdout, err = _record(capsys, out, *change, "--overwrite", "--episodes", "2")
    assert code == 0, err
    assert "recorded 2 episode(s)" in stdout


def test_record_resumes_with_the_same_arguments_given_otherwise(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "logs"
    code, _, err = _record(capsys, out)
    assert code == 0, err
    copy = tmp_path / "copy.yaml"  # the same config by path: the same content, the same episodes
    copy.write_text(HALLWAY_V1, encoding="utf-8")
    code, stdout, err = _record(capsys, out, "--config", str(copy), "--episodes", "3")
    assert code == 0, err
    assert "recorded 1 episode(s)" in stdout
    assert "2 already complete" in stdout


def test_record_steps_zero_says_what_it_did(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "logs"
    code, stdout, err = _record(capsys, out, "--steps", "0")
    assert code == 0, err
    assert "recorded 2 episode(s) of 0 steps" in stdout
    assert "400" not in stdout
    log = read_episode_log(out / "episode-00000.jsonl")
    assert (log.n_steps, log.outcome) == (0, "timeout")
    code, stdout, err = _record(capsys, out, "--steps", "0")
    assert code == 0, err
    assert "0 episode(s) of 0 steps" in stdout
    assert "2 already complete" in stdout
