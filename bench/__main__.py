"""Run every benchmark module of this package that has a ``main()`` (or those named on the command line)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import sys
import time
import traceback
from pathlib import Path


def _modules() -> list[str]:
    here = Path(__file__).resolve().parent
    return sorted(m.name for m in pkgutil.iter_modules([str(here)]) if not m.name.startswith("_"))


def main(argv: list[str] | None = None) -> int:
    names = list(sys.argv[1:] if argv is None else argv)
    available = _modules()
    if any(n in ("-h", "--help") for n in names):
        print("usage: python -m bench [NAME ...]\n\nbenchmarks: " + ", ".join(available))
        return 0
    unknown = [n for n in names if n not in available]
    if unknown:
        print(
            f"bench: unknown benchmark(s) {', '.join(unknown)}; available: {', '.join(available)}",
            file=sys.stderr,
        )
        return 2
    failed = []
    for name in names or available:
        module = importlib.import_module(f"bench.{name}")
        if not callable(getattr(module, "main", None)):
            continue
        print(f"=== bench.{name} ===", flush=True)
        t0 = time.perf_counter()
        try:
            module.main([]) if _takes_argv(module.main) else module.main()
        except Exception:  # report and run the others
            traceback.print_exc()
            failed.append(name)
        print(f"=== bench.{name}: {time.perf_counter() - t0:.1f} s ===\n", flush=True)
    if failed:
        print(f"bench: failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def _takes_argv(func) -> bool:
    try:
        return len(inspect.signature(func).parameters) > 0
    except (TypeError, ValueError):
        return False


if __name__ == "__main__":
    sys.exit(main())
