"""The size rules of docs/DESIGN.md, "Architecture": no function over 60 lines and none over 10 parameters,
except compiled kernels, which may be long where their docstring says the length is for speed and take many
values only packed in one record."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "w2l_mission"
MAX_LINES = 60
MAX_PARAMETERS = 10


def functions():
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield path.relative_to(PACKAGE.parent), node


def compiled(node) -> bool:
    return any("jit" in ast.unparse(d) for d in node.decorator_list)


def parameter_count(node) -> int:
    a = node.args
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
    extra = (a.vararg is not None) + (a.kwarg is not None)
    return len(names) + extra - (1 if names[:1] in (["self"], ["cls"]) else 0)


def says_length_is_for_speed(node) -> bool:
    doc = (ast.get_docstring(node) or "").lower()
    return "for speed" in doc


def test_no_function_is_longer_than_the_rule_allows():
    long = [f"{path}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)"
            for path, node in functions()
            if node.end_lineno - node.lineno + 1 > MAX_LINES and not (compiled(node) and says_length_is_for_speed(node))]
    assert long == []


def test_no_function_takes_more_parameters_than_the_rule_allows():
    wide = [f"{path}:{node.lineno} {node.name} ({parameter_count(node)} parameters)"
            for path, node in functions() if parameter_count(node) > MAX_PARAMETERS]
    assert wide == []
