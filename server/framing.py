"""MAVLink framing for one byte stream: raw bytes in, whole packets (with their exact bytes) out.

Each source owns one :class:`PacketParser` (pymavlink's parser keeps per-stream state). The parser
is pymavlink's own ``MAVLink.parse_char`` in robust mode, with two additions a radio link needs:

* datagram mode (UDP): a datagram holds whole packets, so bytes left over at its end are counted
  as bad and dropped instead of being glued to the next datagram;
* re-synchronisation (streams): when a frame fails its CRC or length check, pymavlink throws the
  whole frame away — and with it any good packet that started inside the bogus frame. Here only
  the first byte is dropped and the rest is parsed again, so one noise byte that looks like a
  start marker costs one byte, not the next packets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

_HEADER_LEN_V1 = 6
_MARKER_V1 = 0xFE
_MARKER_V2 = 0xFD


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


@dataclass(slots=True)
class ParserCounts:
    """What one parser has seen; plain integers, written by the receive thread only."""

    bytes: int = 0
    packets: int = 0
    bad_bytes: int = 0
    bad_crc: int = 0


class PacketParser:
    """Turns the bytes of one stream (or datagrams of one socket) into :class:`Packet` objects."""

    def __init__(self, *, source_id: int = 0, datagrams: bool = False) -> None:
        self.source_id = source_id
        self.datagrams = datagrams
        self.counts = ParserCounts()
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True

    def feed(self, data: bytes | bytearray, recv_time_s: float = math.nan) -> list[Packet]:
        """Parse ``data``; return the complete packets in it (bad bytes are counted, never raised)."""
        counts = self.counts
        counts.bytes += len(data)
        mav = self._mav
        out: list[Packet] = []
        m = mav.parse_char(data)
        while m is not None:
            if isinstance(m, mavlink.MAVLink_bad_data):
                self._bad(m)
            else:
                raw = bytes(m.get_msgbuf())
                sysid, compid, seq, msgid = packet_header(raw)
                out.append(Packet(raw, m, recv_time_s, self.source_id, sysid, compid, seq, msgid))
                counts.packets += 1
            m = mav.parse_char(b"")
        if self.datagrams and mav.buf_len() > 0:
            counts.bad_bytes += mav.buf_len()
            self._reset()
        return out

    def _bad(self, m: mavlink.MAVLink_bad_data) -> None:
        data = bytes(m.data)
        if m.reason == "Bad prefix" or len(data) <= 1:
            self.counts.bad_bytes += len(data)
            return
        # A frame that failed CRC/length: drop its start byte only and parse the rest again.
        if "CRC" in m.reason:
            self.counts.bad_crc += 1
        self.counts.bad_bytes += 1
        mav = self._mav
        rest = bytes(mav.buf[mav.buf_index :])
        mav.buf = bytearray(data[1:] + rest)
        mav.buf_index = 0
        mav.expected_length = _HEADER_LEN_V1 + 2

    def _reset(self) -> None:
        mav = self._mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = _HEADER_LEN_V1 + 2
