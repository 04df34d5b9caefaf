"""The flight library: one SQLite row per recording (live session or upload) in the flights folder.

Columns: start time (UTC, ISO 8601), source, duration, max altitude above the pad, file name
(relative to the flights folder), status (``recording``, ``complete``, ``interrupted`` — a session
whose server died, its tlog complete to within the last flush — or ``uploaded``), packets.
Uploads are size-limited, their names sanitised, and every stored path is checked to stay inside
the flights folder.
"""

from __future__ import annotations

import datetime as dt
import re
import sqlite3
import threading
from pathlib import Path, PurePosixPath

DB_NAME = "library.sqlite3"
UPLOADS = "uploads"
MAX_NAME_CHARS = 96
_SAFE = re.compile(r"[^A-Za-z0-9._-]+")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS flights (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    started_utc TEXT NOT NULL,
    source TEXT NOT NULL,
    duration_s REAL,
    max_altitude_m REAL,
    file TEXT NOT NULL UNIQUE,
    status TEXT NOT NULL,
    packets INTEGER NOT NULL DEFAULT 0
)
"""
_COLUMNS = ("id", "started_utc", "source", "duration_s", "max_altitude_m", "file", "status", "packets")


def sanitize_upload_name(name: str) -> str:
    """A safe file name for an uploaded tlog: its last path part, ``[A-Za-z0-9._-]`` only, ``.tlog``.

    ValueError when nothing usable is left or the name does not end in ``.tlog``.
    """
    base = PurePosixPath(name.replace("\\", "/")).name
    base = _SAFE.sub("_", base).lstrip("._-")
    if not base.lower().endswith(".tlog") or len(base) <= len(".tlog"):
        raise ValueError(f"upload name {name!r}: must be a file name ending in .tlog")
    if len(base) > MAX_NAME_CHARS:
        base = base[: MAX_NAME_CHARS - 5] + ".tlog"
    return base


def inside(folder: Path, path: Path) -> bool:
    """True when ``path`` resolves to a location inside ``folder`` (no ``..`` or symlink escape)."""
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


def count_records(path: Path) -> tuple[int, float | None]:
    """(intact records, duration in s from the first record's timestamp to the last) of a tlog;
    (0, None) when it is missing or outside a regular file."""
    from replay.mavio.frames import frame_windows

    if not path.is_file():
        return 0, None
    count, first, last = 0, None, None
    for _, _, index in frame_windows(path):  # (a window at a time: memory bounded whatever the size)
        if len(index):
            count += len(index)
            first = int(index.timestamp_us[0]) if first is None else first
            last = int(index.timestamp_us[-1])
    if first is None or last is None:
        return 0, None
    return count, max(0.0, (last - first) / 1e6)


def utc_now() -> dt.datetime:
    return dt.datetime.now(dt.UTC).replace(microsecond=0)


class FlightLibrary:
    """The SQLite flight index of one flights folder; safe to use from several threads."""

    def __init__(self, flights_dir: Path) -> None:
        self.flights_dir = Path(flights_dir)
        self.flights_dir.mkdir(parents=True, exist_ok=True)
        (self.flights_dir / UPLOADS).mkdir(exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.flights_dir / DB_NAME, check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute(_SCHEMA)
        # A session still "recording" belongs to a server that died: its file is complete to the last
        # flush, and its packets and duration are the file's (the row was last updated at the start).
        dead = self._db.execute("SELECT id, file FROM flights WHERE status = 'recording'").fetchall()
        for flight_id, rel in dead:
            packets, duration_s = count_records(self.flights_dir / rel)
            self._db.execute(
                "UPDATE flights SET status = 'interrupted', packets = ?, "
                "duration_s = COALESCE(?, duration_s) WHERE id = ?",
                (packets, duration_s, flight_id),
            )

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def add(self, *, file: Path, source: str, status: str, started_utc: dt.datetime | None = None) -> int:
        """Register a recording; ``file`` must lie inside the flights folder. Returns its id."""
        rel = self._relative(file)
        started = (started_utc or utc_now()).isoformat().replace("+00:00", "Z")
        with self._lock:
            cur = self._db.execute(
                "INSERT INTO flights (started_utc, source, file, status) VALUES (?, ?, ?, ?)",
                (started, source, rel, status),
            )
            return int(cur.lastrowid)

    def update(
        self,
        flight_id: int,
        *,
        duration_s: float | None = None,
        max_altitude_m: float | None = None,
        status: str | None = None,
        packets: int | None = None,
        source: str | None = None,
    ) -> None:
        fields = {
            "duration_s": duration_s,
            "max_altitude_m": max_altitude_m,
            "status": status,
            "packets": packets,
            "source": source,
        }
        sets = [(k, v) for k, v in fields.items() if v is not None]
        if not sets:
            return
        with self._lock:
            self._db.execute(
                f"UPDATE flights SET {', '.join(f'{k} = ?' for k, _ in sets)} WHERE id = ?",
                (*[v for _, v in sets], flight_id),
            )

    def delete(self, flight_id: int) -> None:
        """Forget a flight (its file is the caller's to remove)."""
        with self._lock:
            self._db.execute("DELETE FROM flights WHERE id = ?", (flight_id,))

    def list(self) -> list[dict]:
        with self._lock:
            rows = self._db.execute(f"SELECT {', '.join(_COLUMNS)} FROM flights ORDER BY id DESC").fetchall()
        return [dict(zip(_COLUMNS, row, strict=True)) for row in rows]

    def get(self, flight_id: int) -> dict | None:
        with self._lock:
            row = self._db.execute(
                f"SELECT {', '.join(_COLUMNS)} FROM flights WHERE id = ?", (flight_id,)
            ).fetchone()
        return None if row is None else dict(zip(_COLUMNS, row, strict=True))

    def path_of(self, flight: dict) -> Path:
        """The absolute path of a flight's tlog; ValueError if the stored name escapes the folder."""
        path = self.flights_dir / flight["file"]
        if not inside(self.flights_dir, path):
            raise ValueError(
                f"flight {flight['id']}: stored file {flight['file']!r} is outside the flights folder"
            )
        return path

    def upload_path(self, name: str) -> Path:
        """Where to store an upload called ``name`` (sanitised, unique, inside uploads/)."""
        safe = sanitize_upload_name(name)
        stamp = utc_now().strftime("%Y%m%dT%H%M%SZ")
        folder = self.flights_dir / UPLOADS
        path = folder / f"{stamp}_{safe}"
        n = 1
        while path.exists():
            n += 1
            path = folder / f"{stamp}-{n}_{safe}"
        if not inside(folder, path):  # cannot happen after sanitising; checked all the same
            raise ValueError(f"upload name {name!r}: resolves outside the uploads folder")
        return path

    def _relative(self, file: Path) -> str:
        file = Path(file)
        if not inside(self.flights_dir, file):
            raise ValueError(f"flight file {file} is not inside the flights folder {self.flights_dir}")
        return file.resolve().relative_to(self.flights_dir.resolve()).as_posix()
