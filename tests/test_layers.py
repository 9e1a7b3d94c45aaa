"""The layers: ``sensors`` is production code that sees what a crane gives it, ``scenes`` describes
the hall, ``harness`` renders and scores. Checked two ways, since each misses what the other sees:

* statically, every ``import`` in the source (inside functions too) and every
  ``importlib.import_module("...")``/``__import__("...")`` with a literal name;
* dynamically, a fresh interpreter imports every module of the layer and lists what got loaded.

And ``harness`` has no import cycle (module-level and lazy imports alike).
"""
from __future__ import annotations

import ast
import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: layer -> the top-level packages it must never import.
FORBIDDEN: dict[str, tuple[str, ...]] = {
    "sensors": ("harness", "scenes", "mitsuba", "drjit"),
    "scenes": ("harness", "sensors", "mitsuba", "drjit"),
    "harness/metrics": ("mitsuba", "drjit", "harness.render", "harness.camera", "harness.experiment"),
}


def imported_names(source: str) -> list[tuple[int, str]]:
    """Every module name the source imports, with its line: import statements anywhere in the file
    and literal-named ``importlib.import_module``/``__import__`` calls."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module))
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            f = node.func
            called = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            if called in ("import_module", "__import__"):
                out.append((node.lineno, node.args[0].value))
    return out


def violations(folder: Path, forbidden: tuple[str, ...]) -> list[str]:
    """``file:line imports name`` for every forbidden import under ``folder``."""
    bad = []
    for path in sorted(folder.rglob("*.py")):
        for line, name in imported_names(path.read_text(encoding="utf-8")):
            if any(name == f or name.startswith(f + ".") for f in forbidden):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {name}")
    return bad


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_no_forbidden_import_in_the_source(layer):
    assert violations(ROOT / layer, FORBIDDEN[layer]) == []


def test_the_static_check_catches_a_lazy_import_of_the_harness(tmp_path):
    """The check above can fail: a sensors module that imports the harness inside a function,
    through importlib, or as ``from harness import x`` is reported (a mutation of the real rule)."""
    pkg = tmp_path / "sensors"
    pkg.mkdir()
    (pkg / "ok.py").write_text("import numpy as np\nfrom sensors.common import Frame\n")
    (pkg / "lazy.py").write_text("def f():\n    from harness.render import backend\n    return backend\n")
    (pkg / "dyn.py").write_text("import importlib\nm = importlib.import_module('scenes.rig')\n")
    (pkg / "plain.py").write_text("from harness import seeds\n")
    global ROOT
    old, ROOT = ROOT, tmp_path
    try:
        bad = violations(pkg, FORBIDDEN["sensors"])
    finally:
        ROOT = old
    assert bad == ["sensors/dyn.py:2 imports scenes.rig", "sensors/lazy.py:2 imports harness.render",
                   "sensors/lazy.py:2 imports harness.render.backend", "sensors/plain.py:1 imports harness",
                   "sensors/plain.py:1 imports harness.seeds"]


_PROBE = """
import importlib, json, pkgutil, sys
pkg = importlib.import_module(sys.argv[1])
names = [pkg.__name__] + [m.name for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")]
for n in names:
    importlib.import_module(n)
print(json.dumps({"modules": names, "loaded": sorted(sys.modules)}))
"""


@pytest.mark.parametrize("package, forbidden", [
    ("sensors", FORBIDDEN["sensors"]),
    ("scenes", FORBIDDEN["scenes"]),
    ("harness.metrics", ("mitsuba", "drjit", "harness.render", "harness.camera")),
])
def test_importing_every_module_of_a_layer_loads_nothing_forbidden(package, forbidden):
    proc = subprocess.run([sys.executable, "-c", _PROBE, package], cwd=ROOT, capture_output=True, text=True,
                          check=True)
    report = json.loads(proc.stdout)
    assert len(report["modules"]) > 1
    loaded = [m for m in report["loaded"] if any(m == f or m.startswith(f + ".") for f in forbidden)]
    assert loaded == []


def _harness_import_graph() -> dict[str, set[str]]:
    """harness module -> the harness modules it imports (anywhere in the file); a package's
    ``__init__`` importing its own submodules is not counted as the submodules importing it."""
    import harness
    names = {"harness"} | {m.name for m in pkgutil.walk_packages(harness.__path__, "harness.")}
    files = {}
    for n in names:
        p = ROOT.joinpath(*n.split("."))
        files[n] = p / "__init__.py" if p.is_dir() else p.with_suffix(".py")

    def owner(name: str) -> str | None:
        while name and name not in names:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for n, path in files.items():
        deps = {owner(m) for _, m in imported_names(path.read_text(encoding="utf-8"))} - {None, n}
        graph[n] = {d for d in deps if not n.startswith(d + ".")}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, stack, on_stack, out, counter = {}, {}, [], set(), [], 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        x = stack.pop()
                        on_stack.discard(x)
                        comp.append(x)
                        if x == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
            elif w not in index:
                index[w] = low[w] = counter
                counter += 1
                stack.append(w)
                on_stack.add(w)
                work.append((w, iter(sorted(graph.get(w, ())))))
            elif w in on_stack:
                low[v] = min(low[v], index[w])
    return out


def test_harness_has_no_import_cycle():
    assert _cycles(_harness_import_graph()) == []


def test_the_cycle_check_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert _cycles(graph) == [["a", "b", "c"]]
