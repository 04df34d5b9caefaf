"""Finding the intact MAVLink frames of a tlog, a window of the file at a time, with numpy.

A tlog is ``[u64 big-endian µs][raw MAVLink packet]`` records with no index (see
:mod:`replay.mavio.tlog`). :func:`frame_windows` reads a file ~1 MiB at a time and yields each
window's intact records; :func:`index_frames` does the same walk over bytes held in memory and
returns them all. Either way as columns (:class:`FrameIndex`): start and end of each packet,
message id, MAVLink version, signed flag, sender and record timestamp — no Python object per
frame, and memory a window's whatever the file's size.

How (the rules of the per-record reader it replaced, to the byte):

1. Every magic byte (0xFE = MAVLink 1, 0xFD = MAVLink 2) is a candidate frame start; its header
   (length, incompat flags, message id) and so its end are read for all candidates of a segment
   of the file (1 MiB) at once: memory is a segment's whatever the file's size or content. The
   window read holds the segment, the 8 bytes before it and the reach after it (a frame and the
   next record's), so a frame across the segment's end is judged whole, as in one pass.
2. In step: from a record boundary the next frame is at +8; following each candidate's end
   (+8) gives the chain of in-step records. Each chain's CRCs — CRC-16/MCRF4XX (x25) over
   header-after-magic + payload + the message's CRC_EXTRA — are computed together, a byte
   column at a time over all frames of one length (:func:`x25_crc`).
3. Where the chain breaks (bad CRC, impossible header, an id outside the dialect) the frame is
   judged alone as before: an unknown id is kept only when the next record's frame is intact
   (a confirmed boundary); otherwise the reader scans forward for the next magic byte whose frame
   has a good CRC, counting the bytes skipped.
4. Record timestamps are judged by :class:`RecordClock` (implausible ones become the previous
   good one); a chain whose stamps all pass is judged in one vectorised comparison.
"""

from __future__ import annotations

import array
import os
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, fields

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

__all__ = ["FrameIndex", "RecordClock", "TlogStats", "frame_windows", "index_frames", "x25_crc", "CRC_EXTRA"]

MAGIC_V1 = 0xFE
MAGIC_V2 = 0xFD
SIGNED = 0x01
"""MAVLink 2 incompat flag: the frame carries a signature."""
SIGNATURE_LEN = mavlink2.MAVLINK_SIGNATURE_BLOCK_LEN
MAX_PACKET = 10 + 255 + 2 + SIGNATURE_LEN
# Plausible record timestamps: 2000-01-01 .. 2100-01-01 in µs since the UNIX epoch.
_EPOCH_MIN_US = 946_684_800_000_000
_EPOCH_MAX_US = 4_102_444_800_000_000
# A record timestamp may step back a little (two receivers merged) or jump ahead (a log
# appended to months later), but not by more than this.
_BACK_TOLERANCE_US = 60_000_000
_AHEAD_TOLERANCE_US = 400 * 86_400_000_000
_TS = struct.Struct(">Q")
_MCRF4XX = mavlink2.mcrf4xx  # fastcrc's C implementation (a pymavlink dependency)

CRC_EXTRA = {msgid: cls.crc_extra for msgid, cls in mavlink2.mavlink_map.items()}
"""CRC_EXTRA per message id of the ardupilotmega dialect."""
_KNOWN_IDS = np.array(sorted(CRC_EXTRA), dtype=np.int64)
_KNOWN_EXTRA = np.array([CRC_EXTRA[i] for i in sorted(CRC_EXTRA)], dtype=np.uint32)


def _mcrf4xx_table() -> np.ndarray:
    """The byte table of CRC-16/MCRF4XX (reflected polynomial 0x8408)."""
    table = np.zeros(256, dtype=np.uint32)
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x8408 if c & 1 else c >> 1
        table[i] = c
    return table


_CRC_TABLE = _mcrf4xx_table()
_CRC_TABLE16 = (lambda x: (x >> 8) ^ _CRC_TABLE[x & 0xFF])(
    (lambda x: (x >> 8) ^ _CRC_TABLE[x & 0xFF])(np.arange(65536, dtype=np.uint32))
).astype(np.uint16)
"""Two zero-byte steps of every 16-bit register value (see :func:`x25_crc`)."""


@dataclass(slots=True)
class TlogStats:
    """What a tlog reader found, filled in as it reads."""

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


@dataclass(frozen=True, slots=True)
class FrameIndex:
    """The intact frames of a buffer, in file order, as columns (one entry per frame)."""

    timestamp_us: np.ndarray
    """uint64 record timestamp (µs since the UNIX epoch), as judged by :class:`RecordClock`."""
    start: np.ndarray
    """int64 offset of the packet's magic byte."""
    end: np.ndarray
    """int64 offset just past the packet (CRC and signature included)."""
    msgid: np.ndarray
    """int64 message id."""
    v2: np.ndarray
    """bool: MAVLink 2 (else 1)."""
    signed: np.ndarray
    """bool: a signed MAVLink 2 frame."""
    sender: np.ndarray
    """int64 ``system id * 256 + component id``."""

    def __len__(self) -> int:
        return len(self.start)

    @property
    def payload_start(self) -> np.ndarray:
        """Offset of each payload's first byte (after the 10- or 6-byte header)."""
        return self.start + np.where(self.v2, 10, 6)

    @property
    def payload_end(self) -> np.ndarray:
        """Offset just past each payload (before the CRC and the signature)."""
        return self.end - np.where(self.signed, 2 + SIGNATURE_LEN, 2)


_INDEX_FIELDS = tuple(f.name for f in fields(FrameIndex))


class RecordClock:
    """Judges record timestamps: plausible ones pass, others become the previous good one.

    Plausible = within 2000..2100 (while the log is on the UNIX-epoch clock) and no more than
    60 s behind / 400 days ahead of the previous good one. Three consecutive rejected stamps that
    agree with one another re-anchor the clock (a log appended on another clock, or a log on a
    boot clock from its start), so one bad stamp never poisons the rest of the file. A MAVLink 2
    record in step passes on the tolerance alone (:meth:`in_step`).
    """

    __slots__ = ("last", "epoch", "run_last", "run_len")

    def __init__(self) -> None:
        self.last: int | None = None
        self.epoch = True
        self.run_last = -1
        self.run_len = 0

    def in_step(self, ts: int, st: TlogStats) -> int:
        """A MAVLink 2 record read in step: within the tolerance of the last good stamp, or judged."""
        last = self.last
        if last is not None and last - _BACK_TOLERANCE_US <= ts <= last + _AHEAD_TOLERANCE_US:
            self.last = ts
            return ts
        return self.judge(ts, st)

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

    def chain(self, ts: np.ndarray, v2: np.ndarray, st: TlogStats) -> np.ndarray:
        """Judge the stamps of consecutive in-step records; the same result as one call each.

        When every stamp passes (the usual case) one vectorised comparison decides; otherwise
        the records are judged one by one.
        """
        if len(ts) == 0:
            return ts
        if self.last is None:  # the file's first record: nothing to compare with yet
            return self._one_by_one(ts, v2, st, resume=True)
        t = ts.astype(np.int64) if int(ts.max()) < 1 << 63 else None
        if t is not None:
            prev = np.concatenate(([self.last], t[:-1]))
            step_ok = (t >= prev - _BACK_TOLERANCE_US) & (t <= prev + _AHEAD_TOLERANCE_US)
            range_ok = (t >= _EPOCH_MIN_US) & (t <= _EPOCH_MAX_US) if self.epoch else True
            if np.all(step_ok & (v2 | range_ok)):
                self.last = int(t[-1])
                if not np.all(v2):
                    self.run_len = 0
                return ts
        return self._one_by_one(ts, v2, st)

    def _one_by_one(
        self, ts: np.ndarray, v2: np.ndarray, st: TlogStats, *, resume: bool = False
    ) -> np.ndarray:
        """Judge each stamp in turn; with ``resume``, hand the rest back to :meth:`chain` once a
        good stamp is known (the first records of a file)."""
        out = np.empty(len(ts), dtype=np.uint64)
        for k, (stamp, is_v2) in enumerate(zip(ts.tolist(), v2.tolist(), strict=True)):
            out[k] = self.in_step(stamp, st) if is_v2 else self.judge(stamp, st)
            if resume and self.last is not None and k + 1 < len(ts):
                out[k + 1 :] = self.chain(ts[k + 1 :], v2[k + 1 :], st)
                break
        return out


def x25_crc(buf: np.ndarray, first: np.ndarray, length: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """CRC-16/MCRF4XX of ``buf[first:first+length] ‖ extra`` for many frames at once.

    Implements: MAVLink's x25 checksum, initial value 0xFFFF, ``crc = (crc >> 8) ^ T[(crc ^ byte)
    & 0xFF]`` per byte with the table of the reflected polynomial 0x8408 (mavlink/c_library_v2
    ``checksum.h``). Two bytes at a time: a 16-bit register is shifted out entirely by 16 bits,
    so ``crc = T16[crc ^ (b0 | b1 << 8)]`` with ``T16[x]`` = two byte steps of ``x`` with zero
    bytes. Run a word column at a time over every frame of one length.

    Args:
        buf: the bytes (uint8).
        first, length: start offset and byte count of each frame's checked bytes (int64).
        extra: each frame's CRC_EXTRA byte.

    Returns:
        uint32 CRC per frame.
    """
    crc = np.full(len(first), 0xFFFF, dtype=np.uint32)
    table, table16 = _CRC_TABLE, _CRC_TABLE16
    for size in np.unique(length).tolist():
        sel = np.flatnonzero(length == size)
        rows = np.lib.stride_tricks.sliding_window_view(buf, size)[first[sel]]  # a row copy each
        words = np.ascontiguousarray(rows[:, : size & ~1]).view("<u2").T.copy()
        c = crc[sel].astype(np.uint16)
        for column in words:
            c = table16[c ^ column]
        c = c.astype(np.uint32)
        tail = [rows[:, size - 1]] if size & 1 else []
        for column in (*tail, extra[sel]):
            c = (c >> 8) ^ table[(c ^ column) & 0xFF]
        crc[sel] = c
    return crc


class _Candidates:
    """Every magic byte of the buffer read as a frame header, with CRCs computed when needed."""

    def __init__(self, buf: np.ndarray, lo: int = 0, hi: int | None = None):
        n = len(buf)
        self.n = n
        seg = buf[lo:hi]  # the magic bytes in [lo, hi); their frames may reach past hi
        pos = np.flatnonzero((seg == MAGIC_V2) | (seg == MAGIC_V1)).astype(np.int64) + lo
        last = n - 1

        def at(offset: int) -> np.ndarray:
            return buf[np.minimum(pos + offset, last)].astype(np.int64)

        v2 = buf[pos] == MAGIC_V2
        plen = at(1)
        flags = at(2)
        signed = v2 & (flags == SIGNED)
        end = np.where(v2, pos + 12 + plen + np.where(signed, SIGNATURE_LEN, 0), pos + 8 + plen)
        ok = np.where(v2, (pos + 10 <= n) & ((flags & ~SIGNED) == 0), pos + 6 <= n) & (end <= n)
        msgid = np.where(v2, at(7) | (at(8) << 8) | (at(9) << 16), at(5))
        j = np.minimum(np.searchsorted(_KNOWN_IDS, msgid), len(_KNOWN_IDS) - 1)
        known = _KNOWN_IDS[j] == msgid
        self.pos, self.v2, self.signed, self.end, self.msgid = pos, v2, signed, end, msgid
        self.ok = ok
        self.known = ok & known
        self.extra = np.where(self.known, _KNOWN_EXTRA[j], 0)
        self.crc_end = np.where(v2, pos + 10, pos + 6) + plen
        # the candidate at each one's end + 8 (the next record's frame in step), -1 if none
        nxt = np.searchsorted(pos, end + 8)
        nxt_c = np.minimum(nxt, len(pos) - 1)
        self.next = np.where(ok & (nxt < len(pos)) & (pos[nxt_c] == end + 8), nxt_c, -1)
        self.status = np.full(len(pos), -1, dtype=np.int8)
        """Per candidate: -1 not computed, 0 bad CRC, 1 good CRC."""
        self._buf = buf

    def index_of(self, offset: int) -> int:
        """The candidate at ``offset``, or -1."""
        i = int(np.searchsorted(self.pos, offset))
        return i if i < len(self.pos) and int(self.pos[i]) == offset else -1

    def check(self, idx: np.ndarray) -> np.ndarray:
        """CRC-good flags of the (known, structurally ok) candidates ``idx``, computed once each."""
        todo = idx[self.status[idx] < 0]
        if len(todo) == 0:
            return self.status[idx] == 1
        first = self.pos[todo] + 1
        length = self.crc_end[todo] - first
        _, group, count = np.unique(length, return_inverse=True, return_counts=True)
        common = count[group] >= _VECTOR_GROUP
        data = self._buf
        if np.any(common):  # frames of a common length: a word column at a time
            many = todo[common]
            crc = x25_crc(data, first[common], length[common], self.extra[many])
            ce = self.crc_end[many]
            received = data[ce].astype(np.uint32) | (data[ce + 1].astype(np.uint32) << 8)
            self.status[many] = crc == received
        for i in todo[~common].tolist():  # the odd ones (resync, garbage): one C call each
            m, ce = int(self.pos[i]), int(self.crc_end[i])
            crc = _MCRF4XX(bytes((int(self.extra[i]),)), _MCRF4XX(data[m + 1 : ce].tobytes(), 0xFFFF))
            self.status[i] = crc == int(data[ce]) | (int(data[ce + 1]) << 8)
        return self.status[idx] == 1

    def good(self, i: int) -> bool:
        return i >= 0 and bool(self.known[i]) and bool(self.check(np.array([i]))[0])


_VECTOR_GROUP = 48
"""Frames of one length checked with numpy together; fewer are checked one C call each."""
_FIRST_BLOCK = 64
_LAST_BLOCK = 1 << 16
"""Records checked together in step: the first after a break, and the most."""


SEGMENT_BYTES = 1 << 20
"""Bytes of the file whose candidates are held at a time (:func:`index_frames`). A candidate's
columns take ~170 B at their peak, so a file that is all magic bytes peaks near 0.2 GB whatever
its size (one table over the whole file: 1.6 GB for 16 MB of 0xFD, a 256 MB upload 25 GB), and a
real tlog's table is a segment's, not the file's (the 20-min 1 kHz flight, 100 MB: 578 -> 211 MB
peak RSS, 0.96 -> 0.81 s CPU)."""
_REACH = 2 * (8 + MAX_PACKET)
"""Bytes past a record boundary that judging it may read: its frame and the next record's."""


def index_frames(
    data: bytes | memoryview | np.ndarray,
    stats: TlogStats | None = None,
    *,
    segment_bytes: int = SEGMENT_BYTES,
) -> FrameIndex:
    """Find every intact record of a tlog held in memory (see the module docstring).

    The walk of :func:`frame_windows` over the buffer's own bytes (each window a view, no copy),
    its windows' frames put together with offsets into ``data``.

    Args:
        data: the file's bytes (``bytes``, an ``mmap``, or a uint8 array).
        stats: updated with messages, bad bytes, bad CRCs, resyncs, tail, timestamps, unknown
            messages and bytes_total (not ``by_type``/``yielded``).
        segment_bytes: the segment's size (tests use small ones to cross many handovers).

    Returns:
        The frames as a :class:`FrameIndex`, in file order.
    """
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    found = [
        _shifted(index, base)
        for _, base, index in _windows(lambda at, size: buf[at : at + size], len(buf), stats, segment_bytes)
    ]
    if len(found) == 1:
        return found[0]
    return FrameIndex(*(np.concatenate([getattr(f, name) for f in found]) for name in _INDEX_FIELDS))


def frame_windows(
    path: str | os.PathLike[str], stats: TlogStats | None = None, *, segment_bytes: int = SEGMENT_BYTES
) -> Iterator[tuple[np.ndarray, int, FrameIndex]]:
    """Frame a tlog file read a window at a time: memory bounded whatever the file's size.

    Yields ``(window, base, index)`` per segment of the file: ``window`` the bytes of the file from
    offset ``base`` (the segment, 8 bytes before it and the :data:`_REACH` after it that judging
    its last records reads), ``index`` the intact records that the walk found in this segment with
    ``start``/``end`` offsets into ``window`` (add ``base`` for the file's). A frame that straddles
    two segments is in the window of the segment its record starts in, whole. The frames, in file
    order over all windows, are :func:`index_frames`'s of the whole file, record for record.

    Args:
        path: the tlog.
        stats: as :func:`index_frames`'s, filled in as the windows are read.
        segment_bytes: bytes of the file walked per window (1 MiB; tests use small ones).
    """
    with open(path, "rb") as f:
        size = os.fstat(f.fileno()).st_size

        def read(at: int, length: int) -> np.ndarray:
            f.seek(at)
            got = f.read(length)
            if len(got) != length:
                raise OSError(f"{os.fspath(path)}: changed while read (expected {length} bytes at {at})")
            return np.frombuffer(got, dtype=np.uint8)

        yield from _windows(read, size, stats, segment_bytes)


def _windows(
    read: Callable[[int, int], np.ndarray], size: int, stats: TlogStats | None, segment_bytes: int
) -> Iterator[tuple[np.ndarray, int, FrameIndex]]:
    """The walk along a file of ``size`` bytes, ``read(offset, length)`` a window at a time.

    Each window holds the segment ``[lo, lo + segment_bytes + _REACH)`` whose magic bytes are the
    candidates, the 8 bytes before ``lo`` (a frame found by a scan at ``lo`` has its timestamp there)
    and the :data:`_REACH` after the segment (the candidates' frames and their next records' reach
    that far): every candidate is judged with the bytes it would have in the whole file. The walk
    hands over to the next window at its first record boundary past the segment (or, while it scans
    for a good frame, at the segment's end).
    """
    st = stats if stats is not None else TlogStats()
    st.bytes_total += size
    if size == 0:
        yield np.zeros(0, dtype=np.uint8), 0, _frame_index(None, [], [])
        return
    walk = _Walk(st)
    lo = 0
    while True:
        last = size - lo <= segment_bytes + _REACH
        hi = size if last else lo + segment_bytes + _REACH
        base = max(0, lo - 8)
        window = read(base, (size if last else min(size, hi + _REACH)) - base)
        walk.move_to(window, base)
        cand = _Candidates(window, lo - base, hi - base)
        walk.run(cand, (size if last else hi - _REACH) - base)
        yield window, base, _frame_index(window, walk.parts, walk.stamps, cand)
        walk.parts, walk.stamps = [], []
        if last:
            return
        # (a scan has judged every candidate before hi)
        lo = base + (hi - base if walk.scanning else walk.pos)


def _shifted(index: FrameIndex, base: int) -> FrameIndex:
    if base == 0:
        return index
    start, end = index.start + base, index.end + base
    return FrameIndex(index.timestamp_us, start, end, index.msgid, index.v2, index.signed, index.sender)


class _Walk:
    """The walk along a tlog's records (see the module docstring), one segment's candidates at a time."""

    def __init__(self, st: TlogStats):
        self.buf: np.ndarray = np.zeros(0, dtype=np.uint8)
        self.base = 0
        self.st = st
        self.clock = RecordClock()
        self.pos = 0
        """The next record boundary to judge (or, while :attr:`scanning`, where the scan began), as an
        offset into the window :attr:`buf` (negative: a scan that began in an earlier window)."""
        self.block = _FIRST_BLOCK
        self.scanning = False
        """The last segment ended in a scan for a good frame that found none before its end."""
        self.parts: list[np.ndarray] = []
        self.stamps: list[np.ndarray] = []

    def move_to(self, window: np.ndarray, base: int) -> None:
        """Walk on in ``window``, the file's bytes from offset ``base``."""
        self.pos -= base - self.base
        self.buf, self.base = window, base

    def run(self, cand: _Candidates, stop: int) -> None:
        """Walk on from :attr:`pos` until a record boundary at or past ``stop`` (the file's end in
        the last segment)."""
        buf, st, clock = self.buf, self.st, self.clock
        n = cand.n
        parts, stamps = self.parts, self.stamps
        # per candidate, for the Python walk along the chain: 8 and 1 bytes each (lists: 36 and 8)
        nxt = array.array("q", cand.next.astype(np.int64).tobytes())
        structural = cand.known.tobytes()
        pos = self.pos
        block = self.block
        scanning = self.scanning
        while pos < stop or scanning:
            if not scanning:
                i = cand.index_of(pos + 8)
                # in step: follow the chain of structurally sound records (up to `block` of them, a
                # length that doubles while the file is clean), then check their CRCs at once
                chain: list[int] = []
                append, left = chain.append, block
                while i >= 0 and structural[i] and left:  # (the one Python step per frame: kept bare)
                    append(i)
                    i = nxt[i]
                    left -= 1
                if chain:
                    idx = np.array(chain, dtype=np.int64)
                    good = cand.check(idx)
                    bad = np.flatnonzero(~good)
                    if len(bad):
                        idx = idx[: bad[0]]
                        block = _FIRST_BLOCK
                    if len(idx):
                        ts = _timestamps(buf, cand.pos[idx] - 8)
                        stamps.append(clock.chain(ts, cand.v2[idx], st))
                        parts.append(idx)
                        st.messages += len(idx)
                        pos = int(cand.end[idx[-1]])
                    if len(chain) == block and not len(bad):
                        block = min(2 * block, _LAST_BLOCK)
                        continue
                    i = cand.index_of(pos + 8)
                    if pos >= stop:
                        break
                # the record at pos is not an intact known frame in step: judge it alone
                if i >= 0 and cand.ok[i]:
                    if cand.known[i]:
                        # a bad CRC (a good one would have continued the chain)
                        if not cand.good(i):
                            st.bad_crc += 1
                    elif _confirmed_boundary(cand, i):
                        ts = clock.judge(_TS.unpack_from(buf, pos)[0], st)
                        stamps.append(np.array([ts], dtype=np.uint64))
                        parts.append(np.array([i]))
                        st.messages += 1
                        st.unknown_messages += 1
                        pos = int(cand.end[i])
                        continue
            found = _resync(cand, pos)
            if found < 0:
                if stop < n:  # the scan goes on in the next segment
                    scanning = True
                    break
                scanning = False
                rest = n - pos
                if rest <= 8 + MAX_PACKET:
                    st.truncated_tail_bytes += rest
                else:
                    st.bad_bytes += rest
                    st.resyncs += 1
                pos = n
                break
            scanning = False
            st.resyncs += 1
            m = int(cand.pos[found])
            if m - 8 >= pos:
                st.bad_bytes += m - 8 - pos
                ts = clock.judge(_TS.unpack_from(buf, m - 8)[0], st)
            else:  # the frame starts before a whole timestamp fits: its timestamp is lost
                st.bad_bytes += m - pos
                st.bad_timestamps += 1
                ts = clock.last if clock.last is not None else 0
            stamps.append(np.array([ts], dtype=np.uint64))
            parts.append(np.array([found]))
            st.messages += 1
            pos = int(cand.end[found])
        self.pos, self.block, self.scanning = pos, block, scanning


def _timestamps(buf: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The big-endian u64 record timestamps at offsets ``at``."""
    return np.ascontiguousarray(buf[at[:, None] + np.arange(8)]).view(">u8").ravel().astype(np.uint64)


def _confirmed_boundary(cand: _Candidates, i: int) -> bool:
    """Does candidate ``i``'s frame end the buffer or precede another record's intact frame?"""
    end = int(cand.end[i])
    if end == cand.n:
        return True
    if end + 8 >= cand.n:
        return False
    return cand.good(int(cand.next[i]))


def _resync(cand: _Candidates, pos: int) -> int:
    """First candidate at or after ``pos`` (other than the failed ``pos + 8``) with a good CRC, or -1.

    The candidates are checked a block at a time (64, doubling to 16 Ki while nothing is found):
    a file of garbage in which every byte starts a plausible frame (all 0xFE: a MAVLink 1 DEBUG
    header of 254 bytes each) is scanned in seconds, where one check a candidate took 65 µs a byte.
    """
    known = cand.known
    skip = pos + 8
    start = int(np.searchsorted(cand.pos, pos))
    step = 64
    while start < len(known):
        idx = start + np.flatnonzero(known[start : start + step])
        if len(idx):
            hit = np.flatnonzero(cand.check(idx) & (cand.pos[idx] != skip))
            if len(hit):
                return int(idx[hit[0]])
        start += step
        step = min(2 * step, 1 << 14)
    return -1


def _frame_index(buf, parts, stamps, cand: _Candidates | None = None) -> FrameIndex:
    if not parts or cand is None:
        empty = np.zeros(0, dtype=np.int64)
        return FrameIndex(
            np.zeros(0, np.uint64), empty, empty, empty, empty.astype(bool), empty.astype(bool), empty
        )
    idx = np.concatenate(parts)
    start = cand.pos[idx]
    v2 = cand.v2[idx]
    sys_at = np.where(v2, start + 5, start + 3)
    sender = buf[sys_at].astype(np.int64) * 256 + buf[sys_at + 1]
    return FrameIndex(
        timestamp_us=np.concatenate(stamps).astype(np.uint64),
        start=start,
        end=cand.end[idx],
        msgid=cand.msgid[idx],
        v2=v2,
        signed=cand.signed[idx],
        sender=sender,
    )
