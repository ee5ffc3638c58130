"""Inputs the ``mirl`` command line used to take silently: numbers that are no numbers and a
torn or unterminated last line in ``mirl sweep import``, a sweep spec naming a config, map or
RL model that cannot be used (every trial recorded as failed, exit 0), and ``mirl fit`` on
ground truth off the map or on logs with no step to learn from. Each case is one line naming
the file and the line or field, exit code 2, before any work; beside each, the legitimate
input that must keep working. Run in-process on files made in ``tmp_path``."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import pytest

from mirl_env.logs import read_episode_log
from mirl_env.maps import config_dir, load_map
from mirl_env.world import resolve_config
from mirl_learn.bridges.rl.artifacts import ENV_JSON_FORMAT, world_identity
from mirl_learn.cli import main
from mirl_learn.errors import SpecError
from mirl_learn.experiments.results import read_results
from mirl_learn.experiments.store import store_path
from mirl_learn.experiments.sweep import load_spec, run_sweep

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / "docs" / "results" / "time-limit-hallway-40" / "results.csv"
LINES = TABLE.read_text(encoding="utf-8").splitlines(keepends=True)
HEADER = LINES[0].rstrip("\n").split(",")


def run(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line_error(code: int, stdout: str, err: str, *needles: str) -> None:
    assert code == 2, err
    errors = [line for line in err.strip().splitlines() if ": warning: " not in line]  # e.g. a log cut short
    assert len(errors) == 1, err
    assert errors[0].startswith("mirl "), err
    assert "Traceback" not in err
    assert not stdout.strip()
    for needle in needles:
        assert needle in err, (needle, err)


# --- mirl sweep import ------------------------------------------------------------------------------------


def _with_cell(line: str, column: str, value: str) -> str:
    cells = line.rstrip("\n").split(",")
    cells[HEADER.index(column)] = value
    return ",".join(cells) + "\n"


@pytest.mark.parametrize(
    ("column", "value"),
    [
        ("observability", "nan"),
        ("lba_joint", "inf"),
        ("lba_joint", "-Infinity"),
        ("total_s", "1e400"),  # reads as infinity
        ("prediction_1", "NaN"),
    ],
)
def test_a_number_that_is_not_finite_is_refused_naming_line_and_column(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], column: str, value: str
) -> None:
    path = tmp_path / "results.csv"
    path.write_text("".join([*LINES[:3], _with_cell(LINES[3], column, value), *LINES[4:6]]), encoding="utf-8")
    code, stdout, err = run(capsys, "sweep", "import", path, "--out", tmp_path / "store")
    assert_one_line_error(code, stdout, err, f"{path}, line 4: {column} {value!r} is not a finite number")
    assert not store_path(tmp_path / "store").exists()  # nothing half imported


def test_finite_numbers_of_every_spelling_are_imported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "results.csv"
    lines = [_with_cell(LINES[1], "total_s", "1e-3"), _with_cell(LINES[2], "lba_joint", "-0.0"), LINES[3]]
    path.write_text("".join([LINES[0], *lines]), encoding="utf-8")
    code, _, err = run(capsys, "sweep", "import", path, "--out", tmp_path / "store")
    assert code == 0, err
    rows = read_results(tmp_path / "store")
    assert rows[0]["total_s"] == "1e-3"
    assert rows[1]["lba_joint"] == "-0.0"


def test_a_complete_last_row_without_its_newline_is_imported(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """As many tools write a file's end; the row was dropped as if torn."""
    path = tmp_path / "results.csv"
    path.write_text("".join(LINES[:6]).removesuffix("\n"), encoding="utf-8")
    code, stdout, err = run(capsys, "sweep", "import", path, "--out", tmp_path / "store")
    assert code == 0, err
    assert "5 row(s)" in stdout
    assert "left out" not in stdout
    rows = read_results(tmp_path / "store")
    assert [r["trial_id"] for r in rows] == [line.split(",")[0] for line in LINES[1:6]]
    code, _, err = run(capsys, "sweep", "export", tmp_path / "store", "--out", tmp_path / "again.csv")
    assert code == 0, err
    assert (tmp_path / "again.csv").read_text(encoding="utf-8") == "".join(LINES[:6])  # with its newline now


@pytest.mark.parametrize(
    ("tail", "what"),
    [
        (LINES[6][:40], "fields, the header has 24"),  # cut in the middle of a row
        (LINES[6].split(",", 1)[0] + ',"hallway', "a quote opened on it is never closed"),
    ],
    ids=["fields", "quote"],
)
def test_a_torn_last_line_is_refused_unless_skipped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], tail: str, what: str
) -> None:
    path = tmp_path / "results.csv"
    path.write_text("".join(LINES[:6]) + tail, encoding="utf-8")
    code, stdout, err = run(capsys, "sweep", "import", path, "--out", tmp_path / "store")
    assert_one_line_error(code, stdout, err, f"{path}, line 7: the last line is cut short", what)
    assert "--skip-torn-last-line" in err
    assert not store_path(tmp_path / "store").exists()
    code, stdout, err = run(capsys, "sweep", "import", path, "--out", tmp_path / "store", "--skip-torn-last-line")
    assert code == 0, err
    assert "5 row(s)" in stdout
    assert "line 7, cut short without its newline, left out" in stdout
    assert len(read_results(tmp_path / "store")) == 5


def test_a_quote_that_swallows_rows_is_refused_even_when_skipping_a_torn_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Skipping leaves out one physical line, never the complete rows a stray quote runs over."""
    path = tmp_path / "results.csv"
    path.write_text("".join([*LINES[:3], 'x,"hallway,random\n', *LINES[3:6]]).removesuffix("\n"), encoding="utf-8")
    code, stdout, err = run(capsys, "sweep", "import", path, "--out", tmp_path / "store", "--skip-torn-last-line")
    assert_one_line_error(code, stdout, err, f"{path}, line 4: not valid CSV")
    assert not store_path(tmp_path / "store").exists()


def test_the_help_of_sweep_import_documents_the_torn_line_flag(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["sweep", "import", "--help"])
    assert info.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "--skip-torn-last-line" in out
    assert "leave out a last line that is cut short" in out


# --- sweep specs --------------------------------------------------------------------------------------------

SPEC = """\
name: faults
runs_per_point: 1
factors:
  config: [CONFIG]
  method: [METHOD]
  observability: [OBS]
  observe_steps: [5]
"""


def _spec(
    tmp_path: Path, config: str = "hallway-v0", method: str = "random", obs: str = "0.3", extra: str = ""
) -> Path:
    path = tmp_path / "spec.yaml"
    text = SPEC.replace("CONFIG", config).replace("METHOD", method).replace("OBS", obs)
    path.write_text(text + textwrap.dedent(extra), encoding="utf-8")
    return path


def _rl_model(directory: Path, config: str, observability: float) -> Path:
    """A directory as ``mirl train-rl`` leaves it for the world of ``config`` at
    ``observability``: its env.json, and a model.zip that is only a placeholder (the spec's
    check reads env.json; a trial loads the model)."""
    cfg = resolve_config(config=config, observability=observability)
    meta = {"format": ENV_JSON_FORMAT, "env_id": "mirl/Penetrate-Hallway-v0", "algo": "ppo"}
    directory.mkdir(parents=True)
    (directory / "env.json").write_text(json.dumps(meta | world_identity(cfg, load_map(cfg.map))))
    (directory / "model.zip").write_bytes(b"")
    return directory


def _files(tmp_path: Path) -> None:
    """Configs of every kind of fault, in ``tmp_path/cfgs``."""
    cfgs = tmp_path / "cfgs"
    cfgs.mkdir()
    (cfgs / "no-map-file.yaml").write_text("extends: hallway-v0\nmap: nowhere.txt\n")
    (cfgs / "bad.txt").write_text("#####\n#S.G#\n##Z##\n")
    (cfgs / "bad-map.yaml").write_text("extends: hallway-v0\nmap: bad.txt\n")
    (cfgs / "own-map.yaml").write_text("extends: hallway-v0\nmap: copy.txt\n")
    (cfgs / "copy.txt").write_text((config_dir() / "maps" / "hallway.txt").read_text())
    _rl_model(tmp_path / "models" / "other-world", "hallway", 1.0)


@pytest.mark.parametrize(
    ("kwargs", "needles"),
    [
        ({"config": "no-such-config"}, ["factors.config[0] 'no-such-config'", "no shipped config"]),
        ({"config": "../outside/x.yaml"}, ["factors.config[0] '../outside/x.yaml'", "no such config file"]),
        ({"config": "cfgs/no-map-file.yaml"}, ["factors.config[0]", "nowhere.txt: no such map file"]),
        ({"config": "cfgs/bad-map.yaml"}, ["its map does not load", "bad.txt, line 3, column 3: unknown character"]),
        (
            {"method": "rl", "extra": "method_options: {rl: {model: models/missing}}\n"},
            ["method_options.rl: cannot run at config 'hallway-v0', observability 0.3", "models/missing/env.json"],
        ),
        (
            {"method": "rl", "extra": "method_options: {rl: {model: models/other-world}}\n"},
            ["method_options.rl", "was trained on", "observability 1"],
        ),
    ],
)
def test_a_spec_naming_what_cannot_be_used_is_refused_before_any_trial(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    kwargs: dict[str, str],
    needles: list[str],
) -> None:
    """Before: exit 0 with every trial recorded as failed."""
    monkeypatch.chdir(tmp_path)  # a spec's paths are relative to the working directory
    _files(tmp_path)
    spec = _spec(tmp_path, **kwargs)
    code, stdout, err = run(capsys, "sweep", spec, "--out", tmp_path / "out", "--quiet")
    assert_one_line_error(code, stdout, err, f"mirl sweep: error: {spec}: ", *needles)
    assert not (tmp_path / "out").exists()  # not even a store


def test_a_spec_naming_usable_files_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A config path from the working directory whose map is relative to the config, beside a shipped name."""
    monkeypatch.chdir(tmp_path)
    _files(tmp_path)
    spec = _spec(tmp_path, config="hallway, cfgs/own-map.yaml")
    code, _, err = run(capsys, "sweep", spec, "--out", "out", "--quiet")
    assert code == 0, err
    rows = read_results(tmp_path / "out")
    assert sorted(r["config"] for r in rows) == ["cfgs/own-map.yaml", "hallway-v2"]  # a bare name's row: explicit
    assert all(r["error"] == "" for r in rows), [r["error"] for r in rows]


def test_a_model_trained_for_the_spec_s_world_is_accepted(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    _rl_model(tmp_path / "models" / "fits", "hallway", 0.3)
    spec = load_spec(_spec(tmp_path, method="rl", extra="method_options: {rl: {model: models/fits}}\n"))
    assert spec.method_options["rl"] == {"model": "models/fits"}


def test_every_shipped_spec_loads_from_the_repository_root(monkeypatch: pytest.MonkeyPatch) -> None:
    """Their configs, maps and committed RL models (docs/results/rl-*) all pass the check."""
    monkeypatch.chdir(ROOT)
    specs = sorted((ROOT / "configs" / "sweeps").glob("*.yaml"))
    assert len(specs) > 20
    with_rl = [load_spec(p).name for p in specs if "rl" in load_spec(p).factors.method]
    assert len(with_rl) >= 5


def test_run_sweep_checks_a_spec_that_did_not_come_from_a_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mirl_learn.experiments.sweep import SweepSpec

    monkeypatch.chdir(tmp_path)
    spec = SweepSpec.model_validate(
        {
            "name": "made",
            "runs_per_point": 1,
            "factors": {"config": ["hallway-v0", "gone.yaml"], "method": ["random"], "observability": [0.3]}
            | {"observe_steps": [5]},
        }
    )
    with pytest.raises(SpecError, match=r"sweep 'made': factors.config\[1\] 'gone.yaml': gone.yaml: no such config"):
        run_sweep(spec, tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


# --- mirl fit ---------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 30-step log of the hallway at full observability, with ground truth."""
    out = tmp_path_factory.mktemp("record")
    argv = ["record", "--config", "hallway-v0", "--observability", "1.0", "--episodes", "1", "--steps", "30"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    return out / "episode-00000.jsonl"


def _edited(log: Path, path: Path, agent: str, t: int, pose: list[int]) -> Path:
    """``log`` with ``agent``'s true pose at step ``t`` replaced by ``pose`` (line t + 2)."""
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert records[t + 1]["t"] == t
    records[t + 1]["truth"]["poses"][agent] = pose
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


@pytest.mark.parametrize(
    ("pose", "why"),
    [
        ([0, 0, 0], "(0, 0) is not a cell this robot may stand on"),  # a wall
        ([500, 3, 1], "(500, 3) is not a cell this robot may stand on"),  # off the map
    ],
)
def test_fit_refuses_ground_truth_off_the_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], log: Path, pose: list[int], why: str
) -> None:
    """Before: the accuracy was reported as if the truth were the world's."""
    bad = _edited(log, tmp_path / "bad.jsonl", "patroller_1", 7, pose)
    code, stdout, err = run(capsys, "fit", bad, "--method", "maxent")
    assert_one_line_error(code, stdout, err, f"{bad}, line 9: truth.poses.patroller_1 at t=7: {pose}", why)


def test_export_names_the_line_of_ground_truth_off_the_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], log: Path
) -> None:
    """``mirl export imitation`` refuses it by the same check (it named line 1)."""
    bad = _edited(log, tmp_path / "bad.jsonl", "patroller_0", 3, [0, 0, 0])
    code, stdout, err = run(capsys, "export", "imitation", bad, "--out", tmp_path / "out")
    assert_one_line_error(code, stdout, err, f"{bad}, line 5: truth.poses.patroller_0 at t=3: [0, 0, 0]")


def test_fit_refuses_a_log_with_no_steps(tmp_path: Path, capsys: pytest.CaptureFixture[str], log: Path) -> None:
    header_only = tmp_path / "header.jsonl"
    header_only.write_text(log.read_text().splitlines(keepends=True)[0])
    assert read_episode_log(header_only).n_steps == 0  # a valid log: a recording cut short after its header
    for logs in ([header_only], [log, header_only]):
        code, stdout, err = run(capsys, "fit", *logs, "--method", "maxent")
        assert_one_line_error(code, stdout, err, f"{header_only}: no step records", "nothing to learn from")


def test_fit_refuses_steps_0(capsys: pytest.CaptureFixture[str], log: Path) -> None:
    code, stdout, err = run(capsys, "fit", log, "--method", "maxent", "--steps", "0")
    assert_one_line_error(code, stdout, err, "--steps 0 leaves no step of the logs to learn from")


def test_fit_learns_from_a_few_steps_of_a_good_log(capsys: pytest.CaptureFixture[str], log: Path) -> None:
    code, stdout, err = run(capsys, "fit", log, "--method", "maxent", "--steps", "10", "--json")
    assert code == 0, err
    out = json.loads(stdout)
    assert out["steps"] == 10
    assert sum(out["pairs"]) > 0  # at full observability L saw moves to learn from
    assert set(out["lba"]) == {"patroller_0", "patroller_1", "joint"}
