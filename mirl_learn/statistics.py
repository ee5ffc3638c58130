"""The statistics mirl reports beside every comparison, on scipy.stats: binomial intervals,
the exact McNemar test of paired outcomes, and a summary of trial rows."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["mcnemar_p", "summarise", "wilson"]


def wilson(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (Wilson 1927; scipy's
    ``binomtest(...).proportion_ci(method="wilson")``). ``(0.0, 1.0)`` when ``n == 0``."""
    if n < 0 or not 0 <= successes <= max(n, 0):
        raise ValueError(f"need 0 <= successes <= n, got successes={successes}, n={n}")
    if n == 0:
        return 0.0, 1.0
    from scipy import stats

    ci = stats.binomtest(successes, n).proportion_ci(confidence_level=confidence, method="wilson")
    lo = 0.0 if successes == 0 else max(0.0, float(ci.low))  # exact at the ends (no rounding residue)
    hi = 1.0 if successes == n else min(1.0, float(ci.high))
    return lo, hi


def mcnemar_p(only_a: int, only_b: int) -> float:
    """The two-sided p of the exact McNemar test: of the pairs where the outcomes differ,
    ``only_a`` went to a and ``only_b`` to b; under no difference each is Binomial(n, 1/2).
    1.0 when no pair differs."""
    if only_a < 0 or only_b < 0:
        raise ValueError(f"need non-negative counts, got {only_a} and {only_b}")
    n = only_a + only_b
    if n == 0:
        return 1.0
    from scipy import stats

    return float(stats.binomtest(only_a, n, 0.5).pvalue)


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Success, detection and timeout rates of trial rows (each with an ``outcome`` and
    ``steps``), each with its 95% Wilson interval, and the mean episode length."""
    n = len(rows)
    out: dict[str, Any] = {"n": n}
    for key, outcome in (("success", "goal"), ("detected", "detected"), ("timeout", "timeout")):
        k = sum(r["outcome"] == outcome for r in rows)
        lo, hi = wilson(k, n)
        out |= {f"{key}": k, f"{key}_rate": k / n if n else 0.0, f"{key}_ci": [lo, hi]}
    out["mean_steps"] = float(np.mean([float(r["steps"]) for r in rows])) if n else 0.0
    return out
