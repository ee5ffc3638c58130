"""Behaviour preserved: runs 0 and 1 of every config x method x observability of both golden
tables (tests/golden.py: the v2 world and the v0 world) reproduce their committed rows.

``python tests/golden.py`` compares every row of both."""

from __future__ import annotations

import pytest
from golden import TABLES, compare_row, golden_rows, golden_trials

from mirl_learn.experiments.sweep import Trial, run_one


def _subset() -> list[tuple[str, Trial]]:
    return [(table, t) for table in sorted(TABLES) for t in golden_trials(table) if t.run in (0, 1)]


@pytest.mark.parametrize("table", sorted(TABLES))
def test_golden_table_covers_its_spec(table: str) -> None:
    rows = golden_rows(table)
    assert sorted(rows) == sorted(t.trial_id for t in golden_trials(table))
    outcomes = {r["outcome"] for r in rows.values()}
    assert {"goal", "detected"} <= outcomes, "a golden table of one outcome would pin too little"
    assert all(r["error"] == "" for r in rows.values())


def test_the_checked_subset_covers_every_point_twice() -> None:
    points = {}
    for table, t in _subset():
        key = (table, t.config, t.method, t.observability)
        points[key] = points.get(key, 0) + 1
    assert len(points) == 2 * 4 * 2 + 2 * 7 * 2
    assert set(points.values()) == {2}


@pytest.mark.parametrize(
    ("table", "trial"),
    _subset(),
    ids=lambda x: x if isinstance(x, str) else f"{x.config}-{x.method}-{x.observability}-r{x.run}",
)
def test_trial_reproduces_its_golden_row(table: str, trial: Trial) -> None:
    expected = golden_rows(table)[trial.trial_id]
    assert compare_row(expected, run_one(trial), table) == {}
