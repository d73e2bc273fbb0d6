"""The shape issue 11 set: no module under virgort/ over 400 lines, `Runtime` with at most
15 instance attributes, no function or method in the runtime or the detector over 40
lines. Read from the source with `ast`, so a change that breaks one fails here."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "virgort"
MAX_MODULE = 400
MAX_FUNCTION = 40
MAX_RUNTIME_ATTRS = 15


def _modules() -> list[Path]:
    return sorted(PKG.rglob("*.py"))


def test_no_module_is_over_400_lines() -> None:
    long = {str(p.relative_to(PKG)): n for p in _modules()
            if (n := len(p.read_text().splitlines())) > MAX_MODULE}
    assert not long, long


def _runtime_class() -> ast.ClassDef:
    tree = ast.parse((PKG / "runtime" / "runtime.py").read_text())
    return next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "Runtime")


def test_runtime_has_at_most_15_instance_attributes() -> None:
    attrs = {t.attr for node in ast.walk(_runtime_class())
             for t in (node.targets if isinstance(node, ast.Assign) else
                       [node.target] if isinstance(node, ast.AnnAssign | ast.AugAssign) else [])
             if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name)
             and t.value.id == "self"}
    assert len(attrs) <= MAX_RUNTIME_ATTRS, sorted(attrs)
    assert len(attrs) >= 5  # the walk sees the assignments at all


@pytest.mark.parametrize("room", ["runtime", "detector"])
def test_no_function_in_the_runtime_or_detector_is_over_40_lines(room: str) -> None:
    long = {}
    for path in sorted((PKG / room).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                assert node.end_lineno is not None
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION:
                    long[f"{path.name}:{node.name}"] = n
    assert not long, long
