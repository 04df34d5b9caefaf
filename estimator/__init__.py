"""Apogee's estimator: math, sensor and rocket models, the flight filter, phases, the headless run()."""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path


def _source_digest() -> str:
    """A hash of every estimator source file (subpackages included), 12 hex digits: names the
    folders where compiled kernels of this version of the sources live (numba's cache,
    :mod:`estimator.native`'s build)."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha1()
    for path in sorted(here.rglob("*.py")):
        digest.update(path.relative_to(here).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


SOURCE_DIGEST = _source_digest()
"""This version of the estimator's sources (see :func:`_source_digest`)."""
COMPILED_DIR = Path(__file__).resolve().parent / "__pycache__"
"""Where the compiled kernels' folders are, one per :data:`SOURCE_DIGEST`."""


def _numba_cache_dir() -> None:
    """Point numba's on-disk cache at a folder named by :data:`SOURCE_DIGEST`.

    Numba keys a cached kernel on its own file's time stamp only, so a kernel that calls kernels
    in other files (``run_kernel`` → ``imu_step`` → ``predict_kernel`` …) would keep stale machine
    code after those files change. A folder per source hash makes any edit a fresh cache.
    Respects an explicit ``NUMBA_CACHE_DIR``.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    folder = str(COMPILED_DIR / f"numba-{SOURCE_DIGEST}")
    if "numba" in sys.modules:
        from numba.core import config

        if not config.CACHE_DIR:
            config.CACHE_DIR = folder
    else:
        os.environ["NUMBA_CACHE_DIR"] = folder


_numba_cache_dir()
