"""The statistics mirl reports beside every comparison, on scipy.stats: binomial intervals,
the exact McNemar test of paired outcomes, t intervals, paired t-tests (and the Wilcoxon
signed-rank test beside them), and a summary of trial rows. Every interval and test in mirl
comes from here."""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

__all__ = [
    "Paired",
    "mcnemar",
    "mcnemar_p",
    "paired",
    "paired_t",
    "summarise",
    "t_interval",
    "wilson",
]

K = TypeVar("K")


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


def mcnemar(a: Mapping[K, int | bool], b: Mapping[K, int | bool]) -> dict[str, int | float]:
    """The exact McNemar test of two methods' outcomes (``a[key]``, ``b[key]``: success) on
    the keys both have: ``n`` pairs, ``b`` won by a alone, ``c`` by b alone, and ``p``."""
    common = [k for k in a if k in b]
    only_a = sum(1 for k in common if a[k] and not b[k])
    only_b = sum(1 for k in common if b[k] and not a[k])
    return {"n": len(common), "b": only_a, "c": only_b, "p": mcnemar_p(only_a, only_b)}


def t_interval(x: npt.ArrayLike, confidence: float = 0.95) -> tuple[float, float, float]:
    """The mean of ``x`` (NaNs left out) and its t interval (Student's t with n - 1 degrees of
    freedom); NaN bounds for fewer than two values, all NaN for none."""
    from scipy import stats

    a = np.asarray(x, dtype=np.float64)
    a = a[~np.isnan(a)]
    if not len(a):
        return math.nan, math.nan, math.nan
    m = float(a.mean())
    if len(a) < 2:
        return m, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + confidence / 2, len(a) - 1) * a.std(ddof=1) / math.sqrt(len(a)))
    return m, m - half, m + half


def paired_t(x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[float, float]:
    """The paired two-sided t-test of ``x`` against ``y`` (pairs in order): ``(t, p)``."""
    from scipy import stats

    res = stats.ttest_rel(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    return float(res.statistic), float(res.pvalue)


@dataclass(frozen=True)
class Paired:
    """A paired comparison of a against b (:func:`paired`)."""

    n: int  # pairs
    mean_diff: float  # mean of a - b
    t: float
    p_t: float  # paired t-test
    p_wilcoxon: float  # Wilcoxon signed-rank test
    worse: int  # pairs where a < b
    ties: int
    better: int  # pairs where a > b


def paired(a: Mapping[Any, float], b: Mapping[Any, float]) -> Paired:
    """Paired comparison of ``a`` against ``b`` on the keys both have (NaNs left out): mean
    of a - b (keys in sorted order), paired t-test, Wilcoxon signed-rank test, and how often a is worse, tied or
    better (by more than 1e-12). With no difference at all both p are 1; with fewer than two
    pairs, or a constant non-zero difference, the t-test's are NaN."""
    from scipy import stats

    common = sorted(k for k in a if k in b and not (math.isnan(a[k]) or math.isnan(b[k])))
    x = np.array([a[k] for k in common], dtype=np.float64)
    y = np.array([b[k] for k in common], dtype=np.float64)
    d = x - y
    n = len(d)
    worse, better = int((d < -1e-12).sum()), int((d > 1e-12).sum())
    ties = n - worse - better
    t = p_t = p_w = math.nan
    if n >= 2:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if d.std() > 0:
                t, p_t = paired_t(x, y)
            elif (d == 0).all():
                t, p_t = 0.0, 1.0
            if (np.abs(d) > 1e-12).any():
                try:
                    p_w = float(stats.wilcoxon(x, y).pvalue)
                except ValueError:
                    p_w = math.nan
            else:
                p_w = 1.0
    return Paired(n, float(d.mean()) if n else math.nan, t, p_t, p_w, worse, ties, better)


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
