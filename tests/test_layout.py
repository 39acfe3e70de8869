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
    ("ridejax._aot", "ridejax.xla_options"):
        "_aot asks xla_options for quick_compile_options, and xla_options."
        "use_compilation_cache sets _aot's folder (_aot.py is another part's)",
    ("ridejax.adjoint", "ridejax.integrate"):
        "adjoint takes integrate._sample_out, and integrate calls adjoint (integrate.py "
        "is another part's)",
    ("ridejax.terrain", "ridejax.catalog"):
        "terrain.__getattr__ forwards catalog_dir to ridejax.catalog for bench_process "
        "(bench_process.py is another part's); goes when it imports ridejax.catalog",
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


def import_graph() -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """``(module_level, lazy)``: each module's ridejax imports at module level, and
    those only inside function bodies."""
    mods = _modules()
    top: dict[str, set[str]] = {}
    lazy: dict[str, set[str]] = {}

    for name, path in mods.items():
        is_pkg = path.name == "__init__.py"

        def targets(node) -> list[str]:
            if isinstance(node, ast.Import):
                return [a.name for a in node.names if a.name in mods]
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                src = ".".join(base + ([node.module] if node.module else []))
            else:
                src = node.module or ""
            if src not in mods:
                return []
            return [f"{src}.{a.name}" if f"{src}.{a.name}" in mods else src
                    for a in node.names]

        t, z = set(), set()

        def walk(node, in_function: bool) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.Import, ast.ImportFrom)):
                    (z if in_function else t).update(targets(child))
                walk(child, in_function or isinstance(
                    child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

        walk(ast.parse(path.read_text(), str(path)), False)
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
