"""Sweeps: spec validation, per-trial seeds, streaming results, kill and resume, backends."""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from procs import children, running

from mirl_learn.errors import UsageError
from mirl_learn.experiments.sweep import (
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
  config: [hallway-v0]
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
    spec = load_spec(_spec(tmp_path, SMALL.replace("config: [hallway-v0]", "config: [hallway-v0, office-v0]")))
    assert spec_columns(spec) == COLUMNS
    assert COLUMNS[14:17] == ["lba_joint", "lba_patroller_0", "lba_patroller_1"]
    assert len(COLUMNS) == len(set(COLUMNS))
    assert COLUMNS[0] == "trial_id"
    assert COLUMNS[-1] == "error"


def test_the_columns_follow_the_configs_agents(tmp_path):
    """A config whose patrollers have other names gets its own accuracy columns."""
    text = (Path(__file__).resolve().parents[1] / "configs" / "hallway-v0.yaml").read_text(encoding="utf-8")
    renamed = text.replace("name: hallway", "name: renamed").replace("patroller_0:", "alice:")
    renamed = renamed.replace("patroller_1:", "bob:")
    (tmp_path / "renamed.yaml").write_text(renamed, encoding="utf-8")
    config = str(tmp_path / "renamed.yaml")
    spec_text = SMALL.replace("config: [hallway-v0]", f"config: [{config}, hallway-v0]").replace(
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
    assert rows["hallway-v0"]["lba_patroller_0"] != ""
    assert rows["hallway-v0"]["lba_alice"] == ""
    # one trial's own row has its own agents' columns
    one = run_one(next(t for t in trials(spec) if t.config == config))
    assert [c for c in one if c.startswith("lba_")] == ["lba_joint", "lba_alice", "lba_bob"]
    assert float(one["lba_alice"]) == float(rows[config]["lba_alice"])


def test_a_results_csv_of_before_the_store_is_imported_and_needs_force_identity(tmp_path):
    """A directory with only a results.csv (an older sweep): the sweep imports it, then refuses to
    mix rows of unknown provenance with its own unless told to."""
    spec = load_spec(_spec(tmp_path))
    run_sweep(spec, tmp_path / "first", progress=False)
    old = [c for c in COLUMNS if c != "max_steps"]  # a table from before the max_steps column
    out = tmp_path / "out"
    out.mkdir()
    keep = read_results(tmp_path / "first")[:3]
    with open(out / "results.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, old, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        w.writerows(keep)
    with pytest.raises(UsageError, match=r"imported from .*results.csv.*--force-identity"):
        run_sweep(spec, out, progress=False)
    counts = run_sweep(spec, out, progress=False, force_identity=True)
    assert (counts["already_done"], counts["ran"]) == (3, 1)
    rows = read_results(out)
    assert len(rows) == 4
    assert [r["max_steps"] for r in rows[:3]] == ["", "", ""]  # the imported rows as they were
    assert rows[3]["max_steps"] == "400"


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (("runs_per_point: 2", "runs_per_point: 0"), "runs_per_point"),
        (("method: [known-policy, random]", "method: [known-policy, telepathy]"), "factors"),
        (("observability: [0.3]", "observability: [1.5]"), "factors.observability"),
        (("observe_steps: [20]", "observe_steps: [-3]"), "factors.observe_steps"),
        (("observe_steps: [20]", "observe_steps: [20]\n  max_steps: [0]"), "factors.max_steps"),
        (("name: small", "name: small\nflavour: mint"), "flavour"),
        (("  config: [hallway-v0]\n", ""), "factors.config"),
        (
            ("method: [known-policy, random]", "method: [random, random]"),
            "factors.method: lists 'random' more than once",
        ),
        (("observability: [0.3]", "observability: [0.3, 0.3]"), "factors.observability"),
        (("observability: [0.3]", "observability: [true]"), "factors.observability"),
        (("observe_steps: [20]", "observe_steps: [true]"), "factors.observe_steps"),
        (("runs_per_point: 2", "runs_per_point: true"), "runs_per_point"),
        (("runs_per_point: 2", "runs_per_point: 1e9"), "runs_per_point"),  # YAML 1.1: the string '1e9'
        (("runs_per_point: 2", "runs_per_point: 1000000000"), "2000000000 trials; a sweep has at most 100,000"),
        (("runs_per_point: 2", "runs_per_point: 1.0e+9"), "runs_per_point"),
        (("root_seed: 7", "root_seed: -1"), "root_seed"),
        (("name: small", "name: small\nmethod_options: {mirl: {max_evaluations: 5}}"), "method_options.mirl: not a"),
        (
            ("name: small", "name: small\nmethod_options: {random: {window: 5}}"),
            "method 'random' has no options ['window']",
        ),
        (("name: small", "name: small\nmethod_options: {random: []}"), "method_options.random"),
        (("method: [known-policy, random]", "method: [rl]"), "needs the option model=DIR"),
        (("name: small", "name: small\nroot_seed: 3"), "line 3: key 'root_seed' repeats the one on line 2"),
    ],
)
def test_malformed_spec_names_the_field(tmp_path, change, field):
    path = _spec(tmp_path, SMALL.replace(*change))
    with pytest.raises(SpecError) as err:
        load_spec(path)
    assert str(path) in str(err.value)
    assert field in str(err.value)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ("{mirl: {max_evaluations: many}}", "method_options.mirl.max_evaluations: Input should be a valid integer"),
        ("{mirl: {max_evaluations: 0}}", "method_options.mirl.max_evaluations"),
        ("{mirl: {max_evaluations: true}}", "method_options.mirl.max_evaluations"),
        (
            "{mirl: {init: maxent}}",
            "mirl has no option 'init'; it takes ['max_evaluations', 'samples', 'search', 'seed']",
        ),
        ("{mirl-interaction: {seed: -2}}", "method_options.mirl-interaction.seed"),
        ("{mirl-interaction: {samples: -1}}", "method_options.mirl-interaction.samples"),
        ("{mirl-interaction: {search: anneal}}", "search must be one of ['global', 'best', 'paper']"),
        ("{rl: {model: [a, b]}}", "method_options.rl.model"),
        ("{rl: {model: runs/x, deterministic: 1}}", "method_options.rl.deterministic"),
    ],
)
def test_method_options_are_typed_per_method(tmp_path, monkeypatch, options, message):
    def spec(options: str) -> Path:
        text = SMALL.replace("method: [known-policy, random]", "method: [mirl, mirl-interaction, rl]")
        return _spec(tmp_path, text + f"method_options: {options}\n")

    if "rl:" not in options:
        options = options.replace("{", "{rl: {model: runs/x}, ", 1)
    with pytest.raises(SpecError, match=re.escape(message)):
        load_spec(spec(options))
    monkeypatch.chdir(tmp_path)  # a spec's paths are relative to the working directory
    _rl_model(tmp_path / "runs" / "x", "hallway", 0.3)
    good = load_spec(spec("{mirl: {max_evaluations: 5}, rl: {model: runs/x, deterministic: false}}"))
    assert good.method_options["mirl"] == {"max_evaluations": 5}
    # samples: 0 (no screen) is a count the methods take, as mirl-em's start from the MaxEnt fit
    unscreened = load_spec(spec("{mirl: {samples: 0}, mirl-interaction: {samples: 0}, rl: {model: runs/x}}"))
    assert unscreened.method_options["mirl"] == {"samples": 0}


def _rl_model(directory: Path, config: str, observability: float) -> None:
    """A directory as ``mirl train-rl`` leaves it, for the world of ``config`` at
    ``observability``: its env.json, and a model.zip that is only a placeholder (a spec's
    check reads env.json; the model is loaded when a trial starts)."""
    from mirl_env.maps import load_map
    from mirl_env.world import resolve_config
    from mirl_learn.bridges.rl.artifacts import ENV_JSON_FORMAT, world_identity

    cfg = resolve_config(config=config, observability=observability)
    meta = {"format": ENV_JSON_FORMAT, "env_id": "mirl/Penetrate-Hallway-v0", "algo": "ppo"}
    directory.mkdir(parents=True)
    (directory / "env.json").write_text(json.dumps(meta | world_identity(cfg, load_map(cfg.map))))
    (directory / "model.zip").write_bytes(b"")


def test_a_yaml_alias_bomb_is_refused_fast(tmp_path):
    """Fifteen lines whose aliases expand to 10^12 values: refused before anything expands."""
    lines = [
        "name: bomb",
        "root_seed: 0",
        "runs_per_point: 1",
        "x0: &x0 [lol, lol, lol, lol, lol, lol, lol, lol, lol, lol]",
    ]
    lines += [f"x{i}: &x{i} [{', '.join([f'*x{i - 1}'] * 10)}]" for i in range(1, 12)]
    lines += SMALL.split("\n", 3)[3].splitlines()
    lines.insert(3, "method_options: {random: {window: *x11}}")
    path = _spec(tmp_path, "\n".join(lines) + "\n")
    t0 = time.perf_counter()
    with pytest.raises(SpecError, match=r"line \d+: YAML aliases \(\*name\) are not allowed"):
        load_spec(path)
    assert time.perf_counter() - t0 < 1.0


def test_a_huge_spec_file_is_refused_before_reading(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_text(SMALL + "# " + "x" * 1_100_000 + "\n")
    with pytest.raises(SpecError, match="bytes; a sweep spec is at most 1,000,000"):
        load_spec(path)


def test_spec_that_is_not_yaml(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: [unclosed\n")
    with pytest.raises(SpecError, match="not valid YAML"):
        load_spec(path)


def test_results_stream_and_resume_skips_done_trials(tmp_path):
    spec = load_spec(_spec(tmp_path))
    out = tmp_path / "out"
    first = run_sweep(spec, out, progress=False)
    assert first == {"total": 4, "already_done": 0, "ran": 4, "by_others": 0, "failed": 0, "seconds": first["seconds"]}
    rows = read_results(out)
    assert [list(r) for r in rows[:1]] == [COLUMNS]
    assert (out / "results.sqlite").is_file()
    assert not (out / "results.csv").exists()  # the store is the table; `mirl sweep export` writes the CSV
    assert sorted(r["trial_id"] for r in rows) == sorted(t.trial_id for t in trials(spec))
    again = run_sweep(spec, out, progress=False)
    assert again["ran"] == 0
    assert len(read_results(out)) == 4


def test_a_sweep_of_another_identity_is_refused_naming_what_differs(tmp_path):
    out = tmp_path / "out"
    run_sweep(load_spec(_spec(tmp_path)), out, progress=False)
    before = read_results(out)
    reseeded = load_spec(_spec(tmp_path, SMALL.replace("root_seed: 7", "root_seed: 8")))
    with pytest.raises(UsageError, match=r"another sweep: spec.root_seed: 7 in the store, 8 now; .*--force-identity"):
        run_sweep(reseeded, out, progress=False)
    # a config file whose content changed is another identity too
    text = (Path(__file__).resolve().parents[1] / "configs" / "hallway-v0.yaml").read_text(encoding="utf-8")
    (tmp_path / "mine.yaml").write_text(text, encoding="utf-8")
    mine = SMALL.replace("config: [hallway-v0]", f"config: [{tmp_path / 'mine.yaml'}]")
    run_sweep(load_spec(_spec(tmp_path, mine)), tmp_path / "mine", progress=False)
    (tmp_path / "mine.yaml").write_text(text.replace("max_steps: 400", "max_steps: 401"), encoding="utf-8")
    with pytest.raises(UsageError, match=r"configs\..*mine.yaml\.config_sha256"):
        run_sweep(load_spec(_spec(tmp_path, mine)), tmp_path / "mine", progress=False)
    # more runs per point extend the same sweep; the override keeps the rows and records the new identity
    more = load_spec(_spec(tmp_path, SMALL.replace("runs_per_point: 2", "runs_per_point: 3")))
    assert run_sweep(more, out, progress=False)["ran"] == 2
    counts = run_sweep(reseeded.model_copy(update={"runs_per_point": 3}), out, progress=False, force_identity=True)
    assert counts["ran"] == 0
    assert read_results(out)[:4] == before
    assert run_sweep(reseeded, out, progress=False)["ran"] == 0  # now the recorded identity


def test_the_spec_file_is_written_only_when_it_changes(tmp_path):
    spec = load_spec(_spec(tmp_path))
    out = tmp_path / "out"
    run_sweep(spec, out, progress=False)
    stamp = (out / "spec.yaml").stat().st_mtime_ns
    time.sleep(0.01)
    run_sweep(spec, out, progress=False)
    assert (out / "spec.yaml").stat().st_mtime_ns == stamp


def test_a_failing_trial_is_recorded_and_the_sweep_goes_on(tmp_path, monkeypatch):
    import mirl_learn.experiments.sweep.runs as runs

    real = runs.run_trial

    def run_trial(config, method, **kwargs):
        if config == "hallway-v1":
            raise RuntimeError("the world broke")
        return real(config, method, **kwargs)

    monkeypatch.setattr(runs, "run_trial", run_trial)
    text = SMALL.replace("config: [hallway-v0]", "config: [hallway-v0, hallway-v1]")
    spec = load_spec(_spec(tmp_path, text))
    counts = run_sweep(spec, tmp_path / "out", progress=False)
    assert counts["ran"] == 8
    assert counts["failed"] == 4
    rows = read_results(tmp_path / "out")
    bad = [r for r in rows if r["config"] == "hallway-v1"]
    assert len(bad) == 4
    assert all(r["outcome"] == "error" and r["error"] == "RuntimeError: the world broke" for r in bad)
    assert all(r["error"] == "" for r in rows if r["config"] == "hallway-v0")


def test_failed_trials_run_again_on_a_rerun_unless_no_retry(tmp_path, monkeypatch):
    import mirl_learn.experiments.sweep.runs as runs

    spec = load_spec(_spec(tmp_path))
    out = tmp_path / "out"
    real = runs.run_trial
    monkeypatch.setattr(runs, "run_trial", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("flaky\ndisk")))
    assert run_sweep(spec, out, progress=False)["failed"] == 4
    assert {r["error"] for r in read_results(out)} == {"RuntimeError: flaky | disk"}  # one line
    monkeypatch.setattr(runs, "run_trial", real)
    assert run_sweep(spec, out, progress=False, retry=False)["ran"] == 0
    counts = run_sweep(spec, out, progress=False)
    assert (counts["already_done"], counts["ran"], counts["failed"]) == (0, 4, 0)
    rows = read_results(out)
    assert len(rows) == 4
    assert all(r["error"] == "" for r in rows)
    assert run_sweep(spec, out, progress=False)["ran"] == 0


def test_process_pool_gives_the_same_rows_as_one_process(tmp_path):
    spec = load_spec(_spec(tmp_path))
    run_sweep(spec, tmp_path / "one", workers=1, progress=False)
    run_sweep(spec, tmp_path / "two", workers=2, progress=False)
    assert _strip(read_results(tmp_path / "one")) == _strip(read_results(tmp_path / "two"))


# --- faults: concurrent sweeps, kills --------------------------------------------------------------------

#: The fault-injection tests' sweep: 12 quick trials.
FAULT = SMALL.replace("runs_per_point: 2", "runs_per_point: 6").replace("observe_steps: [20]", "observe_steps: [10]")


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The rows of the fault spec run in one go, in this process (timings left out)."""
    root = tmp_path_factory.mktemp("uninterrupted")
    run_sweep(load_spec(_spec(root, FAULT)), root / "out", progress=False)
    rows = _strip(read_results(root / "out"))
    assert len(rows) == 12
    return rows


def _sweep_cmd(spec_path: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "mirl_learn.cli", "sweep", str(spec_path), "--out", str(out), "--quiet", *extra]


def _rows_in(out: Path) -> int:
    if not (out / "results.sqlite").exists():
        return 0
    return len(read_results(out))


def _wait_for_rows(out: Path, n: int, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if _rows_in(out) >= n:
            return
        time.sleep(0.05)
    raise AssertionError(f"no {n} rows in {out} (process ended with {proc.poll()})")


def _assert_exactly_once(out: Path, spec_path: Path, uninterrupted) -> None:
    rows = read_results(out)
    ids = [r["trial_id"] for r in rows]
    assert len(ids) == len(set(ids)) == 12
    assert sorted(ids) == sorted(t.trial_id for t in trials(load_spec(spec_path)))
    assert _strip(rows) == uninterrupted


def test_two_concurrent_sweeps_share_the_work(tmp_path, uninterrupted):
    spec_path = _spec(tmp_path, FAULT)
    out = tmp_path / "out"
    procs = [
        subprocess.Popen(_sweep_cmd(spec_path, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for _ in range(2)
    ]
    outputs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outputs
    ran = [int(re.search(r"(\d+) trial\(s\) run now", o).group(1)) for o, _ in outputs]
    assert sum(ran) == 12, outputs  # no trial ran twice
    _assert_exactly_once(out, spec_path, uninterrupted)
    assert subprocess.run(_sweep_cmd(spec_path, out), capture_output=True, text=True, check=True).stdout.startswith(
        "sweep small: 0 trial(s) run now, 12 already in"
    )


def test_kill_and_resume_runs_every_trial_exactly_once(tmp_path, uninterrupted):
    spec_path = _spec(tmp_path, FAULT)
    out = tmp_path / "out"
    cmd = _sweep_cmd(spec_path, out, "--workers", "2")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    _wait_for_rows(out, 3, proc)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers
    proc.wait()
    before = _rows_in(out)
    assert 0 < before < 12
    done = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    assert f"{12 - before} trial(s) run now, {before} already in" in done
    _assert_exactly_once(out, spec_path, uninterrupted)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_the_workers_of_a_killed_sweep_exit_with_it(tmp_path, uninterrupted):
    spec_path = _spec(tmp_path, FAULT)
    out = tmp_path / "out"
    cmd = _sweep_cmd(spec_path, out, "--workers", "2")
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for_rows(out, 2, proc)
    workers = children(proc.pid)
    assert len(workers) >= 2
    proc.send_signal(signal.SIGKILL)  # the sweep alone: its workers are not told
    proc.wait()
    deadline = time.time() + 20
    while time.time() < deadline and any(running(w) for w in workers):
        time.sleep(0.1)
    assert not [w for w in workers if running(w)], "orphaned workers still run"
    assert _rows_in(out) < 12
    subprocess.run(cmd, check=True, capture_output=True)
    _assert_exactly_once(out, spec_path, uninterrupted)


#: A sweep that kills itself in the middle of writing its third row (after the INSERT, before the COMMIT).
_DIES_IN_A_TRANSACTION = """
import os, signal, sys
from mirl_learn import store
from mirl_learn.cli import main

put = store.SweepStore.put
calls = []

def dying_put(self, row, owner):
    calls.append(row["trial_id"])
    if len(calls) == 3:
        self.conn.execute("BEGIN IMMEDIATE")
        marks = ", ".join("?" for _ in self.columns)
        self.conn.execute(f"INSERT INTO results VALUES ({marks})", [str(row.get(c, "")) for c in self.columns])
        os.kill(os.getpid(), signal.SIGKILL)
    return put(self, row, owner)

store.SweepStore.put = dying_put
sys.exit(main(sys.argv[1:]))
"""


def test_a_sweep_killed_in_the_middle_of_a_write_loses_nothing_and_repeats_nothing(tmp_path, uninterrupted):
    spec_path = _spec(tmp_path, FAULT)
    out = tmp_path / "out"
    args = ["sweep", str(spec_path), "--out", str(out), "--quiet"]
    proc = subprocess.run([sys.executable, "-c", _DIES_IN_A_TRANSACTION, *args], capture_output=True, check=False)
    assert proc.returncode == -signal.SIGKILL
    assert _rows_in(out) == 2  # the third row's transaction never committed
    from mirl_learn.experiments.store import open_store

    with open_store(out, readonly=True) as store:
        assert len(store.claims()) == 1  # the dead sweep's claim on the third trial, taken over below
    done = subprocess.run(_sweep_cmd(spec_path, out), check=True, capture_output=True, text=True).stdout
    assert "10 trial(s) run now, 2 already in" in done
    _assert_exactly_once(out, spec_path, uninterrupted)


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


def test_compare_tests_the_pairs_it_is_asked_for(capsys: pytest.CaptureFixture[str]) -> None:
    """``mirl compare --pair A B``: McNemar on the episodes both ran, counted from the
    committed rows here; a name the tables do not hold is a usage error (one line, exit 2)."""
    from mirl_learn.cli import main

    root = Path(__file__).resolve().parents[1]
    em, hyb = root / "docs/results/v2-hallway-em-low", root / "docs/results/v2-hallway-rl-hybrid-low"
    assert main(["compare", str(em), f"{hyb}:hybrid", "--pair", "rl (hybrid)", "mirl-em", "--json"]) == 0
    (point,) = json.loads(capsys.readouterr().out)
    (test,) = [t for t in point["tests"] if (t["first"], t["second"]) == ("rl (hybrid)", "mirl-em")]

    def wins(path: Path) -> dict[str, int]:
        with (path / "results.csv").open() as fh:
            return {r["seed"]: int(r["success"]) for r in csv.DictReader(fh)}

    a, b = wins(hyb), wins(em)
    assert test["n"] == len(set(a) & set(b)) == 200
    assert (test["b"], test["c"]) == (
        sum(a[k] and not b[k] for k in a),
        sum(b[k] and not a[k] for k in a),
    )
    assert main(["compare", str(em), "--pair", "rl (hybrid)", "mirl-em"]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert err.startswith("mirl compare: error: --pair names ['rl (hybrid)']")


def test_the_code_version_names_the_checkouts_commit() -> None:
    """A store records the commit it was made at: the checkout's HEAD, wherever the sweep module sits."""
    import subprocess

    from mirl_learn.experiments.sweep import code_version

    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        pytest.skip("not a git checkout")
    head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
    assert code_version()["commit"] == head.stdout.strip()
