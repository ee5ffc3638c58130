"""Every example in README.md and docs/*.md runs as written.

Conventions of the documentation's fenced blocks:

* ```` ```bash ```` blocks are commands: each block runs through ``bash -euo pipefail`` as a
  whole, in the page's working directory (below). ```` ```console ```` blocks run their
  ``$ `` lines the same way; their other lines are output and are not run.
* ```` ```python ```` blocks run with this interpreter, ``python -c``, in the same directory.
* Every other block (```` ```text ````, ```` ```yaml ````, indented text, ...) is output or a
  format, not a command, and is not run.
* An HTML comment on the line before a block marks it: ``<!-- example: side-venv NAME -->``
  runs it under the side venv ``.venv-NAME/`` at the repository's root, which the test
  builds on first use (``python3 scripts/side_venv.py NAME``, as the MARL and imitation
  tests do). No block is left out.

Each page runs in a fresh working directory of its own: a copy of the repository made of
symbolic links to its files, with ``.venv/`` standing for the interpreter's virtual
environment (its ``bin`` first on ``PATH``, so ``mirl`` and ``.venv/bin/python`` are the test
suite's), ``runs/`` empty, and the page's blocks run in order (a later block may read what an
earlier one wrote). ``MINARI_DATASETS_PATH`` points into that directory.

Sizes. Examples are written at the sizes a user runs them; the test shrinks them through
:data:`CAPS` (an option's value is lowered to at most the cap), :data:`EXTRA_ARGS` (options
appended to a command) and :func:`tiny_spec` (the sweep specs of ``configs/sweeps/`` at one
point of two methods), so that every example runs in seconds and none is skipped for its size.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
RUN_LANGS = ("bash", "console", "python")

#: Options whose value the test lowers to at most this (training steps, episodes, runs).
CAPS: dict[str, int] = {
    "--timesteps": 256,  # mirl train-rl, train_marl.py sb3
    "--iterations": 1,  # train_marl.py rllib
    "--episodes": 2,  # mirl record, rl evaluate, rl paired, rl demos, export minari
    "--runs-per-point": 1,  # mirl sweep
    "--seeds": 2,  # mirl rl compare, mirl grid run
    "--eval-episodes": 2,  # mirl train-rl
}
#: Options appended to a command that starts with the key (the benchmarks' sizes).
EXTRA_ARGS: dict[str, str] = {
    "mirl train-rl": "--eval-episodes 2",
    "./scripts/run.sh": "--observe-steps 30",
    "./scripts/test.sh": "tests/test_layout.py -q -p no:cacheprovider",
    ".venv/bin/python scripts/bench_env.py": "--steps 200 --repeats 1 --vector-envs 8 --vector-steps 20",
    ".venv/bin/python scripts/bench_learn.py": "--repeats 1 --max-states 2000 --irl-max-states 2000 --no-imitation",
    ".venv/bin/python scripts/bench_trial.py": "--baseline none --configs hallway-v2 --methods known-policy --settings 1.0:20 --seeds 0 --learners maxent --fit-seeds 0",
    ".venv/bin/python scripts/bench_sweep.py": "--trials 2",
}
#: A page's examples must finish within this many seconds in all.
PAGE_TIMEOUT = 900


@dataclass(frozen=True)
class Example:
    """One fenced block of a page: where it is, its language, its text and its marker."""

    page: Path
    line: int
    lang: str
    text: str
    side_venv: str | None = None

    @property
    def where(self) -> str:
        return f"{_name(self.page)}:{self.line}"


def _name(page: Path) -> str:
    """``page`` relative to the repository, or as it is when it lies outside."""
    return str(page.relative_to(ROOT)) if page.is_relative_to(ROOT) else str(page)


_FENCE = re.compile(r"^```\s*([\w-]*)\s*$")
_MARKER = re.compile(r"^<!--\s*example:\s*(.*?)\s*-->\s*$")


def examples(page: Path) -> list[Example]:
    """The runnable blocks of ``page`` (bash, console, python), in order."""
    lines = page.read_text().splitlines()
    found: list[Example] = []
    i = 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m or not m.group(1):
            i += 1
            continue
        lang, start = m.group(1), i
        end = next((j for j in range(i + 1, len(lines)) if lines[j].strip() == "```"), None)
        if end is None:
            raise AssertionError(f"{_name(page)}:{start + 1}: a ``` block that never closes")
        marker = _marker(lines, start, page)
        if lang in RUN_LANGS:
            text = "\n".join(lines[start + 1 : end]) + "\n"
            found.append(Example(page, start + 1, lang, text, marker))
        i = end + 1
    return found


def _marker(lines: list[str], fence: int, page: Path) -> str | None:
    """The side venv named by the ``<!-- example: ... -->`` line before a block, if any."""
    if fence == 0:
        return None
    m = _MARKER.match(lines[fence - 1].strip())
    if not m:
        return None
    words = m.group(1).split()
    if len(words) != 2 or words[0] != "side-venv":
        raise AssertionError(f"{_name(page)}:{fence}: unknown example marker {m.group(1)!r}")
    return words[1]


def shrink(command: str) -> str:
    """``command`` at the test's sizes: :data:`CAPS` applied, :data:`EXTRA_ARGS` appended."""

    def cap(m: re.Match[str]) -> str:
        return f"{m.group(1)} {min(int(m.group(2)), CAPS[m.group(1)])}"

    options = "|".join(re.escape(o) for o in CAPS)
    out = []
    for line in command.splitlines():
        line = re.sub(rf"({options})[ =](\d+)", cap, line)
        code, hash_, comment = line.partition("  #")
        for prefix, extra in EXTRA_ARGS.items():
            if code.strip().startswith(prefix):
                code = f"{code.rstrip()} {extra}{code[len(code.rstrip()) :]}"
        out.append(code + (hash_ + comment if hash_ else ""))
    return "\n".join(out) + "\n"


def tiny_spec(spec: dict[str, object]) -> dict[str, object]:
    """A sweep spec cut to its first two methods, one value of every other factor but the
    configs, and one run per point (its method options kept for the methods that remain)."""
    factors = dict(spec["factors"])  # type: ignore[call-overload]
    for key, values in factors.items():
        if key != "config":
            factors[key] = values[:2] if key == "method" else values[:1]
    options = {m: o for m, o in dict(spec.get("method_options") or {}).items() if m in factors["method"]}
    return {**spec, "runs_per_point": 1, "factors": factors, "method_options": options}


def workdir(tmp: Path) -> Path:
    """A working copy of the repository under ``tmp``: links to its files, a ``.venv`` of
    this interpreter's environment, the shipped sweep specs made tiny, an empty ``runs/``."""
    work = tmp / "repo"
    work.mkdir()
    for entry in ROOT.iterdir():
        if entry.name in {".git", ".venv", "runs", "configs"} or entry.name.endswith("_cache"):
            continue
        (work / entry.name).symlink_to(entry)
    configs = work / "configs"
    configs.mkdir()
    for entry in (ROOT / "configs").iterdir():
        if entry.name != "sweeps":
            (configs / entry.name).symlink_to(entry)
    (configs / "sweeps").mkdir()
    for spec in sorted((ROOT / "configs" / "sweeps").glob("*.yaml")):
        tiny = tiny_spec(yaml.safe_load(spec.read_text()))
        (configs / "sweeps" / spec.name).write_text(yaml.safe_dump(tiny, sort_keys=False))
    venv = work / ".venv"
    venv.mkdir()
    prefix = Path(sys.prefix)
    for part in ("bin", "lib", "lib64", "include", "pyvenv.cfg"):
        if (prefix / part).exists():
            (venv / part).symlink_to(prefix / part)
    # scripts/venv.sh finds an installed .venv for this pyproject.toml and leaves it alone
    digest = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    (venv / ".mirl-installed").write_text(f"{digest} dev\n")
    if (ROOT / ".mypy_cache").is_dir():
        shutil.copytree(ROOT / ".mypy_cache", work / ".mypy_cache")
    (work / "runs").mkdir()
    return work


def environment(work: Path) -> dict[str, str]:
    """The examples' environment: the venv's ``bin`` first on PATH, the working copy's code."""
    env = dict(os.environ)
    env["PATH"] = f"{work / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONPATH"] = str(work)
    env["MINARI_DATASETS_PATH"] = str(work / "minari")
    env.update(MPLBACKEND="Agg", SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy", PYTHONHASHSEED="0")
    return env


def run_example(example: Example, work: Path, env: dict[str, str], timeout: float) -> None:
    """Run one block in ``work``; AssertionError naming the block, with its output, on failure."""
    if example.lang == "python":
        argv = [sys.executable, "-c", example.text]
        shown = example.text
    else:
        text = example.text
        if example.lang == "console":
            text = "".join(line[2:] + "\n" for line in text.splitlines() if line.startswith("$ "))
        shown = shrink(text)
        argv = ["bash", "-euo", "pipefail", "-c", shown]
    try:
        done = subprocess.run(argv, cwd=work, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"{example.where}: did not finish within {timeout:.0f} s:\n{shown}") from None
    if done.returncode != 0:
        raise AssertionError(
            f"{example.where}: exit {done.returncode}\n--- ran:\n{shown}\n--- stdout:\n{done.stdout[-4000:]}"
            f"\n--- stderr:\n{done.stderr[-4000:]}"
        )


def side_venv(name: str) -> Path:
    """The side venv ``.venv-NAME/`` at the repository's root, built on first use by
    ``scripts/side_venv.py`` (as the MARL and imitation tests build theirs)."""
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import side_venv as builder
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    builder.ENVIRONMENTS[name].python()
    return ROOT / f".venv-{name}"


def run_page(page: Path, tmp: Path) -> None:
    """Run every example of ``page`` in order (a side-venv block under its venv, built if
    missing)."""
    work = workdir(tmp)
    env = environment(work)
    for example in examples(page):
        if example.side_venv:
            venv = side_venv(example.side_venv)
            link = work / venv.name
            if not link.is_symlink():  # the working copy links the root's entries: it may be there
                link.symlink_to(venv)
        run_example(example, work, env, PAGE_TIMEOUT)


#: Pages whose examples train agents, run Ray or time the benchmarks: a minute or more each.
SLOW_PAGES = {"rl.md", "sweeps.md", "architecture.md"}


@pytest.mark.parametrize(
    "page",
    [
        pytest.param(p, marks=pytest.mark.expensive) if p.name in SLOW_PAGES else p
        for p in PAGES
        if p.exists() and examples(p)
    ],
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_page_examples_run(page: Path, tmp_path: Path) -> None:
    run_page(page, tmp_path)


def test_every_page_is_parsed() -> None:
    """The pages exist and the README's two commands are among its examples."""
    readme = examples(ROOT / "README.md")
    commands = "".join(e.text for e in readme if e.lang == "bash")
    assert "./scripts/run.sh" in commands
    assert "./scripts/test.sh" in commands
    assert len(PAGES) > 5


def test_a_failing_example_fails(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text("text\n\n```bash\ntrue\nfalse\necho never\n```\n\n```text\nnot run\n```\n")
    (found,) = examples(page)
    work = tmp_path / "w"
    work.mkdir()
    with pytest.raises(AssertionError, match="exit 1"):
        run_example(found, work, environment(work), 60)
    bad_python = Example(found.page, 1, "python", "raise SystemExit(3)\n")
    with pytest.raises(AssertionError, match="exit 3"):
        run_example(bad_python, work, environment(work), 60)


def test_shrink_lowers_sizes_and_keeps_the_rest() -> None:
    cmd = "mirl train-rl --timesteps 200000 --seed 0 --out runs/rl/ppo   # PPO\nmirl record --episodes 1 --out x\n"
    assert shrink(cmd) == (
        "mirl train-rl --timesteps 256 --seed 0 --out runs/rl/ppo --eval-episodes 2   # PPO\nmirl record --episodes 1 --out x\n"
    )


def test_markers_and_output_blocks(tmp_path: Path) -> None:
    page = tmp_path / "p.md"
    page.write_text(
        "<!-- example: side-venv marl -->\n```bash\nx\n```\n```console\n$ echo hi\nhi\n```\n```yaml\na: 1\n```\n"
    )
    found = examples(page)
    assert [(e.lang, e.side_venv) for e in found] == [("bash", "marl"), ("console", None)]
    page.write_text("<!-- example: skip -->\n```bash\nx\n```\n")
    with pytest.raises(AssertionError, match="unknown example marker"):
        examples(page)
