"""Sweeps: spec validation, per-trial seeds, streaming results, kill and resume, backends."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from mirl_learn.sweep import (
    SpecError,
    load_spec,
    read_results,
    result_columns,
    run_one,
    run_sweep,
    spec_columns,
    trials,
)

COLUMNS = result_columns(["patroller_0", "patroller_1"])  # the shipped configs' agents

TIMING = {"learn_s", "plan_s", "total_s"}

SMALL = """\
name: small
root_seed: 7
runs_per_point: 2
factors:
  config: [hallway]
  method: [known-policy, random]
  observability: [0.3]
  observe_steps: [20]
"""


def _spec(tmp_path: Path, text: str = SMALL) -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(textwrap.dedent(text))
    return path


def _strip(rows):
    return sorted(({k: v for k, v in r.items() if k not in TIMING} for r in rows), key=lambda r: r["trial_id"])


def test_trials_and_seeds(tmp_path):
    spec = load_spec(_spec(tmp_path))
    ts = trials(spec)
    assert len(ts) == 4
    assert len({t.trial_id for t in ts}) == 4
    # the same episode for every method (paired comparisons), different runs differ
    by_run = {}
    for t in ts:
        by_run.setdefault(t.run, set()).add(t.seed)
    assert all(len(seeds) == 1 for seeds in by_run.values())
    assert by_run[0] != by_run[1]
    # any subset reruns identically: seeds depend only on the root seed and the trial's key
    assert [t.seed for t in trials(load_spec(_spec(tmp_path)))] == [t.seed for t in ts]
    other = load_spec(_spec(tmp_path, SMALL.replace("root_seed: 7", "root_seed: 8")))
    assert [t.seed for t in trials(other)] != [t.seed for t in ts]


def test_trial_ids_and_seeds_are_stable_across_versions(tmp_path):
    """Resuming relies on ids that do not change between releases (these are the ids and
    seeds the first release wrote for this spec)."""
    ts = trials(load_spec(_spec(tmp_path)))
    assert [(t.trial_id, t.seed) for t in ts] == [
        ("65004b92fb7421e6", 1722891493),
        ("b8bc2be064ad15a0", 2275863332),
        ("f1424c22e00e987c", 1722891493),
        ("8f5dc8d615047902", 2275863332),
    ]


def test_an_episode_limit_factor_pairs_the_same_episodes(tmp_path):
    plain = trials(load_spec(_spec(tmp_path)))
    assert trials(load_spec(_spec(tmp_path, SMALL + "  max_steps: [null]\n"))) == plain
    ts = trials(load_spec(_spec(tmp_path, SMALL + "  max_steps: [60, 90]\n")))
    assert len(ts) == 2 * len(plain)
    assert len({t.trial_id for t in ts}) == len(ts)
    assert {t.max_steps for t in ts} == {60, 90}
    # the same episode under either limit
    seeds = {}
    for t in ts:
        seeds.setdefault((t.method, t.run), set()).add(t.seed)
    assert all(len(v) == 1 for v in seeds.values())
    assert {s for v in seeds.values() for s in v} == {t.seed for t in plain}


def test_the_episode_limit_reaches_the_trial(tmp_path):
    spec = load_spec(
        _spec(tmp_path, SMALL.replace("method: [known-policy, random]", "method: [random]") + "  max_steps: [25]\n")
    )
    run_sweep(spec, tmp_path / "out", progress=False)
    rows = read_results(tmp_path / "out")
    assert len(rows) == 2
    assert all(r["error"] == "" and r["max_steps"] == "25" for r in rows)
    assert all(int(r["steps"]) <= 25 for r in rows)
    # without the factor the row records the config's own limit
    run_sweep(load_spec(_spec(tmp_path)), tmp_path / "plain", progress=False)
    assert {r["max_steps"] for r in read_results(tmp_path / "plain")} == {"400"}


def test_the_columns_of_the_shipped_configs(tmp_path):
    spec = load_spec(_spec(tmp_path, SMALL.replace("config: [hallway]", "config: [hallway, office]")))
    assert spec_columns(spec) == COLUMNS
    assert COLUMNS[14:17] == ["lba_joint", "lba_patroller_0", "lba_patroller_1"]
    assert len(COLUMNS) == len(set(COLUMNS)) == 24


def test_the_columns_follow_the_configs_agents(tmp_path):
    """A config whose patrollers have other names gets its own accuracy columns."""
    text = (Path(__file__).resolve().parents[1] / "configs" / "hallway.yaml").read_text(encoding="utf-8")
    renamed = text.replace("name: hallway", "name: renamed").replace("patroller_0:", "alice:")
    renamed = renamed.replace("patroller_1:", "bob:")
    (tmp_path / "renamed.yaml").write_text(renamed, encoding="utf-8")
    config = str(tmp_path / "renamed.yaml")
    spec_text = SMALL.replace("config: [hallway]", f"config: [{config}, hallway]").replace(
        "method: [known-policy, random]", "method: [mirl]"
    )
    spec = load_spec(_spec(tmp_path, spec_text.replace("runs_per_point: 2", "runs_per_point: 1")))
    columns = spec_columns(spec)
    assert [c for c in columns if c.startswith("lba_")] == [
        "lba_joint",
        "lba_alice",
        "lba_bob",
        "lba_patroller_0",
        "lba_patroller_1",
    ]
    run_sweep(spec, tmp_path / "out", progress=False)
    rows = {r["config"]: r for r in read_results(tmp_path / "out")}
    assert list(rows[config]) == columns
    assert rows[config]["error"] == "", rows[config]["error"]
    assert rows[config]["lba_alice"] != ""
    assert rows[config]["lba_patroller_0"] == ""
    assert rows["hallway"]["lba_patroller_0"] != ""
    assert rows["hallway"]["lba_alice"] == ""
    # one trial's own row has its own agents' columns
    one = run_one(next(t for t in trials(spec) if t.config == config))
    assert [c for c in one if c.startswith("lba_")] == ["lba_joint", "lba_alice", "lba_bob"]
    assert float(one["lba_alice"]) == float(rows[config]["lba_alice"])


def test_a_table_with_other_columns_is_not_appended_to(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    old = [c for c in COLUMNS if c != "max_steps"]
    (out / "results.csv").write_text(",".join(old) + "\n")
    with pytest.raises(ValueError, match=r"other columns.*missing \['max_steps'\].*new --out"):
        run_sweep(load_spec(_spec(tmp_path)), out, progress=False)
    assert (out / "results.csv").read_text() == ",".join(old) + "\n"


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (("runs_per_point: 2", "runs_per_point: 0"), "runs_per_point"),
        (("method: [known-policy, random]", "method: [known-policy, telepathy]"), "factors"),
        (("observability: [0.3]", "observability: [1.5]"), "factors.observability"),
        (("observe_steps: [20]", "observe_steps: [-3]"), "factors.observe_steps"),
        (("observe_steps: [20]", "observe_steps: [20]\n  max_steps: [0]"), "factors.max_steps"),
        (("name: small", "name: small\nflavour: mint"), "flavour"),
        (("  config: [hallway]\n", ""), "factors.config"),
    ],
)
def test_malformed_spec_names_the_field(tmp_path, change, field):
    path = _spec(tmp_path, SMALL.replace(*change))
    with pytest.raises(SpecError) as err:
        load_spec(path)
    assert str(path) in str(err.value)
    assert field in str(err.value)


def test_spec_that_is_not_yaml(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: [unclosed\n")
    with pytest.raises(SpecError, match="not valid YAML"):
        load_spec(path)


def test_results_stream_and_resume_skips_done_trials(tmp_path):
    spec = load_spec(_spec(tmp_path))
    out = tmp_path / "out"
    first = run_sweep(spec, out, progress=False)
    assert first == {"total": 4, "already_done": 0, "ran": 4, "failed": 0, "seconds": first["seconds"]}
    rows = read_results(out)
    assert [list(r) for r in rows[:1]] == [COLUMNS]
    assert sorted(r["trial_id"] for r in rows) == sorted(t.trial_id for t in trials(spec))
    again = run_sweep(spec, out, progress=False)
    assert again["ran"] == 0
    assert len(read_results(out)) == 4


def test_a_torn_last_line_is_cut_and_rerun(tmp_path):
    spec = load_spec(_spec(tmp_path))
    out = tmp_path / "out"
    run_sweep(spec, out, progress=False)
    path = out / "results.csv"
    text = path.read_text()
    path.write_text(text[: len(text) - 10])  # the machine died in the middle of a row
    counts = run_sweep(spec, out, progress=False)
    assert counts["ran"] == 1
    rows = read_results(out)
    assert len(rows) == 4
    assert len({r["trial_id"] for r in rows}) == 4


def test_a_failing_trial_is_recorded_and_the_sweep_goes_on(tmp_path):
    text = SMALL.replace("config: [hallway]", "config: [hallway, no-such-config]")
    spec = load_spec(_spec(tmp_path, text))
    counts = run_sweep(spec, tmp_path / "out", progress=False)
    assert counts["ran"] == 8
    assert counts["failed"] == 4
    rows = read_results(tmp_path / "out")
    bad = [r for r in rows if r["config"] == "no-such-config"]
    assert len(bad) == 4
    assert all(r["outcome"] == "error" and "no-such-config" in r["error"] for r in bad)
    assert all(r["error"] == "" for r in rows if r["config"] == "hallway")


def test_process_pool_gives_the_same_rows_as_one_process(tmp_path):
    spec = load_spec(_spec(tmp_path))
    run_sweep(spec, tmp_path / "one", workers=1, progress=False)
    run_sweep(spec, tmp_path / "two", workers=2, progress=False)
    assert _strip(read_results(tmp_path / "one")) == _strip(read_results(tmp_path / "two"))


def test_kill_and_resume_runs_every_trial_exactly_once(tmp_path):
    text = SMALL.replace("runs_per_point: 2", "runs_per_point: 6")
    spec_path = _spec(tmp_path, text)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "mirl_learn.cli", "sweep", str(spec_path), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.time() + 120
    results = out / "results.csv"
    while time.time() < deadline:  # wait for a few rows, then kill the whole process group
        if results.exists() and results.read_text().count("\n") >= 4:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = len(read_results(out))
    assert 0 < before < 12
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rows = read_results(out)
    ids = [r["trial_id"] for r in rows]
    assert sorted(ids) == sorted(t.trial_id for t in trials(load_spec(spec_path)))
    assert len(ids) == len(set(ids)) == 12


def test_ray_backend_matches_local(tmp_path):
    ray = pytest.importorskip("ray")
    spec = load_spec(_spec(tmp_path))
    run_sweep(spec, tmp_path / "local", progress=False)
    try:
        run_sweep(spec, tmp_path / "ray", backend="ray", workers=2, progress=False)
    finally:
        ray.shutdown()
    assert _strip(read_results(tmp_path / "local")) == _strip(read_results(tmp_path / "ray"))


def test_bad_backend_and_workers(tmp_path):
    spec = load_spec(_spec(tmp_path))
    with pytest.raises(ValueError, match="backend"):
        run_sweep(spec, tmp_path / "x", backend="slurm", progress=False)
    with pytest.raises(ValueError, match="workers"):
        run_sweep(spec, tmp_path / "x", workers=0, progress=False)


def test_cli_runs_per_point_is_a_prefix_of_the_full_sweep(tmp_path):
    from mirl_learn.cli import main

    spec_path = _spec(tmp_path, SMALL.replace("runs_per_point: 2", "runs_per_point: 3"))
    out = tmp_path / "out"
    assert main(["sweep", str(spec_path), "--out", str(out), "--runs-per-point", "1", "--quiet"]) == 0
    first = {r["trial_id"] for r in read_results(out)}
    assert len(first) == 2
    assert main(["sweep", str(spec_path), "--out", str(out), "--quiet"]) == 0
    rows = read_results(out)
    assert len(rows) == 6
    assert first <= {r["trial_id"] for r in rows}
