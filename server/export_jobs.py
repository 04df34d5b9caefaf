"""Flight exports (estimates CSV, KML) computed once per flight revision, in a worker process, cached on disk.

A CSV export runs a whole headless estimate (seconds of CPU, numba holding the GIL): on a thread of
the station it took the live path's time (issue 14: 4 parallel downloads cut the live state frames
from 59 to 33 /s), and each request ran it again. Here:

* an export is a file named by the flight and its *revision* — the tlog's size and mtime
  (``flight-7-r123456-1765000000123456789.csv``): an unchanged flight is served from disk, a
  recording that grew is exported anew, older revisions of that flight are removed;
* the computation runs in one spawned, niced process (a :class:`ProcessPoolExecutor` of one), off
  the live path; it writes into a private folder and the result is moved into place, so a reader
  never sees half a file;
* concurrent requests for the same export wait for the one computation (one future per file name,
  on the server's event loop).

The export functions are ``server/exports.py``'s, called unchanged.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing as mp
import os
import shutil
import tempfile
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any


def revision_name(flight_id: int, tlog: Path, suffix: str) -> str:
    """The export's file name for the tlog as it is now (size and mtime in ns)."""
    st = tlog.stat()
    return f"flight-{flight_id}-r{st.st_size}-{st.st_mtime_ns}{suffix}"


def _worker_init() -> None:
    from server.worker import die_with_parent

    die_with_parent()
    with contextlib.suppress(OSError, AttributeError):  # (no os.nice on Windows)
        os.nice(10)  # below the station's own threads and its estimator


def _export_into(fn: Callable[..., Any], tlog: str, folder: str, name: str, kwargs: dict) -> list[str]:
    """In the worker: ``fn(tlog, folder/name, **kwargs)`` into a fresh private folder; the files it made."""
    fn(Path(tlog), Path(folder) / name, **kwargs)
    return sorted(os.listdir(folder))


class ExportJobs:
    """The export cache of one station (see the module docstring). :meth:`close` at shutdown."""

    def __init__(self, *, start_method: str = "spawn") -> None:
        self._ctx = mp.get_context(start_method)
        self._pool: ProcessPoolExecutor | None = None
        self._running: dict[Path, asyncio.Future[Path]] = {}
        self.computed = 0
        """Exports computed (not served from disk)."""

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=1, mp_context=self._ctx, initializer=_worker_init)
        return self._pool

    async def get(
        self, fn: Callable[..., Any], tlog: Path, folder: Path, flight_id: int, suffix: str, **kwargs: Any
    ) -> Path:
        """The export of ``tlog``'s current revision: from disk, from the computation already
        running, or computed now. Exceptions of ``fn`` reach every waiting caller."""
        out = folder / revision_name(flight_id, tlog, suffix)
        if out.is_file():
            return out
        running = self._running.get(out)
        if running is not None:
            return await asyncio.shield(running)
        future: asyncio.Future[Path] = asyncio.get_running_loop().create_future()
        self._running[out] = future
        try:
            result = await self._compute(fn, tlog, folder, out, flight_id, suffix, kwargs)
        except BaseException as exc:
            future.set_exception(exc)
            future.exception()  # retrieved: no "never retrieved" warning when nobody else waited
            raise
        else:
            future.set_result(result)
            return result
        finally:
            del self._running[out]

    async def _compute(self, fn, tlog: Path, folder: Path, out: Path, flight_id: int, suffix: str, kwargs):
        folder.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=".export-", dir=folder))
        try:
            loop = asyncio.get_running_loop()
            made = await loop.run_in_executor(
                self._executor(), _export_into, fn, str(tlog), str(work), out.name, kwargs
            )
            self.computed += 1
            for name in made:  # the export and what it writes beside it (events, summary)
                os.replace(work / name, folder / name)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        self._remove_older(folder, flight_id, suffix, keep=out)
        return out

    @staticmethod
    def _remove_older(folder: Path, flight_id: int, suffix: str, *, keep: Path) -> None:
        """Other revisions of this flight's export (and their files beside them)."""
        stem = keep.name.removesuffix(suffix)
        for p in folder.glob(f"flight-{flight_id}-r*"):
            beside = suffix == ".csv" and p.name.endswith((".events.json", ".summary.json"))
            if p.name.split(".")[0] != stem and (p.suffix == suffix or beside):
                with contextlib.suppress(OSError):
                    p.unlink()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None
