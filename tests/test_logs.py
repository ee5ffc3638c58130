"""Episode logs: round trips, validation messages that name the line, append safety."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mirl_env.logs import (
    LOG_FORMAT,
    LOG_VERSION,
    EpisodeLogWriter,
    IncompleteLogWarning,
    LogError,
    iter_episode_logs,
    read_episode_log,
    write_episode_log,
)

AGENTS = ("patroller_0", "patroller_1")


def header_kwargs(**overrides: Any) -> dict[str, Any]:
    kwargs: dict[str, Any] = {
        "map_name": "boyd2",
        "map_hash": "0123456789abcdef",
        "config": {"horizon": np.int64(50), "nested": {"p": np.array([0.9, 0.1])}},
        "seed": 7,
        "agents": AGENTS,
        "visible_cells": [[1, 2], [1, 3], [2, 3]],
        "observability": 0.3,
    }
    kwargs.update(overrides)
    return kwargs


def make_steps(n_steps: int, seed: int = 0) -> list[dict[str, Any]]:
    """Random steps with truth; about half the patroller poses are occluded, some steps interact."""
    rng = np.random.default_rng(seed)
    steps = []
    for t in range(n_steps):
        poses = {a: [int(rng.integers(20)), int(rng.integers(30)), int(rng.integers(4))] for a in AGENTS}
        interaction = None
        if t % 7 == 3:
            interaction = {"agents": list(AGENTS), "profile": ["stop", "go"], "step": t % 2}
        truth = {
            "poses": poses,
            "actions": {a: int(rng.integers(5)) for a in AGENTS},
            "executed": {a: int(rng.integers(5)) for a in AGENTS},
            "interaction": interaction,
        }
        seen = {a: poses[a] if rng.random() < 0.5 else None for a in AGENTS}
        subject = [int(rng.integers(20)), int(rng.integers(30)), int(rng.integers(4))]
        steps.append({"t": t, "subject": subject, "seen": seen, "truth": truth})
    return steps


def write_log(path: Path, n_steps: int = 5, outcome: str | None = "goal", **overrides: Any) -> list[dict[str, Any]]:
    steps = make_steps(n_steps)
    end = None if outcome is None else {"t": n_steps - 1, "outcome": outcome, "info": {"reward": 1.5}}
    write_episode_log(path, steps=steps, end=end, **header_kwargs(**overrides))
    return steps


def edit_line(path: Path, number: int, change: Callable[[dict[str, Any]], None]) -> None:
    """Apply ``change`` to the JSON object on 1-based line ``number`` of ``path``."""
    lines = path.read_text().splitlines()
    record = json.loads(lines[number - 1])
    change(record)
    lines[number - 1] = json.dumps(record)
    path.write_text("\n".join(lines) + "\n")


def test_round_trip_of_a_50_step_episode_with_occlusion(tmp_path: Path) -> None:
    path = tmp_path / "ep0.jsonl"
    steps = write_log(path, n_steps=50)
    log = read_episode_log(path)

    assert log.n_steps == 50
    assert log.agents == AGENTS
    assert log.outcome == "goal"
    assert log.end_info == {"reward": 1.5}
    assert log.has_truth
    assert log.truth_poses is not None
    assert log.truth_actions is not None
    assert log.truth_executed is not None
    np.testing.assert_array_equal(log.subject, [s["subject"] for s in steps])
    assert log.subject.shape == (50, 3)
    assert log.subject.dtype == np.int64
    for i, a in enumerate(AGENTS):
        expected_seen = [s["seen"][a] if s["seen"][a] is not None else [-1, -1, -1] for s in steps]
        np.testing.assert_array_equal(log.seen[i], expected_seen)
        np.testing.assert_array_equal(log.seen_mask(a), [s["seen"][a] is not None for s in steps])
        np.testing.assert_array_equal(log.truth_poses[i], [s["truth"]["poses"][a] for s in steps])
        np.testing.assert_array_equal(log.truth_actions[i], [s["truth"]["actions"][a] for s in steps])
        np.testing.assert_array_equal(log.truth_executed[i], [s["truth"]["executed"][a] for s in steps])
    occluded = ~log.seen_mask("patroller_0")
    assert 0 < occluded.sum() < 50, "the fixture should mix seen and occluded steps"
    inter = np.array([s["truth"]["interaction"] is not None for s in steps])
    np.testing.assert_array_equal(log.interacting, np.stack([inter, inter]))
    expected_step = [s["truth"]["interaction"]["step"] if s["truth"]["interaction"] else -1 for s in steps]
    np.testing.assert_array_equal(log.interaction_step, [expected_step, expected_step])
    assert log.interaction_profiles == [("stop", "go") if i else None for i in inter]
    assert log.seen.shape == log.truth_poses.shape == (2, 50, 3)
    assert not log.seen.flags.writeable


def test_header_fields(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path)
    first = json.loads(path.read_text().splitlines()[0])
    assert first["type"] == "header"
    assert first["format"] == LOG_FORMAT == "mirl-episode-log"
    assert first["version"] == LOG_VERSION == 1
    assert first["map"] == {"name": "boyd2", "hash": "0123456789abcdef"}
    assert first["agents"] == list(AGENTS)
    assert datetime.fromisoformat(first["created"]).utcoffset() == timedelta(0)

    log = read_episode_log(path)
    assert (log.map_name, log.map_hash, log.seed) == ("boyd2", "0123456789abcdef", 7)
    assert log.header["config"] == {"horizon": 50, "nested": {"p": [0.9, 0.1]}}
    assert log.header["observability"] == 0.3
    np.testing.assert_array_equal(log.visible_cells, [[1, 2], [1, 3], [2, 3]])
    assert log.visible_cells.shape == (3, 2)


def test_every_record_is_one_line_ending_in_newline(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path, n_steps=4)
    text = path.read_text()
    assert text.endswith("\n")
    types = [json.loads(line)["type"] for line in text.splitlines()]
    assert types == ["header", "step", "step", "step", "step", "end"]


def test_truncated_last_line_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "runs" / "ep0.jsonl"
    write_log(path, n_steps=3, outcome=None)  # lines: header, steps t=0..2 on lines 2..4
    path.write_bytes(path.read_bytes()[:-15])  # tear the last step record
    with pytest.raises(LogError, match=r"ep0\.jsonl, line 4: truncated record") as info:
        read_episode_log(path)
    assert info.value.line == 4

    with pytest.warns(IncompleteLogWarning, match="ep0.jsonl: no end record after line 3"):
        salvaged = read_episode_log(path, allow_truncated=True)
    assert salvaged.n_steps == 2
    assert salvaged.outcome is None


def test_corrupt_json_in_the_middle_names_the_line(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path, n_steps=5)
    lines = path.read_text().splitlines()
    lines[2] = lines[2][:20] + "}" + lines[2][40:]
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(LogError, match=r"line 3: invalid JSON"):
        read_episode_log(path)


def test_wrong_t_sequence(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path, n_steps=5)
    edit_line(path, 4, lambda r: r.update(t=5))
    with pytest.raises(LogError, match=r"line 4: 't' is 5, expected 2"):
        read_episode_log(path)


def test_bad_heading_is_refused_by_reader_and_writer(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path, n_steps=5)
    edit_line(path, 3, lambda r: r.update(subject=[1, 1, 4]))
    with pytest.raises(LogError, match=r"line 3: subject\.heading must be < 4, got 4"):
        read_episode_log(path)

    with EpisodeLogWriter(tmp_path / "w.jsonl", **header_kwargs()) as writer:
        with pytest.raises(ValueError, match="heading"):
            writer.step(0, [1, 1, 0], {"patroller_0": [2, 2, -1], "patroller_1": None})
        with pytest.raises(ValueError, match=r"\[row, col, heading\]"):
            writer.step(0, [1, 1], {"patroller_0": None, "patroller_1": None})
        assert writer.n_steps == 0


@pytest.mark.parametrize(
    ("number", "change", "message"),
    [
        (3, lambda r: r.update(subject=[1e30, 1, 1]), r"line 3: subject\.row must be an integer, got 1e\+30"),
        (3, lambda r: r.update(subject=[10**30, 1, 1]), r"line 3: subject\.row must be < 9223372036854775808"),
        (2, lambda r: r["seen"].update(patroller_0=[1, -1, 0]), r"line 2: seen\.patroller_0\.col must be >= 0, got -1"),
        (
            4,
            lambda r: r["truth"]["poses"].update(patroller_1=[1, 2]),
            r"line 4: truth\.poses\.patroller_1 must be \[row, col",
        ),
        (
            5,
            lambda r: r["truth"]["actions"].update(patroller_0=True),
            r"line 5: truth\.actions\.patroller_0 must be an integer",
        ),
        (
            5,
            lambda r: r["truth"].update(interaction={"agents": ["patroller_0"], "profile": ["go"], "step": 0}),
            r"line 5: truth\.interaction\.agents must have at least 2 entries",
        ),
        (
            5,
            lambda r: r["truth"].update(interaction={"agents": list(AGENTS), "profile": ["go"], "step": 10**30}),
            r"line 5: truth\.interaction\.step must be < ",
        ),
        (
            5,
            lambda r: r["truth"].update(
                interaction={"agents": ["patroller_0", "x"], "profile": ["go", "go"], "step": 0}
            ),
            r"line 5: truth\.interaction must name agents of the header",
        ),
        (5, lambda r: r["truth"].pop("interaction"), r"line 5: truth lacks 'interaction'"),
        (1, lambda r: r.update(visible_cells=[[1, 2], [3, 10**30]]), r"line 1: visible_cells\[1\]\.col must be < "),
        (1, lambda r: r.update(agents={"patroller_0": 0, "patroller_1": 1}), r"line 1: agents must be a valid list"),
        (1, lambda r: r.update(created=None), r"line 1: created must be a valid string, got None"),
        (1, lambda r: r.pop("seed"), r"line 1: header lacks 'seed'"),
        (6, lambda r: r.update(outcome="won"), r"line 6: outcome must be 'goal', 'detected', 'timeout' or 'stopped'"),
    ],
)
def test_bad_values_name_the_line_and_field(
    tmp_path: Path, number: int, change: Callable[[dict[str, Any]], None], message: str
) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path, n_steps=4)  # lines: header, steps t=0..3 on lines 2..5 (t=3 interacts), end on 6
    edit_line(path, number, change)
    with pytest.raises(LogError, match=message) as info:
        read_episode_log(path)
    assert info.value.line == number


@pytest.mark.parametrize(
    ("number", "old", "new"),
    [
        (1, '"observability": 0.3', '"observability": 1e400'),  # a typed field
        (1, '"horizon": 50', '"horizon": 1e400'),  # inside the header's config, which is not typed
        (4, '"reward": 1.5', '"reward": -1E+400'),  # inside the end record's info
    ],
)
def test_numbers_beyond_float_range_are_refused_anywhere(tmp_path: Path, number: int, old: str, new: str) -> None:
    """Python's json reads 1e400 as infinity, which the format forbids: refused, naming the line."""
    path = tmp_path / "ep.jsonl"
    write_log(path, n_steps=2)  # lines: header, two steps, end
    text = path.read_text()
    assert old in text.splitlines()[number - 1]
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(
        LogError, match=rf"line {number}: number {re.escape(new.split(': ')[1])} is beyond a float's range"
    ):
        read_episode_log(path)


def test_integers_too_long_for_python_are_refused_with_the_line(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path, n_steps=2)
    path.write_text(path.read_text().replace('"horizon": 50', '"horizon": 1' + "0" * 5000, 1))
    with pytest.raises(LogError, match=r"line 1: invalid JSON \(Exceeds the limit"):
        read_episode_log(path)


def test_writer_refuses_nan_in_the_config(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"config must hold only JSON values, no NaN"):
        EpisodeLogWriter(tmp_path / "w.jsonl", **header_kwargs(config={"p": float("nan")}))
    assert not (tmp_path / "w.jsonl").exists()


def test_unknown_agent_is_refused_by_reader_and_writer(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path, n_steps=5)
    edit_line(path, 2, lambda r: r["seen"].update(patroller_9=r["seen"].pop("patroller_1")))
    with pytest.raises(LogError, match=r"line 2: seen has unknown agents \['patroller_9'\]"):
        read_episode_log(path)

    with EpisodeLogWriter(tmp_path / "w.jsonl", **header_kwargs()) as writer, pytest.raises(ValueError, match="9"):
        writer.step(0, [1, 1, 0], {"patroller_0": None, "patroller_9": None})


def test_wrong_format(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path)
    edit_line(path, 1, lambda r: r.update(format="x"))
    with pytest.raises(LogError, match=r"line 1: not a mirl episode log \(format 'x'\)"):
        read_episode_log(path)


def test_newer_version_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path)
    edit_line(path, 1, lambda r: r.update(version=7))
    with pytest.raises(LogError, match=r"line 1: log version 7 is newer than this mirl \(1\)"):
        read_episode_log(path)


def test_map_hash_mismatch_names_both_hashes(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path)
    assert read_episode_log(path, expected_map_hash="0123456789abcdef").n_steps == 5
    with pytest.raises(LogError, match=r"line 1: .*'0123456789abcdef'.*'feedfacefeedface'"):
        read_episode_log(path, expected_map_hash="feedfacefeedface")


def test_missing_end_record_gives_outcome_none(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path, n_steps=6, outcome=None)
    with pytest.warns(IncompleteLogWarning, match=r"ep\.jsonl: no end record after line 7 .*6 steps with outcome None"):
        log = read_episode_log(path)
    assert log.outcome is None
    assert log.end_info is None
    assert log.n_steps == 6


def test_records_after_the_end_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path, n_steps=2)
    with path.open("a") as f:
        f.write(path.read_text().splitlines()[1] + "\n")
    with pytest.raises(LogError, match=r"line 5: 'step' record after the end record"):
        read_episode_log(path)


def test_observation_only_log(tmp_path: Path) -> None:
    path = tmp_path / "robot.jsonl"
    with EpisodeLogWriter(path, **header_kwargs(seed=None, observability=None)) as writer:
        writer.step(0, [3, 3, 0], {"patroller_0": [1, 2, 1], "patroller_1": None})
        writer.step(1, [3, 3, 1], {"patroller_0": None, "patroller_1": [1, 3, 3]})
        with pytest.raises(ValueError, match="none may"):
            writer.step(2, [3, 3, 1], {"patroller_0": None, "patroller_1": None}, make_steps(3)[2]["truth"])
        writer.end(1, "stopped")
    assert all("truth" not in json.loads(line) for line in path.read_text().splitlines())
    log = read_episode_log(path)
    assert not log.has_truth
    assert log.seed is None
    assert log.truth_poses is None
    assert log.truth_actions is None
    assert log.interacting is None
    assert log.interaction_profiles is None
    np.testing.assert_array_equal(log.seen, [[[1, 2, 1], [-1, -1, -1]], [[-1, -1, -1], [1, 3, 3]]])
    np.testing.assert_array_equal(log.seen_mask("patroller_1"), [False, True])
    assert log.outcome == "stopped"


def test_overwrite_refusal(tmp_path: Path) -> None:
    path = tmp_path / "ep.jsonl"
    write_log(path, n_steps=3)
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="overwrite=True"):
        EpisodeLogWriter(path, **header_kwargs())
    assert path.read_bytes() == before
    with EpisodeLogWriter(path, overwrite=True, **header_kwargs()) as writer:
        writer.step(0, [0, 0, 0], {"patroller_0": None, "patroller_1": None})
    with pytest.warns(IncompleteLogWarning):
        assert read_episode_log(path).n_steps == 1


def test_writer_flushes_each_record(tmp_path: Path) -> None:
    path = tmp_path / "deep" / "dir" / "ep.jsonl"  # parent directories are created
    steps = make_steps(3)
    with EpisodeLogWriter(path, **header_kwargs()) as writer:
        assert len(path.read_text().splitlines()) == 1
        for s in steps:
            writer.step(s["t"], s["subject"], s["seen"], s["truth"])
            assert path.read_text().endswith("\n")
        with pytest.warns(IncompleteLogWarning):  # readable while the writer is still open
            live = read_episode_log(path)
        assert live.n_steps == 3
        assert live.outcome is None
        writer.end(2, "detected")
        assert read_episode_log(path).outcome == "detected"
    assert path.read_text().count("\n") == 5


def test_writer_refuses_wrong_t_and_bad_outcome(tmp_path: Path) -> None:
    with EpisodeLogWriter(tmp_path / "ep.jsonl", **header_kwargs()) as writer:
        with pytest.raises(ValueError, match="expected 0"):
            writer.step(1, [0, 0, 0], {"patroller_0": None, "patroller_1": None})
        writer.step(0, [0, 0, 0], {"patroller_0": None, "patroller_1": None})
        with pytest.raises(ValueError, match="outcome"):
            writer.end(0, "won")
        writer.end(0, "timeout")
        with pytest.raises(ValueError, match="after the end"):
            writer.step(1, [0, 0, 0], {"patroller_0": None, "patroller_1": None})


def test_iter_episode_logs_is_sorted(tmp_path: Path) -> None:
    for name in ("b.jsonl", "a.jsonl", "c.txt"):
        (tmp_path / name).write_text("")
    assert [p.name for p in iter_episode_logs(tmp_path)] == ["a.jsonl", "b.jsonl"]
    with pytest.raises(FileNotFoundError):
        iter_episode_logs(tmp_path / "missing")


poses = st.tuples(st.integers(0, 60), st.integers(0, 60), st.integers(0, 3))


@pytest.mark.filterwarnings("ignore::mirl_env.logs.IncompleteLogWarning")  # the logs have no end record
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(poses, st.none() | poses, st.none() | poses), max_size=25))
def test_seen_sequences_round_trip(tmp_path: Path, sequence: list[tuple[Any, Any, Any]]) -> None:
    path = tmp_path / "prop.jsonl"
    with EpisodeLogWriter(path, overwrite=True, **header_kwargs()) as writer:
        for t, (subject, seen0, seen1) in enumerate(sequence):
            writer.step(t, subject, {"patroller_0": seen0, "patroller_1": seen1})
    log = read_episode_log(path)
    assert log.n_steps == len(sequence)
    assert log.seen.shape == (2, len(sequence), 3)
    np.testing.assert_array_equal(log.subject.reshape(-1, 3), np.array([s for s, _, _ in sequence]).reshape(-1, 3))
    for i in range(2):
        expected = [p[1 + i] if p[1 + i] is not None else (-1, -1, -1) for p in sequence]
        np.testing.assert_array_equal(log.seen[i], np.array(expected, dtype=np.int64).reshape(-1, 3))
        np.testing.assert_array_equal(log.seen_mask(AGENTS[i]), [p[1 + i] is not None for p in sequence])
