"""Config names: a bare name is the current (v2) world, the v0 world has its explicit name, the
notice of a bare name comes once, and results record the explicit name (mirl_env.names)."""

from __future__ import annotations

import hashlib
import json
import sqlite3
import warnings
from collections.abc import Iterator
from pathlib import Path

import gymnasium
import pytest

import mirl_env
import mirl_env.names
from mirl_env.config import load_config
from mirl_env.envs import PenetrateEnv, PenetrateVectorEnv
from mirl_env.logs import read_episode_log
from mirl_env.names import ALIASES, NameNotice, explicit_name, trial_key
from mirl_env.world import resolve_config
from mirl_learn.cli import main
from mirl_learn.errors import SpecError, UsageError
from mirl_learn.experiments.sweep import load_spec, read_results, run_sweep, sweep_identity, trials
from mirl_learn.subject.trial import run_trial

#: sha256 (first 16 hex digits) of each v0 config's validated dump, its name left out, as
#: configs/hallway.yaml and office.yaml had it before they became hallway-v0 and office-v0.
V0_CONTENT = {"hallway-v0": "eb26cad3cdf9b6df", "office-v0": "63c3399b59ae6e82"}

SPEC = """\
name: names
root_seed: 5
runs_per_point: 1
factors:
  config: [{config}]
  method: [random]
  observability: [0.3]
  observe_steps: [5]
"""


@pytest.fixture
def fresh_notices(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[warnings.WarningMessage]]:
    """No bare name noticed yet in this process; every warning recorded."""
    monkeypatch.setattr(mirl_env.names, "_noticed", set())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield caught


def _notices(caught: list[warnings.WarningMessage]) -> list[str]:
    return [str(w.message) for w in caught if issubclass(w.category, NameNotice)]


def _content(name: str) -> str:
    dump = load_config(name).model_dump(mode="json", exclude={"name"})
    return hashlib.sha256(json.dumps(dump, sort_keys=True).encode()).hexdigest()[:16]


def _spec(tmp_path: Path, config: str, name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(SPEC.format(config=config), encoding="utf-8")
    return path


# --- a bare name is the current world --------------------------------------------------------------------


@pytest.mark.parametrize("bare", ["hallway", "office"])
def test_a_bare_name_loads_the_v2_config_under_its_explicit_name(bare: str, fresh_notices: list) -> None:
    assert ALIASES[bare] == f"{bare}-v2"
    cfg = load_config(bare)
    assert cfg == load_config(f"{bare}-v2")
    assert cfg.name == f"{bare}-v2"
    assert cfg.sensing.moving_view is True
    assert cfg.patrollers.failure == "stall"
    assert resolve_config(config=bare) == cfg
    assert resolve_config(map=bare) == cfg


def test_a_bare_name_in_extends_is_the_v2_config(tmp_path: Path, fresh_notices: list) -> None:
    path = tmp_path / "mine.yaml"
    path.write_text("extends: hallway\nname: mine\n", encoding="utf-8")
    cfg = load_config(path)
    assert cfg.model_dump(exclude={"name"}) == load_config("hallway-v2").model_dump(exclude={"name"})
    assert len(_notices(fresh_notices)) == 1


def test_the_env_defaults_are_the_v2_hallway_without_a_notice(fresh_notices: list) -> None:
    assert PenetrateEnv().config.name == "hallway-v2"
    assert mirl_env.parallel_env().config.name == "hallway-v2"
    assert mirl_env.env().unwrapped.config.name == "hallway-v2"
    assert PenetrateVectorEnv(num_envs=2).config.name == "hallway-v2"
    assert resolve_config().name == "hallway-v2"
    assert mirl_env.parallel_env().possible_agents == ["patroller_0", "patroller_1", "subject_0"]
    assert _notices(fresh_notices) == []


def test_env_map_argument_takes_a_bare_name_as_v2(fresh_notices: list) -> None:
    assert PenetrateEnv(map="office").config.name == "office-v2"
    assert mirl_env.parallel_env(map="hallway").config.name == "hallway-v2"


def test_an_env_given_only_a_config_keeps_that_config_s_map() -> None:
    env = PenetrateEnv(config="office-v1")
    assert (env.config.name, env.config.map) == ("office-v1", "office")
    par = mirl_env.parallel_env(config="office-v0")
    assert (par.config.name, par.config.map) == ("office-v0", "office")


def test_mirl_record_defaults_to_the_v2_hallway(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["record", "--steps", "5", "--quiet"]
    assert main([*argv, "--out", str(tmp_path / "default")]) == 0
    assert main([*argv, "--config", "hallway-v2", "--out", str(tmp_path / "v2")]) == 0
    _, err = capsys.readouterr()
    assert err == ""  # the default and an explicit name give no notice
    default = (tmp_path / "default" / "episode-00000.jsonl").read_text(encoding="utf-8")
    assert default == (tmp_path / "v2" / "episode-00000.jsonl").read_text(encoding="utf-8")
    assert read_episode_log(tmp_path / "default" / "episode-00000.jsonl").header["config"]["name"] == "hallway-v2"


# --- the v0 world by its explicit name -------------------------------------------------------------------


@pytest.mark.parametrize("name", ["hallway-v0", "office-v0"])
def test_the_v0_config_is_the_v0_world_unchanged(name: str) -> None:
    cfg = load_config(name)
    assert cfg.name == name
    assert (cfg.patrollers.success, cfg.patrollers.failure, cfg.patrollers.discount) == (0.67, "uniform", 0.95)
    assert cfg.sensing.moving_view is False
    assert cfg.subject.name == "subject"
    assert _content(name) == V0_CONTENT[name]  # all but the name as before the rename
    assert _content(name) != _content(name.replace("-v0", "-v2"))


@pytest.mark.parametrize(("title", "name"), [("Hallway", "hallway"), ("Office", "office")])
def test_the_ids_keep_their_versions_on_the_explicit_configs(title: str, name: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # Gymnasium: an older version is out of date
        for version in ("v0", "v1", "v2"):
            env = gymnasium.make(f"mirl/Penetrate-{title}-{version}")
            assert env.unwrapped.config.name == f"{name}-{version}"  # type: ignore[attr-defined]


def test_the_old_file_names_are_gone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    configs = mirl_env.maps.config_dir()
    assert not (configs / "hallway.yaml").exists()
    assert not (configs / "office.yaml").exists()
    monkeypatch.chdir(tmp_path)
    with pytest.raises(mirl_env.ConfigError, match=r"the shipped config is named without the suffix: hallway"):
        load_config("hallway.yaml")


# --- the notice ------------------------------------------------------------------------------------------


def test_the_notice_comes_once_per_bare_name(fresh_notices: list) -> None:
    for _ in range(3):
        load_config("hallway")
    assert explicit_name("hallway") == "hallway-v2"
    (notice,) = _notices(fresh_notices)
    assert "'hallway' names hallway-v2" in notice
    assert "hallway-v0" in notice
    load_config("office")
    load_config("office")
    assert len(_notices(fresh_notices)) == 2
    assert "'office' names office-v2" in _notices(fresh_notices)[1]
    assert "office-v0" in _notices(fresh_notices)[1]


@pytest.mark.parametrize("name", ["hallway-v0", "hallway-v1", "hallway-v2", "office-v0", "office-v2"])
def test_no_notice_for_an_explicit_name(name: str, fresh_notices: list) -> None:
    load_config(name)
    assert explicit_name(name) == name
    assert _notices(fresh_notices) == []


def test_the_cli_prints_the_notice_as_one_line_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(mirl_env.names, "_noticed", set())
    argv = ["demo", "--config", "hallway", "--observe-steps", "2", "--no-gif", "--json", "--out", str(tmp_path)]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert err.splitlines() == [
        "mirl demo: notice: config 'hallway' names hallway-v2, the current world; the paper's uniform-noise "
        "world is hallway-v0 (docs/environments.md)"
    ]
    assert json.loads(out)["config"] == "hallway-v2"


# --- results record the explicit name --------------------------------------------------------------------


def test_a_trial_records_the_explicit_name(fresh_notices: list) -> None:
    assert run_trial("hallway", "random", observability=0.3, observe_steps=2, seed=0).config == "hallway-v2"


def test_a_spec_with_a_bare_name_is_the_sweep_of_the_explicit_name(tmp_path: Path, fresh_notices: list) -> None:
    bare = load_spec(_spec(tmp_path, "hallway", "bare.yaml"))
    explicit = load_spec(_spec(tmp_path, "hallway-v2", "explicit.yaml"))
    assert bare.factors.config == ["hallway-v2"]
    assert trials(bare) == trials(explicit)
    assert sweep_identity(bare) == sweep_identity(explicit)
    assert [t.config for t in trials(bare)] == ["hallway-v2"]
    run_sweep(bare, tmp_path / "out", progress=False)
    (row,) = read_results(tmp_path / "out")
    assert row["config"] == "hallway-v2"
    assert row["trial_id"] == trials(explicit)[0].trial_id
    assert len(_notices(fresh_notices)) == 1


def test_a_bare_name_beside_its_explicit_name_is_a_repeat(tmp_path: Path, fresh_notices: list) -> None:
    with pytest.raises(SpecError, match=r"factors\.config"):
        load_spec(_spec(tmp_path, "hallway, hallway-v2"))


def test_the_v0_trials_keep_the_ids_and_seeds_of_their_former_names(tmp_path: Path) -> None:
    """An archived v0 spec pinned to hallway-v0 lists the trials it was made with as hallway:
    the ids and seeds of the v0 golden table (tests/data/golden) and of docs/results."""
    assert trial_key("hallway-v0") == "hallway"
    assert trial_key("office-v0") == "office"
    assert trial_key("hallway-v2") == "hallway-v2"
    (t,) = trials(load_spec(_spec(tmp_path, "hallway-v0")))
    (v2,) = trials(load_spec(_spec(tmp_path, "hallway-v2", "v2.yaml")))
    assert t.config == "hallway-v0"
    assert (t.trial_id, t.seed) != (v2.trial_id, v2.seed)
    golden = Path(__file__).parent / "data" / "golden" / "results.csv"
    first = golden.read_text(encoding="utf-8").splitlines()[1].split(",")
    assert first[:2] == ["eb3251804aed61c5", "hallway-v0"]  # the golden table's first row, by its old key
    from golden import golden_trials

    assert (golden_trials("v0")[0].trial_id, golden_trials("v0")[0].config) == ("eb3251804aed61c5", "hallway-v0")


def test_a_store_made_when_hallway_meant_v0_is_refused(tmp_path: Path, fresh_notices: list) -> None:
    """A store of a spec that said ``hallway`` when it named v0 (made here from a v0 sweep, its
    identity written as it was then) is not resumed by the same spec today."""
    out = tmp_path / "old"
    run_sweep(load_spec(_spec(tmp_path, "hallway-v0")), out, progress=False)
    with sqlite3.connect(out / "results.sqlite") as conn:  # the identity as the old release wrote it
        (text,) = conn.execute("SELECT value FROM meta WHERE key = 'identity'").fetchone()
        conn.execute("UPDATE meta SET value = ? WHERE key = 'identity'", (text.replace('"hallway-v0"', '"hallway"'),))
    conn.close()
    with pytest.raises(UsageError, match=r"holds the results of another sweep: .*hallway"):
        run_sweep(load_spec(_spec(tmp_path, "hallway", "now.yaml")), out, progress=False)
    assert len(read_results(out)) == 1
