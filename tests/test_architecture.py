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
    """{dotted module name: its file} of every module of the packages, subpackages included
    (`comparisons.vv.checks`; a subpackage's __init__ is the subpackage itself)."""
    out = {}
    for p in PACKAGES:
        for f in (ROOT / p).rglob("*.py"):
            parts = f.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" and len(parts) > 2 else parts)] = f
    return out


def _imports(modules) -> dict:
    """{module: the project's modules it imports}."""
    edges = {m: set() for m in modules}
    for m, path in modules.items():
        # The package a relative import starts from: the module's own (its subpackage, if any).
        here = m.split(".") if path.name == "__init__.py" else m.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level >= 1:
                base = ".".join(here[:len(here) - node.level + 1])
                if node.module:
                    targets = [f"{base}.{node.module}"] + [f"{base}.{node.module}.{a.name}" for a in node.names]
                else:
                    targets = [f"{base}.{a.name}" for a in node.names]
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


def _named_in_design() -> dict:
    """{package: the module names design §3 gives it}: `pkg/x.py` anywhere in §3 names x of
    pkg; a bare `x.py` names x of the package whose paragraph (**`pkg/`**) it stands in."""
    import re

    text = (ROOT / "docs" / "design.md").read_text()
    section = text[text.index("## 3. Architecture"):text.index("### Run records")]
    named = {p: set() for p in PACKAGES}
    parts = re.split(r"\*\*`(\w+)/`\*\*", section)
    for i in range(1, len(parts), 2):
        for qualifier, name in re.findall(r"(?<![\w.])(?:(\w+)/(?:\w+/)?)?(\w+)\.py\b", parts[i + 1]):
            named.setdefault(qualifier or parts[i], set()).add(name)
    return named


def test_design_section_3_names_every_module_and_only_modules_that_exist():
    """Issue 42, 5: design §3 had drifted (sph/settings.py, particle_run.py, rz_run.py and
    axisymmetric.py were not in it). Every module of every package is named in §3, and every
    module §3 names exists, so a newcomer's map of the code is the code."""
    named = _named_in_design()
    for package in PACKAGES:
        modules = {f.stem for f in (ROOT / package).rglob("*.py")} - {"__init__", "__main__"}
        assert sorted(modules - named[package]) == [], f"{package}: modules design §3 does not name"
        assert sorted(named[package] - modules - {"__main__"}) == [], f"{package}: design §3 names modules that do not exist"


# The one lookup that points down-to-up by design (design §3, impact/solvers.py): the solver
# registry in impact reads each solver's `parameters` module, its case keys, by name.
RUNTIME_EXCEPTIONS = {("impact.solvers", "parameters")}


def test_runtime_module_lookups_stay_inside_the_layering():
    """Issue 42, 5: impact/solvers.py and jetbench/cli.py load modules through importlib
    strings, which the import statements do not show. Each such lookup is followed: the module
    it names exists, and the layering allows the edge, or it is the declared exception
    (RUNTIME_EXCEPTIONS)."""
    import re

    from impact.solvers import SOLVERS

    modules = _modules()
    found = [(m, target) for m, path in modules.items()
             for target in re.findall(r"import_module\(\s*f?[\"']([\w.{}]+)[\"']", path.read_text())]
    assert len(found) >= 2, found           # the two lookups of the issue, at least
    # jetbench/cli.py's `analyse` looks its modules up in comparisons.ANALYSES.
    from comparisons import ANALYSES

    found += [("jetbench.cli", module) for module, _ in ANALYSES.values()]
    for m, target in found:
        # A formatted name ({...}) stands for each registered solver's package.
        names = sorted({re.sub(r"\{[^}]*\}", s.package, target) for s in SOLVERS.values()}) if "{" in target \
            else [target]
        for name in names:
            assert name in modules, (m, name)
            here, there = m.split(".")[0], name.split(".")[0]
            assert here == there or there in ALLOWED[here] or (m, name.split(".", 1)[1]) in RUNTIME_EXCEPTIONS, (m, name)
