"""The fault corpus: bad, odd and hostile inputs with the verdict each must get, rerun in one command.

    python tests/faults/run.py                 # every case, counts by verdict and by area
    python tests/faults/run.py -k spec -v      # the cases whose id or area contains "spec", one line each
    python tests/faults/run.py --json out.json # the verdicts as JSON
    python tests/faults/run.py --isolate       # each case in a process of its own (8 GiB, its timeout)

``--isolate`` is for judging code that may not survive a case (an older commit, through
``PYTHONPATH``): a case that exhausts its memory or dies is a ``traceback``, one that runs
past its time a ``hang``, and the run goes on.

Each ``tests/faults/*.yaml`` holds a list of cases (docs/threat-model.md says what each kind
of input is promised). A case runs in-process in a fresh temporary directory, its working
directory, and gets one verdict:

=================  ==============================================================================
clear error        expected an error and got it: the CLI exited 2 (or the case's ``exit``) with one
                   ``mirl ...: error:`` line matching ``match``, or the code raised one of ``raises``
held               expected to work and did (exit 0, no exception), and ``check`` passed
traceback          an exception escaped the CLI, or the code raised something other than ``raises``
unclear error      the right kind of failure, but its message does not match ``match``
silently wrong     expected an error and got none, or ``check`` failed
lost               ``check`` found user data gone (an AssertionError starting with ``lost:``)
ran code           the case's ``marker`` file exists afterwards: something ran a payload
hang               the case ran longer than its ``timeout`` (default 60 s)
=================  ==============================================================================

A case's keys: ``id``, ``area`` (config, spec, map, log, csv, store, env, rl, export, cli),
``note``, ``files`` (name: text, or ``{python: EXPR}`` giving str or bytes, ``{copy: PATH}``
from the repository root, ``{fifo: true}``), ``setup`` (Python run first), one of ``cli``
(argv for ``mirl``) or ``python`` (code), ``expect`` (error or ok), ``raises``, ``match``,
``exit``, ``check`` (Python run after, same namespace), ``timeout``, ``failed_at_base``
(whether the case failed on the commit before the reliability fixes; informational).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import re
import shutil
import signal
import sys
import tempfile
import traceback
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[2]
CASES = Path(__file__).resolve().parent
VERDICTS = (
    "clear error",
    "held",
    "traceback",
    "unclear error",
    "silently wrong",
    "lost",
    "ran code",
    "hang",
)
GOOD = ("clear error", "held")
AREAS = ("config", "spec", "map", "log", "csv", "store", "env", "rl", "export", "cli")
KEYS = {
    "id",
    "area",
    "note",
    "files",
    "setup",
    "cli",
    "python",
    "expect",
    "raises",
    "match",
    "exit",
    "check",
    "timeout",
    "failed_at_base",
    "marker",
}


class CorpusError(ValueError):
    """A malformed case file: the file, the case and what is wrong."""


@dataclass
class Outcome:
    """What one case got: its ``verdict`` and the line that explains it."""

    case: dict[str, Any]
    verdict: str
    detail: str

    @property
    def good(self) -> bool:
        return self.verdict in GOOD


def load_cases(directory: Path = CASES) -> list[dict[str, Any]]:
    """Every case of ``directory/*.yaml``, checked for its keys (:class:`CorpusError`)."""
    cases: list[dict[str, Any]] = []
    seen: dict[str, Path] = {}
    for path in sorted(directory.glob("*.yaml")):
        data = yaml.safe_load(path.read_text(encoding="utf-8")) or []
        if not isinstance(data, list):
            raise CorpusError(f"{path}: expected a list of cases")
        for i, case in enumerate(data):
            where = f"{path.name}[{i}]"
            if not isinstance(case, dict) or "id" not in case:
                raise CorpusError(f"{where}: a case is a mapping with an id")
            unknown = sorted(set(case) - KEYS)
            if unknown:
                raise CorpusError(f"{where} ({case['id']}): unknown keys {unknown}")
            if case["id"] in seen:
                raise CorpusError(f"{where}: id {case['id']!r} repeats one in {seen[case['id']].name}")
            if case.get("area") not in AREAS:
                raise CorpusError(f"{where} ({case['id']}): area must be one of {', '.join(AREAS)}")
            if ("cli" in case) == ("python" in case):
                raise CorpusError(f"{where} ({case['id']}): give exactly one of cli and python")
            if case.get("expect") not in ("error", "ok"):
                raise CorpusError(f"{where} ({case['id']}): expect must be error or ok")
            seen[case["id"]] = path
            cases.append({**case, "_file": path.name})
    return cases


@contextlib.contextmanager
def _in_directory(path: Path) -> Iterator[None]:
    old = Path.cwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


class _Timeout(BaseException):
    """Raised by the alarm when a case runs past its time (a BaseException: no ``except Exception`` eats it)."""


@contextlib.contextmanager
def _deadline(seconds: float) -> Iterator[None]:
    def ring(signum: int, frame: Any) -> None:
        raise _Timeout

    old = signal.signal(signal.SIGALRM, ring)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _make_files(files: dict[str, Any]) -> None:
    for name, spec in (files or {}).items():
        target = Path(name)
        target.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(spec, str):
            target.write_text(spec, encoding="utf-8")
        elif isinstance(spec, dict) and "python" in spec:
            value = eval(spec["python"], {"__builtins__": __builtins__, "json": json})  # the corpus is ours
            if isinstance(value, bytes):
                target.write_bytes(value)
            else:
                target.write_text(str(value), encoding="utf-8")
        elif isinstance(spec, dict) and "copy" in spec:
            source = ROOT / spec["copy"]
            if source.is_dir():
                shutil.copytree(source, target)
            else:
                shutil.copyfile(source, target)
        elif isinstance(spec, dict) and spec.get("fifo"):
            os.mkfifo(target)
        else:
            raise CorpusError(f"file {name!r}: give text, {{python: EXPR}}, {{copy: PATH}} or {{fifo: true}}")


def _names(exc: BaseException) -> set[str]:
    return {cls.__name__ for cls in type(exc).__mro__}


def _run_cli(argv: list[str]) -> tuple[int, str, str]:
    from mirl_learn.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:  # argparse's own errors
            code = exc.code if isinstance(exc.code, int) else 2
    return int(code), out.getvalue(), err.getvalue()


def _helpers() -> None:
    """Make tests/faults/helpers.py importable as ``fault_helpers`` for the cases' code."""
    if "fault_helpers" not in sys.modules:
        import importlib.util

        spec = importlib.util.spec_from_file_location("fault_helpers", CASES / "helpers.py")
        assert spec is not None
        assert spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules["fault_helpers"] = module
        spec.loader.exec_module(module)


def run_case(case: dict[str, Any]) -> Outcome:
    """Run one case in a fresh temporary directory and judge it."""
    _helpers()
    with tempfile.TemporaryDirectory(prefix="mirl-fault-") as tmp, _in_directory(Path(tmp)):
        marker = Path(tmp) / case.get("marker", "marker")
        namespace: dict[str, Any] = {"__name__": f"fault_{case['id'].replace('-', '_')}", "marker": str(marker)}
        try:
            with _deadline(float(case.get("timeout", 60))):
                return _judge(case, namespace, marker)
        except _Timeout:
            return Outcome(case, "hang", f"still running after {case.get('timeout', 60)} s")
        finally:
            if marker.exists():
                return Outcome(case, "ran code", f"{marker.name} exists: a payload ran")  # noqa: B012


def _judge(case: dict[str, Any], namespace: dict[str, Any], marker: Path) -> Outcome:
    _make_files(case.get("files") or {})
    if case.get("setup"):
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            exec(case["setup"], namespace)
    match = case.get("match")
    wants_error = case["expect"] == "error"
    if "cli" in case:
        try:
            code, out, err = _run_cli(case["cli"])
        except Exception as exc:
            return Outcome(case, "traceback", f"{type(exc).__name__}: {str(exc)[:200]}")
        namespace.update(exit_code=code, stdout=out, stderr=err)
        if "Traceback (most recent call last)" in err:
            return Outcome(case, "traceback", err.strip().splitlines()[-1][:200])
        lines = [line for line in err.splitlines() if re.match(r"mirl[\w -]*: error: ", line)]
        if wants_error:
            if code == 0:
                return Outcome(case, "silently wrong", "exit 0; expected an error")
            if code != int(case.get("exit", 2)) or len(lines) != 1:
                return Outcome(case, "unclear error", f"exit {code}, {len(lines)} error line(s): {err.strip()[:200]}")
            if match and not re.search(match, lines[0], re.IGNORECASE):
                return Outcome(case, "unclear error", f"message does not match {match!r}: {lines[0][:200]}")
            detail = lines[0]
        else:
            if code != 0:
                return Outcome(case, "silently wrong", f"exit {code}: {err.strip()[:200]}")
            detail = "exit 0"
    else:
        try:
            exec(case["python"], namespace)
        except Exception as exc:
            message = " ".join(str(exc).split())
            if not wants_error:
                return Outcome(case, "traceback", f"{type(exc).__name__}: {message[:200]}")
            accepted = set(case.get("raises") or ["Exception"])
            if not (_names(exc) & accepted):
                return Outcome(
                    case, "traceback", f"{type(exc).__name__} (expected {sorted(accepted)}): {message[:160]}"
                )
            if match and not re.search(match, message, re.IGNORECASE):
                return Outcome(case, "unclear error", f"message does not match {match!r}: {message[:200]}")
            detail = f"{type(exc).__name__}: {message[:200]}"
        else:
            if wants_error:
                return Outcome(case, "silently wrong", "no exception; expected one")
            detail = "ran through"
    if case.get("check"):
        try:
            exec(case["check"], namespace)
        except AssertionError as exc:
            text = str(exc)
            return Outcome(case, "lost" if text.startswith("lost:") else "silently wrong", text[:200] or "check failed")
        except Exception as exc:
            return Outcome(case, "traceback", f"check: {type(exc).__name__}: {str(exc)[:200]}")
    return Outcome(case, "clear error" if wants_error else "held", detail)


def run_isolated(case: dict[str, Any], memory: int = 8 << 30, cases: Path = CASES) -> Outcome:
    """:func:`run_case` in a child process capped at ``memory`` bytes of address space."""
    import resource
    import subprocess

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))

    timeout = float(case.get("timeout", 60)) + 30  # the child's own alarm first; this for a child stuck in C
    with tempfile.TemporaryDirectory(prefix="mirl-fault-run-") as tmp:
        out = Path(tmp) / "verdict.json"
        cmd = [sys.executable, str(Path(__file__).resolve()), "--case", case["id"], "--json", str(out)]
        cmd += ["--cases", str(cases)]
        try:
            proc = subprocess.run(cmd, preexec_fn=limit, capture_output=True, text=True, timeout=timeout, check=False)
        except subprocess.TimeoutExpired:
            return Outcome(case, "hang", f"still running after {timeout:g} s (killed)")
        if out.is_file():
            row = json.loads(out.read_text(encoding="utf-8"))[0]
            return Outcome(case, row["verdict"], row["detail"])
        last = (proc.stderr.strip().splitlines() or [f"exit {proc.returncode}"])[-1]
        return Outcome(case, "traceback", f"the process died (exit {proc.returncode}): {last[:200]}")


def summary(outcomes: list[Outcome]) -> str:
    """Counts by verdict, by area and verdict, and the cases that failed on the base commit."""
    by = Counter(o.verdict for o in outcomes)
    lines = [f"{len(outcomes)} cases: " + ", ".join(f"{by[v]} {v}" for v in VERDICTS if by[v])]
    areas = sorted({o.case["area"] for o in outcomes})
    width = max(len(a) for a in areas) if areas else 4
    lines.append(f"{'area':<{width}}  " + "  ".join(f"{v:>14}" for v in VERDICTS))
    for area in areas:
        counts = Counter(o.verdict for o in outcomes if o.case["area"] == area)
        lines.append(f"{area:<{width}}  " + "  ".join(f"{counts[v]:>14}" for v in VERDICTS))
    base = [o for o in outcomes if o.case.get("failed_at_base")]
    lines.append(f"{len(base)} of these cases failed on the commit before the reliability fixes")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Rerun the fault corpus and count the verdicts.")
    parser.add_argument("-k", default="", help="only cases whose id or area contains this")
    parser.add_argument("-v", "--verbose", action="store_true", help="one line per case")
    parser.add_argument("--json", default=None, help="write the verdicts to this JSON file")
    parser.add_argument("--isolate", action="store_true", help="each case in a child process (8 GiB)")
    parser.add_argument("--cases", default=str(CASES), help="the folder of case files (default tests/faults)")
    parser.add_argument("--case", default=None, help=argparse.SUPPRESS)  # one case by id (the child's)
    args = parser.parse_args(argv)
    try:
        cases = [c for c in load_cases(Path(args.cases)) if args.k in c["id"] or args.k == c["area"]]
        if args.case is not None:
            cases = [c for c in cases if c["id"] == args.case]
    except CorpusError as exc:
        print(f"faults: error: {exc}", file=sys.stderr)
        return 2
    outcomes = []
    for case in cases:
        try:
            outcome = run_isolated(case, cases=Path(args.cases)) if args.isolate else run_case(case)
        except Exception as exc:  # the harness's own fault (a bad setup): say which case
            outcome = Outcome(case, "traceback", f"harness: {type(exc).__name__}: {exc}")
            traceback.print_exc()
        outcomes.append(outcome)
        if args.case is None and (args.verbose or not outcome.good):
            print(f"{outcome.verdict:>14}  {case['id']}  ({case['_file']}): {outcome.detail}", flush=True)
    if args.case is None:
        print(summary(outcomes))
    if args.json:
        rows = [
            {"id": o.case["id"], "area": o.case["area"], "verdict": o.verdict, "detail": o.detail} for o in outcomes
        ]
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n", encoding="utf-8")
    return 0 if all(o.good for o in outcomes) else 1


if __name__ == "__main__":
    sys.path.append(str(ROOT))  # after PYTHONPATH: a checkout named there (an older commit) is what runs
    sys.exit(main())
