"""The house's shape, drawn from the code itself: every import (module level and inside
functions) between dropbench's modules, checked against the order data flows in, so a new
arrow that runs upward or closes a circle fails here, not in a reviewer's head."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# lowest first; a module may import its own room and the rooms before it
ROOMS = ["scenes", "shaders", "backends", "harness.jobs", "harness.score", "harness.gt",
         "harness.run", "harness.regress", "harness.report", "harness.doctor", "harness.cli"]
PACKAGE_ROOT = "harness"         # harness/__init__.py: the version only, importable by all
LONGEST_FUNCTION = 60


def _modules() -> dict:
    mods = {}
    for top in ("scenes", "shaders", "backends", "harness"):
        for p in (ROOT / top).rglob("*.py"):
            name = ".".join(p.relative_to(ROOT).with_suffix("").parts)
            mods[name.removesuffix(".__init__")] = p
    return mods


def _targets(mods, name, node) -> list[str]:
    if isinstance(node, ast.Import):
        found = [a.name for a in node.names]
    else:
        pkg = name if mods[name].name == "__init__.py" else name.rpartition(".")[0]
        if node.level:
            pkg = ".".join(pkg.split(".")[:len(pkg.split(".")) - node.level + 1])
            base = f"{pkg}.{node.module}" if node.module else pkg
        else:
            base = node.module
        found = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base
                 for a in node.names]
    out = []
    for t in found:
        while t and t not in mods:
            t = t.rpartition(".")[0]
        if t and t != name:
            out.append(t)
    return out


def import_graph() -> dict:
    mods = _modules()
    graph = {}
    for name, path in mods.items():
        tree = ast.parse(path.read_text())
        graph[name] = {t for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))
                       for t in _targets(mods, name, n)}
    return graph


def room(module: str) -> int | None:
    best = None
    for i, r in enumerate(ROOMS):
        if (module == r or module.startswith(r + ".")) and (best is None
                                                            or len(r) > len(ROOMS[best])):
            best = i
    return best


def upward(graph) -> list[str]:
    return [f"{m} -> {t}" for m, ts in graph.items() for t in ts
            if t != PACKAGE_ROOT and room(t) is not None and room(m) is not None
            and room(t) > room(m)]


def cycles(graph) -> list[list[str]]:
    found, state = [], {}

    def visit(u, stack):
        state[u] = 1
        stack.append(u)
        for v in sorted(graph.get(u, ())):
            if state.get(v) == 1:
                found.append(stack[stack.index(v):] + [v])
            elif v not in state:
                visit(v, stack)
        stack.pop()
        state[u] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [])
    return found


def test_every_module_lives_in_a_room():
    assert [m for m in import_graph() if room(m) is None and m != PACKAGE_ROOT] == []


def test_no_import_runs_upward():
    assert upward(import_graph()) == []


def test_no_import_circle():
    assert cycles(import_graph()) == []


def test_the_checks_see_a_planted_upward_arrow_and_circle():
    g = import_graph()
    g["harness.jobs.render"] = g["harness.jobs.render"] | {"harness.score.metrics"}
    assert "harness.jobs.render -> harness.score.metrics" in upward(g)
    g["harness.score.metrics"] = g["harness.score.metrics"] | {"harness.score.droplet_metrics"}
    assert {"harness.score.droplet_metrics", "harness.score.metrics"} in [set(c) for c in
                                                                       cycles(g)]


def test_harness_top_level_is_packages_and_at_most_four_files():
    files = sorted(p.name for p in (ROOT / "harness").glob("*.py"))
    assert len(files) <= 4, files
    for pkg in (p for p in (ROOT / "harness").iterdir() if (p / "__init__.py").exists()):
        doc = ast.get_docstring(ast.parse((pkg / "__init__.py").read_text()))
        assert doc and len(doc.splitlines()) <= 3, f"{pkg.name}: a docstring of 3 lines at most"


@pytest.mark.parametrize("top", ["harness", "backends", "scenes", "shaders"])
def test_no_function_longer_than_sixty_lines(top):
    long = []
    for p in (ROOT / top).rglob("*.py"):
        mod = ".".join(p.relative_to(ROOT).with_suffix("").parts)
        for n in ast.walk(ast.parse(p.read_text())):
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = n.end_lineno - n.lineno + 1
                if length > LONGEST_FUNCTION:
                    long.append(f"{mod}.{n.name}: {length} lines")
    assert long == []
