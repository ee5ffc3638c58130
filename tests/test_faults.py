"""The fault corpus (tests/faults/*.yaml) as tests: every case must get a clear error or hold.

``python tests/faults/run.py`` reruns the same cases and counts the verdicts by area.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("fault_corpus", Path(__file__).parent / "faults" / "run.py")
assert _spec is not None
assert _spec.loader is not None
corpus = importlib.util.module_from_spec(_spec)
sys.modules["fault_corpus"] = corpus
_spec.loader.exec_module(corpus)

CASES = corpus.load_cases()


def test_the_corpus_covers_every_area() -> None:
    assert {c["area"] for c in CASES} >= {"config", "spec", "map", "log", "csv", "store", "env", "rl"}


@pytest.mark.parametrize("case", CASES, ids=[c["id"] for c in CASES])
def test_a_fault_case_gets_its_verdict(case: dict) -> None:
    outcome = corpus.run_case(case)
    assert outcome.good, f"{outcome.verdict}: {outcome.detail}"


def test_the_judge_can_fail(tmp_path: Path) -> None:
    """The verdicts other than the good ones are reachable: a case that should fail each way does."""
    base = {"id": "x", "area": "cli", "_file": "t"}
    wrong = corpus.run_case({**base, "python": "x = 1", "expect": "error"})
    assert wrong.verdict == "silently wrong"
    tb = corpus.run_case({**base, "python": "{}['a']", "expect": "error", "raises": ["ValueError"]})
    assert tb.verdict == "traceback"
    ran = corpus.run_case({**base, "python": "open(marker, 'w').write('x')", "expect": "ok"})
    assert ran.verdict == "ran code"
    lost = corpus.run_case({**base, "python": "pass", "expect": "ok", "check": "assert False, 'lost: rows'"})
    assert lost.verdict == "lost"
    unclear = corpus.run_case({**base, "python": "raise ValueError('a')", "expect": "error", "match": "b"})
    assert unclear.verdict == "unclear error"
    hang = corpus.run_case({**base, "python": "while True: pass", "expect": "ok", "timeout": 0.2})
    assert hang.verdict == "hang"
    cli_wrong = corpus.run_case({**base, "cli": ["demo", "--config", "nowhere.yaml"], "expect": "ok"})
    assert cli_wrong.verdict == "silently wrong"
    cli_ok = corpus.run_case(
        {**base, "cli": ["demo", "--config", "nowhere.yaml"], "expect": "error", "match": "nowhere"}
    )
    assert cli_ok.verdict == "clear error", cli_ok.detail


def test_an_isolated_run_survives_a_case_that_kills_its_process(tmp_path: Path) -> None:
    """With --isolate a case that exhausts its memory, or dies, is a traceback and the run goes on."""
    (tmp_path / "t.yaml").write_text(
        "- {id: greedy, area: cli, python: 'b = bytearray(16 << 30)', expect: ok}\n"
        "- {id: suicide, area: cli, python: 'import os; os.kill(os.getpid(), 9)', expect: ok}\n"
        "- {id: fine, area: cli, python: 'x = 1', expect: ok}\n"
    )
    cases = corpus.load_cases(tmp_path)
    verdicts = [corpus.run_isolated(c, cases=tmp_path).verdict for c in cases]
    assert verdicts == ["traceback", "traceback", "held"]
