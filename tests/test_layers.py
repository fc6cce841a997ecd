"""The import graph of ``roloma`` runs one way: no cycles, and no import from a lower layer
to a higher one (``docs/architecture.md``).

Every module under ``src/roloma`` is parsed with :mod:`ast` (nothing is imported), so the
test sees every import: module-level, function-local (``def run(): from ..robot import
...``), under ``if TYPE_CHECKING:``, and the lazy ``importlib.import_module("...")`` calls
and ``_EXPORTS = {"name": ".module"}`` tables of the packages' lazy ``__getattr__``. A
function-local import still ties the two modules together (it only moves the cycle from
import time to call time), so it counts the same.

Edges: ``import a.b.c`` and ``from a.b import c`` (``c`` a module or a name) point at the
module named, and also at each package ``__init__`` on the way that the importer is not
inside (importing ``roloma.suf.block`` runs ``roloma/suf/__init__.py``). The root
``roloma/__init__.py`` is left out of those implicit edges: it is the public API and must
stay lazy (a test below says so), so importing a submodule does not load it in practice.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
ROOT = "roloma"

# The layer order, low -> high: a module imports only from its own layer or lower ones.
# A module belongs to the layer of the longest prefix listed (``roloma.suf.block`` -> suf).
LAYERS: tuple[tuple[str, ...], ...] = (
    ("roloma.errors", "roloma._version"),                                       # 0 errors, version
    ("roloma.mrp", "roloma.layout", "roloma.codegen", "roloma.derive_cache", "roloma.robots",
     "roloma.fileio", "roloma.margins", "roloma.cores"),                        # 1 basics, registry
    ("roloma.task",),                                                           # 2 task descriptions
    ("roloma.robot", "roloma.symbolic", "roloma.checks"),                       # 3 the model
    ("roloma.trajectory",),                                                     # 4 trajectory files
    ("roloma.suf",),                                                            # 5 the SUF
    ("roloma.nlp", "roloma.certificate", "roloma.solve"),                       # 6 transcription, solve
    ("roloma.planning",),                                                       # 7 planning pipeline
    ("roloma.sim", "roloma.viz", "roloma.library", "roloma.benchmarks",
     "roloma.exports"),                                                         # 8 consumers
    ("roloma.commands", "roloma.__main__", "roloma"),                           # 9 CLI, public API
)

LAYER_NAMES = ("errors", "basics", "task", "model", "trajectory", "suf", "transcription",
               "planning", "consumers", "cli")


def _module_files() -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` under ``src/roloma``."""
    out = {}
    for path in sorted((SRC / ROOT).rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _module_files()
PACKAGES = {name for name, path in MODULES.items() if path.name == "__init__.py"}


def layer_of(module: str) -> int | None:
    """Index in :data:`LAYERS` of the longest listed prefix of ``module``; None if unlisted."""
    best, best_len = None, -1
    for i, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best_len:
                best, best_len = i, len(prefix)
    return best


def _package_of(importer: str) -> str:
    """The package a relative import in ``importer`` starts from (``__package__``)."""
    return importer if importer in PACKAGES else importer.rpartition(".")[0]


def _resolve(importer: str, module: str | None, level: int) -> str:
    """Absolute name of ``from <level dots><module> import ...`` written in ``importer``."""
    if level == 0:
        return module or ""
    base = _package_of(importer).split(".")
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def _targets(importer: str, tree: ast.AST) -> Iterator[tuple[str, int]]:
    """(imported roloma module, line) for every import written in ``importer``."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == ROOT or alias.name.startswith(ROOT + "."):
                    yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(importer, node.module, node.level)
            if base != ROOT and not base.startswith(ROOT + "."):
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                yield (sub if sub in MODULES else base), node.lineno
        elif isinstance(node, ast.Call) and _is_import_module(node.func):
            args = node.args
            if args and isinstance(args[0], ast.Constant) and isinstance(args[0].value, str):
                yield from _lazy_target(importer, args[0].value, node.lineno)
        elif isinstance(node, ast.Assign) and isinstance(node.value, ast.Dict) and any(
            isinstance(t, ast.Name) and t.id == "_EXPORTS" for t in node.targets
        ):
            for value in node.value.values:
                if isinstance(value, ast.Constant) and isinstance(value.value, str):
                    yield from _lazy_target(importer, value.value, value.lineno)


def _is_import_module(func: ast.expr) -> bool:
    return (isinstance(func, ast.Name) and func.id == "import_module") or (
        isinstance(func, ast.Attribute) and func.attr == "import_module"
    )


def _lazy_target(importer: str, name: str, line: int) -> Iterator[tuple[str, int]]:
    """The module of a string passed to ``import_module`` (relative to the importer's package)."""
    if name.startswith("."):
        level = len(name) - len(name.lstrip("."))
        yield _resolve(importer, name[level:] or None, level), line
    elif name == ROOT or name.startswith(ROOT + "."):
        yield name, line


EXPLICIT: set[tuple[str, str]] = set()  # (importer, module) written in an import, not implied


def import_graph() -> dict[str, dict[str, int]]:
    """importer -> {imported roloma module: first line}, over every module of roloma."""
    graph: dict[str, dict[str, int]] = {name: {} for name in MODULES}
    for importer, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for target, line in _targets(importer, tree):  # a missing module is reported below
            edges = graph[importer]
            chain = target.split(".")
            for n in range(2, len(chain) + 1):  # the packages on the way, then the module
                step = ".".join(chain[:n])
                implicit = n < len(chain)
                if implicit and (step not in PACKAGES or importer == step
                                 or importer.startswith(step + ".")):
                    continue
                if step != importer:
                    edges.setdefault(step, line)
                    if not implicit:
                        EXPLICIT.add((importer, step))
            if target == ROOT and importer != ROOT:
                edges.setdefault(ROOT, line)
                EXPLICIT.add((importer, ROOT))
    return graph


GRAPH = import_graph()


def _cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, {}):
            if w not in graph:
                continue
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
            if len(component) > 1:
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def _one_cycle(graph: dict[str, dict[str, int]], component: list[str]) -> list[str]:
    """One closed path through the first module of a strongly connected component."""
    members = set(component)
    start = component[0]
    # breadth-first search back to start, inside the component
    parents: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v]):
                if w not in members:
                    continue
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(parents[path[-1]])
                    return [start] + path[::-1][1:] + [start]
                if w not in parents:
                    parents[w] = v
                    nxt.append(w)
        frontier = nxt
    return component  # unreachable for a true component


def _edge(a: str, b: str) -> str:
    la, lb = layer_of(a), layer_of(b)
    return (f"{a} -> {b} (layer {la} {LAYER_NAMES[la]} -> layer {lb} {LAYER_NAMES[lb]}; "
            f"{MODULES[a].relative_to(SRC.parent)}:{GRAPH[a][b]})")


def test_every_module_has_a_layer() -> None:
    unlisted = sorted(m for m in MODULES if layer_of(m) is None)
    assert not unlisted, f"modules without a layer in LAYERS: {unlisted}"


def test_imports_exist() -> None:
    missing = sorted(f"{a} -> {b}" for a, edges in GRAPH.items() for b in edges if b not in MODULES)
    assert not missing, "imports of roloma modules that do not exist:\n" + "\n".join(missing)


def test_no_import_cycles() -> None:
    cycles = _cycles(GRAPH)
    lines = [" -> ".join(_one_cycle(GRAPH, c)) + f"   (component: {', '.join(c)})" for c in cycles]
    assert not cycles, f"{len(cycles)} import cycle(s) inside roloma:\n" + "\n".join(lines)


def test_imports_run_downwards() -> None:
    """Explicit imports only: an implied package ``__init__`` has its module's layer."""
    upward = [
        _edge(a, b)
        for a in sorted(GRAPH)
        for b in sorted(GRAPH[a])
        if (a, b) in EXPLICIT and b in MODULES and layer_of(a) is not None
        and layer_of(b) is not None and layer_of(b) > layer_of(a)
    ]
    assert not upward, (f"{len(upward)} import(s) from a lower layer to a higher one:\n"
                        + "\n".join(upward))


def test_root_package_is_lazy() -> None:
    """``roloma/__init__.py`` imports no roloma module at import time (its names are loaded on
    first use by ``__getattr__``), so ``import roloma.suf`` does not drag in the whole API."""
    path = MODULES[ROOT]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    eager = []
    for node in tree.body:  # module level only; imports inside functions run on demand
        if isinstance(node, ast.ImportFrom) and (node.level > 0 or (node.module or "").startswith(ROOT)):
            if _resolve(ROOT, node.module, node.level) != "roloma._version":
                eager.append(f"line {node.lineno}")
        elif isinstance(node, ast.Import) and any(a.name.startswith(ROOT) for a in node.names):
            eager.append(f"line {node.lineno}")
    assert not eager, f"roloma/__init__.py imports roloma modules eagerly at {eager}"


@pytest.mark.parametrize(
    ("importer", "module", "level", "expected"),
    [
        ("roloma.suf.analysis", "errors", 1, "roloma.suf.errors"),
        ("roloma.suf.analysis", "robot", 2, "roloma.robot"),
        ("roloma.suf", "analysis", 1, "roloma.suf.analysis"),
        ("roloma.library.store", None, 2, "roloma"),
        ("roloma.trajectory", "robot", 1, "roloma.robot"),
    ],
)
def test_relative_imports_resolve(importer: str, module: str | None, level: int, expected: str) -> None:
    """The resolver agrees with :func:`importlib.util.resolve_name` (an independent source)."""
    import importlib.util

    assert _resolve(importer, module, level) == expected
    assert importlib.util.resolve_name("." * level + (module or ""), _package_of(importer)) == expected


def test_detector_finds_a_planted_cycle_and_upward_edge() -> None:
    """The checks themselves fail on a known bad graph."""
    graph = {"roloma.robot": {"roloma.suf": 1}, "roloma.suf": {"roloma.robot": 1}, "roloma.errors": {}}
    assert _cycles(graph) == [["roloma.robot", "roloma.suf"]]
    assert _one_cycle(graph, ["roloma.robot", "roloma.suf"]) == ["roloma.robot", "roloma.suf", "roloma.robot"]
    assert layer_of("roloma.robot") < layer_of("roloma.suf.block")
    assert layer_of("roloma.suf.block") == layer_of("roloma.suf")
