"""The paper's figures and a summary table from a sweep's results (``mirl plot DIR``).

* Fig. 6: learned behaviour accuracy against observability, mIRL* and mIRL*+Interaction,
  mean and one standard deviation;
* Fig. 7a: success rate against learned behaviour accuracy (binned);
* Fig. 7b / 7c: success rate against observability / observation time for the four
  methods, with 95% Wilson intervals (7c draws one line per episode limit when a sweep
  varies ``max_steps``);
* ``summary.md``: success rates with intervals per map, method and observability, and per
  observation time and episode limit (with timeouts), each beside the bound's rate over the
  same episodes (the share that admits an undetected route: what ``clairvoyant`` reaches),
  and the paired t-test of accuracy (mIRL*+Interaction against mIRL* on the same episodes) per map.

Each figure is written as PNG and SVG into the results directory, atomically.
"""

from __future__ import annotations

import hashlib
import re
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mirl_env.files import atomic_open
from mirl_learn.errors import MissingDependencyError, UsageError
from mirl_learn.experiments.results import read_results
from mirl_learn.statistics import paired_t, wilson

__all__ = ["draw_figures", "paired_accuracy_test", "wilson"]

METHODS = ["known-policy", "mirl-interaction", "mirl", "maxent", "random", "clairvoyant", "mirl-em"]
LEARNERS = ("mirl-em", "mirl-interaction", "mirl", "maxent")
LABELS = {
    "known-policy": "KnownPolicy",
    "mirl-em": "mIRL-EM",
    "mirl-interaction": "mIRL*+Interaction",
    "mirl": "mIRL*",
    "maxent": "MaxEnt",
    "random": "Random",
    "clairvoyant": "Clairvoyant",
}


def _f(value: str) -> float | None:
    return None if value in ("", None) else float(value)


def _ok(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    return [r for r in rows if not r.get("error")]


def paired_accuracy_test(rows: Sequence[dict[str, str]], config: str) -> dict[str, Any] | None:
    """Paired, two-tailed t-test of joint accuracy, mIRL*+Interaction against mIRL*, on the
    same episodes (same config, observability, observation time and run)."""
    acc: dict[str, dict[tuple[str, str, str], float]] = {"mirl": {}, "mirl-interaction": {}}
    for r in rows:
        if r["config"] == config and r["method"] in acc and _f(r["lba_joint"]) is not None:
            acc[r["method"]][(r["observability"], r["observe_steps"], r["run"])] = float(r["lba_joint"])
    keys = sorted(set(acc["mirl"]) & set(acc["mirl-interaction"]))
    if len(keys) < 2:
        return None
    a = np.array([acc["mirl-interaction"][k] for k in keys])
    b = np.array([acc["mirl"][k] for k in keys])
    t, p = paired_t(a, b)
    return {
        "n": len(keys),
        "mean_interaction": float(a.mean()),
        "mean_mirl": float(b.mean()),
        "t": t,
        "p": p,
    }


_PLAIN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,199}")


def file_stem(name: str) -> str:
    """``name`` (e.g. ``fig6-accuracy-{config}``, the config as the table gives it) as a file
    name that stays inside the results directory: unchanged when it is a plain name (letters,
    digits, ``.``, ``_``, ``-``; no ``..``), else with every other run of characters (a path
    separator above all) as ``_`` and a hash of the whole name added, so two names stay two files."""
    if _PLAIN_NAME.fullmatch(name) and ".." not in name:
        return name
    plain = re.sub(r"[^A-Za-z0-9._-]+", "_", name).replace("..", "_").strip("._-")[:120] or "figure"
    return f"{plain}-{hashlib.sha256(name.encode()).hexdigest()[:8]}"


def _save(fig: Any, directory: Path, name: str) -> list[Path]:
    out = []
    for ext in ("png", "svg"):
        path = directory / f"{file_stem(name)}.{ext}"
        if path.parent != directory:  # pragma: no cover - file_stem has no separators
            raise RuntimeError(f"figure {name!r} would be written outside {directory}")
        with atomic_open(path) as fh:
            fig.savefig(fh, format=ext, dpi=120, bbox_inches="tight")
        out.append(path)
    return out


def _limit_order(limit: str) -> tuple[int, str]:
    """Sort key of a ``max_steps`` cell: numerically, the empty cell first."""
    return len(limit), limit


def _limits(rows: list[dict[str, str]]) -> list[str]:
    """The distinct episode limits in ``rows`` (tables from before the column: one, "")."""
    return sorted({r.get("max_steps", "") for r in rows}, key=_limit_order)


def _rate_plot(ax: Any, rows: list[dict[str, str]], factor: str, xlabel: str) -> None:
    limits: list[str | None] = list(_limits(rows)) if factor == "observe_steps" else [None]
    styles = ["-", "--", ":", "-."]
    xs_all = [v for r in rows if (v := _f(r[factor])) is not None]
    span = (max(xs_all) - min(xs_all)) if xs_all else 0.0
    series = [(m, lim) for m in METHODS for lim in limits]
    for k, (method, limit) in enumerate(series):
        groups: dict[float, list[int]] = defaultdict(list)
        for r in rows:
            if r["method"] == method and _f(r[factor]) is not None and limit in (None, r.get("max_steps", "")):
                groups[float(r[factor])].append(int(r["success"]))
        if not groups:
            continue
        xs = sorted(groups)
        ps = [float(np.mean(groups[x])) for x in xs]
        ci = [wilson(sum(groups[x]), len(groups[x])) for x in xs]
        lo = [p - c[0] for p, c in zip(ps, ci, strict=True)]
        hi = [c[1] - p for p, c in zip(ps, ci, strict=True)]
        shift = 0.012 * span * (k - (len(series) - 1) / 2)  # side by side, so the intervals stay readable
        ax.errorbar(
            [x + shift for x in xs],
            ps,
            yerr=[lo, hi],
            marker="o",
            capsize=3,
            label=LABELS[method] if len(limits) == 1 else f"{LABELS[method]}, limit {limit}",
            color=f"C{METHODS.index(method)}",
            linestyle=styles[limits.index(limit) % len(styles)],
        )
    ax.set_xlabel(xlabel)
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1)
    if len(limits) > 1:
        ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    else:
        ax.legend(fontsize=8)


def draw_figures(directory: str | Path) -> dict[str, Any]:
    """Draw every figure and the summary for ``DIR/results.csv``; returns what was written."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise MissingDependencyError('mirl plot needs matplotlib: pip install "mirl[plot]"') from None
    directory = Path(directory)
    rows = _ok(read_results(directory))
    if not rows:
        raise UsageError(f"{directory} has no successful trials to plot")
    written: list[Path] = []
    configs = sorted({r["config"] for r in rows})
    for config in configs:
        sub = [r for r in rows if r["config"] == config]
        # Fig. 6
        fig, ax = plt.subplots(figsize=(5, 3.5))
        for method in LEARNERS:
            groups: dict[float, list[float]] = defaultdict(list)
            for r in sub:
                if r["method"] == method and _f(r["lba_joint"]) is not None and _f(r["observability"]) is not None:
                    groups[float(r["observability"])].append(float(r["lba_joint"]))
            if groups:
                xs = sorted(groups)
                ax.errorbar(
                    xs,
                    [np.mean(groups[x]) for x in xs],
                    yerr=[np.std(groups[x]) for x in xs],
                    marker="o",
                    capsize=3,
                    label=LABELS[method],
                )
        ax.set_xlabel("degree of observability")
        ax.set_ylabel("learned behaviour accuracy")
        ax.set_title(f"Fig. 6 ({config})")
        ax.legend(fontsize=8)
        written += _save(fig, directory, f"fig6-accuracy-{config}")
        plt.close(fig)
        # Fig. 7a
        fig, ax = plt.subplots(figsize=(5, 3.5))
        bins = np.linspace(0, 1, 11)
        for method in LEARNERS:
            pts = [
                (float(r["lba_joint"]), int(r["success"]))
                for r in sub
                if r["method"] == method and _f(r["lba_joint"]) is not None
            ]
            if not pts:
                continue
            acc, suc = np.array(pts).T
            idx = np.clip(np.digitize(acc, bins) - 1, 0, len(bins) - 2)
            xs, ys = [], []
            for b in sorted(set(idx.tolist())):
                xs.append(float((bins[b] + bins[b + 1]) / 2))
                ys.append(float(suc[idx == b].mean()))
            ax.plot(xs, ys, marker="o", label=LABELS[method])
        ax.set_xlabel("learned behaviour accuracy")
        ax.set_ylabel("success rate")
        ax.set_ylim(0, 1)
        ax.set_title(f"Fig. 7a ({config})")
        ax.legend(fontsize=8)
        written += _save(fig, directory, f"fig7a-success-vs-accuracy-{config}")
        plt.close(fig)
        for name, factor, label in (
            ("fig7b-success-vs-observability", "observability", "degree of observability"),
            ("fig7c-success-vs-time", "observe_steps", "observation time (steps)"),
        ):
            fig, ax = plt.subplots(figsize=(5, 3.5))
            _rate_plot(ax, sub, factor, label)
            ax.set_title(f"{name.split('-')[0].replace('fig', 'Fig. ')} ({config})")
            written += _save(fig, directory, f"{name}-{config}")
            plt.close(fig)
    summary = _summary(rows, configs)
    with atomic_open(directory / "summary.md") as fh:
        fh.write(summary.encode())
    written.append(directory / "summary.md")
    return {"files": [str(p) for p in written], "summary": summary}


def _cells(g: list[dict[str, str]], rate: str) -> str:
    """The table cells of one group: trials, success with its interval, the ``rate``
    column's share, mean accuracy (the paper's joint measure), mean policy agreement over the
    patrollers' poses, the share of fits naming the true equilibrium, and the bound's rate with its interval over the group's
    episodes that record it ("-" in tables from before the column)."""
    s = sum(int(r["success"]) for r in g)
    lo, hi = wilson(s, len(g))
    share = sum(int(r[rate]) for r in g) / len(g)
    accs = [float(r["lba_joint"]) for r in g if _f(r["lba_joint"]) is not None]
    acc = f"{np.mean(accs):.3f}" if accs else "-"
    agree = [v for r in g for k, x in r.items() if k.startswith("agreement_") and (v := _f(x)) is not None]
    agreement = f"{np.mean(agree):.3f}" if agree else "-"
    named = [int(v) for r in g if (v := _f(r.get("equilibrium_correct", ""))) is not None]
    identified = f"{np.mean(named):.3f}" if named else "-"
    bounds = [int(b) for r in g if (b := _f(r.get("bound", ""))) is not None]
    bound = "- | -"
    if bounds:
        b_lo, b_hi = wilson(sum(bounds), len(bounds))
        bound = f"{sum(bounds) / len(bounds):.3f} | [{b_lo:.3f}, {b_hi:.3f}]"
    return (
        f"{len(g)} | {s / len(g):.3f} | [{lo:.3f}, {hi:.3f}] | {share:.3f} | {acc} | {agreement} | {identified} "
        f"| {bound} |"
    )


def _summary(rows: list[dict[str, str]], configs: list[str]) -> str:
    lines = ["# Sweep summary", ""]
    for config in configs:
        sub = [r for r in rows if r["config"] == config]
        lines += [
            f"## {config}",
            "",
            "Bound: the share of the same episodes that admit an undetected route from S at t = 0 "
            "(what the clairvoyant reaches).",
            "",
            "| method | observability | trials | success | 95% interval | detected | mean accuracy "
            "| policy agreement | equilibrium named | bound | 95% interval |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        keys = sorted(
            {(r["method"], r["observability"]) for r in sub},
            key=lambda k: (METHODS.index(k[0]) if k[0] in METHODS else 9, k[1]),
        )
        for method, obs in keys:
            g = [r for r in sub if r["method"] == method and r["observability"] == obs]
            lines.append(f"| {LABELS.get(method, method)} | {obs or 'line of sight'} | {_cells(g, 'detected')}")
        lines += [
            "",
            "By observation time (the episode limit counts the observation steps too):",
            "",
            "| method | observation steps | episode limit | trials | success | 95% interval | timed out "
            "| mean accuracy | policy agreement | equilibrium named | bound | 95% interval |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        tkeys = sorted(
            {(r["method"], r["observe_steps"], r.get("max_steps", "")) for r in sub},
            key=lambda k: (METHODS.index(k[0]) if k[0] in METHODS else 9, int(k[1]), _limit_order(k[2])),
        )
        for method, steps, limit in tkeys:
            g = [
                r
                for r in sub
                if r["method"] == method and r["observe_steps"] == steps and r.get("max_steps", "") == limit
            ]
            lines.append(f"| {LABELS.get(method, method)} | {steps} | {limit or '-'} | {_cells(g, 'timed_out')}")
        test = paired_accuracy_test(sub, config)
        lines.append("")
        if test:
            lines.append(
                f"Paired two-tailed t-test of accuracy, mIRL*+Interaction against mIRL* ({test['n']} paired episodes): "
                f"means {test['mean_interaction']:.3f} and {test['mean_mirl']:.3f}, t = {test['t']:.2f}, p = {test['p']:.3g}."
            )
        else:
            lines.append("No paired mIRL* / mIRL*+Interaction episodes for a t-test.")
        lines.append("")
    return "\n".join(lines)
