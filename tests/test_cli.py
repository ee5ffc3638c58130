"""Tests of the ``mirl`` command line (mirl_learn.cli), run in-process, plus one run of the console script."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mirl_env.logs import read_episode_log
from mirl_env.maps import load_map
from mirl_learn.cli import main

HALLWAY = load_map("hallway")


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def demo_json(capsys: pytest.CaptureFixture[str], out: Path, *extra: str) -> dict:
    code, stdout, err = run(capsys, "demo", "--out", str(out), "--json", *extra)
    assert code == 0, err
    lines = [line for line in stdout.splitlines() if line.strip()]
    assert len(lines) == 1, stdout  # exactly one JSON object, nothing else
    return json.loads(lines[0])


def assert_user_error(code: int, err: str) -> None:
    assert code == 2
    assert err.strip()
    assert "Traceback" not in err


# --- demo -------------------------------------------------------------------------------------------------


def test_demo_writes_log_and_gif(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    code, stdout, err = run(capsys, "demo", "--out", str(out), "--seed", "0")
    assert code == 0, err
    assert "outcome" in stdout
    log = read_episode_log(out / "episode.jsonl")
    assert log.outcome in ("goal", "detected", "timeout")
    assert log.n_steps > 0
    assert log.seed == 0
    assert log.map_hash == HALLWAY.hash
    assert log.outcome in stdout
    with Image.open(out / "episode.gif") as gif:
        assert gif.format == "GIF"
        assert gif.n_frames > 1
        assert gif.is_animated
        assert gif.size == (HALLWAY.width * 16, HALLWAY.height * 16)


def test_demo_files_get_the_same_permissions(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # the log and the animation are written to the same directory by the same run: both should be as
    # readable as any file the user creates (the umask), not one of them private
    out = tmp_path / "demo"
    code, _, err = run(capsys, "demo", "--out", str(out), "--seed", "0")
    assert code == 0, err
    log_mode = (out / "episode.jsonl").stat().st_mode & 0o777
    gif_mode = (out / "episode.gif").stat().st_mode & 0o777
    assert gif_mode == log_mode, f"episode.gif has mode {gif_mode:o}, episode.jsonl {log_mode:o}"


def test_demo_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    result = demo_json(capsys, out, "--seed", "3")
    assert {"outcome", "steps", "seed"} <= set(result)
    assert result["seed"] == 3
    assert result["outcome"] in ("goal", "detected", "timeout")
    log = read_episode_log(out / "episode.jsonl")
    assert result["steps"] == log.n_steps
    assert result["outcome"] == log.outcome


def test_demo_same_seed_same_result(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a = demo_json(capsys, tmp_path / "a", "--seed", "7", "--no-gif")
    b = demo_json(capsys, tmp_path / "b", "--seed", "7", "--no-gif")
    assert (a["outcome"], a["steps"]) == (b["outcome"], b["steps"])
    log_a = read_episode_log(tmp_path / "a" / "episode.jsonl")
    log_b = read_episode_log(tmp_path / "b" / "episode.jsonl")
    assert np.array_equal(log_a.subject, log_b.subject)
    assert np.array_equal(log_a.truth_poses, log_b.truth_poses)


def test_demo_seeds_differ(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    logs = []
    for seed in ("0", "1"):
        demo_json(capsys, tmp_path / seed, "--seed", seed, "--no-gif")
        logs.append(read_episode_log(tmp_path / seed / "episode.jsonl"))
    assert not np.array_equal(logs[0].truth_poses[:, 0], logs[1].truth_poses[:, 0])


def test_demo_ascii_prints_frames(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    code, stdout, err = run(capsys, "demo", "--out", str(out), "--seed", "0", "--ascii", "--no-gif")
    assert code == 0, err
    log = read_episode_log(out / "episode.jsonl")
    # one frame per time step plus the final one, each headed "--- t=N" and holding every map row
    frames: list[list[str]] = []
    for line in stdout.splitlines():
        if line.startswith("--- t="):
            assert line == f"--- t={len(frames)}"
            frames.append([])
        else:
            assert frames, f"text before the first frame: {line!r}"
            frames[-1].append(line)
    assert len(frames) == log.n_steps + 1
    for frame in frames:
        assert len(frame) >= HALLWAY.height
        grid = frame[: HALLWAY.height]
        assert all(len(row) == HALLWAY.width for row in grid)
        assert [[ch == "#" for ch in row] for row in grid] == [[ch == "#" for ch in row] for row in HALLWAY.rows]
        assert sum(row.count("L") + row.count("X") for row in grid) == 1  # the subject, drawn once
    assert not (out / "episode.gif").exists()


def test_demo_observability_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    result = demo_json(capsys, tmp_path / "demo", "--seed", "0", "--observability", "1.0", "--no-gif")
    assert result["observability"] == 1.0
    log = read_episode_log(tmp_path / "demo" / "episode.jsonl")
    assert log.header["observability"] == 1.0


# --- record -----------------------------------------------------------------------------------------------


def test_record_writes_logs_with_subject_waiting(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "logs"
    code, stdout, err = run(capsys, "record", "--episodes", "3", "--steps", "50", "--out", str(out), "--quiet")
    assert code == 0, err
    files = sorted(out.glob("*.jsonl"))
    assert len(files) == 3
    seeds = set()
    for path in files:
        log = read_episode_log(path)
        assert log.n_steps == 50
        assert log.outcome is not None
        assert np.all(log.subject[:, :2] == np.array(HALLWAY.start))
        assert np.all(log.subject == log.subject[0])  # never moves, never turns
        seeds.add(log.seed)
    assert len(seeds) == 3  # every episode has its own seed
    assert "3 episode(s)" in stdout


def test_record_resumes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "logs"
    code, _, err = run(capsys, "record", "--episodes", "3", "--steps", "50", "--out", str(out), "--quiet")
    assert code == 0, err
    first = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in out.glob("*.jsonl")}
    code, stdout, err = run(capsys, "record", "--episodes", "5", "--steps", "50", "--out", str(out), "--quiet")
    assert code == 0, err
    assert "2 episode(s)" in stdout
    assert "3 already complete" in stdout
    now = {p.name: p for p in out.glob("*.jsonl")}
    assert len(now) == 5
    for name, (mtime, content) in first.items():
        assert now[name].stat().st_mtime_ns == mtime
        assert now[name].read_bytes() == content
    for path in now.values():
        assert read_episode_log(path).n_steps == 50


def test_record_rerecords_a_torn_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "logs"
    code, _, err = run(capsys, "record", "--episodes", "3", "--steps", "50", "--out", str(out), "--quiet")
    assert code == 0, err
    files = sorted(out.glob("*.jsonl"))
    torn = files[1]
    intact = torn.read_bytes()
    torn.write_bytes(intact[:-7])
    code, stdout, err = run(capsys, "record", "--episodes", "3", "--steps", "50", "--out", str(out), "--quiet")
    assert code == 0, err
    assert "1 episode(s)" in stdout
    assert "2 already complete" in stdout
    log = read_episode_log(torn)
    assert log.outcome is not None
    assert log.n_steps == 50
    # the same per-episode seed: the re-recorded episode is the one that was lost
    assert read_episode_log(torn).seed == json.loads(intact.splitlines()[0])["seed"]
    stripped = [json.loads(line) for line in torn.read_bytes().splitlines()[1:]]
    original = [json.loads(line) for line in intact.splitlines()[1:]]
    assert stripped == original


def test_record_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "logs"
    run(capsys, "record", "--episodes", "2", "--steps", "10", "--out", str(out), "--quiet")
    code, stdout, err = run(
        capsys, "record", "--episodes", "2", "--steps", "10", "--out", str(out), "--quiet", "--overwrite"
    )
    assert code == 0, err
    assert "2 episode(s)" in stdout
    assert "0 already complete" in stdout


# --- bad input --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("command", ["demo", "record"])
def test_unknown_config_name(tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str) -> None:
    code, _, err = run(capsys, command, "--config", "no_such_config", "--out", str(tmp_path / "o"))
    assert_user_error(code, err)
    assert "no_such_config" in err
    assert "hallway" in err  # lists the shipped configs


def test_invalid_yaml_config(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: broken\nmap: [hallway\nmax_steps: 10\n", encoding="utf-8")
    code, _, err = run(capsys, "demo", "--config", str(bad), "--out", str(tmp_path / "o"))
    assert_user_error(code, err)
    assert "bad.yaml" in err
    assert "YAML" in err
    assert "line" in err


def test_config_with_invalid_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nmap: hallway\nmax_steps: -3\npatrollers: {features: [moved], agents: {}}\n")
    code, _, err = run(capsys, "record", "--config", str(bad), "--out", str(tmp_path / "o"), "--quiet")
    assert_user_error(code, err)
    assert "max_steps" in err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["demo", "--observability", "2"], "observability"),
        (["demo", "--observability", "lots"], "observability"),
        (["record", "--episodes", "-1", "--out", "OUT"], "episodes"),
        (["record", "--steps", "many", "--out", "OUT"], "steps"),
        (["demo", "--seed", "x"], "seed"),
        (["record", "--seed", "-5", "--out", "OUT"], "seed"),
        (["frobnicate"], "frobnicate"),
        ([], "COMMAND"),
        (["sweep", "spec.yaml", "--out", "OUT", "--workers", "100000"], "at most 256 workers"),
        (["sweep", "export", "OUT", "--format", "xlsx"], "invalid choice: 'xlsx'"),
        (["sweep", "import", "x.csv"], "--out"),
    ],
)
def test_argparse_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> None:
    argv = [str(tmp_path / "o") if a == "OUT" else a for a in argv]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    _out, err = capsys.readouterr()
    assert needle in err
    assert "usage:" in err
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_map_with_unknown_character(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    conf_dir = tmp_path / "conf"
    conf_dir.mkdir()
    rows = list(HALLWAY.rows)
    rows[3] = rows[3][:4] + "?" + rows[3][5:]  # line 4, column 5
    (conf_dir / "broken_map.txt").write_text("\n".join(rows) + "\n", encoding="utf-8")
    config = (Path(__file__).resolve().parent.parent / "configs" / "hallway-v0.yaml").read_text(encoding="utf-8")
    config = config.replace("name: hallway", "name: broken").replace("map: hallway", "map: broken_map.txt")
    assert "map: broken_map.txt" in config
    (conf_dir / "broken.yaml").write_text(config, encoding="utf-8")
    monkeypatch.chdir(tmp_path)  # the map path is relative to the config file, not to the working directory
    for command in (["demo", "--out", str(tmp_path / "o")], ["record", "--out", str(tmp_path / "o"), "--quiet"]):
        code, _, err = run(capsys, *command, "--config", str(conf_dir / "broken.yaml"))
        assert_user_error(code, err)
        assert "broken_map.txt" in err
        assert "line 4" in err
        assert "column 5" in err
        assert "'?'" in err
    assert not list((tmp_path / "o").glob("*.jsonl"))


def test_config_with_relative_map_path_works(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    conf_dir = tmp_path / "conf"
    conf_dir.mkdir()
    (conf_dir / "copy.txt").write_text(str(HALLWAY) + "\n", encoding="utf-8")
    config = (Path(__file__).resolve().parent.parent / "configs" / "hallway-v0.yaml").read_text(encoding="utf-8")
    (conf_dir / "copy.yaml").write_text(config.replace("map: hallway", "map: copy.txt"), encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "logs"
    code, _stdout, err = run(
        capsys, "record", "--config", str(conf_dir / "copy.yaml"), "--episodes", "1", "--steps", "5", "--out", str(out)
    )
    assert code == 0, err
    (path,) = out.glob("*.jsonl")
    log = read_episode_log(path)
    assert log.map_hash == HALLWAY.hash
    assert log.n_steps == 5


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["penetrate", "--method", "mirl", "--model", "runs/x", "--observe-steps", "5"], "has no options ['model']"),
        (["penetrate", "--method", "rl", "--observe-steps", "5"], "needs the option model=DIR"),
        (["penetrate", "--method", "rl", "--model", "MISSING"], "is MISSING a directory written by `mirl train-rl`?"),
        (["fit", "MISSING"], "No such file"),
        (["fit", "DIR"], "Is a directory"),
        (["plot", "MISSING"], "no such results directory"),
        (["plot", "EMPTY"], "has no successful trials"),
        (["plot", "DIR"], "no results store (results.sqlite) and no results.csv"),
        (["plot", "FILE"], "a file; give a sweep's results directory"),
        (["plot", "FOREIGN"], "not a results table of `mirl sweep` (unknown columns ['name', 'score']"),
        (["plot", "TORN"], "results.csv, line 3: not valid CSV"),
        (["plot", "GARBAGE"], "results.sqlite: file is not a database"),
        (["sweep", "MISSING", "--out", "OUT"], "no such sweep spec"),
        (["sweep", "DIR", "--out", "OUT"], "a directory, not a sweep spec"),
        (["sweep", "HUGE", "--out", "OUT"], "runs_per_point 1000000000 x 2 points = 2000000000 trials"),
        (["sweep", "SPEC", "--out", "FILE"], "--out must be a directory"),
        (
            ["sweep", "SPEC", "--out", "OUT", "--runs-per-point", "99999999"],
            "--runs-per-point: runs_per_point 99999999",
        ),
        (["sweep", "export", "MISSING"], "no such results directory"),
        (["sweep", "export", "EMPTY", "--format", "parquet"], "--format parquet needs pyarrow"),
        (["sweep", "import", "MISSING", "--out", "OUT"], "no such results table"),
        (["sweep", "import", "TORN_CSV", "--out", "OUT"], "line 3: not valid CSV"),
        (["record", "--out", "FILE", "--episodes", "1"], "File exists"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    from mirl_learn.experiments.results import result_columns

    header = ",".join(result_columns(["patroller_0", "patroller_1"]))
    for name in ("dir", "empty", "foreign", "torn", "garbage"):
        (tmp_path / name).mkdir()
    (tmp_path / "empty" / "results.csv").write_text(header + "\n")
    (tmp_path / "foreign" / "results.csv").write_text("name,score\nalice,3\n")
    docs = Path(__file__).resolve().parents[1] / "docs" / "results" / "time-limit-hallway-40" / "results.csv"
    good = docs.read_text(encoding="utf-8").splitlines(keepends=True)
    (tmp_path / "torn" / "results.csv").write_text("".join([*good[:2], 'b,"hallway,x\n', *good[2:5]]))
    (tmp_path / "garbage" / "results.sqlite").write_text("not a database\n" * 100)
    (tmp_path / "file").write_text("not a directory\n")
    spec = "name: s\nruns_per_point: 1\nfactors: {config: [hallway-v0], method: [random, known-policy], "
    spec += "observability: [0.3], observe_steps: [10]}\n"
    (tmp_path / "spec.yaml").write_text(spec)
    (tmp_path / "huge.yaml").write_text(spec.replace("runs_per_point: 1", "runs_per_point: 1000000000"))
    paths = {
        "MISSING": tmp_path / "missing",
        "DIR": tmp_path / "dir",
        "EMPTY": tmp_path / "empty",
        "FOREIGN": tmp_path / "foreign",
        "TORN": tmp_path / "torn",
        "TORN_CSV": tmp_path / "torn" / "results.csv",
        "GARBAGE": tmp_path / "garbage",
        "FILE": tmp_path / "file",
        "OUT": tmp_path / "o",
        "SPEC": tmp_path / "spec.yaml",
        "HUGE": tmp_path / "huge.yaml",
    }
    argv = [str(paths[a]) if a in paths else a for a in argv]
    needle = needle.replace("MISSING", str(paths["MISSING"]))
    if argv[0] == "penetrate":
        argv += ["--out", str(tmp_path / "p"), "--no-gif"]
    code, stdout, err = run(capsys, *argv)
    assert code == 2
    command = " ".join(argv[:2]) if argv[1] in ("export", "import") else argv[0]
    assert err.startswith(f"mirl {command}: error: ")
    assert err.count("\n") == 1, err  # one line
    assert needle in err
    assert "Traceback" not in err
    assert not stdout.strip()
    assert not (tmp_path / "o").exists()  # refused before any work


def test_sweep_export_import_and_plot_from_the_store(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    source = Path(__file__).resolve().parents[1] / "docs" / "results" / "time-limit-hallway-40" / "results.csv"
    out = tmp_path / "store"
    code, stdout, err = run(capsys, "sweep", "import", str(source), "--out", str(out))
    assert code == 0, err
    assert f"720 row(s) of {source} imported into {out / 'results.sqlite'}" in stdout
    code, stdout, err = run(capsys, "sweep", "export", str(out), "--format", "csv")
    assert code == 0, err
    assert (out / "results.csv").read_bytes() == source.read_bytes()
    (out / "results.csv").unlink()  # the figures come from the store
    code, stdout, err = run(capsys, "plot", str(out))
    assert code == 0, err
    assert (out / "fig7c-success-vs-time-hallway-v0.png").is_file()
    assert "| mIRL*+Interaction | 50 | 400 | 40 |" in (out / "summary.md").read_text()


def test_plot_writes_only_inside_its_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A config value such as ../../x.yaml in a table names figures inside the directory, one file each."""
    source = Path(__file__).resolve().parents[1] / "docs" / "results" / "time-limit-hallway-40" / "results.csv"
    lines = source.read_text(encoding="utf-8").splitlines(keepends=True)
    evil = [lines[0], *(line.replace(",hallway-v0,", ",../../x.yaml,", 1) for line in lines[1:])]
    out = tmp_path / "a" / "b" / "sweep"
    out.mkdir(parents=True)
    (out / "results.csv").write_text("".join(evil), encoding="utf-8")
    code, _, err = run(capsys, "plot", str(out))
    assert code == 0, err
    outside = [p for p in tmp_path.rglob("*") if p.is_file() and p.parent != out]
    assert outside == []
    figures = sorted(p.name for p in out.glob("*.png"))
    assert len(figures) == 4  # four figures, four files: none overwrote another
    assert all(name.startswith("fig") and "x.yaml" in name for name in figures)


def test_an_internal_error_raises_with_its_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A bug is not a user error: even a ValueError or RuntimeError raises, it is not printed as one line."""
    import mirl_learn.cli.commands as commands

    for exc in (ValueError("a bug in the world"), RuntimeError("another bug"), KeyError("a missing key")):

        def broken(*args: object, exc: Exception = exc, **kwargs: object) -> None:
            raise exc

        monkeypatch.setattr(commands, "run_episode", broken)
        with pytest.raises(type(exc), match=str(exc).strip("'")):
            main(["demo", "--out", str(tmp_path / "o"), "--no-gif"])
        assert "error:" not in capsys.readouterr().err


def test_an_internal_error_shows_a_traceback_from_the_command_line(tmp_path: Path) -> None:
    code = (
        "import sys\n"
        "import mirl_learn.cli.commands as commands\n"
        "def broken(*args, **kwargs):\n"
        "    raise ValueError('a bug, not a user error')\n"
        "commands.run_episode = broken\n"
        "from mirl_learn.cli import main\n"
        f"sys.exit(main(['demo', '--out', {str(tmp_path / 'o')!r}, '--no-gif']))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 1
    assert "Traceback (most recent call last)" in proc.stderr
    assert "ValueError: a bug, not a user error" in proc.stderr
    assert "error: a bug" not in proc.stderr


# --- the installed console script -------------------------------------------------------------------------


def test_console_script_help() -> None:
    script = Path(sys.executable).with_name("mirl")
    cmd = [str(script), "--help"] if script.exists() else [sys.executable, "-m", "mirl_learn.cli", "--help"]
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "usage: mirl" in proc.stdout
    assert "demo" in proc.stdout
    assert "record" in proc.stdout
    assert "Traceback" not in proc.stderr
