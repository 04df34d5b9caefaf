"""Compile the kernels Python calls into one extension module: ``python -m estimator.native.build``.

Each module named on the command line (default :data:`MODULES`) has a ``native_calls()`` that
returns its kernel calls as ``(kernel, arguments)`` pairs, the arguments made the way the module
makes them for its real calls; each is compiled by ``numba.pycc`` for the numba types of those
arguments (the callees, ``inline`` ones included, compiled into it as the JIT does) and recorded
in the build's manifest with its :func:`~estimator.native.argument_spec`. The build goes to
:func:`~estimator.native.build_dir` (named by the estimator's source hash), written whole in a
temporary folder and renamed, so a reader never sees half a build; the hashes of source files
outside the estimator (``replay/csv_text.py``) and the toolchain go in the manifest.

Nothing is built when the folder holds a build for these sources already (``--force``: again).
A build that fails leaves nothing behind and exits non-zero; the kernels are then compiled by
numba at their first call, as without a build.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ[ENV := "APOGEE_NATIVE"] = "0"  # the kernels as numba dispatchers while building

from estimator import native  # noqa: E402

MODULES = ("estimator.run", "estimator.filter", "replay.csv_text")
"""The modules whose kernel calls are built (each has ``native_calls()``)."""


def _sources(modules: list) -> dict[str, str]:
    """Source files outside the estimator that the build depends on, with their hashes."""
    estimator_dir = Path(native.__file__).resolve().parents[1]
    out = {}
    for module in modules:
        path = Path(module.__file__).resolve()
        if estimator_dir not in path.parents:
            out[path.relative_to(native.REPO).as_posix()] = native.file_digest(path)
    return out


def _entry(kernel, n_args: int):
    """A function of ``n_args`` arguments that calls ``kernel`` (numba's dispatcher) with them.

    What the build exports: the kernel itself is compiled through its dispatcher, as the JIT
    compiles a callee, so a kernel that is also a callee of another (``imu_row`` of
    ``run_kernel``) is compiled once, not once per role, and numba's cache gets it too."""
    names = ", ".join(f"a{i}" for i in range(n_args))
    namespace = {"kernel": kernel}
    exec(f"def entry({names}):\n    return kernel({names})\n", namespace)  # noqa: S102 — our own text
    return namespace["entry"]


def build(module_names: tuple[str, ...] = MODULES, report=print) -> Path:
    """Build the extension module for these sources; returns its folder."""
    import numba
    from numba.pycc import CC

    modules = [importlib.import_module(name) for name in module_names]
    calls = [call for module in modules for call in module.native_calls()]
    final = native.build_dir()
    final.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=".native-", dir=final.parent))
    try:
        cc = CC(native.MODULE_NAME)
        cc.output_dir = str(work)
        kernels = []
        for i, (kernel, args) in enumerate(calls):
            symbol = f"k{i}"
            types = tuple(numba.typeof(a) for a in args)
            cc.export(symbol, types)(_entry(kernel, len(args)))
            name = native.kernel_name(kernel.py_func)
            kernels.append({"name": name, "symbol": symbol, "spec": json.dumps(native.argument_spec(args))})
            report(f"  native build: {name}")
        cc.compile()
        manifest = {"toolchain": native.toolchain(), "sources": _sources(modules), "kernels": kernels}
        (work / native.MANIFEST).write_text(json.dumps(manifest, indent=1))
        work.chmod(0o755)  # mkdtemp's folder is the owner's only
        if final.exists():
            shutil.rmtree(final)
        os.replace(work, final)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return final


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m estimator.native.build", description=__doc__.splitlines()[0]
    )
    parser.add_argument("modules", nargs="*", default=list(MODULES), help="modules with native_calls()")
    parser.add_argument("--force", action="store_true", help="build even if a build for these sources exists")
    args = parser.parse_args(argv)
    os.environ.pop(ENV)
    found = native.find()
    os.environ[ENV] = "0"
    if found is not None and not args.force:
        print(f"native build: up to date ({native.build_dir().name})", flush=True)
        return 0
    print("native build: compiling the kernels ahead of time (about a minute) …", flush=True)
    t0 = time.perf_counter()
    try:
        folder = build(tuple(args.modules), lambda line: print(line, flush=True))
    except Exception as exc:  # noqa: BLE001 — any failure: no build, the JIT remains
        print(
            f"native build failed ({type(exc).__name__}: {exc}); numba will compile at first use",
            file=sys.stderr,
        )
        return 1
    print(f"native build: {folder} ({time.perf_counter() - t0:.1f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
