"""The golden sweeps: fixed tables of trials that pin the trial loop's behaviour.

Two tables, each made by ``mirl sweep SPEC --out DIR`` and ``mirl sweep export DIR``:

* ``tests/data/golden-v2/`` (``v2``): the current world. Both v2 maps, the reacting subject,
  every method (clairvoyant, known-policy, maxent, mirl, mirl-interaction, mirl-em, random),
  observability 0.14 and 1.0, 50 observed steps, three runs a point.
* ``tests/data/golden/`` (``v0``): the oldest world (the paper's noise), the route planner,
  the paper's one-run search for mirl and mirl-interaction; both maps, four methods,
  observability 0.29 and 1.0, 60 observed steps, eight runs a point.

A change that should not alter behaviour (a refactor, an exact optimisation) must reproduce
every row; ``tests/test_golden.py`` checks runs 0 and 1 of every config x method x
observability of both tables, and this script all of them::

    python tests/golden.py                 # both tables, every row, 2 workers
    python tests/golden.py --table v2      # one table
    python tests/golden.py --limit 16      # the first 16 trials of each

It exits 1 and lists the differing rows if any differs. A table is remade only for a
deliberate change of behaviour, and its reason goes below.

History of the v0 table (each regeneration a deliberate change):

* first made with the projection drawing its patrollers' executed actions by the world's
  sampling rule (intended action first), the rule the scalar and batch steppers share;
* made again when the discounted soft value iteration became Newton's method (exact, where
  the backups stopped within 1e-10): the fits' values moved by about 1e-8, and 26 of the 64
  learner rows (12 mirl, 14 mirl-interaction) changed by a pose or two of agreement, two
  named equilibria and one outcome (62 -> 63 successes of 128); known-policy and random rows
  were unchanged. That a 1e-8 change moves a quarter of the fits is the sensitivity of the
  paper's gradient-free search;
* made again when the expected seen features came to count only the moves L tells apart: 8
  office learner rows (4 mirl, 4 mirl-interaction) changed by a pose or so of agreement, no
  outcome.

The v0 spec pins ``search: paper`` for mirl and mirl-interaction (the table predates the
global search, which became their default since) and ``subject: {planner: routes}`` (it
predates the reacting subject): both take the code paths the table was made on.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from mirl_learn.experiments.sweep import Trial, load_spec, run_one, trials

DATA = Path(__file__).parent / "data"
#: The tables by name: their directory (spec.yaml, results.csv).
TABLES = {"v0": DATA / "golden", "v2": DATA / "golden-v2"}
GOLDEN_DIR = TABLES["v0"]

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
#: The v2 table pins policy agreement too (its learners are judged by it).
BEHAVIOUR_V2 = (*BEHAVIOUR, "agreement_patroller_0", "agreement_patroller_1", "bound", "bound_steps")
COLUMNS = {"v0": BEHAVIOUR, "v2": BEHAVIOUR_V2}


def golden_trials(table: str = "v0") -> list[Trial]:
    """The trials of ``table``'s spec, in the spec's order."""
    return trials(load_spec(TABLES[table] / "spec.yaml"))


def golden_rows(table: str = "v0") -> dict[str, dict[str, str]]:
    """``table``'s committed rows by trial id."""
    with open(TABLES[table] / "results.csv", encoding="utf-8", newline="") as fh:
        return {r["trial_id"]: r for r in csv.DictReader(fh)}


def _same(a: str, b: Any) -> bool:
    b = "" if b is None else str(b)
    if a == b:
        return True
    try:
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-12)
    except ValueError:
        return False


def compare_row(expected: dict[str, str], row: dict[str, Any], table: str = "v0") -> dict[str, tuple[str, str]]:
    """The behaviour columns where ``row`` differs from ``expected``: {column: (expected, got)}."""
    return {c: (expected[c], str(row.get(c, ""))) for c in COLUMNS[table] if not _same(expected[c], row.get(c, ""))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--table", choices=sorted(TABLES), action="append", help="default: both")
    parser.add_argument("--limit", type=int, default=None, help="compare only the first N trials of each table")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    if args.limit is not None and args.limit < 1:
        parser.error(f"--limit must be at least 1, got {args.limit}")
    if args.workers < 1:
        parser.error(f"--workers must be at least 1, got {args.workers}")
    bad = 0
    for table in args.table or sorted(TABLES):
        chosen = golden_trials(table)[: args.limit]
        expected = golden_rows(table)
        with ProcessPoolExecutor(max_workers=args.workers) as pool:
            rows = list(pool.map(run_one, chosen))
        differ = 0
        for trial, row in zip(chosen, rows, strict=True):
            diffs = compare_row(expected[trial.trial_id], row, table)
            if diffs:
                differ += 1
                print(
                    f"{table} {trial.trial_id} {trial.config} {trial.method} obs={trial.observability} "
                    f"run={trial.run}: {diffs}"
                )
        print(f"{table}: {len(chosen) - differ} of {len(chosen)} trials match {TABLES[table] / 'results.csv'}")
        bad += differ
    return 1 if bad else 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    raise SystemExit(main())
