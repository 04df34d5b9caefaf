"""The layering of docs/architecture.md: estimator/ imports numpy and itself only; data flows one way;
no import circles (imports inside functions count); no module takes another module's private names."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PROJECT = ("estimator", "replay", "server", "web", "bench")

ALLOWED = {
    "estimator": {"estimator", "numpy", "numba", "scipy"},
    "replay": {"estimator", "replay", "numpy", "numba", "pymavlink", "scipy", "tqdm", "pygeomag"},
    "web": {"estimator", "web", "numpy", "viser"},
}
STDLIB_FORBIDDEN_IN_ESTIMATOR = {
    "asyncio",
    "socket",
    "threading",
    "multiprocessing",
    "subprocess",
    "selectors",
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def _is_stdlib(name: str) -> bool:
    return name in sys.stdlib_module_names or name == "__future__"


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_package_imports_stay_in_their_layer(package: str) -> None:
    bad: list[str] = []
    for path in sorted((REPO / package).rglob("*.py")):
        for name in _imports(path):
            if _is_stdlib(name):
                if package == "estimator" and name in STDLIB_FORBIDDEN_IN_ESTIMATOR:
                    bad.append(f"{path.relative_to(REPO)} imports {name}")
                continue
            if name not in ALLOWED[package]:
                bad.append(f"{path.relative_to(REPO)} imports {name}")
    assert not bad, "imports across the layering of docs/architecture.md:\n" + "\n".join(bad)


# --- the module graph ---------------------------------------------------------------------------


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def project_modules(root: Path = REPO) -> dict[str, Path]:
    """Every module of the project's packages, by dotted name."""
    return {
        _module_name(path, root): path
        for package in PROJECT
        for path in sorted((root / package).rglob("*.py"))
    }


def import_edges(modules: dict[str, Path]) -> dict[str, set[tuple[str, str, int]]]:
    """module → {(imported module, imported name or "", line)}, every import in the file
    (inside functions too), resolved to project modules: ``from a.b import c`` is an edge to
    ``a.b.c`` when that is a module, else to ``a.b`` with name ``c``."""
    edges: dict[str, set[tuple[str, str, int]]] = {}
    for name, path in modules.items():
        out: set[tuple[str, str, int]] = set()
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name in modules:
                        out.add((alias.name, "", node.lineno))
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = name.split(".")
                    anchor = anchor if is_package else anchor[:-1]
                    anchor = anchor[: len(anchor) - (node.level - 1)]
                    base = ".".join(anchor + ([base] if base else []))
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    if sub in modules:
                        out.add((sub, "", node.lineno))
                    elif base in modules:
                        out.add((base, alias.name, node.lineno))
        edges[name] = out
    return edges


def import_cycles(edges: dict[str, set[tuple[str, str, int]]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted.

    A package's ``__init__`` importing its own submodules is not a circle of the submodule's
    making, so edges from a module to a package that contains it are left out.
    """
    graph = {
        m: {t for t, _, _ in targets if not (m.startswith(t + ".") and t != m)}
        for m, targets in edges.items()
    }
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def private_imports(edges: dict[str, set[tuple[str, str, int]]]) -> list[str]:
    """Imports of another module's ``_private`` name, or of a ``_private`` module from outside
    the package that holds it."""
    bad = []
    for module, targets in sorted(edges.items()):
        for target, name, line in sorted(targets):
            if target == module:
                continue
            if name.startswith("_") and not name.startswith("__"):
                bad.append(f"{module}:{line} imports {target}.{name}")
            leaf = target.rsplit(".", 1)[-1]
            owner = target.rsplit(".", 1)[0]
            if leaf.startswith("_") and not leaf.startswith("__") and not module.startswith(owner + "."):
                bad.append(f"{module}:{line} imports the private module {target}")
    return bad


def test_no_import_circles() -> None:
    cycles = import_cycles(import_edges(project_modules()))
    assert not cycles, "import circles (lazy imports inside functions count):\n" + "\n".join(
        " ↔ ".join(c) for c in cycles
    )


def test_no_module_takes_another_modules_private_names() -> None:
    bad = private_imports(import_edges(project_modules()))
    assert not bad, "private names imported across modules (make them public or move them):\n" + "\n".join(
        bad
    )


def test_the_checks_catch_a_circle_and_a_private_import(tmp_path: Path) -> None:
    pkg = tmp_path / "estimator"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "run.py").write_text("def f():\n    from estimator.first_order import g\n    return g\n")
    (pkg / "first_order.py").write_text("from estimator.run import f, _helper\n\ndef g():\n    return f\n")
    (pkg / "leaf.py").write_text("import numpy\n")
    modules = {_module_name(p, tmp_path): p for p in sorted(pkg.rglob("*.py"))}
    edges = import_edges(modules)
    assert import_cycles(edges) == [["estimator.first_order", "estimator.run"]]
    assert private_imports(edges) == ["estimator.first_order:1 imports estimator.run._helper"]


def test_test_modules_have_unique_names() -> None:
    """pytest imports test modules by their basename (no packages under tests/): two files of one
    name in different folders stop the whole collection ("import file mismatch")."""
    tests = Path(__file__).resolve().parents[1]
    names: dict[str, list[str]] = {}
    for path in tests.rglob("test_*.py"):
        names.setdefault(path.name, []).append(str(path.relative_to(tests)))
    assert not {n: p for n, p in names.items() if len(p) > 1}
