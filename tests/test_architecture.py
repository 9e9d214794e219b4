"""The package's layout: imports flow one way (no cycle, not even behind a function-level import),
and the pipeline's layers only import the layers before them.

Every ``import`` / ``from ... import`` statement of every module counts, wherever it stands (module
level, inside a function, under ``TYPE_CHECKING``): a cycle hidden in a function is still a cycle
of the design.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "src" / "qapcorr"

#: Layers in pipeline order; a module may import its own layer and the ones before it. The
#: figures (viz) come before the studies because a study's report draws them; viz itself reads
#: results and rows, never a study.
LAYERS = ("registry", "progress", "core", "io", "shapes", "solvers", "correspondence", "viz",
          "studies", "commands")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@functools.cache
def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in PKG.rglob("*.py")}


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """Package modules that ``name`` imports (resolved; submodules named in a from-import too)."""
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name in known)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target in known:
                out.add(target)
            out.update(f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in known)
    out.discard(name)
    return out


@functools.cache
def _graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    return {m: _imports(m, p, known) for m, p in mods.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in LAYERS else None


def test_the_graph_sees_function_level_imports():
    # the checker itself: solve() imports the presets inside the function
    graph = _graph()
    assert "qapcorr.io.presets" in graph["qapcorr.solvers.base"]
    assert graph["qapcorr.correspondence.pipeline"]  # imports of a large module are found


def test_no_import_cycle():
    cycles = _cycles(_graph())
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_cycle_detector_finds_a_planted_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]


@pytest.mark.parametrize("module", sorted(_modules()))
def test_layers_import_only_earlier_layers(module):
    mine = _layer(module)
    if mine is None:
        return  # the package root, cli and data sit outside the layers
    graph = _graph()
    later = {dep for dep in graph[module]
             if _layer(dep) is not None and LAYERS.index(_layer(dep)) > LAYERS.index(mine)}
    assert not later, f"{module} ({mine}) imports later layers: {sorted(later)}"


def test_modules_stay_small():
    big = {m: n for m, p in _modules().items()
           if (n := len(p.read_text().splitlines())) > 520}
    assert not big, f"modules over 520 lines: {big}"


def _code_lines(node: ast.FunctionDef) -> int:
    """Lines of a function's body without its docstring."""
    body = node.body
    first = body[0]
    if (isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant)
            and isinstance(first.value.value, str)):
        if len(body) == 1:
            return 0
        first = body[1]
    return node.end_lineno - first.lineno + 1


def test_public_functions_stay_short():
    long = []
    for name, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) \
                    and not node.name.startswith("_") and _code_lines(node) > 80:
                long.append(f"{name}.{node.name} ({_code_lines(node)} lines)")
    assert not long, f"public functions over 80 lines of code: {long}"
