"""The priors package: imports flow one way (no cycle among its modules), none is hidden inside a
function, nothing imports scikit-learn, and every module stays under 500 lines."""

from __future__ import annotations

import ast
from pathlib import Path

import motionprior.priors

PKG = Path(motionprior.priors.__file__).parent


def _imports(tree: ast.Module) -> list[tuple[str, bool]]:
    """(module, at module level?) for every import statement in the file."""
    top = set(map(id, tree.body))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, id(node) in top) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.append((node.module, id(node) in top))
    return out


def _graph() -> dict[str, set[str]]:
    graph = {}
    for path in PKG.glob("*.py"):
        name = f"motionprior.priors.{path.stem}"
        deps = {m for m, _ in _imports(ast.parse(path.read_text()))}
        graph[name] = {d for d in deps if d.startswith("motionprior.priors.")} - {name}
    return graph


def test_priors_modules_import_without_a_cycle():
    graph = _graph()
    graph.pop("motionprior.priors.__init__")  # the package re-exports every module
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        if state.get(node) == 1:
            raise AssertionError("import cycle: " + " -> ".join([*path, node]))
        if state.get(node) == 2:
            return
        state[node] = 1
        for dep in sorted(graph.get(node, ())):
            visit(dep, [*path, node])
        state[node] = 2

    for node in sorted(graph):
        visit(node, [])


def test_no_function_level_imports_no_sklearn_and_short_modules():
    for path in sorted(PKG.glob("*.py")):
        text = path.read_text()
        imports = _imports(ast.parse(text))
        hidden = [m for m, top in imports if not top]
        assert not hidden, f"{path.name}: imports inside a function: {hidden}"
        assert not [m for m, _ in imports if m.split(".")[0] == "sklearn"], path.name
        assert len(text.splitlines()) < 500, f"{path.name}: {len(text.splitlines())} lines"
