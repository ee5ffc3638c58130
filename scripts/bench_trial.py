"""Whole penetration trials and single fits, timed beside an older commit in the same run.

    .venv/bin/python scripts/bench_trial.py [--baseline 47ebb48] [--configs hallway-v2 office-v2]
        [--methods known-policy mirl-interaction mirl-em] [--settings 0.14:50 0.14:200]
        [--seeds 0 1] [--learners mirl mirl-interaction mirl-em] [--fit-seeds 0 1 2 3 4] [--json]

For each config, setting ``observability:observe_steps`` and method, every seed's trial
(``run_trial``, the default reacting subject) runs once with this checkout and once with
``--baseline`` (checked out with ``git worktree add --detach`` into a temporary directory,
removed at the end), each case in a fresh process of its own that first runs one untimed
trial (seed 10,000) so that compiling the world is not counted; the two alternate case
by case, so load on the machine falls on both. It prints each case's seconds (the trial's
``timings["total_s"]``: observe, learn, re-plan, go; and its learn / plan split) beside
the baseline's, their ratio, whether the outcome is the same, and the sum over all cases
with its ratio per setting. Then each learner's single fit (``learn`` on what L sees from
S in the first ``observe_steps`` steps, :func:`watch_from_start`) on the fit seeds:
median seconds, now and then.

``--startup N`` first times ``mirl --help`` (this checkout and the baseline) beside
``python -c "import gymnasium"``, N runs each in turn, and prints the medians and the
ratio (target: ``mirl --help`` at most twice ``import gymnasium``).

Every process runs on one core: ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and
``MKL_NUM_THREADS`` are 1. ``--baseline none`` times this checkout alone.

Targets (printed with the result): the sum of the trials of each setting at least 8x
cheaper than at 47ebb48, and every office fit at most 0.3 s median.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
#: The trial-cost target: the sum of a setting's trials at least this many times cheaper.
SPEEDUP_TARGET = 8.0
#: The most an office fit may take, median seconds.
OFFICE_FIT_TARGET = 0.3
ONE_CORE = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


# -- the worker: runs in a process whose mirl is the checkout under test ---------------------------------------


def _imports() -> tuple[Any, Any, Any, Any, Any]:
    """``run_trial``, ``watch_from_start``, ``get_method``, ``resolve_config``, ``world_model`` from
    whichever layout the checkout on ``sys.path`` has (subpackages, or the flat one of before)."""
    from mirl_env.world import resolve_config, world_model

    try:
        from mirl_learn.learners.observations import watch_from_start
        from mirl_learn.subject.methods import get_method
        from mirl_learn.subject.trial import run_trial
    except ImportError:  # the flat layout
        from mirl_learn.methods import get_method  # type: ignore[no-redef]
        from mirl_learn.observations import watch_from_start  # type: ignore[no-redef]
        from mirl_learn.trial import run_trial  # type: ignore[no-redef]
    return run_trial, watch_from_start, get_method, resolve_config, world_model


def worker(job: dict[str, Any]) -> dict[str, Any]:
    """Run one case: ``{"kind": "trial"|"fit", "config", "method", "obs", "steps", "seeds"}``."""
    import time

    run_trial, watch_from_start, get_method, resolve_config, world_model = _imports()
    config, method, obs, steps = job["config"], job["method"], job["obs"], job["steps"]
    if job["kind"] == "trial":
        run_trial(config, method, observability=obs, observe_steps=steps, seed=10_000)
        out = []
        for s in job["seeds"]:
            r = run_trial(config, method, observability=obs, observe_steps=steps, seed=s)
            out.append({"seed": s, "outcome": r.outcome} | {k: r.timings[k] for k in ("total_s", "learn_s", "plan_s")})
        return {"trials": out}
    model = world_model(resolve_config(config=config))
    learner = get_method(method)
    learner.learn(model, watch_from_start(model, obs, steps, 10_000))
    seconds = []
    for s in job["seeds"]:
        watched = watch_from_start(model, obs, steps, s)
        t0 = time.perf_counter()
        learner.learn(model, watched)
        seconds.append(time.perf_counter() - t0)
    return {"fits": seconds}


# -- the driver ---------------------------------------------------------------------------------------------------


def run_case(checkout: Path, job: dict[str, Any]) -> dict[str, Any]:
    env = os.environ | ONE_CORE | {"PYTHONPATH": str(checkout), "PYTHONWARNINGS": "ignore"}
    proc = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(job)],
        env=env,
        cwd=checkout,
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        raise SystemExit(f"bench_trial: a case failed in {checkout}: {job}\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def checkout_baseline(commit: str, into: Path) -> Path:
    where = into / "baseline"
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(where), commit], check=True, capture_output=True
    )
    return where


def remove_baseline(where: Path) -> None:
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(where)], check=False, capture_output=True
    )


def startup(base: Path | None, runs: int, say: Any) -> dict[str, float]:
    """Median wall seconds of ``mirl --help`` (now, and at the baseline) and of ``import
    gymnasium``, the three run in turn ``runs`` times after one warm-up each."""
    import time

    commands = {
        "mirl --help": (ROOT, ["-m", "mirl_learn.cli", "--help"]),
        "import gymnasium": (ROOT, ["-c", "import gymnasium"]),
    }
    if base is not None:
        commands["mirl --help (baseline)"] = (base, ["-m", "mirl_learn.cli", "--help"])
    seconds: dict[str, list[float]] = {k: [] for k in commands}
    for i in range(runs + 1):
        for name, (checkout, argv) in commands.items():
            env = os.environ | ONE_CORE | {"PYTHONPATH": str(checkout)}
            t0 = time.perf_counter()
            subprocess.run([sys.executable, *argv], env=env, cwd=checkout, capture_output=True, check=True)
            if i:  # the first round warms the file cache
                seconds[name].append(time.perf_counter() - t0)
    medians = {k: statistics.median(v) for k, v in seconds.items()}
    for name, m in medians.items():
        say(f"{name:24s} {m:6.3f} s median of {runs}")
    ratio = medians["mirl --help"] / medians["import gymnasium"]
    say(f"mirl --help / import gymnasium: {ratio:.2f} (target at most 2)\n")
    return medians | {"ratio": ratio}


def _ratio(old: float | None, new: float) -> str:
    return "" if old is None else f"{old / max(new, 1e-9):7.1f}x"


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--worker"]:  # a case, run under the checkout on PYTHONPATH (perhaps an older one)
        print(json.dumps(worker(json.loads(argv[1]))))
        return 0
    from mirl_learn.cli.types import observation_setting

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--baseline", default="47ebb48", help="commit to time beside this checkout, or 'none'")
    parser.add_argument("--configs", nargs="+", default=["hallway-v2", "office-v2"])
    parser.add_argument("--methods", nargs="*", default=["known-policy", "mirl-interaction", "mirl-em"])
    parser.add_argument("--settings", nargs="+", type=observation_setting, default=[(0.14, 50), (0.14, 200)])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    parser.add_argument("--learners", nargs="*", default=["mirl", "mirl-interaction", "mirl-em"])
    parser.add_argument("--fit-seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--startup", type=int, default=0, metavar="N", help="time mirl --help first, N runs")
    parser.add_argument("--no-trials", action="store_true", help="skip the trials and the fits")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="mirl-bench-"))
    base = None if args.baseline == "none" else checkout_baseline(args.baseline, tmp)
    rows: list[dict[str, Any]] = []
    fits: list[dict[str, Any]] = []
    say = (lambda *a, **k: None) if args.json else print
    starts = None
    try:
        if args.startup:
            starts = startup(base, args.startup, say)
        if args.no_trials:
            args.settings, args.learners = [], []
        if args.settings:
            say(f"trials: seconds now, at {args.baseline}, and then / now (one core; medians where several)")
            say(
                f"{'config':11s} {'method':17s} {'setting':>8s} {'seed':>4s} {'now s':>7s} {'learn':>6s} {'plan':>6s}"
                f" {'then s':>7s} {'ratio':>8s}  outcome"
            )
        for obs, steps in args.settings:
            for config in args.configs:
                for method in args.methods:
                    job = {
                        "kind": "trial",
                        "config": config,
                        "method": method,
                        "obs": obs,
                        "steps": steps,
                        "seeds": args.seeds,
                    }
                    now = run_case(ROOT, job)["trials"]
                    then = run_case(base, job)["trials"] if base else [None] * len(now)
                    for a, b in zip(now, then, strict=True):
                        row = {"config": config, "method": method, "observability": obs, "observe_steps": steps} | {
                            "seed": a["seed"],
                            "now": a,
                            "then": b,
                        }
                        rows.append(row)
                        same = "" if b is None else ("same" if a["outcome"] == b["outcome"] else f"was {b['outcome']}")
                        say(
                            f"{config:11s} {method:17s} {obs:4.2f}:{steps:<3d} {a['seed']:4d} {a['total_s']:7.2f} {a['learn_s']:6.2f}"
                            f" {a['plan_s']:6.2f} {'' if b is None else format(b['total_s'], '7.2f'):>7s} "
                            f"{_ratio(None if b is None else b['total_s'], a['total_s']):>8s}  {a['outcome']} {same}",
                            flush=True,
                        )
        sums = {}
        for obs, steps in args.settings:
            sel = [r for r in rows if (r["observability"], r["observe_steps"]) == (obs, steps)]
            now_s = sum(r["now"]["total_s"] for r in sel)
            then_s = sum(r["then"]["total_s"] for r in sel) if base else None
            sums[f"{obs}:{steps}"] = {"now_s": now_s, "then_s": then_s, "trials": len(sel)}
            say(
                f"sum of {len(sel)} trials at {obs}:{steps}: now {now_s:.2f} s"
                + (
                    ""
                    if then_s is None
                    else f", then {then_s:.2f} s, {then_s / now_s:.1f}x cheaper (target {SPEEDUP_TARGET:g}x)"
                )
            )
        if args.learners:
            say(f"\nfits: median seconds over seeds {args.fit_seeds}")
            say(f"{'config':11s} {'learner':17s} {'setting':>8s} {'now s':>7s} {'then s':>7s} {'ratio':>8s}")
        for obs, steps in args.settings:
            for config in args.configs:
                for method in args.learners:
                    job = {
                        "kind": "fit",
                        "config": config,
                        "method": method,
                        "obs": obs,
                        "steps": steps,
                        "seeds": args.fit_seeds,
                    }
                    now_f = statistics.median(run_case(ROOT, job)["fits"])
                    then_f = statistics.median(run_case(base, job)["fits"]) if base else None
                    fits.append(
                        {
                            "config": config,
                            "method": method,
                            "observability": obs,
                            "observe_steps": steps,
                            "now_s": now_f,
                            "then_s": then_f,
                        }
                    )
                    say(
                        f"{config:11s} {method:17s} {obs:4.2f}:{steps:<3d} {now_f:7.3f} {'' if then_f is None else format(then_f, '7.3f'):>7s} {_ratio(then_f, now_f):>8s}",
                        flush=True,
                    )
        slow = [f for f in fits if f["config"].startswith("office") and f["now_s"] > OFFICE_FIT_TARGET]
        (say if fits else (lambda *a, **k: None))(
            f"office fits over {OFFICE_FIT_TARGET} s median: "
            + (
                ", ".join(f"{f['method']} {f['observability']}:{f['observe_steps']} {f['now_s']:.2f} s" for f in slow)
                or "none"
            )
        )
        if args.json:
            print(
                json.dumps(
                    {
                        "args": vars(args),
                        "trials": rows,
                        "sums": sums,
                        "fits": fits,
                        "startup": starts,
                    }
                )
            )
    finally:
        if base is not None:
            remove_baseline(base)
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
