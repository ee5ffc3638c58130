"""Behaviour preserved: a fast subset of the golden sweep reproduces its committed rows.

``python scripts/check_golden.py`` compares all of it (128 trials, about 2 minutes)."""

from __future__ import annotations

import pytest
from golden import compare_row, golden_rows, golden_trials

from mirl_learn.sweep import Trial, run_one


def _subset() -> list[Trial]:
    chosen = []
    for t in golden_trials():
        if t.run == 0 and (t.config == "hallway" or t.method in ("known-policy", "mirl-interaction")):
            chosen.append(t)
    return chosen


def test_golden_table_covers_the_spec() -> None:
    rows = golden_rows()
    assert sorted(rows) == sorted(t.trial_id for t in golden_trials())
    outcomes = {r["outcome"] for r in rows.values()}
    assert {"goal", "detected"} <= outcomes, "a golden table of one outcome would pin too little"
    assert all(r["error"] == "" for r in rows.values())


@pytest.mark.parametrize("trial", _subset(), ids=lambda t: f"{t.config}-{t.method}-{t.observability}")
def test_trial_reproduces_its_golden_row(trial: Trial) -> None:
    expected = golden_rows()[trial.trial_id]
    assert compare_row(expected, run_one(trial)) == {}
