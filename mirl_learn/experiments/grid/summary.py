"""The learner grid's report (``mirl grid summary``): per cell (observability x steps), for
each method and dynamics, the mean agreement with its 95% t interval, the equilibrium
identification rate (Wilson interval) and mean entropy with and without a seen interaction,
the mean prediction at +1 and +10, and the median fit time; then paired tests (t-test and
Wilcoxon signed-rank, :func:`mirl_learn.statistics.paired`): each fitted method against the
MaxEnt fit it starts from, ``mirl-em`` against ``mirl-interaction``, and ``estimated``
against ``given`` for every method; and last the grid's aims, each with its verdict."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from mirl_learn.experiments.grid.fits import DEFAULT_METHODS, DYNAMICS, HORIZONS, START, Row
from mirl_learn.statistics import Paired, paired, t_interval, wilson

__all__ = ["by_seed", "fmt_p", "fmt_value", "metric", "obs_label", "pred_mean", "summarise_grid"]


def _num(v: str | None) -> float:
    try:
        return float(v) if v not in (None, "") else math.nan
    except ValueError:
        return math.nan


def pred_mean(row: Row) -> float:
    """The mean of a row's predictions over the horizons (NaN if any is missing)."""
    return float(np.mean([_num(row.get(f"pred_{k}")) for k in HORIZONS]))


def metric(row: Row, name: str) -> float:
    """A row's value of column ``name`` (or ``pred_mean``), NaN when empty."""
    return pred_mean(row) if name == "pred_mean" else _num(row.get(name))


def fmt_value(x: float, fmt: str = ".3f") -> str:
    """A number of a report, ``-`` for NaN."""
    return "-" if math.isnan(x) else format(x, fmt)


def fmt_p(x: float) -> str:
    """A p-value of a report (two significant digits), ``-`` for NaN."""
    return "-" if math.isnan(x) else f"{x:.2g}"


def obs_label(f: float) -> str:
    """An observability as the report names it."""
    return f"{f:g}"


Cell = tuple[float, int]
Series = dict[tuple[str, str], list[Row]]  # (method, dynamics) -> rows


def by_seed(rows: list[Row], name: str) -> dict[int, float]:
    """``{seed: metric}`` of ``rows``."""
    return {int(r["seed"]): metric(r, name) for r in rows}


def summarise_grid(rows: list[Row]) -> str:
    """The Markdown report of a grid table (module doc)."""
    cells: dict[Cell, Series] = defaultdict(lambda: defaultdict(list))
    methods: list[str] = []
    for r in rows:
        cells[(float(r["observability"]), int(r["steps"]))][(r["method"], r["dynamics"])].append(r)
        if r["method"] not in methods:
            methods.append(r["method"])
    rank = {m: i for i, m in enumerate([*DEFAULT_METHODS, *sorted(set(methods) - set(DEFAULT_METHODS))])}
    configs = sorted({r["config"] for r in rows})
    lines = [f"# Learner grid: {', '.join(configs) or '(no rows)'}", ""]
    lines.append(
        f"{len(rows)} fits. Agreement: share of all poses where the learned policy picks the true action "
        "(mean over the patrollers; 95% t interval). Equilibrium identified: the most weighted candidate is the "
        "true profile (95% Wilson interval), with and without an interaction seen in the window; entropy in nats. "
        "Prediction: probability on the patrollers' true cells k steps after the window. Fit time: median of "
        "`total_s` (the noise estimate included for `estimated`)."
    )
    lines.append("")
    aims: dict[str, list[str]] = {"start agreement_mean": [], "start pred_mean": [], "em": [], "time": []}
    em_present = "mirl-em" in methods
    for cell in sorted(cells):
        f, steps = cell
        series = cells[cell]
        keys = sorted(series, key=lambda k: (rank.get(k[0], 99), DYNAMICS.index(k[1]) if k[1] in DYNAMICS else 9))
        seeds = {int(r["seed"]) for rs in series.values() for r in rs}
        lines += [f"## observability {obs_label(f)}, {steps} steps observed ({len(seeds)} windows)", ""]
        lines.append(
            "| method | dynamics | fits | agreement [95%] | agreement on Obs(S) | eq. identified, seen "
            "| entropy, seen | eq. identified, unseen | entropy, unseen | pred +1 | pred +10 | median fit s |"
        )
        lines.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for key in keys:
            rs = series[key]
            m, lo, hi = t_interval([metric(r, "agreement_mean") for r in rs])
            seen_m = t_interval([metric(r, "agreement_seen_mean") for r in rs])[0]
            eq_cols = []
            for flag in ("True", "False"):
                sub = [r for r in rs if r["interaction_seen"] == flag and r["eq_identified"] != ""]
                if not sub:
                    eq_cols += ["-", "-"]
                    continue
                k = sum(r["eq_identified"] == "True" for r in sub)
                wl, wh = wilson(k, len(sub))
                eq_cols.append(f"{k}/{len(sub)} = {k / len(sub):.2f} [{wl:.2f}, {wh:.2f}]")
                eq_cols.append(fmt_value(float(np.nanmean([metric(r, "eq_entropy") for r in sub])), ".2f"))
            p1 = t_interval([metric(r, "pred_1") for r in rs])[0]
            p10 = t_interval([metric(r, "pred_10") for r in rs])[0]
            times = [metric(r, "total_s") for r in rs]
            med = float(np.nanmedian(times)) if times else math.nan
            lines.append(
                f"| {key[0]} | {key[1]} | {len(rs)} | {fmt_value(m)} [{fmt_value(lo)}, {fmt_value(hi)}] | {fmt_value(seen_m)} | "
                f"{eq_cols[0]} | {eq_cols[1]} | {eq_cols[2]} | {eq_cols[3]} | {fmt_value(p1)} | {fmt_value(p10)} | {fmt_value(med, '.2f')} |"
            )
        lines.append("")
        tests: list[tuple[str, str, str, Paired]] = []  # (comparison, metric, dynamics, result)
        dyns = [d for d in DYNAMICS if any(k[1] == d for k in keys)]
        for d in dyns:
            if (START, d) not in series:
                continue
            for method in [k[0] for k in keys if k[1] == d and k[0] != START]:
                for name in ("agreement_mean", "pred_mean"):
                    res = paired(by_seed(series[(method, d)], name), by_seed(series[(START, d)], name))
                    tests.append((f"{method} vs its start {START}", name, d, res))
                    if method != "known-policy" and res.mean_diff < 0:
                        aims[f"start {name}"].append(
                            f"{method} ({d}) at observability {obs_label(f)}, {steps} steps: "
                            f"{res.mean_diff:+.4f} against {START} (paired t p = {fmt_p(res.p_t)}, n = {res.n})"
                        )
        for d in dyns:
            if ("mirl-em", d) in series and ("mirl-interaction", d) in series:
                for name in ("agreement_mean", "pred_1", "pred_10", "pred_mean"):
                    res = paired(by_seed(series[("mirl-em", d)], name), by_seed(series[("mirl-interaction", d)], name))
                    tests.append(("mirl-em vs mirl-interaction", name, d, res))
                    if f <= 0.29 + 1e-9 and name in ("agreement_mean", "pred_mean"):
                        ok = res.mean_diff > 0 and res.p_t < 0.01
                        aims["em"].append(
                            f"{'met' if ok else 'NOT met'}: observability {obs_label(f)}, {steps} steps, {d}, "
                            f"{name}: {res.mean_diff:+.4f} (paired t p = {fmt_p(res.p_t)}, Wilcoxon p = {fmt_p(res.p_wilcoxon)}, n = {res.n})"
                        )
        for method in [k[0] for k in keys if k[1] == "given"]:
            if (method, "estimated") in series:
                for name in ("agreement_mean", "pred_10"):
                    res = paired(by_seed(series[(method, "estimated")], name), by_seed(series[(method, "given")], name))
                    tests.append((f"{method}: estimated vs given", name, "", res))
        for d in dyns:
            if ("mirl-em", d) in series:
                fits = np.array([metric(r, "fit_s") for r in series[("mirl-em", d)]])
                aims["time"].append(
                    f"observability {obs_label(f)}, {steps} steps, {d}: median {np.nanmedian(fits):.3f} s, "
                    f"95th percentile {np.nanpercentile(fits, 95):.3f} s, max {np.nanmax(fits):.3f} s, "
                    f"{int((fits <= 1.0).sum())}/{len(fits)} fits in at most 1 s"
                )
        if tests:
            lines.append(
                "Paired tests (first minus second, per seed; t: paired t-test; W: Wilcoxon signed-rank; "
                "worse/ties/better: sign counts of the first against the second):"
            )
            lines.append("")
            lines.append(
                "| comparison | metric | dynamics | pairs | mean diff | t | p (t) | p (W) | worse/ties/better |"
            )
            lines.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
            for comp, name, d, res in tests:
                lines.append(
                    f"| {comp} | {name} | {d or '-'} | {res.n} | {fmt_value(res.mean_diff, '+.4f')} | {fmt_value(res.t, '.2f')} | "
                    f"{fmt_p(res.p_t)} | {fmt_p(res.p_wilcoxon)} | {res.worse}/{res.ties}/{res.better} |"
                )
            lines.append("")
    lines += ["## Aims", ""]
    start_fitted = any(m != START for m in methods) and START in methods
    for name, label in (("agreement_mean", "agreement"), ("pred_mean", "prediction (pred_mean)")):
        failures = aims[f"start {name}"]
        head = f"* No fitted method below its own start ({START}) on average, in {label}:"
        if not start_fitted:
            lines.append(f"{head} not measured ({START} or a fitted method is missing).")
        elif failures:
            lines.append(f"{head} NOT met in {len(failures)} cell(s):")
            lines += [f"  * {a}" for a in failures]
        else:
            lines.append(f"{head} met in every cell.")
    if not em_present:
        lines.append(
            "* mirl-em above mirl-interaction at observability <= 0.29 (paired, p < 0.01): mirl-em is not in the table."
        )
        lines.append("* A mirl-em fit in at most 1 s: mirl-em is not in the table.")
    else:
        lines.append(
            "* mirl-em above mirl-interaction at observability <= 0.29 (paired t, p < 0.01) in agreement and in "
            "prediction (pred_mean: the mean over +1, +5, +10, +20):"
        )
        lines += [f"  * {a}" for a in aims["em"]] or ["  * no cell at observability <= 0.29 with both methods"]
        lines.append("* A mirl-em fit in at most 1 s (`fit_s`, the noise estimate apart):")
        lines += [f"  * {a}" for a in aims["time"]]
    lines.append("")
    return "\n".join(lines)
