"""The shape issue 12 asked of estimator/: no import circle (lazy imports count), no private name
imported from another module, numba kernels of at most 8 parameters, functions of at most 120 lines."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ESTIMATOR = REPO / "estimator"
MAX_KERNEL_PARAMETERS = 8
MAX_FUNCTION_LINES = 120


def _module(path: Path) -> str:
    parts = path.relative_to(REPO).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _estimator_modules() -> dict[str, Path]:
    return {_module(p): p for p in sorted(ESTIMATOR.rglob("*.py"))}


def _imported(tree: ast.AST, modules: dict[str, Path]) -> set[str]:
    """The estimator modules a file imports anywhere in it (inside functions too)."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        else:
            continue
        out.update(name for name in names if name in modules)
    return out


def test_no_import_circle_in_estimator() -> None:
    modules = _estimator_modules()
    graph = {name: _imported(ast.parse(path.read_text()), modules) - {name} for name, path in modules.items()}
    graph = {name: {d for d in deps if not name.startswith(d + ".")} for name, deps in graph.items()}
    circles: list[list[str]] = []
    state: dict[str, int] = {}

    def visit(name: str, path: list[str]) -> None:
        state[name] = 1
        for dep in sorted(graph[name]):
            if state.get(dep) == 1:
                circles.append(path[path.index(dep) :] + [dep] if dep in path else [name, dep])
            elif dep not in state:
                visit(dep, path + [dep])
        state[name] = 2

    for name in sorted(graph):
        if name not in state:
            visit(name, [name])
    assert not circles, "import circles in estimator/:\n" + "\n".join(" -> ".join(c) for c in circles)


def test_no_private_name_imported_from_an_estimator_module() -> None:
    bad = []
    for folder in ("estimator", "replay", "server", "web", "tests", "bench"):
        for path in sorted((REPO / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("estimator"):
                    bad += [
                        f"{path.relative_to(REPO)}:{node.lineno} {node.module}.{alias.name}"
                        for alias in node.names
                        if alias.name.startswith("_")
                    ]
    assert not bad, "private names imported:\n" + "\n".join(bad)


def _functions(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.FunctionDef):
            yield node


def test_kernels_take_at_most_eight_parameters() -> None:
    bad = []
    for path in sorted(ESTIMATOR.rglob("*.py")):
        for fn in _functions(path):
            if not any("njit" in ast.unparse(d) for d in fn.decorator_list):
                continue
            a = fn.args
            n = (
                len(a.posonlyargs)
                + len(a.args)
                + len(a.kwonlyargs)
                + (a.vararg is not None)
                + (a.kwarg is not None)
            )
            if n > MAX_KERNEL_PARAMETERS:
                bad.append(f"{path.relative_to(REPO)}:{fn.lineno} {fn.name}: {n} parameters")
    assert not bad, "kernels with more than 8 parameters (group them: FilterState, columns):\n" + "\n".join(
        bad
    )


def test_functions_are_at_most_120_lines() -> None:
    bad = []
    for path in sorted(ESTIMATOR.rglob("*.py")):
        for fn in _functions(path):
            lines = fn.end_lineno - fn.lineno + 1
            if lines > MAX_FUNCTION_LINES:
                bad.append(f"{path.relative_to(REPO)}:{fn.lineno} {fn.name}: {lines} lines")
    assert not bad, "functions over 120 lines (split them into named steps):\n" + "\n".join(bad)
