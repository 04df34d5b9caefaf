"""The kernels compiled ahead of time into one extension module, and where it is found.

``python -m estimator.native.build`` (run by ``make``) compiles the kernels that Python code calls
(the headless loop, the live estimator's three steps, est.csv's formatter) with the argument types
they are called with, into an ordinary extension module (``numba.pycc``) beside numba's cache:
``estimator/__pycache__/native-<SOURCE_DIGEST>/`` (:data:`estimator.SOURCE_DIGEST`, the hash of
every estimator source). A process that finds a build for the sources it runs then calls those
kernels without importing numba or llvmlite (~0.3 s and ~130 MB of a process) and without loading
numba's cache (~0.4 s); see :mod:`estimator.jit`.

A build is used only when all of these hold, else the kernels are compiled by numba as before:

- its folder is named by this version of the estimator's sources;
- the other source files it was built from (``replay/csv_text.py``) have the hash it recorded;
- the Python, numpy and numba it was built with are the ones installed;
- a call's arguments have the types the build was made for (:func:`argument_spec`: dtype, record
  fields and offsets, dimensions, contiguity; named tuples by name, recursively) — the compiled
  code checks no more than an array's item size, so the check is made here, in Python.

The machine code is numba's own (the same compiler and options as the JIT), so results are the
same to the bit (``tests/unit/test_native.py``).
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
from pathlib import Path
from types import ModuleType

import numpy as np

from estimator import COMPILED_DIR, SOURCE_DIGEST

MODULE_NAME = "apogee_native"
"""The extension module's name (its init function is ``PyInit_apogee_native``)."""
MANIFEST = "manifest.json"
ENV_SWITCH = "APOGEE_NATIVE"
"""``APOGEE_NATIVE=0`` in the environment: never use a build (numba compiles every kernel)."""
REPO = Path(__file__).resolve().parents[2]


def build_dir() -> Path:
    """The folder of the build for this version of the estimator's sources."""
    return COMPILED_DIR / f"native-{SOURCE_DIGEST}"


def file_digest(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()


def toolchain() -> dict[str, str]:
    """What a build's machine code depends on besides the sources: Python's ABI, numpy, numba
    (numba's version from its installed metadata's folder name: ``importlib.metadata`` and numba
    itself cost ~0.1 s and ~0.3 s to import)."""
    spec = importlib.util.find_spec("numba")
    site = Path(spec.origin).resolve().parents[1] if spec is not None and spec.origin else None
    found = sorted(p.name for p in site.glob("numba-*.dist-info")) if site is not None else []
    return {
        "python": importlib.machinery.EXTENSION_SUFFIXES[0],
        "numpy": np.__version__,
        "numba": found[-1].removeprefix("numba-").removesuffix(".dist-info") if found else "none",
    }


def argument_spec(value) -> object:
    """What numba would type ``value`` as, in plain Python values (comparable, JSON-able); None
    for a value the build does not cover.

    Arrays: dtype (with record fields and offsets), dimensions, layout; named tuples: their class
    name and their items'; Python floats, ints and bools as numba types them (float64, int64, bool).
    """
    if isinstance(value, tuple):
        items = [argument_spec(v) for v in value]
        if any(item is None for item in items):
            return None
        return [type(value).__name__, items]
    if isinstance(value, np.ndarray):
        layout = "C" if value.flags.c_contiguous else ("F" if value.flags.f_contiguous else "A")
        return ["array", repr(value.dtype), value.ndim, layout]
    if isinstance(value, bool | np.bool_):
        return "bool"
    if isinstance(value, int):
        return "int64"
    if isinstance(value, float):
        return "float64"
    if isinstance(value, np.generic):
        return value.dtype.str
    return None


def kernel_name(py_func) -> str:
    """A kernel's name in a build: ``module:qualname`` of its Python function."""
    return f"{py_func.__module__}:{py_func.__qualname__}"


class NativeKernels:
    """A build: the compiled functions by kernel name and argument spec."""

    def __init__(self, folder: Path, manifest: dict) -> None:
        self._folder = folder
        self._entries: dict[str, list[tuple[str, str]]] = {}
        for entry in manifest["kernels"]:
            self._entries.setdefault(entry["name"], []).append((entry["spec"], entry["symbol"]))
        self.names = frozenset(self._entries)
        """The kernels built (``module:qualname``)."""
        self._module: ModuleType | None = None

    def lookup(self, name: str, args: tuple):
        """The compiled function for kernel ``name`` called with ``args``, or None (not built for
        these argument types)."""
        entries = self._entries.get(name)
        if not entries:
            return None
        spec = json.dumps(argument_spec(args))
        for built, symbol in entries:
            if built == spec:
                return getattr(self._load(), symbol)
        return None

    def _load(self) -> ModuleType:
        if self._module is None:
            path = next(self._folder.glob(MODULE_NAME + ".*"))
            spec = importlib.util.spec_from_file_location(MODULE_NAME, path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            self._module = module
        return self._module


def find() -> NativeKernels | None:
    """The build for these sources and this toolchain, or None (absent, stale, switched off)."""
    if os.environ.get(ENV_SWITCH, "1") == "0":
        return None
    folder = build_dir()
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    if manifest.get("toolchain") != toolchain() or not any(folder.glob(MODULE_NAME + ".*")):
        return None
    for relpath, digest in manifest.get("sources", {}).items():
        path = REPO / relpath
        if not path.is_file() or file_digest(path) != digest:
            return None
    return NativeKernels(folder, manifest)


__all__ = ["ENV_SWITCH", "NativeKernels", "argument_spec", "build_dir", "find", "kernel_name", "toolchain"]
