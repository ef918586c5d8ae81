"""The package layering the README's architecture section describes: no import circle between
packages, and the lower packages import nothing above them (every import counts, also those inside
functions)."""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "vexm_bt"
PACKAGES = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())


def unit_of(module: str) -> str | None:
    """The unit an import lands in: a package (``sim``) or a top-level module (``runtime``)."""
    parts = module.split(".")
    if parts[0] != "vexm_bt" or len(parts) == 1:
        return None
    return parts[1]


def imports_in(source: str, package: list[str]) -> set[str]:
    """Every vexm_bt module a source file in ``package`` (e.g. ["vexm_bt", "sim"]) imports, at its top or in a function."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            module = ".".join([*base, node.module] if node.module else base)
            found.add(module)
            found |= {f"{module}.{a.name}" for a in node.names}  # `from vexm_bt import cli` imports vexm_bt.cli
    return {m for m in found if m.startswith("vexm_bt.")}


def imports_of(path: Path) -> set[str]:
    return imports_in(path.read_text(encoding="utf-8"), list(path.relative_to(PACKAGE.parent).parts[:-1]))


@functools.cache
def unit_graph() -> dict[str, dict[str, set[str]]]:
    """unit -> {imported unit -> the files that import it}, between different units only."""
    graph: dict[str, dict[str, set[str]]] = {}
    for path in PACKAGE.rglob("*.py"):
        src = unit_of(".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts))
        for module in imports_of(path):
            dst = unit_of(module)
            if dst is not None and dst != src and ((PACKAGE / dst).exists() or (PACKAGE / f"{dst}.py").exists()):
                graph.setdefault(src, {}).setdefault(dst, set()).add(str(path.relative_to(PACKAGE.parent)))
    return graph


def cycles(graph) -> list[list[str]]:
    """The strongly connected components with more than one unit (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, {}):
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


def test_there_is_no_import_circle_between_packages():
    graph = {u: edges for u, edges in unit_graph().items() if u in PACKAGES}
    graph = {u: {d: f for d, f in edges.items() if d in PACKAGES} for u, edges in graph.items()}
    assert cycles(graph) == []


def test_there_is_no_import_circle_between_packages_and_top_level_modules():
    assert cycles(unit_graph()) == []


# what each lower package must not import (the layers above it)
ABOVE = {
    "drivers": {"planning", "vision", "robot", "sim", "search", "worlds", "bt", "run", "serve", "dataset", "experiment", "report", "cli", "trees"},
    "planning": {"vision", "robot", "sim", "search", "worlds", "bt", "run", "serve", "dataset", "experiment", "report", "cli", "trees"},
    "vision": {"robot", "sim", "search", "worlds", "bt", "run", "serve", "dataset", "experiment", "report", "cli", "trees"},
    "robot": {"sim", "search", "worlds", "bt", "run", "serve", "dataset", "experiment", "report", "cli", "trees", "runtime", "executive"},
    "sim": {"vision", "search", "worlds", "bt", "run", "serve", "dataset", "experiment", "report", "cli", "trees", "runtime", "executive"},
    "search": {"worlds", "bt", "run", "serve", "dataset", "experiment", "report", "cli", "trees"},
    "worlds": {"bt", "run", "serve", "dataset", "experiment", "report", "cli", "trees", "runtime", "executive"},
}


@pytest.mark.parametrize("low", sorted(ABOVE))
def test_a_lower_package_imports_nothing_above_it(low):
    edges = unit_graph().get(low, {})
    bad = {dst: sorted(files) for dst, files in edges.items() if dst in ABOVE[low]}
    assert bad == {}


def readme_layers() -> dict[str, int]:
    """unit -> its row in the README's architecture table (the rows are the layers, lowest first)."""
    text = (PACKAGE.parent / "README.md").read_text(encoding="utf-8")
    rows = [line for line in text.split("## Architecture", 1)[1].split("\n## ", 1)[0].splitlines() if line.startswith("| `")]
    return {name.rstrip("/").removesuffix(".py"): i for i, row in enumerate(rows) for name in re.findall(r"`([\w./]+)`", row.split("|")[1])}


def test_the_readme_table_is_in_layer_order_and_names_every_unit():
    layers = readme_layers()
    graph = unit_graph()
    assert sorted(set(graph) - set(layers) - {"__init__", "__main__"}) == []
    upward = sorted(f"{src} -> {dst}" for src, edges in graph.items() for dst in edges
                    if src in layers and dst in layers and layers[dst] > layers[src])
    assert upward == []


def test_the_checks_see_imports_inside_functions_and_find_a_circle():
    source = "import os\nfrom vexm_bt import cli\ndef f():\n    from vexm_bt.sim import scene\n    from .stream import x\n"
    found = imports_in(source, ["vexm_bt", "vision"])
    assert {"vexm_bt.cli", "vexm_bt.sim.scene", "vexm_bt.vision.stream"} <= found and "os" not in found
    assert cycles({"a": {"b": set()}, "b": {"c": set()}, "c": {"a": set()}, "d": {"a": set()}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b": set()}, "b": {}}) == []
