"""``mirl compare``, ``mirl grid`` and ``mirl rl``: their argument errors, the paired table's
numbers on committed results, and the RL tools' lazy imports (the grid's runs are in
tests/test_grid.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from mirl_learn.cli import main

ROOT = Path(__file__).resolve().parents[1]
EM = ROOT / "docs/results/v2-hallway-em-low"
HYBRID = ROOT / "docs/results/v2-hallway-rl-hybrid-low"

#: What scripts/paired_table.py printed for EM HYBRID:hybrid --pair "rl (hybrid)" mirl-em (the
#: command it became must print the same).
PAIRED_TABLE = """\
## hallway-v2, observability 0.14, 50 steps observed, limit 400

| method | episodes | success | 95% interval |
| --- | --- | --- | --- |
| mirl-em | 200 | 0.905 | [0.856, 0.938] |
| rl (hybrid) | 200 | 0.915 | [0.868, 0.946] |
| bound | 200 | 1.000 | [0.981, 1.000] |

| first | second | paired episodes | only first | only second | McNemar p |
| --- | --- | --- | --- | --- | --- |
| bound | mirl-em | 200 | 19 | 0 | 3.8e-06 |
| bound | rl (hybrid) | 200 | 17 | 0 | 1.5e-05 |
| rl (hybrid) | mirl-em | 200 | 16 | 14 | 0.86 |

Policy agreement over poses (mean over the patrollers), and paired t-tests:

| method | mean agreement |
| --- | --- |
| mirl-em | 0.894 |
| rl (hybrid) | 0.894 |

| first | second | paired fits | t | p |
| --- | --- | --- | --- | --- |
| mirl-em | rl (hybrid) | 200 | 0.16 | 0.87 |

"""


def test_compare_prints_the_paired_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compare", str(EM), f"{HYBRID}:hybrid", "--pair", "rl (hybrid)", "mirl-em"]) == 0
    assert capsys.readouterr().out == PAIRED_TABLE


def test_compare_json_holds_the_table_and_the_tests(capsys: pytest.CaptureFixture[str]) -> None:
    """--json: the same numbers, unrounded; each rate's interval is the Wilson interval of
    mirl_learn.statistics, and each test's p the exact McNemar p of its counts."""
    from mirl_learn.statistics import mcnemar_p, wilson

    assert main(["compare", str(EM), f"{HYBRID}:hybrid", "--json"]) == 0
    (point,) = json.loads(capsys.readouterr().out)
    assert point["point"] == ["hallway-v2", "0.14", "50", "400"]
    assert point["rates"]["mirl-em"] == {"n": 200, "success": 0.905, "ci95": list(wilson(181, 200))}
    assert point["rates"]["rl (hybrid)"]["success"] == 0.915
    assert [(t["first"], t["second"], t["b"], t["c"]) for t in point["tests"]] == [
        ("bound", "mirl-em", 19, 0),
        ("bound", "rl (hybrid)", 17, 0),
    ]
    assert all(t["p"] == mcnemar_p(t["b"], t["c"]) for t in point["tests"])


def _usage_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """The last stderr line of ``mirl ARGV``, which must exit 2 without a traceback."""
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's usage errors
        code = int(exc.code or 0)
    assert code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err.strip().splitlines()[-1]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["compare"], "mirl compare: error: the following arguments are required: DIR[:LABEL]"),
        (["compare", "MISSING"], "mirl compare: error: MISSING: no such results directory"),
        (["compare", str(EM), "--pair", "mirl-em"], "mirl compare: error: argument --pair: expected 2 arguments"),
        (["compare", "BAD"], "mirl compare: error: "),
        (["grid"], "mirl grid: error: the following arguments are required: TASK"),
        (["grid", "summary"], "mirl grid summary: error: the following arguments are required: table"),
        (["grid", "run", "--out", "X", "--particles", "0"], "mirl grid run: error: argument --particles: expected"),
        (["grid", "run", "--out", "X", "--observability", "x"], "argument --observability: expected a number in"),
        (["rl"], "mirl rl: error: the following arguments are required: TOOL"),
        (["rl", "compare", "--out", "X", "--seeds", "0"], "mirl rl compare: error: argument --seeds: expected a"),
        (["rl", "compare", "--out", "X", "--observability", "2"], "observability must be in [0, 1], got 2.0"),
        (["rl", "evaluate", "D", "--env-kwargs", "[1]"], "mirl rl evaluate: error: argument --env-kwargs: expected"),
        (["rl", "paired", "D", "--baselines", "walk"], "mirl rl paired: error: argument --baselines: invalid choice"),
        (["rl", "paired", "D", "--episodes", "-1"], "argument --episodes: expected a whole number >= 1, got -1"),
        (["rl", "curve", "D"], "mirl rl curve: error: the following arguments are required: --out"),
        (["rl", "curve", "MISSING", "--out", "X.png"], "mirl rl curve: error: MISSING: no training.csv there"),
        (["rl", "demos", "--out", "X", "--gamma", "1.5"], "argument --gamma: expected a number in [0, 1], got 1.5"),
        (["rl", "demos", "--out", "X", "--watch-depth", "3"], "mirl rl demos: error: --watch-fit-at, --watch-horizon"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(
    argv: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "BAD").mkdir()
    (tmp_path / "BAD" / "results.csv").write_text("not,a,results,table\n1,2,3,4\n")
    argv = [str(tmp_path / a) if a in ("X", "X.png", "MISSING", "BAD", "D") else a for a in argv]
    line = _usage_error(argv, capsys)
    assert message.replace("MISSING", str(tmp_path / "MISSING")) in line
    assert not (tmp_path / "X").exists()


def test_the_parser_imports_neither_torch_nor_stable_baselines3() -> None:
    """``mirl --help`` and the help of every new command run without the RL libraries."""
    code = (
        "import sys\n"
        "from mirl_learn.cli import main\n"
        "for argv in (['--help'], ['rl', 'paired', '--help'], ['grid', 'run', '--help'], ['compare', '--help']):\n"
        "    try:\n"
        "        main(argv)\n"
        "    except SystemExit:\n"
        "        pass\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'stable_baselines3', 'sb3_contrib'))\n"
        "print(heavy)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip().splitlines()[-1] == "[]"
    assert "mirl rl paired" in done.stdout


#: What ``mirl --help`` must not load: the learners, the subject's methods, the worlds'
#: compiler, the config schema, the plots, the RL and Ray stacks, and scipy (numpy comes
#: with gymnasium, which registering the ids needs).
HEAVY_AT_START = (
    "mirl_learn.learners",
    "mirl_learn.subject.methods",
    "mirl_learn.subject.policy",
    "mirl_learn.experiments.grid.run",
    "mirl_learn.experiments.sweep",
    "mirl_learn.bridges.rl.wrappers",
    "mirl_env.world",
    "mirl_env.envs",
    "pydantic",
    "scipy",
    "matplotlib",
    "PIL",
    "torch",
    "stable_baselines3",
    "ray",
)


def test_mirl_help_starts_without_the_worlds_the_learners_or_scipy() -> None:
    """``mirl --help`` (every command's parser built) imports what registering the ids needs
    and the option types, nothing of what the commands do: it starts in about the time of
    ``import gymnasium`` (``scripts/bench_trial.py --startup`` measures both)."""
    code = (
        "import sys\n"
        "from mirl_learn.cli import main\n"
        "try:\n"
        "    main(['--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        f"heavy = sorted(m for m in sys.modules if m.startswith({HEAVY_AT_START!r}))\n"
        "print(heavy)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip().splitlines()[-1] == "[]"
    assert "penetrate" in done.stdout


def test_the_lazy_choices_still_check_and_list_the_methods(capsys) -> None:
    """``--method`` reads the registry only when parsing or showing help: an unknown name is
    still a usage error naming the known ones, and ``penetrate --help`` still lists them."""
    from mirl_learn.cli import main

    with pytest.raises(SystemExit) as err:
        main(["penetrate", "--method", "nope"])
    assert err.value.code == 2
    assert "invalid choice: 'nope'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["penetrate", "--help"])
    out = capsys.readouterr().out
    assert "mirl-interaction" in out
    assert "known-policy" in out


@pytest.mark.parametrize(
    ("kind", "text", "value"),
    [
        ("observability", "0.14", 0.14),
        ("probability", "1", 1.0),
        ("positive_fraction", "1.0", 1.0),
        ("nonneg_int", "0", 0),
        ("positive_int", "7", 7),
        ("workers", "256", 256),
        ("finite_nonneg", "0", 0.0),
        ("finite_positive", "3e-4", 3e-4),
        ("observation_setting", "0.14:50", (0.14, 50)),
        ("json_object", '{"ent_coef": 0.01}', {"ent_coef": 0.01}),
    ],
)
def test_argument_types_read_good_values(kind: str, text: str, value: object) -> None:
    from mirl_learn.cli import types

    assert getattr(types, kind)(text) == value


@pytest.mark.parametrize(
    ("kind", "text", "message"),
    [
        ("observability", "1.01", "observability must be in [0, 1], got 1.01"),
        ("observability", "nan", "observability must be in [0, 1], got nan"),
        ("probability", "-0.5", "a probability must be in [0, 1], got -0.5"),
        ("unit_interval", "x", "expected a number in [0, 1], got 'x'"),
        ("positive_fraction", "0", "expected a number in (0, 1], got 0.0"),
        ("nonneg_int", "-1", "expected a whole number >= 0, got -1"),
        ("nonneg_int", "1.5", "expected a whole number >= 0, got '1.5'"),
        ("positive_int", "0", "expected a whole number >= 1, got 0"),
        ("workers", "257", "at most 256 workers, got 257"),
        ("finite_nonneg", "inf", "expected a finite number >= 0, got inf"),
        ("finite_positive", "0", "expected a finite number > 0, got 0.0"),
        ("observation_setting", "1.0", "expected OBSERVABILITY:STEPS such as 1.0:100, got '1.0'"),
        ("observation_setting", "1.0:-3", "expected a whole number >= 0, got -3"),
        ("json_object", "[1]", "expected a JSON object such as"),
        ("json_object", '{"a": NaN}', "NaN is not allowed"),
    ],
)
def test_argument_types_refuse_bad_values(kind: str, text: str, message: str) -> None:
    import argparse

    from mirl_learn.cli import types

    with pytest.raises(argparse.ArgumentTypeError) as exc:
        getattr(types, kind)(text)
    assert message in str(exc.value)


def test_rl_compare_writes_every_trial_and_the_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``mirl rl compare`` without a model: each method's trials on seeds 0..N-1 as CSV rows, and
    the summaries (Wilson intervals of mirl_learn.statistics) in the JSON beside it."""
    import csv

    from mirl_learn.statistics import wilson

    out = tmp_path / "deep" / "trials.csv"
    argv = ["rl", "compare", "--methods", "random", "known-policy", "--seeds", "2", "--workers", "1"]
    assert main([*argv, "--observe-steps", "20", "--out", str(out)]) == 0
    printed = capsys.readouterr().out.strip().splitlines()
    assert printed[-1] == f"wrote {out} and {out.with_suffix('.json')}"
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["method"], r["seed"] != "") for r in rows] == [("random", True)] * 2 + [("known-policy", True)] * 2
    meta = json.loads(out.with_suffix(".json").read_text())
    assert meta["command"]["methods"] == ["random", "known-policy"]
    assert meta["command"]["rows"] == str(out)
    for s in meta["summary"]:
        assert s["n"] == 2
        assert s["success_ci"] == list(wilson(s["success"], 2))
    assert [json.loads(line) for line in printed[:-1]] == meta["summary"]
