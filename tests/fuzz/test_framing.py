"""The parser against noise (issue 14, item 3): hypothesis and a seeded fuzzer, real pymavlink packets.

Before the parser was rewritten, 20,000 random datagrams gave 956 fake packets (unknown message
ids were accepted without any check) and a real packet behind noise in one datagram survived
77.7 % of the time (the fake frame's length swallowed it).
"""

from __future__ import annotations

import random
import struct

from hypothesis import given, settings
from hypothesis import strategies as st
from mavtools import PacketMaker
from noise import noise_before, noisy_datagram
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator.mavcrc import x25crc

from server.framing import PacketParser, x25_crc

UNKNOWN_ID = 0x00FFEE  # not in the ardupilotmega dialect


def unknown_frame(system_id: int, component_id: int, payload: bytes, seq: int) -> bytes:
    """A MAVLink 2 frame of an id outside the dialect (its CRC cannot be checked by anyone)."""
    header = struct.pack(
        "<BBBBBBBHB",
        0xFD,
        len(payload),
        0,
        0,
        seq,
        system_id,
        component_id,
        UNKNOWN_ID & 0xFFFF,
        UNKNOWN_ID >> 16,
    )
    crc = x25crc(header[1:] + payload).crc
    return header + payload + struct.pack("<H", crc)


def custom(maker: PacketMaker, payload: bytes) -> bytes:
    """An unknown-id frame from ``maker``'s sender with its next sequence number."""
    mav = maker.mav
    frame = unknown_frame(mav.srcSystem, mav.srcComponent, payload, mav.seq)
    mav.seq = (mav.seq + 1) % 256
    return frame


def heard(maker: PacketMaker, *, datagrams: bool = True) -> PacketParser:
    """A parser that has heard one valid HEARTBEAT of ``maker``'s sender."""
    parser = PacketParser(datagrams=datagrams)
    assert len(parser.feed(maker.heartbeat())) == 1
    return parser


def test_unknown_frame_is_outside_the_dialect() -> None:
    assert UNKNOWN_ID not in mavlink.mavlink_map
    assert len(unknown_frame(1, 1, b"abc", 0)) == 12 + 3


@given(st.binary(max_size=300))
def test_x25_crc_is_mavlinks(data: bytes) -> None:
    assert x25_crc(data) == x25crc(data).crc


def test_twenty_thousand_noise_datagrams_make_no_packet() -> None:
    rng = random.Random(14)
    maker = PacketMaker(1, 1)
    parser = heard(maker)
    fakes = [p for _ in range(20_000) for p in parser.feed(noisy_datagram(rng))]
    assert fakes == [], f"{len(fakes)} fake packets, e.g. {fakes[0].msg_type} {fakes[0].raw[:12].hex()}"
    assert parser.counts.bad_bytes == parser.counts.bytes - len(maker.heartbeat())


@settings(max_examples=400)
@given(noise=st.binary(min_size=1, max_size=80), t=st.floats(0, 100))
def test_a_packet_behind_noise_in_one_datagram_always_survives(noise: bytes, t: float) -> None:
    maker = PacketMaker(1, 1)
    parser = heard(maker)
    packet = maker.highres_imu(t)
    got = [p.raw for p in parser.feed(noise + packet)]
    assert got == [packet]


@settings(max_examples=200)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 30),
    chunk=st.integers(1, 300),
)
def test_a_stream_with_noise_between_packets_loses_no_packet(seed: int, n: int, chunk: int) -> None:
    rng = random.Random(seed)
    maker = PacketMaker(1, 1)
    packets = [
        maker.highres_imu(i * 0.0025) if i % 3 else maker.scaled_pressure(i * 0.0025) for i in range(n)
    ]
    stream = b"".join(noise_before(rng, p) if rng.random() < 0.5 else p for p in packets)
    parser = PacketParser(datagrams=False)
    got = [p.raw for i in range(0, len(stream), chunk) for p in parser.feed(stream[i : i + chunk])]
    assert got == packets


def test_unknown_ids_are_kept_only_when_the_framing_confirms_them() -> None:
    maker = PacketMaker(1, 1)
    parser = heard(maker)
    first = custom(maker, b"custom telemetry")
    assert [p.raw for p in parser.feed(first)] == [first], "alone in its datagram: ends it"
    pair = [custom(maker, b"more"), maker.highres_imu(1.0)]
    assert [p.raw for p in parser.feed(b"".join(pair))] == pair, "a valid frame follows it"
    framed_by_noise = [custom(maker, b"again"), b"\x01\x02", maker.highres_imu(1.1)]
    assert [p.raw for p in parser.feed(b"".join(framed_by_noise))] == [framed_by_noise[2]], "noise follows it"
    assert parser.counts.unknown == 2 and parser.counts.unknown_refused == 1

    late = unknown_frame(1, 1, b"custom telemetry", (maker.mav.seq + 40) % 256)
    assert parser.feed(late) == [], "its sequence number does not follow on from the sender's"
    assert heard(maker).feed(unknown_frame(77, 13, b"x", 1)) == [], "a sender never heard with a valid CRC"
    assert PacketParser(datagrams=True).feed(first) == [], "nobody was heard yet"


def test_a_valid_frame_inside_an_unknown_one_wins() -> None:
    maker = PacketMaker(1, 1)
    good = maker.highres_imu(2.0)
    parser = heard(maker)
    # A false start whose length covers the real packet and ends exactly at the datagram's end.
    false_start = unknown_frame(1, 1, b"\x00" * 3 + good + b"\x00" * 5, maker.mav.seq)
    datagram = false_start[: 10 + 3] + good + false_start[10 + 3 + len(good) :]
    assert len(datagram) == len(false_start)
    assert [p.raw for p in parser.feed(datagram)] == [good]
    assert parser.counts.unknown_refused == 1


def test_a_stream_holds_an_unknown_frame_until_the_next_frame_confirms_it() -> None:
    maker = PacketMaker(1, 1)
    parser = heard(maker, datagrams=False)
    held = custom(maker, b"xyz")
    good = maker.highres_imu(3.0)
    assert parser.feed(held) == [], "the bytes after it have not arrived"
    assert [p.raw for p in parser.feed(good[:5])] == []
    assert [p.raw for p in parser.feed(good[5:])] == [held, good]


def test_mavlink1_and_signed_frames_pass_and_unknown_flags_do_not() -> None:
    mav = mavlink.MAVLink(None, srcSystem=3, srcComponent=4)
    v1 = bytes(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav, force_mavlink1=True))
    signer = mavlink.MAVLink(None, srcSystem=3, srcComponent=4)
    signer.signing.secret_key = b"k" * 32
    signer.signing.sign_outgoing = True
    signed = bytes(signer.heartbeat_encode(6, 8, 0, 0, 0).pack(signer))
    assert signed[2] == 0x01 and len(signed) == 12 + signed[1] + 13
    parser = PacketParser(datagrams=True)
    assert [p.raw for p in parser.feed(v1 + signed)] == [v1, signed]
    odd = bytearray(signed)
    odd[2] = 0x03  # an incompatibility flag nobody defined
    assert parser.feed(bytes(odd)) == []
