"""The learning curves of ``training.csv`` (``mirl rl curve``): the success of the episodes
played from S (the benchmark's start) and, optionally, of all training episodes, over env
steps, with the curriculum's farthest start below, and labelled reference lines."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

from mirl_learn.bridges.rl.train import TRAINING_CSV
from mirl_learn.errors import UsageError

__all__ = ["draw_training_curves", "read_training_curve"]


def read_training_curve(source: str | Path) -> tuple[str, list[dict[str, str]]]:
    """The curve's name and rows of a train-rl directory (its training.csv) or a training
    CSV file; a closing row of a few episodes only is left out."""
    path = Path(source) / TRAINING_CSV if Path(source).is_dir() else Path(source)
    if not path.is_file():
        raise UsageError(f"{source}: no {TRAINING_CSV} there")
    with path.open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if len(rows) > 1 and int(rows[-1]["steps"]) - int(rows[-2]["steps"]) < 0.5 * (
        int(rows[-2]["steps"]) - int(rows[0]["steps"])
    ) / max(len(rows) - 2, 1):
        rows = rows[:-1]  # the closing row of a few episodes only
    return (Path(source).name if Path(source).is_dir() else path.stem), rows


def draw_training_curves(
    sources: Sequence[str | Path],
    outs: Sequence[str | Path],
    *,
    lines: Sequence[tuple[str, float]] = (),
    all_starts: bool = False,
) -> list[Path]:
    """Draw the curves of ``sources`` with the reference ``lines`` (label, value) into every
    image file of ``outs`` (.png, .svg, ...); the files written."""
    curves = [read_training_curve(s) for s in sources]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_d) = plt.subplots(2, 1, figsize=(8, 6), sharex=True, height_ratios=[3, 1])
    for name, rows in curves:
        steps = [int(r["steps"]) / 1e6 for r in rows]
        (line,) = ax.plot(steps, [float(r["from_s_success"]) for r in rows], label=f"{name}: from S")
        if all_starts:
            ax.plot(steps, [float(r["success"]) for r in rows], ls=":", color=line.get_color(), label="all starts")
        ax_d.plot(steps, [int(r["d_max"]) for r in rows], color=line.get_color())
    for k, (label, value) in enumerate(lines):
        # after the curves' colours, so that no two lines share one (up to ten in all)
        ax.axhline(value, color=f"C{(len(curves) + k) % 10}", ls=("--", "-.", ":")[k % 3], lw=1)
        ax.annotate(
            label, (0, value), xycoords=("axes fraction", "data"), xytext=(3, 2), textcoords="offset points", fontsize=7
        )
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("training success (sampled actions)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax_d.set_ylabel("d_max")
    ax_d.set_xlabel("env steps (millions)")
    fig.tight_layout()
    written = []
    for out in outs:
        fig.savefig(out, dpi=120)
        written.append(Path(out))
    plt.close(fig)
    return written
