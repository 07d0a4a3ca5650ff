"""The package's imports go one way (docs/architecture.md): no import circle, counting the
imports inside functions too, and no layer imports a layer above it."""

from __future__ import annotations

import ast
from pathlib import Path

import flexarm

ROOT = Path(flexarm.__file__).parent

#: layer of each top-level part (docs/architecture.md); a module may import its own layer
#: and the layers below
LAYER = {
    "status": 0, "errors": 0, "_validation": 0, "_io": 0, "_nbutil": 0, "_simd": 0,
    "model": 1, "control": 2, "sim": 3, "experiments": 4,
    "sweep": 5, "benchmark": 5, "gym": 5, "rig": 5,
    "plotting": 6, "cli": 6, "workflows": 6, "__main__": 6, "__init__": 6,
}  # fmt: skip
#: leaf modules any layer may use: they import nothing of flexarm (the figures' colours)
LEAVES = {"plotting.style"}
#: the imports across layer 5 that the architecture allows (the benchmark runs its chunks
#: on the sweeps' store)
ALLOWED_SIDEWAYS = {("benchmark", "sweep")}


def _modules() -> dict[str, Path]:
    out = {}
    for f in ROOT.rglob("*.py"):
        parts = f.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def _runtime_nodes(tree: ast.AST):
    """Every node of ``tree`` except those under ``if TYPE_CHECKING:`` (annotations only)."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            test = getattr(child, "test", None)
            if isinstance(child, ast.If) and ast.unparse(test).endswith("TYPE_CHECKING"):
                todo.extend(child.orelse)
                continue
            todo.append(child)


def _imports(mods: dict[str, Path]) -> dict[str, set[str]]:
    """module -> the flexarm modules it imports anywhere (top level or in a function)."""
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, f in mods.items():
        pkg = m if f.name == "__init__.py" else m.rpartition(".")[0]
        for node in _runtime_nodes(ast.parse(f.read_text(encoding="utf-8"))):
            targets = []
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".") if pkg else []
                    base = base[: len(base) - (node.level - 1)]
                    mod = ".".join([*base, *([node.module] if node.module else [])])
                elif node.module and node.module.startswith("flexarm"):
                    mod = node.module.removeprefix("flexarm").lstrip(".")
                else:
                    continue
                targets.append(mod)
                targets += [f"{mod}.{a.name}".lstrip(".") for a in node.names]
            elif isinstance(node, ast.Import):
                targets += [
                    a.name.removeprefix("flexarm").lstrip(".")
                    for a in node.names
                    if a.name.startswith("flexarm.")
                ]
            for t in targets:
                # a package's __init__ is a namespace, not a dependency of its submodules
                if t in mods and t != m and mods[t].name != "__init__.py":
                    graph[m].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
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


def test_the_leaves_import_nothing_of_flexarm():
    graph = _imports(_modules())
    assert {leaf: graph[leaf] for leaf in LEAVES} == {leaf: set() for leaf in LEAVES}


def test_the_graph_sees_imports_inside_functions():
    graph = _imports(_modules())
    # flexarm.cli imports the workflows inside its command functions only
    assert "workflows" in graph["cli"]
    assert "sim.result" in graph["sim.batch"]


def test_no_import_circle():
    assert _cycles(_imports(_modules())) == []


def test_no_layer_imports_a_layer_above_it():
    bad = []
    for m, targets in _imports(_modules()).items():
        top = m.split(".")[0] if m else "__init__"
        for t in targets:
            other = t.split(".")[0]
            if other == top or t in LEAVES:
                continue
            up = LAYER[other] > LAYER[top]
            sideways = LAYER[other] == LAYER[top] == 5 and (top, other) not in ALLOWED_SIDEWAYS
            if up or sideways:
                bad.append(f"{m} -> {t}")
    assert bad == []


def test_a_circle_is_found():
    toy = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(toy) == [["a", "b", "c"]]
