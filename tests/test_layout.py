"""The packages' layout: no import cycles, and mirl_learn uses only mirl_env's public names.

Every import statement counts, wherever it stands (module top, inside a function, under
``TYPE_CHECKING``): a cycle through a lazy import is still a cycle of the design.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mirl_env", "mirl_learn")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _imports(module: str) -> list[tuple[str, list[str], int]]:
    """Every import of ``module``: (imported module, names taken from it, line)."""
    path = MODULES[module]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(alias.name, [], node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the module's package upwards
                package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
                base = ".".join(package[: len(package) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            out.append((base, [alias.name for alias in node.names], node.lineno))
    return out


def _targets(base: str, names: list[str]) -> set[str]:
    """The project modules an import loads: ``from a.b import c`` is ``a.b.c`` if that is a
    module, else ``a.b``; ``import a.b.c`` is the longest project module it names."""
    found = {f"{base}.{n}" for n in names if f"{base}.{n}" in MODULES}
    if len(found) < len(names) or not names:
        parts = base.split(".")
        while parts and ".".join(parts) not in MODULES:
            parts.pop()
        if parts:
            found.add(".".join(parts))
    return found


def import_graph(package: str) -> dict[str, set[str]]:
    """``graph[m]``: the modules of ``package`` that module ``m`` of it imports."""
    graph = {}
    for m in MODULES:
        if m == package or m.startswith(package + "."):
            deps = {d for base, names, _ in _imports(m) for d in _targets(base, names)}
            graph[m] = {d for d in deps if d != m and (d == package or d.startswith(package + "."))}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), or a self-loop."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph[v]:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_cycle_finder_finds_cycles() -> None:
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_every_module_is_seen() -> None:
    assert {"mirl_learn.trial", "mirl_learn.rl.policy", "mirl_learn.cli.parser", "mirl_env.world"} <= set(MODULES)
    graph = import_graph("mirl_learn")
    assert "mirl_learn.methods" in graph["mirl_learn.trial"]
    assert "mirl_learn.rl.artifacts" in graph["mirl_learn.rl.policy"]


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_cycles(package: str) -> None:
    assert cycles(import_graph(package)) == []


def test_mirl_learn_uses_only_public_names_of_mirl_env() -> None:
    private = []
    for m in MODULES:
        if not m.startswith("mirl_learn"):
            continue
        for base, names, line in _imports(m):
            if base != "mirl_env" and not base.startswith("mirl_env."):
                continue
            bad = [p for p in base.split(".") if p.startswith("_")]
            bad += [n for n in names if n.startswith("_")]
            if bad:
                private.append(f"{MODULES[m].relative_to(ROOT)}:{line}: {base} {names}")
    assert private == []


def test_the_registry_does_not_import_the_rl_package() -> None:
    """torch and stable-baselines3 are optional: asking for another method never loads mirl_learn.rl."""
    code = (
        "import sys\n"
        "from mirl_learn import run_trial\n"
        "from mirl_learn.methods import available_methods, get_method\n"
        "get_method('mirl'); assert 'rl' in available_methods()\n"
        "assert 'mirl_learn.rl' not in sys.modules, 'mirl_learn.rl was imported'\n"
        "get_method('rl', model='nowhere')\n"
        "assert 'mirl_learn.rl.policy' in sys.modules\n"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=False)
    assert proc.returncode == 0, proc.stderr
