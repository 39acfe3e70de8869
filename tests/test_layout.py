"""The package's import graph has no circle (issue 20).

The graph is read from the source with :mod:`ast`, nothing is imported: a node per module
of ``ridejax/`` (the package itself is the node ``ridejax``, its ``__init__``), an edge
``a -> b`` when ``a`` imports ``b`` (``import ridejax.b``, ``from . import b``,
``from .b import x``; ``from . import x`` with ``x`` not a module is an edge to the
package).  Two graphs are checked:

* Module-level imports (anything outside a function body, ``if`` blocks included): no
  cycle at all.  A cycle there is an import that works or fails by the order modules
  happen to be imported in.
* Module-level and function-level (lazy) imports together: no cycle either, except the
  imports named in ``PENDING`` with their reason.  A lazy import runs when the function
  does, after every module has loaded, so it cannot fail for order; it still makes two
  modules each need the other, which is the circle the issue is about (``terrain`` read
  the catalog through ``cards``, which builds ``Terrain``).  Edges *into* the package
  node from a function body are left out: at call time ``ridejax/__init__`` has run,
  and reading an attribute of it (``from . import __version__``) orders nothing, while
  ``__init__`` imports every public module and would close a circle with any of them.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "ridejax"

PENDING: dict[tuple[str, str], str] = {
}
"""Function-level imports left out of the second graph until the part of issue 20 that
may edit their modules: ``(importer, imported): why``."""


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = p.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _source(name: str, is_pkg: bool, node: ast.ImportFrom) -> str:
    """The module a ``from ... import`` in module ``name`` reads from."""
    if not node.level:
        return node.module or ""
    base = name.split(".") if is_pkg else name.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _targets(mods, name: str, is_pkg: bool, node) -> list[str]:
    """The ridejax modules an import statement in module ``name`` makes it need."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name in mods]
    src = _source(name, is_pkg, node)
    if src not in mods:
        return []
    return [f"{src}.{a.name}" if f"{src}.{a.name}" in mods else src for a in node.names]


def _walk(node, in_function: bool = False):
    """``(import statement, inside a function body)`` for every import under ``node``."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            yield child, in_function
        yield from _walk(child, in_function or isinstance(
            child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))


def import_graph() -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """``(module_level, lazy)``: each module's ridejax imports at module level, and
    those only inside function bodies."""
    mods = _modules()
    top: dict[str, set[str]] = {}
    lazy: dict[str, set[str]] = {}
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        t, z = set(), set()
        for node, in_function in _walk(ast.parse(path.read_text(), str(path))):
            (z if in_function else t).update(_targets(mods, name, is_pkg, node))
        top[name] = t - {name}
        lazy[name] = z - t - {name, "ridejax"}
    return top, lazy


def cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[frozenset[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(frozenset(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_at_module_level():
    top, _ = import_graph()
    assert len(top) > 40  # the walk found the package
    assert cycles(top) == []


def test_no_import_cycle_counting_lazy_imports():
    top, lazy = import_graph()
    both = {m: top[m] | {w for w in lazy[m] if (m, w) not in PENDING} for m in top}
    assert [sorted(c) for c in cycles(both)] == []
    assert all(w in lazy[m] for m, w in PENDING), "a pending import went: drop it here"


def test_the_graph_sees_lazy_imports():
    """The walk finds a known function-level import (else the second test proves
    nothing)."""
    _, lazy = import_graph()
    assert "ridejax.reference" in lazy["ridejax.run"]


def test_readme_layout_names_every_module():
    """The README's Layout section names each module of ``ridejax/`` (top level; the
    subcommands are ``ridejax/commands/``) and no module that is gone."""
    import re

    readme = (PACKAGE.parent / "README.md").read_text()
    layout = readme[readme.index("## Layout"):]
    layout = layout[: layout.index("\n## ", 1)]
    named = set(re.findall(r"^ridejax/(\w+)\.py", layout, flags=re.M))
    have = {p.stem for p in PACKAGE.glob("*.py")} - {"__init__"}
    assert sorted(have - named) == [], "modules missing from the README's Layout"
    assert sorted(named - have) == [], "the README's Layout names modules that are gone"


PENDING_PRIVATE: dict[tuple[str, str], str] = {
}
"""Private names still imported across modules, until the part of issue 20 that may edit
their owners gives them public names: ``(importer, owner.name): why``."""


def test_no_private_name_imported_from_another_module():
    """``from .x import _name`` across modules only for the pending ones.  A module whose
    own name starts with ``_`` (``ridejax._io``, ``_columns``, ``_aot``, ...) is an
    internal interface: importing it, or public names from it, is fine.  Attribute
    access (``x._name``) is not seen by this check."""
    mods = _modules()
    found = set()
    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(node, ast.ImportFrom):
                continue
            src = _source(name, is_pkg, node)
            if src not in mods:
                continue
            for a in node.names:
                if (a.name.startswith("_") and not a.name.startswith("__")
                        and f"{src}.{a.name}" not in mods):
                    found.add((name, f"{src}.{a.name}"))
    assert sorted(found - set(PENDING_PRIVATE)) == []
    assert sorted(set(PENDING_PRIVATE) - found) == [], "a pending import went: drop it here"
