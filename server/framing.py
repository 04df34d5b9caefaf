"""MAVLink framing for one byte stream: raw bytes in, whole packets (with their exact bytes) out.

Each source owns one :class:`PacketParser`. It finds frames itself (``re`` finds the start
markers, ``binascii`` computes the CRC, both at C speed) and asks pymavlink only to decode frames
that passed, so a datagram of noise costs a few microseconds instead of pymavlink's per-byte
state machine. The rules, each against a failure seen on a noisy link (docs/pitfalls.md,
"pymavlink and noise"):

* **Known message id: the CRC decides** (X.25 over header and payload plus the message's
  CRC_EXTRA). A frame that fails costs its start byte only: the rest is scanned again, so a
  noise byte that looks like a start marker never swallows the good packet that follows.
* **Unknown message id: the framing decides.** There is no CRC_EXTRA to check against, so such
  a frame is kept only when the stream stays framed after it — its last byte ends the datagram,
  or the next byte starts a valid frame — and no valid frame starts inside it (a valid frame
  wins, and the scan goes on from the byte after the false start); and only from a sender this
  parser has already heard with a valid CRC, with a sequence number that follows on from that
  sender's last (at most ``_SEQ_WINDOW`` ahead). Every MAVLink component sends HEARTBEAT and
  numbers all its packets in one sequence, so a real sender of custom messages passes; noise
  has a random system/component id and sequence number. mavlink-router
  (``Endpoint::read_msg``) and pymavlink/MAVProxy (``MAVLink.decode`` returns
  ``MAVLink_unknown`` before any CRC check) forward unknown ids unchecked, "better forward than
  silently drop"; both then lose the packets the bogus length swallowed. mavlink-router also
  counts a sender only after a valid CRC — :mod:`server.link` does the same.
* **MAVLink 2 incompatibility flags other than "signed" (0x01) reject the frame**, as the C
  library does: a receiver must not parse what it does not understand. **A MAVLink 1 frame
  longer than its message** (all fields, extensions included) is rejected too: MAVLink 1 has
  no truncation and no room for newer fields, and the check removes most of the CRC
  collisions of frame-shaped noise (the 16-bit CRC lets one random candidate in 65,536 pass).
* **Datagram mode (UDP):** a datagram holds whole packets; an incomplete frame at its end is
  noise, never glued to the next datagram. **Stream mode (TCP, serial):** an incomplete frame
  waits for its remaining bytes (at most one frame, 280 bytes, is ever held) — unless a frame
  with a valid CRC starts inside it: then it was a false start.
"""

from __future__ import annotations

import binascii
import math
import re
from dataclasses import dataclass

from pymavlink.dialects.v10 import ardupilotmega as mavlink_v1
from pymavlink.dialects.v20 import ardupilotmega as mavlink

_MARKER_V1 = 0xFE
_MARKER_V2 = 0xFD
_MARKERS = re.compile(rb"[\xfd\xfe]")
_IFLAG_SIGNED = 0x01
_SIGNATURE_LEN = 13
_CONFIRM_DEPTH = 4
"""How many unknown-id frames in a row may vouch for each other before a valid one must come."""
_MAX_KNOWN_SENDERS = 256
"""Senders remembered per parser as heard with a valid CRC (the table starts over when full)."""
_SEQ_WINDOW = 16
"""An unknown-id frame's sequence number may be at most this far ahead of its sender's last
(15 packets lost in between)."""

# What a frame at a start marker turned out to be.
_VALID, _UNKNOWN, _SHORT, _BAD, _BAD_CRC = range(5)

_REV8 = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))
_CRC_EXTRA = {msgid: bytes((_REV8[cls.crc_extra],)) for msgid, cls in mavlink.mavlink_map.items()}
"""Each known message's CRC_EXTRA byte, bit-reversed for :func:`x25_crc`."""
_V1_LEN = {msgid: cls.unpacker.size for msgid, cls in mavlink_v1.mavlink_map.items()}
"""Each MAVLink 1 message's payload (bytes): its base fields, no extensions (pymavlink's v1.0
dialect). MAVLink 1 has neither truncation nor extensions, so a MAVLink 1 frame of a known id
and any other length is not that message (random bytes passed the CRC as one, bench fuzz)."""


def x25_crc(data: bytes, extra: bytes = b"") -> int:
    """MAVLink's checksum (CRC-16/MCRF4XX: X.25 polynomial, reflected, init 0xFFFF) at C speed.

    Implements: a reflected CRC is the bit-reversal of the plain CRC over the bit-reversed bytes;
    ``binascii.crc_hqx`` is the plain CRC-CCITT (polynomial 0x1021) and 0xFFFF reverses to
    itself. ``extra`` is already bit-reversed (``_CRC_EXTRA``).
    """
    c = binascii.crc_hqx(data.translate(_REV8), 0xFFFF)
    if extra:
        c = binascii.crc_hqx(extra, c)
    return (_REV8[c & 0xFF] << 8) | _REV8[c >> 8]


@dataclass(frozen=True, slots=True)
class Packet:
    """One received MAVLink packet: its exact bytes, its header and the decoded message."""

    raw: bytes
    """The packet exactly as received (start marker to CRC/signature)."""
    msg: mavlink.MAVLink_message
    """pymavlink's decoded message (``MAVLink_unknown`` for ids outside the dialect)."""
    recv_time_s: float
    """Ground-station wall clock (``time.time()``) when the bytes arrived (s)."""
    source_id: int
    """Which source heard it."""
    system_id: int
    component_id: int
    seq: int
    msg_id: int
    record_index: int = -1
    """Position in the replayed recording (replay only), -1 for live packets."""

    @property
    def msg_type(self) -> str:
        return self.msg.get_type()


def packet_header(raw: bytes | bytearray) -> tuple[int, int, int, int]:
    """(system_id, component_id, seq, msg_id) read from a packet's own header bytes.

    Implements: MAVLink 1 header ``FE len seq sys comp msgid``; MAVLink 2 header
    ``FD len incompat compat seq sys comp msgid(3 bytes, little-endian)``.
    """
    if raw[0] == _MARKER_V2:
        return raw[5], raw[6], raw[4], raw[7] | (raw[8] << 8) | (raw[9] << 16)
    return raw[3], raw[4], raw[2], raw[5]


def sender_at(buf: bytes, i: int) -> tuple[tuple[int, int], int]:
    """((system_id, component_id), seq) of the frame starting at ``buf[i]`` (its header is complete)."""
    system_id, component_id, seq, _ = packet_header(buf[i : i + 10])
    return (system_id, component_id), seq


def frame_at(buf: bytes, i: int) -> tuple[int, int]:
    """(verdict, end) of the frame starting at ``buf[i]`` (a start marker); ``end`` is one past it.

    Implements: MAVLink 1 frame = 6-byte header + payload + CRC (2); MAVLink 2 frame = 10-byte
    header + payload + CRC (2) [+ signature (13) when incompat flag 0x01]; CRC = X.25 over
    ``buf[i+1 : end_of_payload]`` then CRC_EXTRA of the message id.
    """
    n = len(buf)
    if buf[i] == _MARKER_V2:
        if n - i < 10:
            return _SHORT, n
        incompat = buf[i + 2]
        if incompat & ~_IFLAG_SIGNED:
            return _BAD, i + 1
        payload_end = i + 10 + buf[i + 1]
        end = payload_end + 2 + (_SIGNATURE_LEN if incompat else 0)
        msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
    else:
        if n - i < 6:
            return _SHORT, n
        payload_end = i + 6 + buf[i + 1]
        end = payload_end + 2
        msgid = buf[i + 5]
        v1_len = _V1_LEN.get(msgid)
        if v1_len is not None and buf[i + 1] != v1_len:
            return _BAD, i + 1
    if end > n:
        return _SHORT, end
    extra = _CRC_EXTRA.get(msgid)
    if extra is None:
        return _UNKNOWN, end
    if x25_crc(buf[i + 1 : payload_end], extra) != buf[payload_end] | (buf[payload_end + 1] << 8):
        return _BAD_CRC, end
    return _VALID, end


@dataclass(slots=True)
class ParserCounts:
    """What one parser has seen; plain integers, written by the receive thread only."""

    bytes: int = 0
    packets: int = 0
    bad_bytes: int = 0
    bad_crc: int = 0
    unknown: int = 0
    """Frames of a message id outside the dialect, kept (the framing confirmed them)."""
    unknown_refused: int = 0
    """Frames of an unknown id refused: the bytes after them were not a frame, a valid frame
    started inside them, or their sender was never heard with a valid CRC."""


class PacketParser:
    """Turns the bytes of one stream (or datagrams of one socket) into :class:`Packet` objects."""

    def __init__(self, *, source_id: int = 0, datagrams: bool = False) -> None:
        self.source_id = source_id
        self.datagrams = datagrams
        self.counts = ParserCounts()
        self._mav = mavlink.MAVLink(None)
        self._pending = b""
        self._senders: dict[tuple[int, int], int] = {}
        """Senders heard with a valid CRC and their last sequence number: the only ones whose
        unknown-id frames may be kept."""

    def feed(self, data: bytes | bytearray, recv_time_s: float = math.nan) -> list[Packet]:
        """Parse ``data``; return the complete packets in it (bad bytes are counted, never raised)."""
        counts = self.counts
        counts.bytes += len(data)
        buf = self._pending + bytes(data) if self._pending else bytes(data)
        frames, kept_from = self._scan(buf, final=self.datagrams)
        self._pending = buf[kept_from:]
        out: list[Packet] = []
        framed = 0
        for start, end in frames:
            raw = buf[start:end]
            try:
                msg = self._mav.decode(bytearray(raw))
            except mavlink.MAVError:  # a payload the dialect cannot unpack: noise after all
                counts.bad_crc += 1
                continue
            framed += end - start
            sysid, compid, seq, msgid = packet_header(raw)
            out.append(Packet(raw, msg, recv_time_s, self.source_id, sysid, compid, seq, msgid))
        counts.packets += len(out)
        counts.bad_bytes += kept_from - framed
        return out

    def _scan(self, buf: bytes, *, final: bool) -> tuple[list[tuple[int, int]], int]:
        """The frames in ``buf`` as (start, end), and where the unparsed tail begins."""
        frames: list[tuple[int, int]] = []
        counts = self.counts
        search = _MARKERS.search
        i = 0
        while (m := search(buf, i)) is not None:
            i = m.start()
            verdict, end = frame_at(buf, i)
            if verdict == _UNKNOWN:
                confirmed = self._follows_on(*sender_at(buf, i)) and self._confirmed(
                    buf, i, end, final=final, depth=0
                )
                if confirmed is None:
                    return frames, i
                if confirmed:
                    counts.unknown += 1
                    self._know(*sender_at(buf, i))
                    frames.append((i, end))
                    i = end
                    continue
                counts.unknown_refused += 1
            elif verdict == _VALID:
                self._know(*sender_at(buf, i))
                frames.append((i, end))
                i = end
                continue
            if verdict == _SHORT and not final and not self._valid_inside(buf, i, end):
                return frames, i  # the rest of this frame has not arrived yet
            if verdict == _BAD_CRC:
                counts.bad_crc += 1
            i += 1  # a false start costs one byte: scan again from the next
        return frames, len(buf)

    @staticmethod
    def _valid_inside(buf: bytes, i: int, end: int) -> bool:
        """Whether a complete frame with a valid CRC starts inside ``buf[i:end]`` after ``i``.

        A frame still waiting for its bytes is dropped for such a one: the CRC vouches for it,
        nothing yet for the waiting one (a stream does not stall behind a false start).
        """
        return any(frame_at(buf, m.start())[0] == _VALID for m in _MARKERS.finditer(buf, i + 1, end))

    def _know(self, sender: tuple[int, int], seq: int) -> None:
        senders = self._senders
        if sender not in senders and len(senders) >= _MAX_KNOWN_SENDERS:
            senders.clear()
        senders[sender] = seq

    def _follows_on(self, sender: tuple[int, int], seq: int) -> bool:
        """Whether ``seq`` is at most :data:`_SEQ_WINDOW` ahead of ``sender``'s last (a known sender)."""
        last = self._senders.get(sender)
        return last is not None and (seq - last - 1) & 0xFF < _SEQ_WINDOW

    def _confirmed(self, buf: bytes, i: int, end: int, *, final: bool, depth: int) -> bool | None:
        """Whether the unknown-id frame ``buf[i:end]`` is framed; None = wait for more bytes."""
        for m in _MARKERS.finditer(buf, i + 1, end):
            verdict, _ = frame_at(buf, m.start())
            if verdict == _VALID:
                return False  # a valid frame starts inside it: it is a false start
            if verdict == _SHORT and not final:
                return None
        if end == len(buf):
            return True if final else None
        if buf[end] not in (_MARKER_V1, _MARKER_V2):
            return False
        verdict, next_end = frame_at(buf, end)
        if verdict == _VALID:
            return True
        if verdict == _SHORT:
            return False if final else None
        if verdict == _UNKNOWN and depth < _CONFIRM_DEPTH:
            return self._confirmed(buf, end, next_end, final=final, depth=depth + 1)
        return False
