"""The archived sweeps of docs/results rerun as they were made.

Every sweep archived in ``docs/results/NAME/`` (its ``spec.yaml`` beside its rows) reruns its
first trial (:func:`load_spec`, :func:`trials`, :func:`run_one`) from the repository root, as
``mirl sweep`` would (specs name RL models by paths relative to it), and the trial must do
what the stored row of the same trial id says: outcome, steps, go_time and the named
equilibrium exactly, the learned accuracies and policy agreements to 1e-9 (relative).

A spec pins what has changed its default since the rows were made (the route planner, the
learners' searches, mirl-em's start). The first trial of a sweep often does not read them
(the clairvoyant plans with no model), so each pinned spec also reruns the first trial of
the first method its ``method_options`` name.

Some tables are from an older version of the code whose behaviour changed deliberately
since; their mismatches are expected (``xfail(strict=True)``: a trial that starts matching
fails the test, so that the index in docs/results/README.md can be corrected). Each spec's
twin in configs/sweeps must describe the same sweep (but ``runs_per_point``).

Each spec's resolved form (what ``mirl sweep`` writes beside new results,
``spec.resolved.yaml``: every default written out) reads back through the loader and runs
the same trials with the same settings, and its first trial gives the same row as the
archived spec's own.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from functools import cache
from pathlib import Path
from typing import Any

import pytest

from mirl_learn.experiments.results import read_results
from mirl_learn.experiments.sweep import SweepSpec, Trial, load_spec, resolve_spec, run_one, trials
from mirl_learn.experiments.sweep.provenance import resolved_text
from mirl_learn.subject.methods import get_method
from mirl_learn.subject.policy import SubjectSettings

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
SWEEPS = ROOT / "configs" / "sweeps"
ENTRIES = sorted(p.parent.name for p in RESULTS.glob("*/spec.yaml"))

#: Columns compared exactly; the ``lba_*`` and ``agreement_*`` columns are compared as floats.
EXACT = ("outcome", "steps", "go_time", "equilibrium")
FLOAT_PREFIXES = ("lba_", "agreement_")

V0 = (
    "rows from an older version of the code: the v0 sweeps predate the projection's one "
    "sampling rule shared with the world's steppers (commit 670a801: the route planner's "
    "forecasts) and the soft value iteration by Newton's method (08f5a45: the fits)"
)
NEWTON = (
    "rows from an older version of the code: made before the soft value iteration by "
    "Newton's method (commit 08f5a45), which moved some of the paper's search's fits"
)
HYBRID = (
    "rows from an older version of the code: the hybrid agent's watch was fitted by mirl-em "
    "before its screened start (commit 06d3524), and the rl method's watch learner takes no "
    "options to ask for the old start"
)
#: (entry, method of the rerun trial): why its stored row does not reproduce.
EXPECTED_MISMATCHES: dict[tuple[str, str], str] = {
    ("paper-hallway-100", "known-policy"): V0,
    ("paper-hallway-100", "mirl"): V0,
    ("time-limit-hallway-40", "mirl-interaction"): V0,
    ("v1-hallway-baseline", "mirl-interaction"): NEWTON,
    ("v2-hallway-rl-hybrid-low", "rl"): HYBRID,
}

NEEDS_SB3 = pytest.mark.skipif(
    importlib.util.find_spec("stable_baselines3") is None, reason="the rl method needs stable-baselines3 (rl extra)"
)


@cache
def _spec(entry: str) -> SweepSpec:
    return load_spec(RESULTS / entry / "spec.yaml")


def _raw_spec(entry: str) -> dict[str, Any]:
    import yaml

    return yaml.safe_load((RESULTS / entry / "spec.yaml").read_text(encoding="utf-8"))


def _methods_to_rerun(entry: str) -> list[str]:
    """The method of the spec's first trial, and the first method its ``method_options`` pin."""
    raw = _raw_spec(entry)
    factors = raw["factors"]
    first = factors["method"][0]  # trials() lists every trial of the first method first
    pinned = [m for m in (raw.get("method_options") or {}) if m != "rl"]
    return [first, pinned[0]] if pinned and pinned[0] != first else [first]


def _cases() -> list[Any]:
    out = []
    for entry in ENTRIES:
        for method in _methods_to_rerun(entry):
            marks = []
            if method == "rl":
                marks.append(NEEDS_SB3)
            if (entry, method) in EXPECTED_MISMATCHES:
                marks.append(pytest.mark.xfail(strict=True, reason=EXPECTED_MISMATCHES[(entry, method)]))
            out.append(pytest.param(entry, method, marks=marks, id=f"{entry}-{method}"))
    return out


def _first_trial(entry: str, method: str, monkeypatch: pytest.MonkeyPatch) -> Trial:
    monkeypatch.chdir(ROOT)  # a spec's paths (RL models) are relative to the repository root
    return next(t for t in trials(_spec(entry)) if t.method == method)


def _stored(entry: str) -> dict[str, dict[str, str]]:
    return {r["trial_id"]: r for r in read_results(RESULTS / entry)}


def _same_float(stored: str, got: Any) -> bool:
    got = "" if got is None else str(got)
    if stored == got:
        return True
    try:
        return math.isclose(float(stored), float(got), rel_tol=1e-9)
    except ValueError:
        return False


def differences(stored: dict[str, str], row: dict[str, Any]) -> dict[str, tuple[str, str]]:
    """The behaviour columns where the rerun ``row`` differs from the ``stored`` one:
    {column: (stored, rerun)}."""
    out = {}
    for column, value in stored.items():
        got = row.get(column, "")
        if column in EXACT:
            if value != ("" if got is None else str(got)):
                out[column] = (value, str(got))
        elif column.startswith(FLOAT_PREFIXES) and not _same_float(value, got):
            out[column] = (value, str(got))
    return out


def test_every_archived_results_folder_has_a_spec() -> None:
    with_rows = sorted(
        p.name for p in RESULTS.iterdir() if (p / "results.csv").is_file() or (p / "results.sqlite").is_file()
    )
    assert with_rows == ENTRIES


@pytest.mark.parametrize("entry", ENTRIES)
def test_the_shipped_spec_is_the_archived_one(entry: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    archived = _spec(entry)
    shipped = load_spec(SWEEPS / f"{archived.name}.yaml")
    assert shipped.model_dump(exclude={"runs_per_point"}) == archived.model_dump(exclude={"runs_per_point"})


@pytest.mark.parametrize(("entry", "method"), _cases())
def test_first_trial_reproduces_its_stored_row(entry: str, method: str, monkeypatch: pytest.MonkeyPatch) -> None:
    trial = _first_trial(entry, method, monkeypatch)
    stored = _stored(entry)
    assert trial.trial_id in stored, f"{entry}: no stored row for the trial {trial.trial_id}"
    row = run_one(trial)
    assert row["error"] == ""
    assert differences(stored[trial.trial_id], row) == {}


@pytest.mark.parametrize("entry", ENTRIES)
def test_the_resolved_spec_runs_the_same_trials_with_the_same_settings(
    entry: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.chdir(ROOT)
    archived = _spec(entry)
    path = tmp_path / "spec.resolved.yaml"
    path.write_text(resolved_text(resolve_spec(archived)), encoding="utf-8")
    resolved = load_spec(path)
    old, new = trials(archived), trials(resolved)
    assert [(t.trial_id, t.seed, t.config, t.method, t.run) for t in new] == [
        (t.trial_id, t.seed, t.config, t.method, t.run) for t in old
    ]
    # every setting explicit, and the same as the archived spec's with today's defaults
    fields = [f.name for f in dataclasses.fields(SubjectSettings) if f.name != "observe_steps"]
    assert sorted(resolved.subject) == sorted(fields)
    assert SubjectSettings.from_options(0, resolved.subject) == SubjectSettings.from_options(0, archived.subject)
    for method in archived.factors.method:
        given = archived.method_options.get(method, {})
        kind = type(get_method(method, **given))
        assert resolved.method_options[method] == {**kind.option_defaults(), **given}


def test_the_resolved_spec_reproduces_a_stored_row(monkeypatch: pytest.MonkeyPatch) -> None:
    """A pinned learner's trial (the second run of its first point: the first is rerun
    above), from its sweep's resolved spec (every option and setting explicit), gives the
    stored row."""
    entry, method = "v2-hallway-learners", "mirl"
    monkeypatch.chdir(ROOT)
    trial = [t for t in trials(resolve_spec(_spec(entry))) if t.method == method][1]
    assert trial.run == 1
    assert ("planner", "react") in trial.subject_options
    assert ("search", "best") in trial.method_options
    row = run_one(trial)
    assert row["error"] == ""
    assert differences(_stored(entry)[trial.trial_id], row) == {}
