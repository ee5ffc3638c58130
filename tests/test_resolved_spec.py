"""A sweep's resolved spec (mirl_learn.experiments.sweep.provenance): every default written
out, read back by the spec loader, and rerun to the same rows."""

from __future__ import annotations

import dataclasses
import importlib.util
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from mirl_learn.errors import SpecError
from mirl_learn.experiments.sweep import (
    RESOLVED_SPEC,
    load_spec,
    provenance_differences,
    read_results,
    resolve_spec,
    run_sweep,
    trials,
)
from mirl_learn.experiments.sweep.provenance import resolved_text
from mirl_learn.subject.methods import get_method
from mirl_learn.subject.policy import SubjectSettings

TIMING = {"learn_s", "plan_s", "total_s"}

#: Every shipped method that needs no trained model, a few options and settings given.
EVERY_METHOD = """\
name: every-method
root_seed: 3
runs_per_point: 1
factors:
  config: [hallway]
  method: [known-policy, random, clairvoyant, maxent, mirl, mirl-interaction, mirl-em]
  observability: [0.3]
  observe_steps: [20]
method_options:
  mirl: {max_evaluations: 5}
  mirl-em: {noise: em}
subject: {window: 10}
"""

#: A tiny sweep to rerun: the defaults decide its planner and the learner's search.
TINY = """\
name: tiny
root_seed: 11
runs_per_point: 2
factors:
  config: [hallway-v2]
  method: [known-policy, mirl]
  observability: [1.0]
  observe_steps: [20]
  max_steps: [70]
method_options:
  mirl: {max_evaluations: 4, samples: 0}
"""


def _write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def _rows(directory: Path) -> list[dict[str, Any]]:
    rows = ({k: v for k, v in r.items() if k not in TIMING} for r in read_results(directory))
    return sorted(rows, key=lambda r: r["trial_id"])


def _settings_fields() -> list[dataclasses.Field[Any]]:
    return [f for f in dataclasses.fields(SubjectSettings) if f.name != "observe_steps"]


def test_the_resolved_spec_writes_out_every_default(tmp_path: Path) -> None:
    spec = load_spec(_write(tmp_path / "spec.yaml", EVERY_METHOD))
    resolved = resolve_spec(spec)
    # every subject setting but the observe_steps factor, the given ones kept, the rest the loader's defaults
    assert list(resolved.subject) == [f.name for f in _settings_fields()]
    for f in _settings_fields():
        assert resolved.subject[f.name] == spec.subject.get(f.name, f.default), f.name
    # every method, each with every option it takes (the shipped ones need none given)
    assert list(resolved.method_options) == spec.factors.method
    for method in spec.factors.method:
        kind = type(get_method(method))
        assert list(resolved.method_options[method]) == kind.option_names(), method
        given = spec.method_options.get(method, {})
        assert resolved.method_options[method] == {**kind.option_defaults(), **given}, method
    assert resolved.method_options["mirl"]["max_evaluations"] == 5
    assert resolved.method_options["mirl"]["search"] == "global"
    assert resolved.method_options["mirl-em"]["noise"] == "em"
    assert resolved.subject["window"] == 10
    assert resolved.subject["planner"] == "react"
    # the factors as given, the episode limit explicit (null: each config's own)
    assert resolved.factors == spec.factors
    assert resolved.factors.max_steps == [None]
    assert resolved.provenance is not None
    # the bare name is stored as the world it names
    assert set(resolved.provenance.configs["hallway-v2"]) == {"config_sha256", "map_hash"}
    assert set(resolved.provenance.code) == {"mirl", "commit"}


def test_the_rl_methods_defaults_are_every_option_but_its_model() -> None:
    if importlib.util.find_spec("stable_baselines3") is None:
        pytest.skip("the rl method needs stable-baselines3 (rl extra)")
    from mirl_learn.bridges.rl.policy import RLPolicy

    assert set(RLPolicy.option_defaults()) == set(RLPolicy.option_names()) - {"model"}


@pytest.mark.parametrize("method", ["mirl", "mirl-interaction", "mirl-em"])
def test_a_learners_defaults_given_explicitly_fit_as_when_left_out(method: str) -> None:
    from mirl_env.world import resolve_config, world_model
    from mirl_learn.learners.observations import watch_from_start

    model = world_model(resolve_config(None, "hallway-v2", observability=0.5))
    obs = watch_from_start(model, 0.5, 40, 4)
    small = {"max_evaluations": 4, "samples": 8} if method != "mirl-em" else {"max_iter": 3, "samples": 8}
    kind = type(get_method(method))
    left_out = get_method(method, **small).learn(model, obs)  # type: ignore[attr-defined]
    explicit = get_method(method, **{**kind.option_defaults(), **small}).learn(model, obs)  # type: ignore[attr-defined]
    assert left_out.weights is not None
    assert explicit.weights is not None
    np.testing.assert_array_equal(explicit.weights, left_out.weights)
    np.testing.assert_array_equal(explicit.policies, left_out.policies)
    assert explicit.equilibria == left_out.equilibria
    np.testing.assert_array_equal(explicit.equilibrium_weights, left_out.equilibrium_weights)


def test_a_resolved_spec_reads_back_as_itself(tmp_path: Path) -> None:
    resolved = resolve_spec(load_spec(_write(tmp_path / "spec.yaml", EVERY_METHOD)))
    path = tmp_path / RESOLVED_SPEC
    path.write_text(resolved_text(resolved), encoding="utf-8")
    again = load_spec(path)
    assert again == resolved
    assert resolve_spec(again) == resolved  # resolving twice changes nothing
    assert [(t.trial_id, t.seed) for t in trials(again)] == [(t.trial_id, t.seed) for t in trials(resolved)]
    assert provenance_differences(again) == []


def test_a_provenance_of_unknown_fields_is_refused_naming_them(tmp_path: Path) -> None:
    resolved = resolve_spec(load_spec(_write(tmp_path / "spec.yaml", TINY)))
    data = resolved.model_dump(mode="json")
    data["provenance"]["weather"] = "fine"
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    with pytest.raises(SpecError, match=r"bad\.yaml: provenance\.weather"):
        load_spec(path)


def test_what_changed_since_a_spec_was_resolved_is_named(tmp_path: Path) -> None:
    resolved = resolve_spec(load_spec(_write(tmp_path / "spec.yaml", TINY)))
    assert resolved.provenance is not None
    configs = {"hallway-v2": {**resolved.provenance.configs["hallway-v2"], "config_sha256": "0" * 16}}
    older = resolved.model_copy(
        update={"provenance": resolved.provenance.model_copy(update={"configs": configs, "code": {"mirl": "0.0.1"}})}
    )
    assert provenance_differences(older) == [
        f"config 'hallway-v2' config_sha256: {'0' * 16} then, "
        f"{resolved.provenance.configs['hallway-v2']['config_sha256']} now",
        f"code mirl: 0.0.1 then, {resolved.provenance.code['mirl']} now",
    ]
    unknown_commit = resolved.provenance.model_copy(update={"code": {**resolved.provenance.code, "commit": None}})
    assert provenance_differences(resolved.model_copy(update={"provenance": unknown_commit})) == []


def test_a_sweep_writes_its_resolved_spec_and_rerunning_it_gives_the_same_rows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mirl_learn.cli import main

    spec_path = _write(tmp_path / "spec.yaml", TINY)
    first = tmp_path / "first"
    assert main(["sweep", str(spec_path), "--out", str(first), "--quiet"]) == 0
    path = first / RESOLVED_SPEC
    assert path.read_text(encoding="utf-8").startswith("# This sweep's spec with every default written out")
    assert "provenance" not in (first / "spec.yaml").read_text(encoding="utf-8")  # the given spec, as given
    resolved = load_spec(path)
    assert resolved == resolve_spec(load_spec(spec_path))
    capsys.readouterr()
    again = tmp_path / "again"
    assert main(["sweep", str(path), "--out", str(again), "--quiet"]) == 0
    assert "warning" not in capsys.readouterr().err  # same configs, same code
    assert len(_rows(first)) == 4
    assert _rows(again) == _rows(first)
    assert load_spec(again / RESOLVED_SPEC) == resolved
    assert load_spec(again / "spec.yaml") == resolved  # the spec it was given


def test_the_resolved_spec_keeps_its_rows_when_the_defaults_change(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What a spec without ``subject: {planner: ...}`` suffered when the default planner
    changed: with another default it reruns differently, its resolved spec does not."""
    text = TINY.replace("[known-policy, mirl]", "[known-policy]").split("method_options:")[0]
    text = text.replace("runs_per_point: 2", "runs_per_point: 4")  # runs 2 and 3 go later with routes
    spec = load_spec(_write(tmp_path / "spec.yaml", text))
    run_sweep(spec, tmp_path / "then", progress=False)
    resolved = load_spec(tmp_path / "then" / RESOLVED_SPEC)
    original = SubjectSettings.from_options.__func__  # type: ignore[attr-defined]

    def routes_by_default(cls: type[SubjectSettings], observe_steps: int, options: Any = None) -> SubjectSettings:
        return original(cls, observe_steps, {"planner": "routes", **(options or {})})

    monkeypatch.setattr(SubjectSettings, "from_options", classmethod(routes_by_default))
    run_sweep(spec, tmp_path / "now", progress=False)
    run_sweep(resolved, tmp_path / "resolved", progress=False)
    assert _rows(tmp_path / "now") != _rows(tmp_path / "then")
    assert _rows(tmp_path / "resolved") == _rows(tmp_path / "then")
