"""The layering of design §3, read off the import statements of every module (top-level and
inside functions alike): no module cycle, and no import that points up or across."""
from __future__ import annotations

import ast

from .conftest import ROOT

PACKAGES = ("impact", "sph", "reference_fem", "comparisons", "studies", "jetbench")
# What each package may import of the project (design §3): impact at the bottom; the solvers
# on it and never each other; comparisons reads records, so no solver; studies and jetbench on top.
ALLOWED = {"impact": set(), "sph": {"impact"}, "reference_fem": {"impact"}, "comparisons": {"impact"},
           "studies": {"impact", "comparisons"}, "jetbench": set(PACKAGES) - {"jetbench"}}


def _modules() -> dict:
    return {f"{p}.{f.stem}": f for p in PACKAGES for f in (ROOT / p).glob("*.py")}


def _imports(modules) -> dict:
    """{module: the project's modules it imports}."""
    edges = {m: set() for m in modules}
    for m, path in modules.items():
        package = m.split(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                targets = [f"{package}.{node.module}"] if node.module else [f"{package}.{a.name}" for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            edges[m].update(t for t in targets if t in modules)
    return edges


def test_no_package_imports_up_or_across():
    edges = _imports(_modules())
    wrong = sorted((a, b) for a, bs in edges.items() for b in bs
                   if b.split(".")[0] != a.split(".")[0] and b.split(".")[0] not in ALLOWED[a.split(".")[0]])
    assert wrong == []


def test_no_module_import_cycle():
    edges = _imports(_modules())
    state = {}      # 1: on the path, 2: done

    def visit(m, path):
        state[m] = 1
        for t in sorted(edges[m]):
            if state.get(t) == 1:
                raise AssertionError(f"import cycle: {' -> '.join(path[path.index(t):] + [t])}")
            if t not in state:
                visit(t, path + [t])
        state[m] = 2

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])


def test_the_checks_see_a_cycle_and_an_upward_import(tmp_path, monkeypatch):
    """Negative control: a module graph with a cycle and an impact → sph edge fails both."""
    import pytest

    fake = {"impact.a": {"impact.b"}, "impact.b": {"impact.a", "sph.run"}, "sph.run": set()}
    monkeypatch.setattr(__import__(__name__, fromlist=["_imports"]), "_imports", lambda modules: fake)
    with pytest.raises(AssertionError, match="import cycle"):
        test_no_module_import_cycle()
    with pytest.raises(AssertionError):
        test_no_package_imports_up_or_across()
