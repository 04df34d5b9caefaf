"""The recorder: every received packet, byte for byte, into one timestamped .tlog per session.

It runs on its own thread behind an unbounded queue, so the disk never blocks ingest; the file is
flushed to the operating system at least every ``flush_interval_s`` (100 ms), so a ``kill -9`` of
the server loses at most the last 100 ms. The file format is pymavlink's tlog
(``[u64 big-endian µs since the epoch][raw packet]...``), written by :class:`replay.mavio.tlog.TlogWriter`.
"""

from __future__ import annotations

import datetime as dt
import os
import queue
import threading
import time
from pathlib import Path

from replay.mavio.tlog import TlogWriter


def default_flights_dir() -> Path:
    """``$XDG_DATA_HOME/apogee/flights`` (``~/.local/share/apogee/flights`` when unset)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "apogee" / "flights"


def session_path(flights_dir: Path, started_utc: dt.datetime, *, suffix: str = "") -> Path:
    """A new, unused file name ``YYYY-MM-DDTHH-MM-SSZ[suffix].tlog`` in ``flights_dir``."""
    stem = started_utc.strftime("%Y-%m-%dT%H-%M-%SZ") + suffix
    path = flights_dir / f"{stem}.tlog"
    n = 1
    while path.exists():
        n += 1
        path = flights_dir / f"{stem}-{n}.tlog"
    return path


class Recorder:
    """Writes packets given to :meth:`put` to ``path`` on a background thread."""

    def __init__(self, path: Path, *, flush_interval_s: float = 0.1) -> None:
        if not 0 < flush_interval_s <= 1.0:
            raise ValueError(f"recorder flush interval {flush_interval_s} s must be in (0, 1]")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.flush_interval_s = flush_interval_s
        self._writer = TlogWriter(self.path, flush_interval_s=flush_interval_s)
        self._queue: queue.SimpleQueue[tuple[bytes, int] | None] = queue.SimpleQueue()
        self.packets = 0
        self.bytes = 0
        self.errors = 0
        self.last_error: str | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    def put(self, raw: bytes, recv_time_s: float) -> None:
        """Queue one packet (never blocks). ``recv_time_s`` is the wall clock when it arrived."""
        if not self._closed:
            self._queue.put((raw, int(recv_time_s * 1e6)))

    def _run(self) -> None:
        writer = self._writer
        last_flush = time.monotonic()
        dirty = False
        while True:
            timeout = max(0.0, self.flush_interval_s / 2 - (time.monotonic() - last_flush))
            try:
                item = self._queue.get(timeout=timeout) if dirty else self._queue.get()
            except queue.Empty:
                item = ()
            if item is None:
                break
            if item:
                raw, ts = item
                try:
                    writer.write(raw, ts)
                    self.packets += 1
                    self.bytes += len(raw)
                    dirty = True
                except OSError as exc:  # disk full, removed: keep running, count it
                    self.errors += 1
                    self.last_error = str(exc)
            if dirty and time.monotonic() - last_flush >= self.flush_interval_s / 2:
                self._flush()
                last_flush = time.monotonic()
                dirty = False
        self._flush()

    def _flush(self) -> None:
        try:
            self._writer.flush()
        except OSError as exc:
            self.errors += 1
            self.last_error = str(exc)

    def close(self, timeout_s: float = 5.0) -> None:
        """Write everything queued so far, then close the file."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join(timeout_s)
        self._writer.close()

    def status(self) -> dict:
        return {
            "file": str(self.path),
            "packets": self.packets,
            "bytes": self.bytes,
            "pending": self._queue.qsize(),
            "errors": self.errors,
            "last_error": self.last_error,
            "closed": self._closed,
        }
