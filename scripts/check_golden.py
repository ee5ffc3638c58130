"""Compare a fresh run of the golden sweep with the committed table, trial by trial.

The golden sweep (tests/data/golden/spec.yaml: both maps, all four methods, observability
0.29 and 1.0, 60 observed steps) pins the behaviour of the whole observe-learn-plan-go loop.
A change that should not alter behaviour (a refactor) must reproduce every row::

    python scripts/check_golden.py            # all rows, 2 workers
    python scripts/check_golden.py --limit 16 # the first 16 trials

Exits 1 and lists the differences if any row differs.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from golden import GOLDEN_DIR, compare_row, golden_rows, golden_trials  # noqa: E402

from mirl_learn.sweep import run_one  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--limit", type=int, default=None, help="compare only the first N trials")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    trials = golden_trials()[: args.limit]
    expected = golden_rows()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(run_one, trials))
    bad = 0
    for trial, row in zip(trials, rows, strict=True):
        diffs = compare_row(expected[trial.trial_id], row)
        if diffs:
            bad += 1
            print(f"{trial.trial_id} {trial.config} {trial.method} obs={trial.observability} run={trial.run}: {diffs}")
    print(f"{len(trials) - bad} of {len(trials)} trials match {GOLDEN_DIR / 'results.csv'}")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
