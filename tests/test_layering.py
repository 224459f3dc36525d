"""The architecture's layering (docs/DESIGN.md, "Architecture") holds: no module imports a higher layer, and
no two modules import each other, counting the imports made inside functions."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "w2l_mission"

# Lowest first; a module belongs to the first prefix that matches its dotted name (without `w2l_mission.`).
LAYERS = (
    ("errors", "constants", "params", "signals", "_cache", "ziggurat", "solver.interface", "resources", "s57",
     "model_registry"),
    ("config", "outputs"),
    ("geo", "export"),
    ("scenario",),
    ("solver", "problems"),
    ("sim",),
    ("plan",),
    ("study", "review"),
    ("app",),
    ("commands", "cli", "__main__"),
)


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of(name: str) -> int:
    for level, prefixes in enumerate(LAYERS):
        if any(name == p or name.startswith(p + ".") for p in prefixes):
            return level
    raise AssertionError(f"module {name or 'w2l_mission'} has no layer: add it to LAYERS and DESIGN")


def imported_modules(path: Path, known: set[str]) -> set[str]:
    here = module_name(path)
    package = here if path.name == "__init__.py" else here.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".") if package else []
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            elif node.module and node.module.startswith("w2l_mission"):
                target = node.module.removeprefix("w2l_mission").lstrip(".")
            else:
                continue
            candidates = [target] + [f"{target}.{a.name}".lstrip(".") for a in node.names]
        elif isinstance(node, ast.Import):
            candidates = [a.name.removeprefix("w2l_mission").lstrip(".") for a in node.names
                          if a.name.startswith("w2l_mission")]
        else:
            continue
        found |= {c for c in candidates if c in known and c != here}
    return found


def import_graph() -> dict[str, set[str]]:
    paths = sorted(PACKAGE.rglob("*.py"))
    known = {module_name(p) for p in paths}
    return {module_name(p): imported_modules(p, known) for p in paths}


def test_no_module_imports_a_higher_layer():
    upward = [f"{m} (layer {layer_of(m)}) imports {d} (layer {layer_of(d)})"
              for m, deps in import_graph().items() if m for d in deps if d and layer_of(d) > layer_of(m)]
    assert upward == []


def test_no_import_cycle():
    graph = import_graph()
    state: dict[str, int] = {}
    cycles = []

    def visit(node, stack):
        state[node] = 1
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                cycles.append(" -> ".join(stack[stack.index(nxt):] + [nxt]))
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert cycles == []


@pytest.mark.parametrize("name, expected", [("geo.grid", 2), ("commands.plan", 9), ("solver.interface", 0)])
def test_layers_are_read_from_the_table(name, expected):
    assert layer_of(name) == expected
