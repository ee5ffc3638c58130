"""Sweep throughput: trials per second with 1 and with 2 local workers, in one run.

    .venv/bin/python scripts/bench_sweep.py [--trials 40] [--method mirl-interaction] [--json]

Runs the same small hallway sweep (observability 0.3, 100 observed steps) into two
temporary directories, once with one worker and once with two, and prints trials per
second and the speed-up. Target: at least 1.8x from the second worker. Each
worker runs on one thread (OMP/OpenBLAS/MKL limited to one, set before numpy loads).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from mirl_learn.cli.types import positive_int  # noqa: E402
from mirl_learn.experiments.sweep import SweepSpec, run_sweep  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=positive_int, default=40)
    parser.add_argument("--method", default="mirl-interaction")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    spec = SweepSpec.model_validate(
        {
            "name": "bench",
            "root_seed": 11,
            "runs_per_point": args.trials,
            "factors": {
                "config": ["hallway-v0"],
                "method": [args.method],
                "observability": [0.3],
                "observe_steps": [100],
            },
        }
    )
    rates = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            counts = run_sweep(spec, Path(tmp), workers=workers, progress=False)
            elapsed = time.perf_counter() - t0
        rates[workers] = counts["ran"] / elapsed
    out = {"trials": args.trials, "method": args.method, "trials_per_s": rates, "speedup": rates[2] / rates[1]}
    if args.json:
        print(json.dumps(out))
        return
    print(f"{args.trials} hallway trials of {args.method} (observability 0.3, 100 observed steps)")
    for w, r in rates.items():
        print(f"  {w} worker(s): {r:.3f} trials/s")
    print(f"  speed-up from the second worker: {out['speedup']:.2f}x (target >= 1.8x)")


if __name__ == "__main__":
    main()
