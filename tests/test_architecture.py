"""The floor plan of ``docs/architecture.md``: no import cycle, no import up the layers.

The imports of ``src/hinfwalk`` are read with :mod:`ast`, at module level and inside
functions, absolute and relative, plus ``importlib.import_module`` with a literal name.
The layer order is parsed from the table in ``docs/architecture.md`` (its one statement).
Negative controls: in a temporary copy of the package, an added upward import and an
added cycle are both caught, and a top-level module the table does not place is named.
"""

from __future__ import annotations

import ast
import functools
import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "src" / "hinfwalk"
DOC = ROOT / "docs" / "architecture.md"


# ----------------------------------------------------------------------------- reading
def modules(pkg: Path) -> dict[str, tuple[Path, bool]]:
    """Dotted name -> (file, is_package) of every module under ``pkg``."""
    out = {}
    for path in sorted(pkg.rglob("*.py")):
        parts = list(path.relative_to(pkg.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join(parts)] = (path, is_pkg)
    return out


def _literal_import_module(node: ast.AST) -> str | None:
    """``importlib.import_module("x")`` / ``import_module("x")`` with a literal name."""
    if not (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)):
        return None
    f = node.func
    name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
    return node.args[0].value if name == "import_module" else None


def import_graph(pkg: Path) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (anywhere in its body).

    ``from a.b import c`` counts as an import of ``a.b.c`` when that is a module, else of
    ``a.b``. Imports of the package root itself are left out (Python loads it before any
    of its modules; ``docs/architecture.md``, "Layers").
    """
    top = pkg.name
    mods = modules(pkg)
    graph: dict[str, set[str]] = {}
    for name, (path, is_pkg) in mods.items():
        base = name if is_pkg else name.rpartition(".")[0]
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    parts = base.split(".")
                    parts = parts[: len(parts) - (node.level - 1)]
                    src = ".".join(parts + ([node.module] if node.module else []))
                else:
                    src = node.module or ""
                targets = [f"{src}.{a.name}" if f"{src}.{a.name}" in mods else src
                           for a in node.names]
            else:
                lit = _literal_import_module(node)
                targets = [lit] if lit else []
            for t in targets:
                while t and t not in mods:  # `import a.b.c` where c is a name
                    t = t.rpartition(".")[0]
                if t and t != top and t != name and t.split(".")[0] == top:
                    found.add(t)
        graph[name] = found
    return graph


def layers(doc: Path = DOC) -> dict[str, int]:
    """Top-level name (``design``, ``errors``, the root ``hinfwalk``) -> layer index."""
    text = doc.read_text()
    m = re.search(r"<!-- layers.*?-->\n(.*?)<!-- /layers -->", text, re.S)
    assert m, f"{doc} has no layer table between '<!-- layers' and '<!-- /layers -->'"
    rows = [r for r in m.group(1).strip().splitlines()[2:] if r.startswith("|")]
    out: dict[str, int] = {}
    for i, row in enumerate(rows):
        cells = [c.strip() for c in row.strip("|").split("|")]
        for name in re.findall(r"`([^`]+)`", cells[1]):
            assert name not in out, f"{name} is placed twice in the layer table"
            out[name] = i
    return out


def layer_of(module: str, table: dict[str, int]) -> int | None:
    parts = module.split(".")
    return table.get(parts[1] if len(parts) > 1 else parts[0])


def unplaced(graph: dict[str, set[str]], table: dict[str, int]) -> list[str]:
    return sorted(m for m in graph if layer_of(m, table) is None)


def upward(graph: dict[str, set[str]], table: dict[str, int]) -> list[tuple[str, str]]:
    """Imports ``(a, b)`` where ``b`` sits in a higher layer than ``a``."""
    bad = []
    for a, outs in graph.items():
        la = layer_of(a, table)
        for b in outs:
            lb = layer_of(b, table)
            if la is not None and lb is not None and lb > la:
                bad.append((a, b))
    return sorted(bad)


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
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
    return sorted(out)


# ----------------------------------------------------------------------------- the plan
@functools.lru_cache(maxsize=1)
def _package_graph() -> dict[str, frozenset[str]]:
    return {k: frozenset(v) for k, v in import_graph(PKG).items()}


def test_the_layer_table_places_every_top_level_module():
    graph = _package_graph()
    table = layers()
    assert {"lti", "model", "design", "analysis", "simulate", "hinfwalk"} <= set(table)
    assert table["lti"] < table["model"] < table["interop"] < table["design"]
    assert table["design"] < table["analysis"] < table["simulate"] < table["commands"]
    assert not unplaced(graph, table), (
        f"modules that docs/architecture.md's layer table does not place: "
        f"{unplaced(graph, table)}")


def test_no_import_runs_up_the_layers():
    bad = upward(_package_graph(), layers())
    assert not bad, "imports up the layer order of docs/architecture.md:\n" + "\n".join(
        f"  {a} -> {b}" for a, b in bad)


def test_no_import_cycle():
    found = cycles(_package_graph())
    assert not found, "import cycles (module-level or inside functions):\n" + "\n".join(
        "  " + " <-> ".join(c) for c in found)


def private_imports(pkg: Path) -> list[tuple[str, str, str]]:
    """(importer, module, name) of every private name imported across subpackages.

    A name with a leading underscore is private to its subpackage (``hinfwalk.design``,
    ``hinfwalk.simulate``, ...): modules of one subpackage may share it, another
    subpackage may not import it. A private *module* of the package root
    (``hinfwalk._io``, ``hinfwalk._progress``) is the package's own and may be imported
    from anywhere in it.
    """
    mods = modules(pkg)
    top = pkg.name
    out = []
    for name, (path, is_pkg) in mods.items():
        parts = name.split(".")
        base = parts if is_pkg else parts[:-1]
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.ImportFrom):
                continue
            if node.level:
                target = base[:len(base) - (node.level - 1)] + (
                    node.module.split(".") if node.module else [])
            else:
                target = (node.module or "").split(".")
            if target[0] != top:
                continue
            for alias in node.names:
                n = alias.name
                if not n.startswith("_") or n.startswith("__"):
                    continue
                if ".".join([*target, n]) in mods:  # a module, not a name
                    continue
                own = parts[1] if len(parts) > 1 else ""
                theirs = target[1] if len(target) > 1 else ""
                if own != theirs:
                    out.append((name, ".".join(target), n))
    return out


def test_no_private_name_crosses_a_subpackage():
    found = private_imports(PKG)
    assert not found, "private names imported from another subpackage (make them public):\n" + (
        "\n".join(f"  {a} imports {m}.{n}" for a, m, n in found))


# ----------------------------------------------------------------------------- controls
@pytest.fixture
def pkg_copy(tmp_path):
    dst = tmp_path / "hinfwalk"
    shutil.copytree(PKG, dst, ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    return dst


def _append(path: Path, text: str) -> None:
    path.write_text(path.read_text() + text)


def test_an_added_upward_import_is_caught(pkg_copy):
    table = layers()
    before = set(upward(_package_graph(), table))  # the copy, before the edit
    # a function-level relative import from the bottom layer into the designs
    _append(pkg_copy / "lti" / "statespace.py", "\n\ndef _up():\n    from ..design import api\n")
    # and an absolute one from the model into the analysis
    _append(pkg_copy / "model" / "linear.py",
            "\n\ndef _up2():\n    import hinfwalk.analysis.brl\n")
    added = set(upward(import_graph(pkg_copy), table)) - before
    assert added == {("hinfwalk.lti.statespace", "hinfwalk.design.api"),
                     ("hinfwalk.model.linear", "hinfwalk.analysis.brl")}


def test_an_added_cycle_is_caught(pkg_copy):
    before = cycles(_package_graph())  # the copy, before the edit
    # _io imports errors at module level; errors importing _io inside a function closes it
    _append(pkg_copy / "errors.py", "\n\ndef _cycle():\n    from hinfwalk import _io\n")
    # importlib with a literal name counts too
    _append(pkg_copy / "lti" / "norms.py",
            "\n\ndef _cycle2():\n    import importlib\n\n"
            "    return importlib.import_module('hinfwalk.lti.sampled')\n")
    after = cycles(import_graph(pkg_copy))
    new = [c for c in after if c not in before]
    assert ["hinfwalk._io", "hinfwalk.errors"] in new
    assert ["hinfwalk.lti.norms", "hinfwalk.lti.sampled"] in new


def test_an_unplaced_top_level_module_is_named():
    graph = {**_package_graph(), "hinfwalk.newthing": frozenset({"hinfwalk.errors"})}
    assert unplaced(graph, layers()) == ["hinfwalk.newthing"]


def test_the_reader_sees_what_grep_would_miss():
    """Independent route: the known function-level and relative imports are in the graph."""
    graph = _package_graph()
    # function-level (inside Controller.to_control)
    assert "hinfwalk.interop" in graph["hinfwalk.design.types"]
    # from-import of a module (`from hinfwalk.design import certificate as cert_mod`)
    assert "hinfwalk.design.certificate" in graph["hinfwalk.design.api"]
    # the root's imports are kept; imports of the root are not
    assert "hinfwalk.model.linear" in graph["hinfwalk"]
    assert "hinfwalk" not in graph["hinfwalk.distributed"]


def test_an_added_private_import_across_subpackages_is_caught(pkg_copy):
    assert private_imports(pkg_copy) == []  # the copy, before the edit
    _append(pkg_copy / "simulate" / "linear.py",
            "\n\ndef _peek():\n    from ..design.sampled.problem import _private_thing\n")
    # within one subpackage a private name may be shared: not reported
    _append(pkg_copy / "design" / "api.py",
            "\n\ndef _peek2():\n    from .sampled.problem import _private_thing\n")
    assert private_imports(pkg_copy) == [
        ("hinfwalk.simulate.linear", "hinfwalk.design.sampled.problem", "_private_thing")]
