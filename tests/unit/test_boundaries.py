"""The layering of docs/architecture.md: estimator/ imports numpy and itself only; data flows one way."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

ALLOWED = {
    "estimator": {"estimator", "numpy", "numba", "scipy"},
    "replay": {"estimator", "replay", "numpy", "pymavlink", "scipy", "tqdm"},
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
    import sys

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
