"""docs/client.md kept in step with `virgort.client`: every public name is on the page,
every public class, function and method has a docstring, and the docstrings are in one
style (numpy: section names underlined with dashes; no Google `Args:` sections)."""

from __future__ import annotations

import inspect
import re
from collections.abc import Iterator
from typing import Any

import pytest

import virgort.client as vc
from tests.helpers import ROOT
from virgort.client import bridge, errors, fleet, missions, robot, streams, wire

DOC = (ROOT / "docs" / "client.md").read_text()
MODULES = (vc, bridge, errors, fleet, missions, robot, streams, wire)
SECTIONS = ("Parameters", "Returns", "Yields", "Raises", "Attributes")
GOOGLE = re.compile(r"^\s*(Args|Arguments|Returns|Raises|Yields|Attributes):\s*$", re.M)


def _in_backticks(name: str) -> bool:
    return re.search(rf"`[^`\n]*\b{re.escape(name)}\b[^`\n]*`", DOC) is not None


def _public_members(cls: type) -> Iterator[tuple[str, Any]]:
    """Its public methods and properties, inherited ones included."""
    seen: set[str] = set()
    for klass in cls.__mro__[:-1]:
        for name, member in vars(klass).items():
            if name.startswith("_") or name in seen:
                continue
            if inspect.isfunction(member) or isinstance(member, property):
                seen.add(name)
                yield name, member


def _documented() -> Iterator[tuple[str, Any]]:
    """Every public class and function of the package's modules, and their methods."""
    seen: set[int] = set()
    for mod in MODULES:
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if not (inspect.isclass(obj) or inspect.isfunction(obj)) or id(obj) in seen:
                continue
            seen.add(id(obj))
            yield f"{mod.__name__}.{name}", obj
            if inspect.isclass(obj):
                for mname, member in _public_members(obj):
                    yield f"{mod.__name__}.{name}.{mname}", member


@pytest.mark.parametrize("name", vc.__all__)
def test_every_public_name_is_on_the_page(name: str) -> None:
    assert _in_backticks(name), f"docs/client.md does not mention `{name}`"


@pytest.mark.parametrize("cls", [vc.Robot, vc.Fleet, vc.Connection])
def test_every_public_method_is_on_the_page(cls: type) -> None:
    missing = [f"{cls.__name__}.{n}" for n, _ in _public_members(cls)
               if not _in_backticks(f"{cls.__name__}.{n}")]
    assert not missing, f"docs/client.md does not mention {missing}"


def test_every_public_object_has_a_numpy_style_docstring() -> None:
    found = list(_documented())
    assert len(found) > 50  # the walk reaches the methods, not just the modules
    bad: list[str] = []
    for qual, obj in found:
        doc = inspect.getdoc(obj.fget if isinstance(obj, property) else obj)
        if not doc:
            bad.append(f"{qual}: no docstring")
            continue
        if GOOGLE.search(doc):
            bad.append(f"{qual}: Google-style section")
        lines = doc.splitlines()
        for i, line in enumerate(lines):
            if line.strip() in SECTIONS and (i + 1 >= len(lines) or set(
                    lines[i + 1].strip()) != {"-"}):
                bad.append(f"{qual}: section {line.strip()!r} not underlined")
    assert not bad, bad
