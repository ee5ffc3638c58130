"""The golden sweep: a fixed table of trials that pins the trial loop's behaviour.

``tests/data/golden/results.csv`` was made by ``mirl sweep tests/data/golden/spec.yaml``;
every change that should not alter behaviour must reproduce it (``tests/test_golden.py``
checks a fast subset, ``scripts/check_golden.py`` all of it). Its history, each
regeneration a deliberate change:

* first made on main at commit 335a594, with the projection drawing its patrollers'
  executed actions by the world's sampling rule (intended action first), the rule the
  scalar and batch steppers share;
* made again after 120619a, when the discounted soft value iteration became Newton's
  method (exact, where the backups stopped within 1e-10): the fits' values moved by about
  1e-8, and 26 of the 64 learner rows (12 mirl, 14 mirl-interaction) changed, by a pose or
  two of agreement, two named equilibria and one outcome (62 -> 63 successes of 128);
  known-policy and random rows were unchanged. That a 1e-8 change moves a quarter of the
  fits is the sensitivity of the gradient-free search issue 12 is about. The spec pins
  ``subject: {planner: routes}``: the table predates the reacting subject;
* made again when the expected seen features came to count only the moves L tells apart
  (issue 12, item 3): 8 office learner rows (4 mirl, 4 mirl-interaction) changed by a pose
  or so of agreement, no outcome. The spec pins ``search: paper`` for both learners: the
  table predates the kept-best search.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

from mirl_learn.sweep import Trial, load_spec, trials

GOLDEN_DIR = Path(__file__).parent / "data" / "golden"

#: The columns that describe what a trial did (timings and ids left out).
BEHAVIOUR = (
    "outcome",
    "steps",
    "go_time",
    "lba_joint",
    "lba_patroller_0",
    "lba_patroller_1",
    "equilibrium",
    "prediction_1",
    "prediction_10",
    "error",
)


def golden_trials() -> list[Trial]:
    return trials(load_spec(GOLDEN_DIR / "spec.yaml"))


def golden_rows() -> dict[str, dict[str, str]]:
    with open(GOLDEN_DIR / "results.csv", encoding="utf-8", newline="") as fh:
        return {r["trial_id"]: r for r in csv.DictReader(fh)}


def _same(a: str, b: Any) -> bool:
    b = "" if b is None else str(b)
    if a == b:
        return True
    try:
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    except ValueError:
        return False


def compare_row(expected: dict[str, str], row: dict[str, Any]) -> dict[str, tuple[str, str]]:
    """The behaviour columns where ``row`` differs from ``expected``: {column: (expected, got)}."""
    return {c: (expected[c], str(row.get(c, ""))) for c in BEHAVIOUR if not _same(expected[c], row.get(c, ""))}
