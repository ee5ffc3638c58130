"""The packages' layout: no import cycles, layers that import only downwards, modules of one
job, and mirl_learn uses only mirl_env's public names.

Every import statement counts, wherever it stands (module top, inside a function, under
``TYPE_CHECKING``): a cycle through a lazy import is still a cycle of the design. Importing
``a.b.c`` from outside ``a.b`` runs ``a.b``'s ``__init__`` too, so a subpackage's ``__init__``
is an edge of every such import of its modules. The top packages' own ``__init__`` files are
left out: every module of the package imports them (mirl_learn's loads its names lazily;
mirl_env's re-exports its public names).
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


def _with_packages(module: str, package: str, importer: str = "") -> set[str]:
    """``module`` and the subpackages (below ``package`` itself) whose ``__init__`` importing it
    from ``importer`` runs: those that do not hold ``importer`` (its own are already running)."""
    parts = module.split(".")
    outer = {".".join(parts[:i]) for i in range(len(package.split(".")) + 1, len(parts))}
    mine = {p for p in outer if importer == p or importer.startswith(p + ".")}
    return ({module} | (outer - mine)) & set(MODULES)


def import_graph(package: str) -> dict[str, set[str]]:
    """``graph[m]``: the modules of ``package`` that module ``m`` of it imports (the
    subpackages whose ``__init__`` runs on the way included)."""
    graph = {}
    for m in MODULES:
        if m == package or m.startswith(package + "."):
            deps = {
                p
                for base, names, _ in _imports(m)
                for d in _targets(base, names)
                for p in _with_packages(d, package, m)
            }
            graph[m] = {d for d in deps if d != m and (d == package or d.startswith(package + "."))}
    return graph


#: mirl_learn's layers, lowest first: a module may import its own layer and those below.
LAYERS = ("learners", "subject", "experiments", "bridges", "cli")
#: At about 400 lines a module is doing two jobs; none may pass this.
MAX_LINES = 450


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
    assert {
        "mirl_learn.subject.trial",
        "mirl_learn.bridges.rl.policy",
        "mirl_learn.cli.parser",
        "mirl_env.world",
    } <= set(MODULES)
    graph = import_graph("mirl_learn")
    assert "mirl_learn.subject.methods" in graph["mirl_learn.subject.trial"]
    assert "mirl_learn.bridges.rl.artifacts" in graph["mirl_learn.bridges.rl.policy"]


@pytest.mark.parametrize("package", PACKAGES)
def test_no_import_cycles(package: str) -> None:
    assert cycles(import_graph(package)) == []


def test_the_cycle_finder_sees_a_cycle_through_a_package_init() -> None:
    """cli.parser importing a module of another package whose module imports cli.reports is a
    cycle through cli's ``__init__`` (which imports cli.parser): the graph counts that edge."""
    assert _with_packages("mirl_learn.cli.reports", "mirl_learn", "mirl_learn.bridges.rl.cli") == {
        "mirl_learn.cli",
        "mirl_learn.cli.reports",
    }
    assert _with_packages("mirl_learn.cli.reports", "mirl_learn", "mirl_learn.cli.parser") == {"mirl_learn.cli.reports"}
    assert _with_packages("mirl_learn.errors", "mirl_learn", "mirl_learn.cli.parser") == {"mirl_learn.errors"}
    graph = {"mirl_learn.cli": {"mirl_learn.cli.parser"}, "mirl_learn.cli.parser": {"mirl_learn.x"}}
    graph["mirl_learn.x"] = {"mirl_learn.cli"}
    assert cycles(graph) == [["mirl_learn.cli", "mirl_learn.cli.parser", "mirl_learn.x"]]


def test_layers_import_only_downwards() -> None:
    rank = {name: i for i, name in enumerate(LAYERS)}
    upward = []
    for m, deps in import_graph("mirl_learn").items():
        own = m.split(".")[1] if m.count(".") else None
        for d in sorted(deps):
            theirs = d.split(".")[1] if d.count(".") else None
            if own in rank and theirs in rank and rank[theirs] > rank[own]:
                upward.append(f"{m} -> {d}")
    assert upward == []


def test_no_module_is_longer_than_its_job() -> None:
    lengths = {str(p.relative_to(ROOT)): len(p.read_text(encoding="utf-8").splitlines()) for p in MODULES.values()}
    assert len(lengths) > 60
    too_long = {f: n for f, n in lengths.items() if n > MAX_LINES}
    assert too_long == {}, f"split these (at most {MAX_LINES} lines a module): {too_long}"


def test_no_module_reads_another_modules_private_names() -> None:
    """``from a.b import _x`` reaches into ``a.b``; a package's own private modules
    (``mirl_env.envs._common`` for ``mirl_env.envs``) are its business."""
    reach = []
    for m in MODULES:
        for base, names, line in _imports(m):
            if not base.startswith(PACKAGES) or base == m:
                continue
            private = [n for n in names if n.startswith("_") and f"{base}.{n}" not in MODULES]
            if private:
                reach.append(f"{MODULES[m].relative_to(ROOT)}:{line}: {base} {private}")
    assert reach == []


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
    """torch and stable-baselines3 are optional: asking for another method never loads mirl_learn.bridges.rl."""
    code = (
        "import sys\n"
        "from mirl_learn import run_trial\n"
        "from mirl_learn.subject.methods import available_methods, get_method\n"
        "get_method('mirl'); assert 'rl' in available_methods()\n"
        "assert 'mirl_learn.bridges.rl' not in sys.modules, 'mirl_learn.bridges.rl was imported'\n"
        "get_method('rl', model='nowhere')\n"
        "assert 'mirl_learn.bridges.rl.policy' in sys.modules\n"
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=False)
    assert proc.returncode == 0, proc.stderr
