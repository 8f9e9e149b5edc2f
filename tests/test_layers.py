"""The package's layers, read from its imports (ast): core < model < backends < simulation < study
< the top (cli, api, __init__). A module imports only from its own layer or below, and no two
modules import each other, directly or round a circle. Lazy imports inside functions count."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "scara_qp"
LAYERS = ["core", "model", "backends", "simulation", "study", ""]  # "" is the top: cli, api


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> set[str]:
    """Every scara_qp module a file imports (absolute or relative; `from X import name` counts
    X.name where that is a module, else X)."""
    here = module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "scara_qp"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            elif node.module and node.module.split(".")[0] == "scara_qp":
                target = node.module
            else:
                continue
            names = {f"{target}.{a.name}" for a in node.names}
            submodules = names & MODULES.keys()
            found |= submodules
            if submodules != names:  # some name is the package's own: its __init__ runs too
                found.add(target)
    return {m for m in found if m in MODULES and m != here}


def layer(module: str) -> int:
    parts = module.split(".")
    name = parts[1] if len(parts) > 2 or (len(parts) == 2 and parts[1] in LAYERS) else ""
    return LAYERS.index(name)


MODULES = {module_name(p): p for p in PACKAGE.rglob("*.py")}
GRAPH = {m: imports(p) for m, p in MODULES.items()}


def test_every_module_sits_in_a_layer() -> None:
    top = {m for m in MODULES if layer(m) == len(LAYERS) - 1}
    assert top == {"scara_qp", "scara_qp.cli", "scara_qp.api"}


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_import_from_a_higher_layer(module: str) -> None:
    upward = sorted(t for t in GRAPH[module] if layer(t) > layer(module))
    assert not upward, f"{module} ({LAYERS[layer(module)] or 'top'}) imports {upward}"


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The circles of a directed graph: each strongly connected component of more than one node
    (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found: list[list[str]] = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                    break
                if child in on:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return found


def test_no_circle_between_modules() -> None:
    # a package __init__ imports its own modules by design; a module importing its package's
    # __init__ back would be a circle, and so counts
    assert cycles(GRAPH) == []


def test_the_checks_catch_what_they_claim() -> None:
    """The detectors on hand-made graphs: an upward edge and a three-module circle."""
    assert layer("scara_qp.study.harness") > layer("scara_qp.model.scenario")
    assert layer("scara_qp.cli") == len(LAYERS) - 1
    assert layer("scara_qp.backends") == LAYERS.index("backends")
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
