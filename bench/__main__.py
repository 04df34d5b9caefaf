"""Run every benchmark module of this package that has a ``main()`` (or those named on the command line).

``python -m bench NAME --option ...``: the options after one name go to that benchmark
(``python -m bench estimator_accuracy --set real-world``).
"""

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
    args = list(sys.argv[1:] if argv is None else argv)
    first_option = next((i for i, a in enumerate(args) if a.startswith("-")), len(args))
    names, options = args[:first_option], args[first_option:]
    available = _modules()
    if not names and any(n in ("-h", "--help") for n in options):
        print(
            "usage: python -m bench [NAME ...] | python -m bench NAME [OPTIONS]\n\nbenchmarks: "
            + ", ".join(available)
        )
        return 0
    if options and len(names) != 1:
        print("bench: options go to one benchmark: python -m bench NAME [OPTIONS]", file=sys.stderr)
        return 2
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
            if options and not _takes_argv(module.main):
                raise SystemExit(f"bench.{name} takes no options")
            module.main(options) if _takes_argv(module.main) else module.main()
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
