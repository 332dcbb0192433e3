"""The layout's rules, checked on the source: no import cycles, every module under 500 lines,
imports flow one way through the layers, and the public contract (DESIGN.md) imports.

The import graph is built from each file's module-level imports (its top-level `import` and
`from ... import` statements, relative ones resolved; imports inside functions and under
`if TYPE_CHECKING:` are not module-level and are left out).
"""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import motionprior

ROOT = Path(motionprior.__file__).parent
MAX_LINES = 500

# Lower layers never import higher ones at module level. A module's layer is that of the
# longest prefix listed; the root package and the public-contract shims sit with what they
# re-export. data/ has two tiers: the motion types and readers (below ops: forward kinematics
# takes a Skeleton) and the pipelines built on ops (retargeting, the catalog, the motion cache).
# viz/ is a plotting library (data and ops only) that the evaluation's figures draw with; its
# command line is cli/view.
LAYERS = {
    "motionprior": 0,
    "motionprior.data": 0,
    "motionprior.io": 0,
    "motionprior.ops": 1,
    "motionprior.kinematics": 1,
    "motionprior.data.retarget": 2,
    "motionprior.data.catalog": 2,
    "motionprior.data.cache": 2,
    "motionprior.features": 3,
    "motionprior.priors": 4,
    "motionprior.recon": 5,
    "motionprior.viz": 6,
    "motionprior.evaluation": 7,
    "motionprior.fit": 8,
    "motionprior.evaluate": 8,
    "motionprior.reconstruct": 8,
    "motionprior.inputs": 8,
    "motionprior.cli": 9,
}
LAYER_NAMES = [
    "data",
    "ops",
    "data pipelines",
    "features",
    "priors",
    "recon",
    "viz",
    "evaluation",
    "fit/evaluate/reconstruct",
    "cli",
]


def modules() -> dict[str, Path]:
    """Every module of the package: dotted name -> source file."""
    found = {"motionprior": ROOT / "__init__.py"}
    for info in pkgutil.walk_packages([str(ROOT)], prefix="motionprior."):
        rel = info.name.split(".")[1:]
        path = ROOT.joinpath(*rel)
        found[info.name] = path / "__init__.py" if info.ispkg else path.with_suffix(".py")
    return found


def _type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _top_level_imports(tree: ast.Module):
    """The module's own import statements: top level, and inside top-level try/if blocks that
    run on import (not `if TYPE_CHECKING:`)."""
    stack = list(tree.body)
    while stack:
        node = stack.pop(0)
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If) and not _type_checking(node.test):
            stack.extend(node.body + node.orelse)
        elif isinstance(node, ast.Try):
            stack.extend(node.body + node.orelse + node.finalbody)
            for h in node.handlers:
                stack.extend(h.body)


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The package modules `name` imports at module level."""
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    out: set[str] = set()
    for node in _top_level_imports(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # `from pkg import sub` imports the submodule pkg.sub when there is one
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        for t in targets:
            if t in known and t != name:
                out.add(t)
            elif t.startswith("motionprior") and t not in known:
                parent = t.rpartition(".")[0]  # `from mod import function`
                if parent in known and parent != name:
                    out.add(parent)
    return out


def import_graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods)
    return {name: imports_of(name, path, known) for name, path in mods.items()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle (its modules, first repeated last), or None."""
    WHITE, GREY, BLACK = 0, 1, 2
    color = dict.fromkeys(graph, WHITE)
    stack: list[str] = []

    def visit(u: str) -> list[str] | None:
        color[u] = GREY
        stack.append(u)
        for v in sorted(graph[u]):
            if color[v] == GREY:
                return stack[stack.index(v) :] + [v]
            if color[v] == WHITE and (c := visit(v)):
                return c
        stack.pop()
        color[u] = BLACK
        return None

    for u in sorted(graph):
        if color[u] == WHITE and (c := visit(u)):
            return c
    return None


def layer(name: str) -> int:
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        prefix = ".".join(parts[:n])
        if prefix in LAYERS:
            return LAYERS[prefix]
    raise KeyError(f"{name}: no layer in tests/test_architecture.py LAYERS")


def test_every_module_imports():
    """`import` of each module on its own works (no cycle hidden by import order)."""
    for name in modules():
        importlib.import_module(name)


def test_no_import_cycles():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_finder_sees_a_cycle():
    """The cycle check itself: a made-up graph with a cycle is caught, a chain is not."""
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_graph_resolves_relative_and_from_imports(tmp_path):
    """`from . import x`, `from ..pkg import f` and `if TYPE_CHECKING:` imports (the latter
    left out) on a small package written here."""
    pkg = tmp_path / "motionprior"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f(): pass\n")
    (pkg / "b.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from motionprior import c\n"
    )
    (pkg / "c.py").write_text("def g():\n    import motionprior.a\n")
    (pkg / "sub" / "__init__.py").write_text("from . import d\n")
    (pkg / "sub" / "d.py").write_text("from ..a import f\n")
    known = {"motionprior", "motionprior.a", "motionprior.b", "motionprior.c"}
    known |= {"motionprior.sub", "motionprior.sub.d"}
    assert imports_of("motionprior.sub", pkg / "sub" / "__init__.py", known) == {
        "motionprior.sub.d"
    }
    assert imports_of("motionprior.sub.d", pkg / "sub" / "d.py", known) == {"motionprior.a"}
    assert imports_of("motionprior.b", pkg / "b.py", known) == set()
    assert imports_of("motionprior.c", pkg / "c.py", known) == set()


@pytest.mark.parametrize("name", sorted(modules()))
def test_module_size(name):
    n = len(modules()[name].read_text().splitlines())
    assert n < MAX_LINES, f"{name}: {n} lines (a module does one job, in < {MAX_LINES} lines)"


def test_layers_flow_one_way():
    """data < ops < data pipelines < features < priors < recon < viz < evaluation <
    fit/evaluate/reconstruct < cli."""
    wrong = []
    for name, deps in sorted(import_graph().items()):
        for dep in sorted(deps):
            if layer(dep) > layer(name):
                line = (
                    f"{name} ({LAYER_NAMES[layer(name)]}) imports {dep} ({LAYER_NAMES[layer(dep)]})"
                )
                wrong.append(line)
    assert not wrong, "imports against the layer order:\n" + "\n".join(wrong)


def test_public_contract():
    """DESIGN.md's public names import from where it says."""
    from motionprior.io import MotionFormatError, load_motion, save_bvh
    from motionprior.kinematics import ForwardKinematics
    from motionprior.priors import PRIORS, build_prior, load_prior

    assert issubclass(MotionFormatError, Exception)
    assert callable(load_motion) and callable(save_bvh) and callable(load_prior)
    assert isinstance(ForwardKinematics, type)
    assert {"fa", "ppca", "ksubspaces", "isotropic", "diag", "full"} <= set(PRIORS)
    assert type(build_prior("ppca", n_components=2, latent_dim=1)).__name__
