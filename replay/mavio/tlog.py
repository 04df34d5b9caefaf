"""MAVLink telemetry logs (``.tlog``): a crash-safe writer and a fast, corruption-tolerant reader.

A tlog is a plain concatenation of records ``[u64 big-endian µs since the UNIX epoch][raw MAVLink
packet]`` — what MAVProxy, QGroundControl and Mission Planner write. There is no index and no
record length, so a reader finds each packet from its own header (magic ``0xFE`` = MAVLink 1,
``0xFD`` = MAVLink 2, the length byte, the incompat flags) and proves it intact with the packet's
CRC-16/MCRF4XX (x25) seeded with the message's CRC_EXTRA.

Both sides are written here with plain file I/O, never through ``mavutil.mavlink_connection``:
mavutil takes a new path for a serial port and executes an existing path containing ``/bin/``
(docs/pitfalls.md).

Reading: :func:`read_tlog` keeps in step with the record boundaries (one CRC check and one
``struct`` unpack per record, no byte-by-byte parsing); when a record does not check out it
scans forward for the next magic byte whose frame has a good CRC, counts the bytes it skipped,
and carries on. Messages come back as real pymavlink objects of the ``ardupilotmega`` MAVLink 2
dialect (which also reads MAVLink 1 frames).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import re
import struct
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

__all__ = [
    "TlogRecord",
    "TlogStats",
    "TlogWriter",
    "iter_frames",
    "read_tlog",
    "mavlink_crc",
]

_TS = struct.Struct(">Q")
_CRC = struct.Struct("<H")
_MAGIC_V1 = 0xFE
_MAGIC_V2 = 0xFD
_MAGIC_RE = re.compile(b"[\xfd\xfe]")
_SIGNED = 0x01
_SIGNATURE_LEN = 13
_MAX_PACKET = 10 + 255 + 2 + _SIGNATURE_LEN
# Plausible record timestamps: 2000-01-01 .. 2100-01-01 in µs since the UNIX epoch.
_EPOCH_MIN_US = 946_684_800_000_000
_EPOCH_MAX_US = 4_102_444_800_000_000
# A record timestamp may step back a little (two receivers merged) or jump ahead (a log
# appended to months later), but not by more than this.
_BACK_TOLERANCE_US = 60_000_000
_AHEAD_TOLERANCE_US = 400 * 86_400_000_000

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


@dataclass(slots=True)
class TlogStats:
    """What :func:`read_tlog` found, filled in as it reads."""

    messages: int = 0
    """Intact messages found (CRC good, or an unknown message id at a clean record boundary),
    including those left out by the ``types`` filter."""
    yielded: int = 0
    """Records handed to the caller."""
    bad_bytes: int = 0
    """Bytes that belong to no intact record (garbage, frames with a bad CRC), tail excluded."""
    bad_crc: int = 0
    """Frames at a record boundary whose CRC did not match (each also counted in bad_bytes)."""
    truncated_tail_bytes: int = 0
    """Bytes of an incomplete last record (a recording cut off mid-write)."""
    resyncs: int = 0
    """Times the reader lost the record boundaries and searched for the next good frame."""
    bad_timestamps: int = 0
    """Records whose own timestamp was missing or implausible (replaced by the previous one)."""
    unknown_messages: int = 0
    """Frames with a message id outside the dialect (CRC not checkable; yielded as UNKNOWN_<id>)."""
    bytes_total: int = 0
    """Size of the file read (bytes)."""
    by_type: dict[str, int] = field(default_factory=dict)
    """Intact messages per type name."""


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
_CRC_EXTRA_BYTES = {msgid: bytes((extra,)) for msgid, (_, extra) in _FRAMES.items()}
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
            end = len(frame) - (2 + _SIGNATURE_LEN if signed else 2)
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


def _check_frame(buf: bytes, m: int, n: int) -> tuple[int, int, bool, bool, int] | None:
    """Is there an intact MAVLink frame starting at ``buf[m]``?

    Returns ``(end, msgid, v2, signed, status)`` where status is 1 = CRC good, 0 = CRC bad,
    2 = unknown message id (CRC not checkable); None when the header is impossible or the frame
    runs past the end of the buffer (then ``end`` is unknown or > n).
    """
    magic = buf[m]
    if magic == _MAGIC_V2:
        if m + 10 > n:
            return None
        flags = buf[m + 2]
        if flags & ~_SIGNED:
            return None
        signed = bool(flags & _SIGNED)
        plen = buf[m + 1]
        end = m + 12 + plen + (_SIGNATURE_LEN if signed else 0)
        if end > n:
            return None
        msgid = buf[m + 7] | (buf[m + 8] << 8) | (buf[m + 9] << 16)
        crc_end = m + 10 + plen
        v2 = True
    elif magic == _MAGIC_V1:
        if m + 6 > n:
            return None
        plen = buf[m + 1]
        end = m + 8 + plen
        if end > n:
            return None
        msgid = buf[m + 5]
        signed = False
        crc_end = m + 6 + plen
        v2 = False
    else:
        return None
    extra = _CRC_EXTRA_BYTES.get(msgid)
    if extra is None:
        return end, msgid, v2, signed, 2
    crc = _MCRF4XX(extra, _MCRF4XX(buf[m + 1 : crc_end], 0xFFFF))
    good = crc == (buf[crc_end] | (buf[crc_end + 1] << 8))
    return end, msgid, v2, signed, 1 if good else 0


def iter_frames(
    data: bytes, stats: TlogStats | None = None
) -> Iterator[tuple[int, int, int, int, bool, bool]]:
    """Find every intact record of a tlog held in memory, without decoding messages.

    Yields ``(timestamp_us, start, end, msgid, v2, signed)`` per intact frame; ``data[start:end]``
    is the packet. Updates ``stats`` (messages, bad bytes, bad CRCs, resyncs, tail, timestamps)
    but not ``by_type``/``yielded``. This is the framing loop shared by :func:`read_tlog` and
    :func:`replay.mavio.decode.read_sensor_log`.

    Implements: in-step reading ``[8-byte µs][frame]`` with a CRC check per frame; on a failure,
    a forward scan for the next magic byte (0xFE/0xFD) whose frame has a good CRC (a frame with an
    unknown id is accepted only in step, where its boundaries are confirmed by the next record).
    """
    st = stats if stats is not None else TlogStats()
    buf = bytes(data)
    n = len(buf)
    st.bytes_total += n
    pos = 0
    clock = _RecordClock()
    judge = clock.judge
    ts_unpack = _TS.unpack_from
    mcrf = _MCRF4XX
    extras = _CRC_EXTRA_BYTES
    if mcrf is None:  # pragma: no cover - fastcrc is a pymavlink dependency
        raise RuntimeError("fastcrc (a pymavlink dependency) is needed to read tlogs fast")
    while pos < n:
        # Fast path: a record exactly at pos.
        m = pos + 8
        if m + 1 < n:
            magic = buf[m]
            if magic == _MAGIC_V2 and m + 10 <= n and not (buf[m + 2] & ~_SIGNED):
                plen = buf[m + 1]
                signed = buf[m + 2] == _SIGNED
                crc_end = m + 10 + plen
                end = crc_end + 2 + (_SIGNATURE_LEN if signed else 0)
                if end <= n:
                    msgid = buf[m + 7] | (buf[m + 8] << 8) | (buf[m + 9] << 16)
                    extra = extras.get(msgid)
                    if extra is not None:
                        if mcrf(extra, mcrf(buf[m + 1 : crc_end], 0xFFFF)) == (
                            buf[crc_end] | (buf[crc_end + 1] << 8)
                        ):
                            ts = ts_unpack(buf, pos)[0]
                            last = clock.last
                            if (
                                last is not None
                                and last - _BACK_TOLERANCE_US <= ts <= last + _AHEAD_TOLERANCE_US
                            ):
                                clock.last = ts
                            else:
                                ts = judge(ts, st)
                            st.messages += 1
                            yield ts, m, end, msgid, True, signed
                            pos = end
                            continue
                        st.bad_crc += 1
                    elif _confirmed_boundary(buf, end, n):
                        ts = judge(ts_unpack(buf, pos)[0], st)
                        st.messages += 1
                        st.unknown_messages += 1
                        yield ts, m, end, msgid, True, signed
                        pos = end
                        continue
            elif magic == _MAGIC_V1 and m + 6 <= n:
                plen = buf[m + 1]
                crc_end = m + 6 + plen
                end = crc_end + 2
                if end <= n:
                    msgid = buf[m + 5]
                    extra = extras.get(msgid)
                    if extra is not None:
                        if mcrf(extra, mcrf(buf[m + 1 : crc_end], 0xFFFF)) == (
                            buf[crc_end] | (buf[crc_end + 1] << 8)
                        ):
                            ts = judge(ts_unpack(buf, pos)[0], st)
                            st.messages += 1
                            yield ts, m, end, msgid, False, False
                            pos = end
                            continue
                        st.bad_crc += 1
                    elif _confirmed_boundary(buf, end, n):
                        ts = judge(ts_unpack(buf, pos)[0], st)
                        st.messages += 1
                        st.unknown_messages += 1
                        yield ts, m, end, msgid, False, False
                        pos = end
                        continue
        # Slow path: lost step. Scan for the next magic byte with an intact frame.
        found = _resync(buf, pos, n)
        if found is None:
            rest = n - pos
            if rest <= 8 + _MAX_PACKET:
                st.truncated_tail_bytes += rest
            else:
                st.bad_bytes += rest
                st.resyncs += 1
            return
        st.resyncs += 1
        m, end, msgid, v2, signed = found
        if m - 8 >= pos:
            st.bad_bytes += m - 8 - pos
            ts = judge(ts_unpack(buf, m - 8)[0], st)
        else:  # the frame starts before a whole timestamp fits: its timestamp is lost
            st.bad_bytes += m - pos
            st.bad_timestamps += 1
            ts = clock.last if clock.last is not None else 0
        st.messages += 1
        yield ts, m, end, msgid, v2, signed
        pos = end


class _RecordClock:
    """Judges record timestamps: plausible ones pass, others become the previous good one.

    Plausible = within 2000..2100 (while the log is on the UNIX-epoch clock) and no more than
    60 s behind / 400 days ahead of the previous good one. Three consecutive rejected stamps that
    agree with one another re-anchor the clock (a log appended on another clock, or a log on a
    boot clock from its start), so one bad stamp never poisons the rest of the file.
    """

    __slots__ = ("last", "epoch", "run_last", "run_len")

    def __init__(self) -> None:
        self.last: int | None = None
        self.epoch = True
        self.run_last = -1
        self.run_len = 0

    def judge(self, ts: int, st: TlogStats) -> int:
        last = self.last
        in_range = _EPOCH_MIN_US <= ts <= _EPOCH_MAX_US
        if (not self.epoch or in_range) and (
            last is None or last - _BACK_TOLERANCE_US <= ts <= last + _AHEAD_TOLERANCE_US
        ):
            self.last = ts
            self.run_len = 0
            return ts
        if self.run_len and self.run_last - _BACK_TOLERANCE_US <= ts <= self.run_last + _AHEAD_TOLERANCE_US:
            self.run_len += 1
        else:
            self.run_len = 1
        self.run_last = ts
        if self.run_len >= 3:
            self.epoch = in_range
            self.last = ts
            self.run_len = 0
            return ts
        st.bad_timestamps += 1
        return last if last is not None else 0


def _confirmed_boundary(buf: bytes, end: int, n: int) -> bool:
    """Does the frame ending at ``end`` end the file or precede another record's intact frame?"""
    if end == n:
        return True
    nxt = end + 8
    if nxt >= n:
        return False
    found = _check_frame(buf, nxt, n)
    return found is not None and found[4] == 1


def _resync(buf: bytes, pos: int, n: int) -> tuple[int, int, int, bool, bool] | None:
    """First magic byte at or after ``pos`` (other than the failed ``pos + 8``) with a good CRC."""
    search = _MAGIC_RE.search
    start = pos
    while True:
        hit = search(buf, start)
        if hit is None:
            return None
        m = hit.start()
        start = m + 1
        if m == pos + 8:
            continue
        found = _check_frame(buf, m, n)
        if found is not None and found[4] == 1:
            end, msgid, v2, signed, _ = found
            return m, end, msgid, v2, signed


def read_tlog(
    path: str | os.PathLike[str],
    *,
    types: set[str] | None = None,
    stats: TlogStats | None = None,
) -> Iterator[TlogRecord]:
    """Iterate the intact messages of a tlog in file order, skipping and counting corruption.

    Args:
        path: the tlog file (read whole into memory; tlogs are tens of MB at most).
        types: message type names to yield (``{"HIGHRES_IMU", "GPS_RAW_INT"}``); None = all.
            Frames of other types are CRC-checked and counted but not decoded.
        stats: filled in as the file is read (see :class:`TlogStats`).

    Returns:
        An iterator of :class:`TlogRecord` (timestamp µs, pymavlink message, raw packet bytes).

    Implements: the tlog layout ``[u64 big-endian µs][packet]`` with per-frame CRC-16/MCRF4XX
    + CRC_EXTRA verification and a magic-byte forward scan to resynchronise (see
    :func:`iter_frames`).
    """
    with open(path, "rb") as f:
        data = f.read()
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
    for ts, start, end, msgid, v2, signed in iter_frames(data, st):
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
