"""Two learner grids of the same windows, paired (``mirl grid compare``): e.g. a method's
fits at two commits, or under two sets of options."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Sequence

import numpy as np

from mirl_learn.errors import UsageError
from mirl_learn.experiments.grid.fits import Row
from mirl_learn.experiments.grid.summary import fmt_p, fmt_value, metric, obs_label
from mirl_learn.statistics import paired

__all__ = ["compare_grids"]


def compare_grids(before: list[Row], after: list[Row], methods: Sequence[str], metrics: Sequence[str]) -> str:
    """Markdown: per cell, dynamics and method, each metric's mean in ``before`` and in
    ``after`` with the paired t-test over the windows both grids fitted (the same seeds:
    the same observations), e.g. a method's fits at two commits."""
    index: dict[tuple[float, int, str, str], dict[int, Row]] = defaultdict(dict)
    for r in before:
        index[(float(r["observability"]), int(r["steps"]), r["dynamics"], r["method"])][int(r["seed"])] = r
    later: dict[tuple[float, int, str, str], dict[int, Row]] = defaultdict(dict)
    for r in after:
        later[(float(r["observability"]), int(r["steps"]), r["dynamics"], r["method"])][int(r["seed"])] = r
    head = "| observability | steps | dynamics | method | pairs | " + " | ".join(
        f"{m}: before -> after (p)" for m in metrics
    )
    lines = [head + " |", "| --- " * (5 + len(metrics)) + "|"]
    found = False
    for key in sorted(k for k in later if k[3] in methods and k in index):
        a_rows, b_rows = index[key], later[key]
        cells = []
        n = 0
        for m in metrics:
            x = {s: metric(r, m) for s, r in a_rows.items()}
            y = {s: metric(r, m) for s, r in b_rows.items()}
            common = [s for s in x if s in y]
            res = paired(y, x)
            n = res.n
            mx = float(np.nanmean([x[s] for s in common])) if common else math.nan
            my = float(np.nanmean([y[s] for s in common])) if common else math.nan
            cells.append(f"{fmt_value(mx)} -> {fmt_value(my)} ({fmt_p(res.p_t)})")
        found = True
        f, steps, dyn, meth = key
        lines.append(f"| {obs_label(f)} | {steps} | {dyn} | {meth} | {n} | " + " | ".join(cells) + " |")
    if not found:
        raise UsageError(f"the two grids share no cell of the methods {list(methods)}")
    return "\n".join(lines)
