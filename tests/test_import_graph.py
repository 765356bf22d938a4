"""The package's import graph: no cycle and no import from a lower layer to a higher one,
function-local imports included (the layers: :mod:`windrower_verify.layers`).

Read from the source with :mod:`ast` (nothing is imported): every ``import`` and
``from ... import`` anywhere in a module -- at the top, inside a function, under
``TYPE_CHECKING`` -- is an edge to the module it names (``from X import name`` to the
submodule ``X.name`` when there is one, else to ``X``).  A submodule's implicit run of its
parent package's ``__init__`` is not counted (as import-linter does not).
"""

from __future__ import annotations

import ast
from functools import lru_cache
from pathlib import Path

import pytest

import windrower_verify
from windrower_verify.layers import LAYERS, layer_of

ROOT = Path(windrower_verify.__file__).resolve().parent
PKG = "windrower_verify"


def _modules() -> dict[str, tuple[Path, bool]]:
    out = {}
    for f in sorted(ROOT.rglob("*.py")):
        parts = list(f.relative_to(ROOT.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join(parts)] = (f, is_pkg)
    return out


def _targets(mod: str, is_pkg: bool, node: ast.AST, mods) -> list[str]:
    names: list[str] = []
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names if a.name.split(".")[0] == PKG]
    elif isinstance(node, ast.ImportFrom):
        if node.level:
            base = mod.split(".") if is_pkg else mod.split(".")[:-1]
            base = base[:len(base) - (node.level - 1)]
            pre = ".".join(base + ([node.module] if node.module else []))
        else:
            pre = node.module or ""
        if pre.split(".")[0] != PKG:
            return []
        names = [f"{pre}.{a.name}" if f"{pre}.{a.name}" in mods else pre for a in node.names]
    out = []
    for t in names:
        while t not in mods and "." in t:
            t = t.rsplit(".", 1)[0]
        if t != mod:
            out.append(t)
    return out


@lru_cache(maxsize=1)
def _nodes() -> dict[str, list]:
    """module -> its import statements and calls of a bare name (parsed once for every test)."""
    out = {}
    for m, (f, _) in _modules().items():
        tree = ast.parse(f.read_text(encoding="utf-8"), filename=str(f))
        out[m] = [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))
                  or (isinstance(n, ast.Call) and isinstance(n.func, ast.Name))]
    return out


@lru_cache(maxsize=1)
def graph() -> dict[str, dict[str, int]]:
    """module -> {imported module: line of the first import}."""
    mods = _modules()
    edges: dict[str, dict[str, int]] = {}
    for m, nodes in _nodes().items():
        e: dict[str, int] = {}
        for node in nodes:
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for t in _targets(m, mods[m][1], node, mods):
                    e[t] = min(e.get(t, node.lineno), node.lineno)
        edges[m] = e
    return edges


def _cycles(edges) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = 0
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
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
    return out


def test_the_cycle_finder_finds_a_cycle():
    """The checker itself: a two-module circle and a three-module one are found, a chain is not."""
    assert _cycles({"a": {"b": 1}, "b": {"a": 1}, "c": {"a": 1}}) == [["a", "b"]]
    assert _cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {}}) == []


def test_the_graph_sees_function_local_and_relative_imports():
    """A function-local relative import is an edge (the cli draws figures only inside its commands)."""
    g = graph()
    assert "windrower_verify.figures.sweep" in g["windrower_verify.cli"]
    assert "windrower_verify.config.shipped" in g["windrower_verify.config.domains"]


def test_no_import_cycle():
    cycles = _cycles(graph())
    assert not cycles, "import cycles (function-local imports counted): " + "; ".join(
        " <-> ".join(c) for c in cycles)


def test_every_module_has_a_layer():
    missing = []
    for m in graph():
        try:
            layer_of(m)
        except KeyError:
            missing.append(m)
    assert not missing, f"add these modules to windrower_verify.layers.LAYERS: {missing}"


def _upward(edges) -> list[str]:
    up = []
    for m, targets in sorted(edges.items()):
        rank, name = layer_of(m)
        for t, line in sorted(targets.items()):
            r2, n2 = layer_of(t)
            if r2 > rank:
                up.append(f"{m} ({name}) line {line} imports {t} ({n2})")
    return up


def test_the_layer_check_finds_an_upward_import():
    """The checker itself: the configuration importing the command line is flagged, the
    reverse is not (the arrow ``catalogue -> analysis.exact_range`` of 0.2 would be)."""
    assert _upward({"windrower_verify.config.loader": {"windrower_verify.cli": 3}}) == [
        "windrower_verify.config.loader (base) line 3 imports windrower_verify.cli (faces)"]
    assert _upward({"windrower_verify.cli": {"windrower_verify.config.loader": 3}}) == []
    assert _upward({"windrower_verify.catalogue": {"windrower_verify.analysis.exact_range": 120}})


def test_no_import_from_a_lower_layer_to_a_higher_one():
    up = _upward(graph())
    assert not up, "imports up the layers of windrower_verify.layers:\n" + "\n".join(up)


@pytest.mark.parametrize("package", ["analysis", "sim"])
def test_analyses_and_sim_draw_and_print_nothing(package):
    """Faces out: analysis/ and sim/ import no matplotlib and call no print (the figures
    package draws, the cli prints)."""
    bad = []
    prefix = f"{PKG}.{package}"
    modules = [m for m in _nodes() if m == prefix or m.startswith(prefix + ".")]
    assert len(modules) > 5
    for m in modules:
        for node in _nodes()[m]:
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                if any(x.split(".")[0] == "matplotlib" for x in names):
                    bad.append(f"{m}:{node.lineno} imports matplotlib")
            elif node.func.id == "print":
                bad.append(f"{m}:{node.lineno} prints")
    assert not bad, bad


def test_the_layers_are_named_once():
    prefixes = [p for _, ps in LAYERS for p in ps]
    assert len(prefixes) == len(set(prefixes))
