"""Limits on what the readers take: nesting depth (YAML and JSON), the length of an
``extends`` chain, file sizes, and regular files only. Each limit gives one clear line that
names the file, through the library and through the CLI (exit 2), never a traceback."""

from __future__ import annotations

import json
import os
import sqlite3
import warnings
from pathlib import Path

import pytest

from mirl_env.config import MAX_EXTENDS, ConfigError, load_config
from mirl_env.files import MAX_DEPTH, json_too_deep, load_strict_yaml, read_regular_file
from mirl_env.logs import IncompleteLogWarning, LogError, read_episode_log
from mirl_env.maps import MapError, load_map
from mirl_learn.cli import main
from mirl_learn.errors import SpecError, UsageError
from mirl_learn.experiments.results import parse_results_csv, result_columns
from mirl_learn.experiments.store import create_store, open_store, store_path
from mirl_learn.experiments.sweep import load_spec

ROOT = Path(__file__).resolve().parents[1]
SPEC = (
    "name: tiny\nroot_seed: 1\nruns_per_point: 1\nfactors:\n  config: [hallway-v2]\n  method: [random]\n"
    "  observability: [0.14]\n  observe_steps: [5]\n"
)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    """``mirl ARGV`` in-process: the exit code and stderr, which must be one line when it fails."""
    code = main(list(argv))
    err = capsys.readouterr().err
    if code != 0:
        assert len(err.strip().splitlines()) == 1, err
    return code, err


def nested_yaml(depth: int, mappings: bool = False) -> str:
    """``a:`` followed by ``depth`` flow lists (or mappings) one inside the other."""
    if mappings:
        return "a: " + "{b: " * depth + "1" + "}" * depth + "\n"
    return "a: " + "[" * depth + "]" * depth + "\n"


@pytest.fixture
def fifo(tmp_path: Path) -> Path:
    path = tmp_path / "pipe"
    os.mkfifo(path)
    return path


# --- nesting depth -------------------------------------------------------------------------------------


def test_yaml_depth_limit_is_exact() -> None:
    assert load_strict_yaml("[" * MAX_DEPTH + "]" * MAX_DEPTH, what="a test")  # MAX_DEPTH lists: fine
    assert load_strict_yaml("a: " + "[" * (MAX_DEPTH - 1) + "]" * (MAX_DEPTH - 1), what="a test")
    with pytest.raises(ValueError, match=f"nested deeper than {MAX_DEPTH} levels"):
        load_strict_yaml("a: " + "[" * MAX_DEPTH + "]" * MAX_DEPTH, what="a test")


@pytest.mark.parametrize("mappings", [False, True], ids=["lists", "mappings"])
def test_deep_yaml_config_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], mappings: bool) -> None:
    path = tmp_path / "deep.yaml"
    path.write_text(nested_yaml(4000, mappings))
    with pytest.raises(ConfigError, match=rf"deep\.yaml, line 1, column \d+: .*nested deeper than {MAX_DEPTH}"):
        load_config(path)
    code, err = run(capsys, "demo", "--config", str(path), "--no-gif", "--out", str(tmp_path / "o"))
    assert code == 2
    assert f"{path}, line 1" in err
    assert "nested deeper than" in err


def test_deep_block_yaml_names_its_line(tmp_path: Path) -> None:
    path = tmp_path / "deep.yaml"
    path.write_text("".join(" " * i + f"k{i}:\n" for i in range(MAX_DEPTH + 5)))
    with pytest.raises(ConfigError, match=rf"deep\.yaml, line {MAX_DEPTH + 1}, column {MAX_DEPTH + 1}: .*nested"):
        load_config(path)


def test_deep_sweep_spec_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "spec.yaml"
    path.write_text(SPEC + "x: " + "[" * 5000 + "]" * 5000 + "\n")  # well under the size limit
    with pytest.raises(SpecError, match=rf"spec\.yaml, line 9, column \d+: .*nested deeper than {MAX_DEPTH}"):
        load_spec(path)
    code, err = run(capsys, "sweep", str(path), "--out", str(tmp_path / "out"))
    assert code == 2
    assert str(path) in err
    assert "nested deeper than" in err
    assert not (tmp_path / "out").exists()


def test_a_shipped_spec_and_config_still_load() -> None:
    assert load_spec(ROOT / "configs" / "sweeps" / "v2-hallway-low.yaml").name == "v2-hallway-low"
    assert load_config("hallway-v2").name == "hallway-v2"


def test_json_depth_check() -> None:
    assert not json_too_deep("[" * MAX_DEPTH + "]" * MAX_DEPTH)
    assert json_too_deep("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1))
    assert json_too_deep(b'{"a": ' * (MAX_DEPTH + 1))  # unclosed counts too
    wide = "[" + ", ".join(["[1, 2]"] * 1000) + "]"  # many brackets, two levels
    assert not json_too_deep(wide)
    in_strings = json.dumps({"s": "[" * 1000, "t": 'a\\"[' + "{" * 500, "u": ["]" * 300]})
    assert not json_too_deep(in_strings)  # brackets in strings (escaped quotes too) are text
    assert json_too_deep(json.dumps({"s": "]" * 300, "x": [[["[" * 5]]]}), limit=3)


def test_deep_log_line_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "deep.jsonl"
    path.write_text("[" * 100_000 + "\n")
    with pytest.raises(LogError, match=rf"deep\.jsonl, line 1: .*nested deeper than {MAX_DEPTH}"):
        read_episode_log(path)
    code, err = run(capsys, "fit", str(path))
    assert code == 2
    assert f"{path}, line 1: " in err
    assert "nested deeper than" in err


def test_deep_value_on_a_later_log_line(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    header = {"type": "header", "format": "mirl-episode-log", "version": 1}
    step = '{"type": "step", "t": 0, "x": ' + "[" * 200 + "]" * 200 + "}"
    path.write_text(json.dumps(header) + "\n" + step + "\n")
    with pytest.raises(LogError, match=r"ep\.jsonl, line 2: .*nested deeper than"):
        read_episode_log(path)


def test_a_torn_deep_final_line_is_a_torn_line(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    path.write_text('{"type": "header"}\n' + "[" * 5000)
    with pytest.raises(LogError, match=r"line 2: truncated record"):
        read_episode_log(path)


def test_recursion_error_is_the_last_resort(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import mirl_learn.cli.commands as commands  # the parser looks a command up there when it runs

    def deep(args: object) -> int:
        raise RecursionError("maximum recursion depth exceeded")

    monkeypatch.setattr(commands, "cmd_demo", deep)
    code, err = run(capsys, "demo", "--out", str(tmp_path))
    assert code == 2
    assert err.strip() == "mirl demo: error: input nested too deep"


def test_deep_json_option_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["train-rl", "--algo-kwargs", '{"a": ' + "[" * 40_000 + "]" * 40_000 + "}"])
    assert info.value.code == 2
    assert f"nested at most {MAX_DEPTH} levels deep" in capsys.readouterr().err


# --- extends chains ------------------------------------------------------------------------------------


def write_chain(directory: Path, n: int) -> Path:
    """``c0.yaml`` extends ``c1.yaml`` ... extends ``c{n-1}.yaml``, which extends the shipped hallway-v2."""
    for i in range(n):
        base = f"c{i + 1}.yaml" if i < n - 1 else "hallway-v2"
        (directory / f"c{i}.yaml").write_text(f"extends: {base}\n" + ("name: chained\n" if i == 0 else ""))
    return directory / "c0.yaml"


def test_extends_chain_up_to_the_limit_loads(tmp_path: Path) -> None:
    # MAX_EXTENDS configs in all: ours, then the shipped hallway-v2 and the hallway-v1 it extends
    assert load_config(write_chain(tmp_path, MAX_EXTENDS - 2)).name == "chained"


def test_extends_chain_beyond_the_limit(tmp_path: Path) -> None:
    with pytest.raises(
        ConfigError, match=rf"c{MAX_EXTENDS - 1}\.yaml: extends: a chain of more than {MAX_EXTENDS} configs .*c0\.yaml"
    ):
        load_config(write_chain(tmp_path, MAX_EXTENDS))


def test_a_long_extends_chain_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    first = write_chain(tmp_path, 1500)
    code, err = run(capsys, "demo", "--config", str(first), "--no-gif", "--out", str(tmp_path / "o"))
    assert code == 2
    assert f"more than {MAX_EXTENDS} configs" in err
    assert str(first) in err


# --- the store's meta table ----------------------------------------------------------------------------


def damaged_store(directory: Path, key: str, value: str) -> Path:
    create_store(directory, result_columns(["patroller_0", "patroller_1"]), {"spec": 1}).close()
    conn = sqlite3.connect(store_path(directory))
    conn.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))
    conn.commit()
    conn.close()
    return store_path(directory)


@pytest.mark.parametrize(
    ("key", "value", "problem"),
    [
        ("columns", "not json", "is not valid JSON"),
        ("identity", "{oops", "is not valid JSON"),
        ("identity", "[" * 3000 + "]" * 3000, f"nests deeper than {MAX_DEPTH} levels"),
        ("columns", '{"a": 1}', "not a list of column names"),
        ("identity", "[1, 2]", "is not a JSON object"),
    ],
)
def test_damaged_store_meta_names_file_and_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], key: str, value: str, problem: str
) -> None:
    path = damaged_store(tmp_path / "sweep", key, value)
    with pytest.raises(UsageError, match=rf"results\.sqlite: meta '{key}' .*{problem}"):
        open_store(path.parent, readonly=True)
    code, err = run(capsys, "sweep", "export", str(path.parent))
    assert code == 2
    assert f"{path}: meta '{key}'" in err
    assert problem in err


def test_damaged_store_meta_stops_a_sweep(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = damaged_store(tmp_path / "sweep", "columns", "not json")
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    code, err = run(capsys, "sweep", str(spec), "--out", str(path.parent), "--quiet")
    assert code == 2
    assert f"{path}: meta 'columns' is not valid JSON" in err


def test_a_sound_store_still_exports(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = damaged_store(tmp_path / "sweep", "identity", json.dumps({"spec": {"a": [[1]]}}))
    code, _ = run(capsys, "sweep", "export", str(path.parent))
    assert code == 0
    assert (path.parent / "results.csv").read_text().startswith("trial_id,")


# --- regular files only, size limits -------------------------------------------------------------------


@pytest.mark.parametrize("special", ["fifo", "/dev/zero"])
def test_config_must_be_a_regular_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fifo: Path, special: str
) -> None:
    path = fifo if special == "fifo" else Path(special)
    kind = "a FIFO" if special == "fifo" else "a character device"
    with pytest.raises(ConfigError, match=f"{path}: not a regular file \\({kind}\\)"):
        load_config(path)
    code, err = run(capsys, "demo", "--config", str(path), "--no-gif", "--out", str(tmp_path / "o"))
    assert code == 2
    assert f"{path}: not a regular file" in err


@pytest.mark.parametrize("special", ["fifo", "/dev/zero"])
def test_map_must_be_a_regular_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fifo: Path, special: str
) -> None:
    path = fifo if special == "fifo" else Path(special)
    with pytest.raises(MapError, match=f"{path}: not a regular file"):
        load_map(path)
    config = tmp_path / "c.yaml"
    config.write_text(f"extends: hallway-v2\nmap: {path}\n")
    code, err = run(capsys, "demo", "--config", str(config), "--no-gif", "--out", str(tmp_path / "o"))
    assert code == 2
    assert f"{path}: not a regular file" in err


@pytest.mark.parametrize("special", ["fifo", "/dev/zero"])
def test_spec_must_be_a_regular_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fifo: Path, special: str
) -> None:
    path = fifo if special == "fifo" else Path(special)
    with pytest.raises(SpecError, match=f"{path}: not a regular file"):
        load_spec(path)
    code, err = run(capsys, "sweep", str(path), "--out", str(tmp_path / "o"))
    assert code == 2
    assert f"{path}: not a regular file" in err


@pytest.mark.parametrize("special", ["fifo", "/dev/zero"])
def test_log_must_be_a_regular_file(capsys: pytest.CaptureFixture[str], fifo: Path, special: str) -> None:
    path = fifo if special == "fifo" else Path(special)
    with pytest.raises(LogError, match=f"^{path}: not a regular file"):
        read_episode_log(path)
    code, err = run(capsys, "fit", str(path))
    assert code == 2
    assert f"{path}: not a regular file" in err


def test_results_csv_and_store_must_be_regular_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fifo: Path
) -> None:
    with pytest.raises(UsageError, match=f"{fifo}: not a regular file"):
        parse_results_csv(fifo)
    with pytest.raises(UsageError, match="not a regular file"):
        parse_results_csv("/dev/zero")
    directory = tmp_path / "sweep"
    directory.mkdir()
    os.mkfifo(store_path(directory))
    code, err = run(capsys, "sweep", "export", str(directory))
    assert code == 2
    assert f"{store_path(directory)}: not a regular file" in err


def test_read_regular_file_limits(tmp_path: Path) -> None:
    path = tmp_path / "f"
    path.write_bytes(b"x" * 10)
    assert read_regular_file(path, 10, limit="at most 10") == b"x" * 10
    path.write_bytes(b"x" * 11)
    with pytest.raises(ValueError, match=r"f: 11 bytes; at most 10$"):
        read_regular_file(path, 10, limit="at most 10")
    with pytest.raises(IsADirectoryError):
        read_regular_file(tmp_path, 10, limit="")
    with pytest.raises(FileNotFoundError):
        read_regular_file(tmp_path / "missing", 10, limit="")


def test_config_size_limit(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    path.write_text("name: big\n" + "#" * 1_000_000 + "\n")
    with pytest.raises(ConfigError, match=r"big\.yaml: 1,000,011 bytes; a config is at most 1,000,000 bytes"):
        load_config(path)


# --- a log without its end record ----------------------------------------------------------------------


def test_a_log_without_its_end_is_read_with_a_warning(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["record", "--episodes", "1", "--steps", "3", "--out", str(tmp_path), "--quiet"]) == 0
    path = tmp_path / "episode-00000.jsonl"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_episode_log(path).outcome == "timeout"  # complete: no warning
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[:-1]))  # the end record dropped
    with pytest.warns(IncompleteLogWarning, match=rf"{path}: no end record after line 4"):
        log = read_episode_log(path)
    assert log.outcome is None
    assert log.n_steps == 3
    capsys.readouterr()
    code = main(["export", "imitation", str(path), "--out", str(tmp_path / "ex")])
    err = capsys.readouterr().err
    assert code == 0
    assert err.splitlines() == [
        f"mirl export imitation: warning: {path}: no end record after line 4 (the episode was cut short, "
        "or is still being recorded): read as 3 steps with outcome None"
    ]
    # `mirl record` reads its own cut-short logs to record them again: no warning there
    assert main(["record", "--episodes", "1", "--steps", "3", "--out", str(tmp_path), "--quiet"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert read_episode_log(path).outcome == "timeout"
