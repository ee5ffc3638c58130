"""Figures and the summary table from a small fixture results table."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from PIL import Image

from mirl_learn.experiments.plots import draw_figures, paired_accuracy_test, wilson
from mirl_learn.experiments.sweep import result_columns

COLUMNS = result_columns(["patroller_0", "patroller_1"])


def _fixture(tmp_path, n_runs=6):
    rng = np.random.default_rng(0)
    rows = []
    for obs in (0.3, 1.0):
        for run in range(n_runs):
            for method, acc in (("known-policy", None), ("random", None), ("mirl", 0.7), ("mirl-interaction", 0.9)):
                row = dict.fromkeys(COLUMNS, "")
                success = int(rng.random() < (0.2 if method == "random" else 0.5))
                row |= {
                    "trial_id": f"{method}-{obs}-{run}",
                    "config": "hallway",
                    "method": method,
                    "observability": obs,
                    "observe_steps": 100,
                    "run": run,
                    "seed": run,
                    "outcome": "goal" if success else "detected",
                    "success": success,
                    "detected": 1 - success,
                    "timed_out": 0,
                    "lba_joint": "" if acc is None else acc + 0.01 * rng.standard_normal(),
                }
                rows.append(row)
    with open(tmp_path / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS)
        w.writeheader()
        w.writerows(rows)
    return rows


def test_figures_and_summary_are_written(tmp_path):
    _fixture(tmp_path)
    out = draw_figures(tmp_path)
    for stem in (
        "fig6-accuracy",
        "fig7a-success-vs-accuracy",
        "fig7b-success-vs-observability",
        "fig7c-success-vs-time",
    ):
        png = tmp_path / f"{stem}-hallway.png"
        svg = tmp_path / f"{stem}-hallway.svg"
        assert png.exists()
        assert svg.read_text().lstrip().startswith("<?xml")
        with Image.open(png) as im:
            assert im.size[0] > 200
            assert im.size[1] > 150
    summary = (tmp_path / "summary.md").read_text()
    assert summary == out["summary"]
    assert "| mIRL*+Interaction | 0.3 | 6 |" in summary
    assert "Paired two-tailed t-test" in summary
    assert not list(tmp_path.glob(".*.tmp"))


def test_paired_t_test_pairs_the_same_episodes(tmp_path):
    rows = _fixture(tmp_path)
    as_text = [{k: str(v) for k, v in r.items()} for r in rows]
    test = paired_accuracy_test(as_text, "hallway")
    assert test is not None
    assert test["n"] == 12
    assert test["mean_interaction"] > test["mean_mirl"]
    assert test["p"] < 1e-6


def test_wilson_interval():
    lo, hi = wilson(5, 10)
    assert lo < 0.5 < hi
    assert lo == pytest.approx(0.2366, abs=1e-3)
    assert wilson(0, 10)[0] == 0.0
    assert wilson(10, 10)[1] == pytest.approx(1.0)


def test_an_empty_table_is_an_error(tmp_path):
    with open(tmp_path / "results.csv", "w") as fh:
        fh.write(",".join(COLUMNS) + "\n")
    with pytest.raises(ValueError, match="no successful trials"):
        draw_figures(tmp_path)


def test_the_summary_splits_observation_time_by_episode_limit(tmp_path):
    rows = _fixture(tmp_path)
    for r in rows:  # the same episodes under a short and a long limit
        r["max_steps"] = 400
        r["timed_out"] = int(r["run"] < 2)
    long = [r | {"trial_id": r["trial_id"] + "-long", "max_steps": 800, "timed_out": 0} for r in rows]
    with open(tmp_path / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, COLUMNS)
        w.writeheader()
        w.writerows(rows + long)
    summary = draw_figures(tmp_path)["summary"]
    timed = 4 / 12  # runs 0 and 1 at each of the two observabilities
    assert "| KnownPolicy | 100 | 400 | 12 |" in summary
    assert "| KnownPolicy | 100 | 800 | 12 |" in summary
    line = next(x for x in summary.splitlines() if x.startswith("| KnownPolicy | 100 | 400 |"))
    assert f"| {timed:.3f} |" in line


def test_a_table_from_before_the_limit_column_still_plots(tmp_path):
    rows = _fixture(tmp_path)
    old = [c for c in COLUMNS if c != "max_steps"]
    with open(tmp_path / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, old, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    summary = draw_figures(tmp_path)["summary"]
    assert "| mIRL*+Interaction | 100 | - | 12 |" in summary
