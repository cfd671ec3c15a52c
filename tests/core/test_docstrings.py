"""The public API of the library modules below documents itself in one format (numpy style).

Every public function, class and method of these modules has a docstring; one that takes
arguments has a ``Parameters`` section, one that returns something a ``Returns`` (or, for a
generator, ``Yields``) section. Properties and ``@overload`` stubs are exempt (the property's
docstring is its return). Add a module here once all of its public API follows the format.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "gatsbi_cli"

MODULES = [
    "clearance.py",
    "documents.py",
    "fileio.py",
    "geo.py",
    "report.py",
    "report_table.py",
    "route_file.py",
    "segment.py",
    "grid/mapping.py",
    "gtsp/__init__.py",
    "gtsp/io.py",
    "inspect/models.py",
    "inspect/plan.py",
    "inspect/view.py",
    "logs/home.py",
    "logs/messages.py",
    "mission/__init__.py",
    "mission/writers.py",
    "sim/rosio.py",
    "sim/world.py",
]

EXEMPT_DECORATORS = {"property", "overload"}


def _sections(doc: str) -> set[str]:
    lines = doc.splitlines()
    return {
        a.strip()
        for a, b in zip(lines, lines[1:], strict=False)
        if b.strip() and set(b.strip()) == {"-"} and len(b.strip()) == len(a.strip())
    }


def _problems(fn: ast.FunctionDef, qual: str, method: bool) -> list[str]:
    doc = ast.get_docstring(fn)
    if not doc:
        return [f"{qual}: no docstring"]
    out = []
    a = fn.args
    names = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
    if method and names[:1] in (["self"], ["cls"]):
        names = names[1:]
    if a.vararg:
        names.append(a.vararg.arg)
    if a.kwarg:
        names.append(a.kwarg.arg)
    sec = _sections(doc)
    if names and "Parameters" not in sec:
        out.append(f"{qual}: takes {', '.join(names)} but has no Parameters section")
    returns = fn.returns is not None and ast.unparse(fn.returns) != "None"
    if returns and fn.name != "__init__" and not sec & {"Returns", "Yields"}:
        out.append(f"{qual}: returns {ast.unparse(fn.returns)} but has no Returns section")
    return out


def _decorator(d: ast.expr) -> str:
    return d.id if isinstance(d, ast.Name) else d.attr if isinstance(d, ast.Attribute) else ""


def _public_api(path: Path) -> list[tuple[ast.FunctionDef | ast.ClassDef, str, bool]]:
    tree = ast.parse(path.read_text())
    items: list[tuple[ast.FunctionDef | ast.ClassDef, str, bool]] = []
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and not node.name.startswith("_"):
            items.append((node, node.name, False))
        elif isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            items.append((node, node.name, False))
            for b in node.body:
                if not isinstance(b, ast.FunctionDef) or b.name.startswith("_"):
                    continue
                if not any(_decorator(d) in EXEMPT_DECORATORS for d in b.decorator_list):
                    items.append((b, f"{node.name}.{b.name}", True))
    return items


@pytest.mark.parametrize("module", MODULES)
def test_public_api_has_numpy_docstrings(module: str) -> None:
    path = PACKAGE / module
    problems: list[str] = []
    for node, qual, method in _public_api(path):
        if isinstance(node, ast.ClassDef):
            if not ast.get_docstring(node):
                problems.append(f"{qual}: no docstring")
        else:
            problems += _problems(node, qual, method)
    assert not problems, f"{module}:\n  " + "\n  ".join(problems)


def test_the_check_catches_a_bare_docstring() -> None:
    fn = ast.parse('def f(a: int) -> int:\n    """Add one."""\n    return a + 1\n').body[0]
    assert isinstance(fn, ast.FunctionDef)
    assert len(_problems(fn, "f", False)) == 2
    good = ast.parse(
        'def f(a: int) -> int:\n    """Add one.\n\n    Parameters\n    ----------\n    a : int\n'
        '\n    Returns\n    -------\n    int\n    """\n'
    ).body[0]
    assert isinstance(good, ast.FunctionDef) and _problems(good, "f", False) == []
