"""The learning side of the ``mirl`` command line: ``mirl penetrate`` and ``mirl fit`` (run in-process)."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mirl_env.logs import read_episode_log
from mirl_learn.cli import main, reports


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def one_json(stdout: str) -> dict:
    lines = [line for line in stdout.splitlines() if line.strip()]
    assert len(lines) == 1, stdout
    return json.loads(lines[0])


PENETRATE = ["penetrate", "--config", "hallway-v0", "--method", "known-policy", "--observability", "0.3"]


def test_penetrate_json_writes_log_and_gif(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code, stdout, err = run(capsys, *PENETRATE, "--observe-steps", "60", "--seed", "0", "--json", "--out", str(out))
    assert code == 0, err
    d = one_json(stdout)
    assert {"method", "seed", "observability", "observe_steps", "success", "detected", "lba", "timings"} <= set(d)
    assert d["method"] == "known-policy"
    assert d["seed"] == 0
    assert d["observability"] == pytest.approx(0.3)
    assert d["observe_steps"] == 60
    assert d["lba"] is None
    assert isinstance(d["success"], bool)
    assert isinstance(d["detected"], bool)
    assert {"learn_s", "plan_s", "total_s"} <= set(d["timings"])
    log = read_episode_log(out / "episode.jsonl")
    assert log.n_steps == d["steps"]
    assert log.outcome == d["outcome"]
    assert d["success"] == (log.outcome == "goal")
    with Image.open(out / "episode.gif") as gif:
        assert gif.format == "GIF"
        assert gif.n_frames > 1


def test_penetrate_summary_mentions_the_outcome(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    code, stdout, err = run(
        capsys, *PENETRATE[:4], "random", "--observe-steps", "30", "--seed", "4", "--out", str(out), "--no-gif"
    )
    assert code == 0, err
    log = read_episode_log(out / "episode.jsonl")
    assert "outcome" in stdout
    assert log.outcome.lower() in stdout.lower()
    assert "random" in stdout
    assert str(out / "episode.jsonl") in stdout
    assert not (out / "episode.gif").exists()


def test_penetrate_max_steps_caps_the_episode(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    argv = [*PENETRATE, "--observe-steps", "30", "--max-steps", "31", "--json", "--out", str(out), "--no-gif"]
    code, stdout, err = run(capsys, *argv)
    assert code == 0, err
    d = one_json(stdout)
    assert d["max_steps"] == 31
    assert d["steps"] <= 31
    assert read_episode_log(out / "episode.jsonl").n_steps == d["steps"]
    with pytest.raises(SystemExit) as exc:  # argparse: a usage message, no traceback
        main([*PENETRATE, "--max-steps", "0", "--out", str(out)])
    assert exc.value.code == 2
    assert "--max-steps" in capsys.readouterr().err


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    out = tmp_path_factory.mktemp("record")
    argv = ["record", "--config", "hallway-v0", "--observability", "1.0", "--episodes", "2", "--steps", "300"]
    code = main([*argv, "--out", str(out), "--quiet"])
    assert code == 0
    logs = sorted(out.glob("*.jsonl"))
    assert len(logs) == 2
    return logs


def test_fit_prints_weights_and_accuracy(recorded: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    code, stdout, err = run(capsys, "fit", *map(str, recorded))
    assert code == 0, err
    assert "mirl fit" in stdout
    for agent in ("patroller_0", "patroller_1"):
        line = next(line for line in stdout.splitlines() if line.strip().startswith(agent))
        assert "moved" in line  # a weight per feature
    accuracy = [line for line in stdout.splitlines() if "accuracy" in line]
    assert len(accuracy) == 1
    assert "joint" in accuracy[0]
    assert "%" in accuracy[0]
    assert "equilibrium" in stdout


def test_fit_json(recorded: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    code, stdout, err = run(capsys, "fit", *map(str, recorded), "--method", "mirl", "--json")
    assert code == 0, err
    d = one_json(stdout)
    assert {"weights", "lba", "seconds"} <= set(d)
    assert set(d["weights"]) == {"patroller_0", "patroller_1"}
    for w in d["weights"].values():
        assert set(w) == {"moved", "turn_around@ends", "turn_around@other"}
        assert sum(v * v for v in w.values()) == pytest.approx(1.0)
        assert w["moved"] > 0  # the patrollers plainly move
    assert set(d["lba"]) == {"patroller_0", "patroller_1", "joint"}
    assert d["lba"]["joint"] > 0.5
    assert d["seconds"] >= 0
    assert d["steps"] == 2 * 301  # two windows of 301 sightings, an unseen step between: 603 times
    assert d["method"] == "mirl"


def test_fit_on_a_corrupt_log_exits_2(tmp_path: Path, recorded: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.jsonl"
    lines = recorded[0].read_text().splitlines(keepends=True)[:20]
    lines[9] = "this is not json\n"
    bad.write_text("".join(lines))
    code, stdout, err = run(capsys, "fit", str(bad))
    assert code == 2
    assert "line 10" in err
    assert str(bad) in err
    assert "Traceback" not in err
    assert not stdout.strip()


def test_fit_on_a_missing_log_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "fit", str(tmp_path / "missing.jsonl"))
    assert code == 2
    assert "missing.jsonl" in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["penetrate", "--method", "nope"], "invalid choice"),
        (["penetrate", "--observability", "1.5"], "observability"),
        (["penetrate", "--observe-steps", "-3"], "observe-steps"),
        (["fit", "x.jsonl", "--method", "known-policy"], "invalid choice"),
        (["fit"], "logs"),
    ],
)
def test_bad_arguments_exit_2_with_a_message(argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert needle in err
    assert "Traceback" not in err


def test_penetrate_runs_the_v2_world_by_default_and_reports_the_bound(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = ["penetrate", "--method", "known-policy", "--observe-steps", "30", "--out", str(out), "--no-gif"]
    code, stdout, err = run(capsys, *argv)
    assert code == 0, err
    assert "on hallway-v2" in stdout
    assert "\n  bound" in stdout
    code, stdout, err = run(capsys, *argv, "--json")
    d = one_json(stdout)
    assert d["config"] == "hallway-v2"
    assert isinstance(d["bound"], bool)
    assert ("arrives undetected at t=" in run(capsys, *argv)[1]) == d["bound"]


@pytest.fixture(scope="module")
def first_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    """The first run's command, shortened to 30 steps of observation: its JSON and output directory."""
    out = tmp_path_factory.mktemp("first-run")
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        code = main(["penetrate", "--observe-steps", "30", "--out", str(out), "--json"])
    assert code == 0
    return one_json(buffer.getvalue()), out


def test_the_first_run_reports_its_new_fields(first_run: tuple[dict, Path]) -> None:
    d, _ = first_run
    assert d["method"] == "mirl-interaction"
    assert d["true_equilibrium"] == ["stop", "sidestep"]
    assert d["equilibrium_candidates"] == 5
    assert d["accuracy_states"] == {"poses": 124, "interaction_states": 114}
    features = ["moved", "turn_around@corridor", "turn_around@corners"]
    for weights in (d["weights"], d["true_weights"]):
        assert set(weights) == {"patroller_0", "patroller_1"}
        for w in weights.values():
            assert list(w)[:3] == features
            assert sum(v * v for v in w.values()) == pytest.approx(1.0, abs=1e-3)  # unit norm (rounded to 4 places)
    assert d["true_weights"]["patroller_0"]["moved"] == pytest.approx(1 / np.sqrt(1 + 1 + 1 + 0.75**2), abs=1e-4)
    # the bound on L's clock: an L that waits out the observation cannot arrive before t = 30
    # nor before the unrestricted bound, and L itself arrives no sooner than it
    assert d["bound"]
    after = d["bound_steps_after_observation"]
    assert after >= max(30, d["bound_steps"])
    if d["outcome"] == "goal":
        assert d["steps"] >= after
    assert {"bound_steps", "equilibrium", "equilibrium_correct", "lba", "agreement"} <= set(d)  # the old keys stay


def test_the_first_runs_summary_says_what_it_means(first_run: tuple[dict, Path]) -> None:
    d, _ = first_run
    text = reports.penetrate(d, as_json=False)
    assert "the clairvoyant arrives at t=" not in text  # the old wording, against L's steps on another clock
    bound = next(line for line in text.splitlines() if line.strip().startswith("bound"))
    assert "on the episode's clock, observation included" in bound
    assert (
        f"waiting out the same 30 observation steps, arrives undetected at t={d['bound_steps_after_observation']}"
        in bound
    )
    assert f"(at t={d['bound_steps']} leaving at once)" in bound
    assert f"L arrived at t={d['steps']}" in bound
    learned, true = "/".join(d["equilibrium"]), "/".join(d["true_equilibrium"])
    assert f"equilibrium: learned {learned}, true {true} (" in text
    assert "policy agreement is that share over the 124 poses alone" in text
    assert "124 poses and 114 interaction states where the learned model picks the true action" in text
    assert "scaled to unit Euclidean norm" in text
    assert "only up to a positive scale" in text
    rows = {line.split()[0]: line.split()[1:] for line in text.splitlines() if line.startswith("    ") and "@" in line}
    row = rows["turn_around@corridor"]  # learned and true, per patroller
    assert row == [
        f"{d['weights']['patroller_0']['turn_around@corridor']:+.3f}",
        f"{d['true_weights']['patroller_0']['turn_around@corridor']:+.3f}",
        f"{d['weights']['patroller_1']['turn_around@corridor']:+.3f}",
        f"{d['true_weights']['patroller_1']['turn_around@corridor']:+.3f}",
    ]


def test_the_first_runs_gif_skips_the_wait_and_is_annotated(first_run: tuple[dict, Path]) -> None:
    d, out = first_run
    with Image.open(out / "episode.gif") as gif:
        n, (w, h) = gif.n_frames, gif.size
        gif.seek(0)
        first = np.asarray(gif.convert("RGB"))
        gif.seek(n - 1)
        last = np.asarray(gif.convert("RGB"))
    assert n < d["steps"] + 1  # frames of the wait were skipped
    assert h > 17 * 16 * 2  # the 9 x 17 map at twice its size, the counter above it
    assert w > 9 * 16 * 2 + 200  # and the legend beside it
    assert not np.array_equal(first[:40], last[:40])  # the counter changed


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [
        ("--threshold", "1.5", "probability"),
        ("--threshold", "high", "expected a number"),
        ("--deadline", "-2", ">= 0"),
        ("--planner", "astar", "invalid choice"),
    ],
)
def test_penetrate_rejects_bad_planner_settings(
    capsys: pytest.CaptureFixture[str], flag: str, value: str, message: str
) -> None:
    with pytest.raises(SystemExit) as exc:  # argparse's own exit, with its usage line
        main(["penetrate", flag, value, "--no-gif"])
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert message in err
    assert "Traceback" not in err


def test_penetrate_takes_the_route_planner_and_the_go_threshold(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The planner flags reach the trial: with --planner routes L commits at its first
    decision and never comes back; both runs report their go time and outcome."""
    base = [
        "penetrate",
        "--method",
        "known-policy",
        "--observe-steps",
        "30",
        "--no-gif",
        "--json",
        "--observability",
        "1.0",
    ]
    react = one_json(run(capsys, *base, "--out", str(tmp_path / "a"), "--threshold", "0.9", "--deadline", "0")[1])
    routes = one_json(run(capsys, *base, "--out", str(tmp_path / "b"), "--planner", "routes")[1])
    for d in (react, routes):
        assert d["outcome"] in ("goal", "detected", "timeout")
        assert d["go_time"] is None or d["go_time"] >= 30
