"""``mirl grid``: the grid of learners on paired observations (a tiny grid; mirl_learn.experiments.grid)."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import mirl_learn.experiments.grid as lg
from mirl_learn.cli import main as mirl_main
from mirl_learn.experiments.grid import fits
from mirl_learn.learners.observations import watch_from_start
from mirl_learn.subject.methods import available_methods

TINY = ["--observability", "0.29", "--steps", "20", "--seeds", "2", "--first-seed", "2000000"]
TINY += ["--dynamics", "given", "--max-evaluations", "8", "--particles", "64", "--quiet"]


def main(argv: list[str]) -> int:
    """``mirl grid ARGV``'s exit code (argparse's usage errors included)."""
    try:
        return mirl_main(["grid", *argv])
    except SystemExit as exc:
        return int(exc.code or 0)


def _rows(path: Path) -> list[dict[str, str]]:
    with (path / "grid.csv").open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def grid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("grid")
    assert main(["run", *TINY, "--methods", "maxent", "mirl", "--out", str(out)]) == 0
    return out


def test_rows_one_per_fit(grid: Path) -> None:
    rows = _rows(grid)
    assert len(rows) == 4  # 2 seeds x 2 methods, given dynamics
    assert [(r["seed"], r["method"]) for r in rows] == [
        ("2000000", "maxent"),
        ("2000000", "mirl"),
        ("2000001", "maxent"),
        ("2000001", "mirl"),
    ]
    for r in rows:
        assert r["config"] == "hallway-v1"
        assert r["dynamics"] == "given"
        assert r["steps"] == "20"
        assert float(r["observability"]) == 0.29
        for key in ("agreement_mean", "agreement_seen_mean", "lba_joint", *(f"pred_{k}" for k in lg.HORIZONS)):
            assert 0.0 <= float(r[key]) <= 1.0, key
        a = [float(r["agreement_patroller_0"]), float(r["agreement_patroller_1"])]
        assert float(r["agreement_mean"]) == pytest.approx(np.mean(a), abs=1e-4)
        assert r["eq_identified"] == ""
        assert r["eq_entropy"] == ""
        assert r["interaction_seen"] in ("True", "False")
        assert r["est_success"] == ""
        assert r["estimate_s"] == ""
        assert float(r["total_s"]) == pytest.approx(float(r["fit_s"]), abs=2e-4)
    meta = json.loads((grid / "grid.json").read_text())
    assert meta["config"] == "hallway-v1"
    assert meta["columns"] == list(rows[0])
    assert meta["runs"][0]["commit"]
    assert meta["runs"][0]["methods"] == ["maxent", "mirl"]


def test_the_future_continues_the_watched_episode() -> None:
    model = lg.true_model("hallway-v1")
    obs = watch_from_start(model, 0.29, 20, 2000000)
    truth = lg.true_future(model, 0.29, 40, 2000000)
    seen = obs.sightings >= 0
    assert seen.any()
    assert (obs.sightings[seen] == truth[:21].T[seen]).all()


def test_rerun_resumes_and_fits_only_what_is_missing(
    grid: Path, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    out = tmp_path / "resume"
    out.mkdir()
    for name in ("grid.csv", "grid.json"):
        (out / name).write_bytes((grid / name).read_bytes())
    before = (out / "grid.csv").read_bytes()
    calls: list[str] = []
    real_fit = fits.fit

    def counting(model: Any, method: str, obs: Any, options: dict[str, Any]) -> Any:
        calls.append(method)
        return real_fit(model, method, obs, options)

    monkeypatch.setattr(fits, "fit", counting)
    assert main(["run", *TINY, "--methods", "maxent", "mirl", "--out", str(out)]) == 0
    assert calls == []
    assert (out / "grid.csv").read_bytes() == before
    assert main(["run", *TINY, "--methods", "maxent", "mirl", "known-policy", "--out", str(out)]) == 0
    assert calls == ["known-policy", "known-policy"]  # a method added later joins the same windows
    rows = _rows(out)
    assert len(rows) == 6
    old = {(r["seed"], r["method"]): r for r in _rows(grid)}
    for r in rows:
        if r["method"] != "known-policy":
            assert r == old[(r["seed"], r["method"])]
        else:
            assert r["agreement_mean"] == "1.0000"
    assert len(json.loads((out / "grid.json").read_text())["runs"]) == 3


def test_jobs_do_not_change_the_rows(grid: Path, tmp_path: Path) -> None:
    assert main(["run", *TINY, "--methods", "maxent", "--jobs", "2", "--out", str(tmp_path)]) == 0
    timing = {"fit_s", "estimate_s", "total_s"}
    strip = [{k: v for k, v in r.items() if k not in timing} for r in _rows(tmp_path)]
    ref = [{k: v for k, v in r.items() if k not in timing} for r in _rows(grid) if r["method"] == "maxent"]
    assert strip == ref


def test_summary_has_the_tables_and_paired_tests(
    grid: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    md = tmp_path / "summary.md"
    assert main(["summary", str(grid), "--markdown", str(md)]) == 0
    text = capsys.readouterr().out
    assert text.strip() == md.read_text().strip()
    assert "## observability 0.29, 20 steps observed (2 windows)" in text
    assert "| maxent | given | 2 |" in text
    assert "| mirl | given | 2 |" in text
    assert "| mirl vs its start maxent | agreement_mean | given | 2 |" in text
    assert "No fitted method below its own start (maxent) on average, in agreement:" in text
    assert "mirl-em is not in the table" in text


def test_summary_of_the_aims_with_mirl_em(grid: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The mirl-em comparisons, on a table whose mirl rows stand in for both (a tie: not met)."""
    rows = _rows(grid)
    extra = [{**r, "method": m} for r in rows if r["method"] == "mirl" for m in ("mirl-interaction", "mirl-em")]
    with (tmp_path / "grid.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows + extra)
    assert main(["summary", str(tmp_path / "grid.csv")]) == 0
    text = capsys.readouterr().out
    assert "| mirl-em vs mirl-interaction | agreement_mean | given | 2 | +0.0000 |" in text
    assert "| mirl-em vs mirl-interaction | pred_10 | given | 2 |" in text
    assert "NOT met: observability 0.29, 20 steps, given, agreement_mean" in text
    assert "fits in at most 1 s" in text


def test_options_reach_the_fits(tmp_path: Path) -> None:
    """``--option`` values are read as JSON where they parse, recorded in grid.json, and
    change the fits (mirl with no screen is another search than the default's)."""
    assert lg.parse_options(["mirl-em:noise=em", "mirl:samples=4", "mirl:seed=2"], ["mirl", "mirl-em"]) == {
        "mirl-em": {"noise": "em"},
        "mirl": {"samples": 4, "seed": 2},
    }
    out = tmp_path / "g"
    assert main(["run", *TINY, "--methods", "mirl", "--option", "mirl:search=paper", "--out", str(out)]) == 0
    meta = json.loads((out / "grid.json").read_text())
    assert "mirl:search=paper" in json.dumps(meta)
    default = tmp_path / "d"
    assert main(["run", *TINY, "--methods", "mirl", "--out", str(default)]) == 0
    a, b = _rows(out), _rows(default)
    assert [r["evaluations"] for r in a] != [r["evaluations"] for r in b]


def test_default_methods_drop_the_unregistered() -> None:
    chosen, notes = lg.choose_methods(None)
    known = available_methods()
    assert chosen == [m for m in lg.DEFAULT_METHODS if m in known]
    assert len(notes) == sum(m not in known for m in lg.DEFAULT_METHODS)


def test_another_config_is_refused(grid: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    meta = json.loads((grid / "grid.json").read_text())
    (tmp_path / "grid.json").write_text(json.dumps({**meta, "config": "office-v1"}))
    assert main(["run", *TINY, "--methods", "maxent", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "holds a grid of config 'office-v1'" in err
    assert not (tmp_path / "grid.csv").exists()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "--observability", "1.5", "--out", "X"], "observability must be in [0, 1]"),
        (["run", "--observability", "-0.1", "--out", "X"], "observability must be in [0, 1]"),
        (["run", "--steps", "0", "--out", "X"], "expected a whole number >= 1, got 0"),
        (["run", "--steps", "many", "--out", "X"], "expected a whole number >= 1, got 'many'"),
        (["run", "--seeds", "0", "--out", "X"], "expected a whole number >= 1, got 0"),
        (["run", "--jobs", "0", "--out", "X"], "expected a whole number >= 1, got 0"),
        (["run", "--first-seed", "-1", "--out", "X"], "expected a whole number >= 0, got -1"),
        (["run", "--dynamics", "learned", "--out", "X"], "invalid choice: 'learned'"),
        (["run", "--methods", "maxent"], "the following arguments are required: --out"),
        (["compare", "A"], "the following arguments are required: after"),
        (["run", "--methods", "no-such-learner", "--out", "X"], "unknown method(s) 'no-such-learner'"),
        (["run", "--methods", "random", "--out", "X"], "learns no model"),
        (["run", "--config", "no-such-config", "--methods", "maxent", "--out", "X"], "config 'no-such-config'"),
        (["run", "--methods", "maxent", "--option", "maxent", "--out", "X"], "expected METHOD:KEY=VALUE"),
        (["run", "--methods", "maxent", "--option", "mirl:samples=3", "--out", "X"], "not one the grid fits"),
        (["run", "--methods", "mirl-em", "--option", "mirl-em:noise=learned", "--out", "X"], "noise must be one of"),
        (["run", "--methods", "mirl", "--option", "mirl:init=zero", "--out", "X"], "has no options ['init']"),
        (["summary", "MISSING"], "no grid table"),
        (["summary", "BAD"], "is not a learner grid table"),
    ],
)
def test_bad_arguments_exit_with_one_line(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "BAD").write_text("a,b\n1,2\n")
    argv = [str(tmp_path / a) if a in ("X", "MISSING", "BAD") else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"mirl grid {argv[0]}: error: ")
    assert message in err[-1]
    assert not any("Traceback" in line for line in err)
    assert not (tmp_path / "X").exists()


def test_compare_pairs_two_grids_of_the_same_windows(
    grid: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A method fitted into two grids of the same windows: one row per cell and method, with
    both means and the paired p; methods the grids do not share are an error."""
    other = tmp_path / "again"
    assert main(["run", *TINY, "--methods", "mirl", "--out", str(other)]) == 0
    rows = _rows(other)
    # rewrite the second grid's agreement so that the expected means are known
    for r in rows:
        r["agreement_mean"] = "0.5000"
    with (other / "grid.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    before = np.mean([float(r["agreement_mean"]) for r in _rows(grid) if r["method"] == "mirl"])
    md = tmp_path / "compare.md"
    assert main(["compare", str(grid), str(other), "--methods", "mirl", "--markdown", str(md)]) == 0
    text = capsys.readouterr().out
    assert text.strip() == md.read_text().strip()
    (line,) = [x for x in text.splitlines() if x.startswith("| 0.29 | 20 | given | mirl |")]
    assert f"| 2 | {before:.3f} -> 0.500 (" in line
    assert main(["compare", str(grid), str(other), "--methods", "mirl-em"]) == 2
    assert "share no cell" in capsys.readouterr().err
