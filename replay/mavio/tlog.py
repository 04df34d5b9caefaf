"""MAVLink telemetry logs (``.tlog``): a crash-safe writer and a fast, corruption-tolerant reader.

A tlog is a plain concatenation of records ``[u64 big-endian µs since the UNIX epoch][raw MAVLink
packet]`` — what MAVProxy, QGroundControl and Mission Planner write. There is no index and no
record length, so a reader finds each packet from its own header (magic ``0xFE`` = MAVLink 1,
``0xFD`` = MAVLink 2, the length byte, the incompat flags) and proves it intact with the packet's
CRC-16/MCRF4XX (x25) seeded with the message's CRC_EXTRA.

Both sides are written here with plain file I/O, never through ``mavutil.mavlink_connection``:
mavutil takes a new path for a serial port and executes an existing path containing ``/bin/``
(docs/pitfalls.md).

Reading: :func:`read_tlog` memory-maps the file and finds its intact frames with numpy
(:func:`replay.mavio.frames.index_frames`: in step with the record boundaries, CRCs checked a
byte column at a time over all frames; when a record does not check out, a forward scan for the
next magic byte whose frame has a good CRC, the bytes skipped counted). Messages come back as
real pymavlink objects of the ``ardupilotmega`` MAVLink 2 dialect (which also reads MAVLink 1
frames).
"""

from __future__ import annotations

import atexit
import contextlib
import heapq
import mmap
import os
import struct
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from replay.mavio.frames import SIGNATURE_LEN, FrameIndex, TlogStats, frame_windows, index_frames

__all__ = [
    "FileTooBig",
    "TlogRecord",
    "TlogStats",
    "TlogWriter",
    "iter_frames",
    "why_not_a_file",
    "merge_tlogs",
    "read_tlog",
    "mavlink_crc",
]

_TS = struct.Struct(">Q")
_CRC = struct.Struct("<H")

_MCRF4XX = mavlink2.mcrf4xx  # fastcrc's C implementation when installed (a pymavlink dependency)


def mavlink_crc(data: bytes, crc_extra: int) -> int:
    """CRC-16/MCRF4XX of a MAVLink frame's header-after-magic + payload, then CRC_EXTRA.

    Implements: MAVLink's x25 checksum, ``crc = x25(data ‖ crc_extra)`` with initial value 0xFFFF
    (mavlink/c_library_v2 ``checksum.h``; pymavlink ``x25crc``).
    """
    if _MCRF4XX is not None:
        return _MCRF4XX(bytes((crc_extra,)), _MCRF4XX(bytes(data), 0xFFFF))
    crc = mavlink2.x25crc(bytes(data))
    crc.accumulate(bytes((crc_extra,)))
    return crc.crc


@dataclass(frozen=True, slots=True)
class TlogRecord:
    """One intact message of a tlog."""

    timestamp_us: int
    """Record timestamp (µs since the UNIX epoch, the ground station's clock when it was logged).
    When the record's own timestamp was implausible this is the previous good one (see
    :attr:`TlogStats.bad_timestamps`)."""
    msg: mavlink2.MAVLink_message
    """The decoded pymavlink message (``msg.get_type()``, ``msg.get_srcSystem()``, fields...)."""
    raw: bytes
    """The packet's bytes exactly as logged (magic to CRC, signature included)."""


class TlogWriter:
    """Append ``[u64 big-endian µs][packet]`` records to a tlog; crash-safe, thread-safe.

    Records are buffered in memory and written to the file at least every ``flush_interval_s``
    (by a background timer thread, so a quiet link is flushed too), on :meth:`flush` and on
    :meth:`close`. A ``kill -9`` loses at most the last ``flush_interval_s`` of data. A failed
    write (disk full) keeps the data buffered and raises; the next flush retries it.

    Args:
        path: the tlog to append to; created if it does not exist (its folder must exist).
        flush_interval_s: the longest time a record waits in memory (s), > 0.
        fsync: also ``os.fsync`` on every flush (survives power loss, costs a disk round trip).
    """

    def __init__(self, path: str | os.PathLike[str], *, flush_interval_s: float = 0.1, fsync: bool = False):
        if not (flush_interval_s > 0):
            raise ValueError(f"TlogWriter: flush_interval_s must be > 0, got {flush_interval_s!r}")
        self.path = Path(path)
        self.flush_interval_s = float(flush_interval_s)
        self._fsync = fsync
        self._file = open(self.path, "ab", buffering=0)  # noqa: SIM115 - owned until close()
        self._buffer = bytearray()
        self._lock = threading.Lock()
        self._last_flush = time.monotonic()
        self._closed = False
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self.records_written = 0
        """Records given to :meth:`write` so far."""
        self.bytes_written = 0
        """Bytes written to the file so far (timestamps included)."""
        atexit.register(self._flush_at_exit)  # an interpreter exit without close() loses nothing

    def write(self, packet: bytes | bytearray | memoryview, timestamp_us: int | None = None) -> None:
        """Append one packet with its timestamp (µs since the UNIX epoch; now when None)."""
        if not isinstance(packet, bytes | bytearray | memoryview):
            raise ValueError(f"TlogWriter.write: packet must be bytes, got {type(packet).__name__}")
        if len(packet) == 0:
            raise ValueError("TlogWriter.write: packet is empty")
        if timestamp_us is None:
            timestamp_us = time.time_ns() // 1000
        elif not (0 <= timestamp_us < 1 << 64):
            raise ValueError(f"TlogWriter.write: timestamp_us {timestamp_us!r} is outside 0 .. 2**64-1")
        with self._lock:
            if self._closed:
                raise ValueError(f"TlogWriter.write: {self.path} is closed")
            self._buffer += _TS.pack(int(timestamp_us))
            self._buffer += packet
            self.records_written += 1
            if time.monotonic() - self._last_flush >= self.flush_interval_s:
                self._flush_locked()
        if self._thread is None:
            self._start_timer()

    def flush(self) -> None:
        """Write every buffered record to the file now."""
        with self._lock:
            self._flush_locked()

    def close(self) -> None:
        """Flush and close the file; further writes raise ValueError. Safe to call twice."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._wake.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        atexit.unregister(self._flush_at_exit)
        with self._lock:
            try:
                self._flush_locked()
            finally:
                self._file.close()

    def _flush_at_exit(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _flush_locked(self) -> None:
        buf = self._buffer
        view = memoryview(buf)
        done = 0
        try:
            while done < len(buf):
                n = self._file.write(view[done:])
                if n is None:  # non-blocking file without room: retry
                    continue
                done += n
            if self._fsync and done:
                os.fsync(self._file.fileno())
        finally:
            view.release()
            del buf[:done]
            self.bytes_written += done
            self._last_flush = time.monotonic()

    def _start_timer(self) -> None:
        with self._lock:
            if self._thread is not None or self._closed:
                return
            self._thread = threading.Thread(
                target=self._timer, name=f"tlog-flush {self.path.name}", daemon=True
            )
            self._thread.start()

    def _timer(self) -> None:
        while not self._wake.wait(self.flush_interval_s / 2):
            with self._lock:
                if self._closed:
                    return
                if self._buffer and time.monotonic() - self._last_flush >= self.flush_interval_s / 2:
                    # on OSError the data stays buffered; the next write/flush/close raises it
                    with contextlib.suppress(OSError):
                        self._flush_locked()


def _frame_table() -> dict[int, tuple[type, int]]:
    return {msgid: (cls, cls.crc_extra) for msgid, cls in mavlink2.mavlink_map.items()}


_FRAMES = _frame_table()
_NAME_BY_ID = {msgid: cls.msgname for msgid, (cls, _) in _FRAMES.items()}


def _fast_decoder_table() -> dict[int, tuple[type, struct.Struct, int, tuple[int, ...] | None]]:
    """Per message id: (class, unpacker, payload size, field order or None when identity).

    Only messages without arrays or strings take the fast path; the others go through
    pymavlink's own ``MAVLink.decode``.
    """
    table = {}
    for msgid, (cls, _) in _FRAMES.items():
        if sum(cls.lengths) != len(cls.lengths) or b"s" in bytes(cls.native_format):
            continue
        order = tuple(cls.orders)
        table[msgid] = (
            cls,
            cls.unpacker,
            cls.unpacker.size,
            None if order == tuple(range(len(order))) else order,
        )
    return table


_FAST = _fast_decoder_table()


class _MessageBuilder:
    """Turns a CRC-checked frame into a pymavlink message, as ``MAVLink.decode`` would."""

    def __init__(self) -> None:
        self._mav = mavlink2.MAVLink(None)
        self._mav.robust_parsing = True

    def build(self, frame: bytes, msgid: int, v2: bool, signed: bool) -> mavlink2.MAVLink_message:
        fast = _FAST.get(msgid)
        if fast is None:
            return self._mav.decode(bytearray(frame))
        cls, unpacker, size, order = fast
        if v2:
            hlen = 10
            end = len(frame) - (2 + SIGNATURE_LEN if signed else 2)
        else:
            hlen = 6
            end = len(frame) - 2
        payload = frame[hlen:end]
        if len(payload) < size:
            values = unpacker.unpack(payload + bytes(size - len(payload)))
        else:
            values = unpacker.unpack_from(payload)
        msg = cls(*values) if order is None else cls(*[values[i] for i in order])
        msg._msgbuf = bytearray(frame)
        msg._payload = payload
        msg._crc = _CRC.unpack_from(frame, end)[0]
        header = msg._header  # made by MAVLink_message.__init__ with the message id; fill it in
        if v2:
            header.incompat_flags, header.compat_flags = frame[2], frame[3]
            header.mlen, header.seq, header.srcSystem, header.srcComponent = (
                frame[1],
                frame[4],
                frame[5],
                frame[6],
            )
        else:
            header.mlen, header.seq, header.srcSystem, header.srcComponent = (
                frame[1],
                frame[2],
                frame[3],
                frame[4],
            )
        if signed:
            msg._link_id = frame[-13]
        return msg


def iter_frames(
    data: bytes | mmap.mmap, stats: TlogStats | None = None
) -> Iterator[tuple[int, int, int, int, bool, bool]]:
    """Find every intact record of a tlog held in memory, without decoding messages.

    Yields ``(timestamp_us, start, end, msgid, v2, signed)`` per intact frame; ``data[start:end]``
    is the packet. Updates ``stats`` (messages, bad bytes, bad CRCs, resyncs, tail, timestamps)
    but not ``by_type``/``yielded``. The frames are found all at once
    (:func:`replay.mavio.frames.index_frames`); this hands them out one by one.
    """
    yield from _rows(index_frames(data, stats))


def _rows(index: FrameIndex) -> Iterator[tuple[int, int, int, int, bool, bool]]:
    return zip(
        index.timestamp_us.tolist(),
        index.start.tolist(),
        index.end.tolist(),
        index.msgid.tolist(),
        index.v2.tolist(),
        index.signed.tolist(),
        strict=True,
    )


def why_not_a_file(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` cannot be read as a tlog — "no such file", "a directory, not a file", "not a
    regular file" (a device, a pipe) — or None when it is a regular file."""
    p = Path(path)
    if p.is_file():
        return None
    if p.is_dir():
        return "a directory, not a file"
    return "not a regular file" if p.exists() else "no such file"


class FileTooBig(ValueError):
    """A file whose reading ran out of memory: one line naming it and its size, never a traceback.

    The readers read a file a window at a time (its size costs no memory), but what they keep of it
    does: the bulk reader's columns of the sensor messages (the estimate, calibrate: ~the size of
    those messages), the replay's every packet (for seeks: ~the file's size again). A file of that
    much more than the process's memory gets this error.
    """

    def __init__(self, path: str | os.PathLike[str], size: int, detail: str = "") -> None:
        why = f" ({detail})" if detail else ""
        super().__init__(
            f"{os.fspath(path)}: a {size / 1e9:.2f} GB file is more than this process's memory can read{why}"
        )


def read_tlog(
    path: str | os.PathLike[str],
    *,
    types: set[str] | None = None,
    stats: TlogStats | None = None,
) -> Iterator[TlogRecord]:
    """Iterate the intact messages of a tlog in file order, skipping and counting corruption.

    Args:
        path: the tlog file (read and framed a window at a time: memory bounded whatever its size,
            :func:`replay.mavio.frames.frame_windows`).
        types: message type names to yield (``{"HIGHRES_IMU", "GPS_RAW_INT"}``); None = all.
            Frames of other types are CRC-checked and counted but not decoded.
        stats: filled in as the file is read (see :class:`TlogStats`).

    Returns:
        An iterator of :class:`TlogRecord` (timestamp µs, pymavlink message, raw packet bytes).

    Implements: the tlog layout ``[u64 big-endian µs][packet]`` with per-frame CRC-16/MCRF4XX
    + CRC_EXTRA verification and a magic-byte forward scan to resynchronise (see
    :func:`iter_frames`).
    """
    st = stats if stats is not None else TlogStats()
    wanted: set[int] | None = None
    if types is not None:
        if isinstance(types, str):
            raise ValueError(f"read_tlog: types must be a set of message names, got the string {types!r}")
        known = set(_NAME_BY_ID.values())
        unknown = {t for t in types if t not in known and not t.startswith("UNKNOWN_")}
        if unknown:
            raise ValueError(
                f"read_tlog: unknown MAVLink message type(s) {sorted(unknown)}; "
                "use names of the ardupilotmega dialect such as HIGHRES_IMU"
            )
        wanted = {i for i, name in _NAME_BY_ID.items() if name in types}
        wanted_unknown = {int(t[8:]) for t in types if t.startswith("UNKNOWN_") and t[8:].isdigit()}
    builder = _MessageBuilder()
    by_type = st.by_type
    names = _NAME_BY_ID
    build = builder.build
    try:
        for window, _base, index in frame_windows(path, st):
            data = window.tobytes() if len(index) else b""  # (slices of bytes are bytes)
            for ts, start, end, msgid, v2, signed in _rows(index):
                name = names.get(msgid)
                if name is None:
                    name = f"UNKNOWN_{msgid}"
                    if wanted is not None and msgid not in wanted_unknown:
                        by_type[name] = by_type.get(name, 0) + 1
                        continue
                elif wanted is not None and msgid not in wanted:
                    by_type[name] = by_type.get(name, 0) + 1
                    continue
                by_type[name] = by_type.get(name, 0) + 1
                raw = data[start:end]
                st.yielded += 1
                yield TlogRecord(ts, build(raw, msgid, v2, signed), raw)
    except MemoryError as exc:
        raise FileTooBig(path, os.stat(path).st_size, str(exc) or "out of memory") from None


def merge_tlogs(paths: Sequence[str | os.PathLike[str]], out: str | os.PathLike[str]) -> int:
    """Interleave the intact records of several tlogs into one, in record-timestamp order.

    What a ground station hearing several vehicles at once records: e.g. a two-stage flight's
    booster and sustainer (each simulated with its own system id,
    :func:`replay.mavio.encode.write_sensor_log`) in one file. Records of equal timestamps keep the
    order of ``paths``, then their file order. Corrupt bytes of the inputs are left out.

    Returns:
        The number of records written.
    """
    streams = [
        ((r.timestamp_us, i, n, r.raw) for n, r in enumerate(read_tlog(path))) for i, path in enumerate(paths)
    ]
    count = 0
    with open(out, "wb") as f:
        for ts, _, _, raw in heapq.merge(*streams):
            f.write(_TS.pack(ts))
            f.write(raw)
            count += 1
    return count
