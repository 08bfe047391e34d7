"""Unit tests of the package's layout: no import circle, no oversized module.

The import graph is read from the source (an AST scan, nothing imported):
every import of a trajscale module, at module level or inside a function
(a lazy import is a circle deferred, not removed), with relative imports
(``from . import cases``) resolved. Imports under ``if TYPE_CHECKING:`` do
not run and are left out, and so is an import of a package the module
sits in (``from .. import __version__``): Python imports a module's
packages before the module in any case.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1] / "trajscale"
#: Most lines a module of trajscale/ may have.
MAX_LINES = 700
#: Tighter limits of some modules (issue 23).
LIMITS = {"sweeps/spec.py": 500}


def _modules(root: pathlib.Path = ROOT) -> dict[str, pathlib.Path]:
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _is_type_checking(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")
    )


def _imports(tree: ast.AST):
    """Every import node, but those under ``if TYPE_CHECKING:``."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif not _is_type_checking(node):
            yield from _imports(node)


def _graph(modules: dict[str, pathlib.Path]) -> dict[str, set[str]]:
    """Module -> the trajscale modules it imports."""
    graph = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        found = set()
        for node in _imports(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
                continue
            target = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                target = ".".join(parts + ([node.module] if node.module else []))
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.add(sub if sub in modules else target)
        graph[name] = {
            m
            for m in found
            if m in modules and m != name and not name.startswith(m + ".")
        }
    return graph


def _circles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(component)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_scan_finds_a_circle_and_resolves_relative_imports(tmp_path):
    pkg = tmp_path / "trajscale"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("__version__ = '0'\n")
    (pkg / "a.py").write_text("def f():\n    from .sub import b\n")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "b.py").write_text(
        "from typing import TYPE_CHECKING\nfrom .. import __version__\n"
        "from ..a import f\nif TYPE_CHECKING:\n    from . import c\n"
    )
    (pkg / "sub" / "c.py").write_text("from . import b\n")
    graph = _graph(_modules(pkg))
    assert graph["trajscale.a"] == {"trajscale.sub.b"}
    assert graph["trajscale.sub.b"] == {"trajscale.a"}  # not the package, not c
    assert graph["trajscale.sub.c"] == {"trajscale.sub.b"}
    assert _circles(graph) == [{"trajscale.a", "trajscale.sub.b"}]


def test_no_import_circle():
    circles = [c for c in _circles(_graph(_modules()))]
    assert not circles, "import circles: " + "; ".join(
        " <-> ".join(sorted(c)) for c in circles
    )


@pytest.mark.parametrize(
    "path", sorted(_modules().values()), ids=lambda p: str(p.relative_to(ROOT))
)
def test_module_size(path):
    lines = len(path.read_text(encoding="utf-8").splitlines())
    name = path.relative_to(ROOT).as_posix()
    most = LIMITS.get(name, MAX_LINES)
    assert lines <= most, f"{name}: {lines} lines (at most {most})"
