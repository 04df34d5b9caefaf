"""replay.mavio.frames: the numpy frame finder against pymavlink, on real packets and mutated files."""

from __future__ import annotations

import struct

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from replay.mavio.encode import MavlinkEncoder
from replay.mavio.frames import CRC_EXTRA, MAX_PACKET, TlogStats, frame_windows, index_frames, x25_crc
from replay.mavio.tlog import read_tlog

T0_US = 1_780_272_000_000_000
REACH = 2 * (8 + MAX_PACKET)
"""How far past a segment the frame finder reads (a frame and the next record's)."""


def _records() -> list[bytes]:
    """Tlog records of real packets: MAVLink 2 of several types, MAVLink 1, and signed frames."""
    from estimator.samples import BaroSample, GpsSample, ImuSample

    rng = np.random.default_rng(5)
    enc = MavlinkEncoder(system_id=1, component_id=1)
    mav = mavlink2.MAVLink(None, srcSystem=9, srcComponent=2)
    signer = mavlink2.MAVLink(None, srcSystem=4, srcComponent=7)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    packets = []
    for i in range(120):
        t = 0.01 * i
        kind = i % 8
        if kind == 0:
            packets.append(mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav, force_mavlink1=True))
        elif kind == 3:
            packets.append(signer.attitude_encode(i, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(signer))
        elif kind == 5:
            packets.append(enc.gps_raw_int(GpsSample(t, 47.0, 8.0, 500.0, rng.normal(size=3), 3, 9)))
        elif kind == 6:
            packets.append(enc.scaled_pressure(BaroSample(t, 95000.0 + i, 20.0)))
        else:
            packets.append(enc.highres_imu(ImuSample(t, rng.normal(size=3), rng.normal(size=3))))
    return [struct.pack(">Q", T0_US + 10_000 * i) + p for i, p in enumerate(packets)]


RECORDS = _records()


def _pymavlink_packets(path) -> list[bytes]:
    conn = mavutil.mavlink_connection(str(path))  # a file this test wrote
    out = []
    try:
        while (m := conn.recv_msg()) is not None:
            if m.get_type() != "BAD_DATA":
                out.append(bytes(m.get_msgbuf()))
    finally:
        conn.close()
    return out


def test_x25_crc_equals_pymavlinks_for_every_length():
    rng = np.random.default_rng(1)
    lengths = np.repeat(np.arange(1, 290), 3)
    first = np.concatenate(([0], np.cumsum(lengths)[:-1]))
    buf = rng.integers(0, 256, size=int(lengths.sum()), dtype=np.uint8)
    extra = rng.integers(0, 256, size=len(lengths)).astype(np.uint32)
    ours = x25_crc(buf, first, lengths, extra)
    theirs = [
        mavlink2.mcrf4xx(bytes((int(e),)), mavlink2.mcrf4xx(buf[f : f + n].tobytes(), 0xFFFF))
        for f, n, e in zip(first, lengths, extra, strict=True)
    ]
    assert ours.tolist() == theirs


def test_index_columns_describe_each_frame():
    data = b"".join(RECORDS)
    stats = TlogStats()
    index = index_frames(data, stats)
    assert len(index) == len(RECORDS) == stats.messages
    packets = [r[8:] for r in RECORDS]
    assert [data[s:e] for s, e in zip(index.start.tolist(), index.end.tolist(), strict=True)] == packets
    assert index.timestamp_us.tolist() == [T0_US + 10_000 * i for i in range(len(RECORDS))]
    assert index.v2.tolist() == [p[0] == 0xFD for p in packets]
    assert index.signed.tolist() == [p[0] == 0xFD and p[2] == 1 for p in packets]
    assert set(index.sender.tolist()) == {1 * 256 + 1, 9 * 256 + 2, 4 * 256 + 7}
    ids = [p[7] | p[8] << 8 | p[9] << 16 if p[0] == 0xFD else p[5] for p in packets]
    assert index.msgid.tolist() == ids and all(i in CRC_EXTRA for i in ids)
    payloads = [
        data[a:b] for a, b in zip(index.payload_start.tolist(), index.payload_end.tolist(), strict=True)
    ]
    assert [len(p) for p in payloads] == [p[1] for p in packets]


@settings(max_examples=60, deadline=None)
@given(
    flips=st.lists(
        st.tuples(st.integers(0, len(RECORDS) - 1), st.integers(18, 300), st.integers(1, 255)), max_size=12
    ),
    # pymavlink itself fails (AttributeError in mavmmaplog.init_arrays) on a file of a few records
    cut=st.one_of(st.none(), st.integers(sum(map(len, RECORDS)) // 2, sum(map(len, RECORDS)) - 1)),
)
def test_mutated_files_read_as_pymavlink_reads_them(tmp_path_factory, flips, cut):
    """Bytes flipped in payloads/CRCs and a cut-off tail: the same messages as pymavlink, in order."""
    records = [bytearray(r) for r in RECORDS]
    for k, at, mask in flips:
        rec = records[k]
        rec[at % (len(rec) - 18) + 18] ^= mask  # past the timestamp and the MAVLink 2 header
    data = b"".join(records)
    if cut is not None:
        data = data[:cut]
    path = tmp_path_factory.mktemp("mut") / "m.tlog"
    path.write_bytes(data)
    ours = [r.raw for r in read_tlog(path)]
    assert ours == _pymavlink_packets(path)


@settings(max_examples=60, deadline=None)
@given(
    edits=st.lists(
        st.tuples(
            st.integers(0, 10**6),
            st.sampled_from(["flip", "insert", "delete"]),
            st.binary(min_size=1, max_size=24),
        ),
        max_size=10,
    )
)
def test_any_mutation_costs_only_the_records_it_touches(tmp_path_factory, edits):
    """Inserted, deleted or flipped bytes anywhere: nothing invented, every untouched record read."""
    data = bytearray(b"".join(RECORDS))
    bounds = np.cumsum([0] + [len(r) for r in RECORDS])
    touched = set()
    for at, kind, blob in sorted(edits, reverse=True):  # from the end: earlier offsets stay valid
        at %= len(data)
        k = int(np.searchsorted(bounds, at, side="right") - 1)
        touched.update(range(k - 2, k + 3))  # a record, and one on either side of each boundary
        if kind == "flip":
            data[at] ^= blob[0] | 1
        elif kind == "insert":
            data[at:at] = blob
        else:
            del data[at : at + len(blob)]
    path = tmp_path_factory.mktemp("mut") / "m.tlog"
    path.write_bytes(bytes(data))
    stats = TlogStats()
    got = [r.raw for r in read_tlog(path, stats=stats)]
    written = {_unsigned(r[8:]) for r in RECORDS}
    invented = [p for p in got if _unsigned(p) not in written and not _unknown(p)]
    assert not invented
    untouched = [RECORDS[k][8:] for k in range(len(RECORDS)) if k not in touched]
    missing = [p for p in untouched if p not in got]
    assert not missing, f"{len(missing)} untouched records lost"


EDITS = st.lists(
    st.tuples(
        st.integers(0, 10**6),
        st.sampled_from(["flip", "insert", "delete", "markers"]),
        st.binary(min_size=1, max_size=600),
    ),
    max_size=8,
)
"""Edits of a tlog of :data:`RECORDS` (twice): bytes flipped, inserted, deleted, runs of start markers."""


def _edited(edits) -> bytes:
    data = bytearray(b"".join(RECORDS) * 2)
    for at, kind, blob in sorted(edits, reverse=True):
        at %= len(data)
        if kind == "flip":
            data[at] ^= blob[0] | 1
        elif kind == "insert":
            data[at:at] = blob
        elif kind == "markers":  # start markers in a row: a scan through candidates
            data[at:at] = bytes([0xFD if blob[0] & 1 else 0xFE]) * len(blob)
        else:
            del data[at : at + len(blob)]
    return bytes(data)


@settings(max_examples=80, deadline=None)
@given(edits=EDITS, segment=st.integers(1, 4000))
def test_segments_give_the_whole_files_index(edits, segment):
    """The file framed a segment at a time (handovers at record boundaries, mid-chain and in the
    middle of a scan through garbage) gives the index and the counts of one pass over it all."""
    data = _edited(edits)
    whole, split = TlogStats(), TlogStats()
    one = index_frames(bytes(data), whole, segment_bytes=len(data))
    many = index_frames(bytes(data), split, segment_bytes=segment)
    for name in ("timestamp_us", "start", "end", "msgid", "v2", "signed", "sender"):
        a, b = getattr(one, name), getattr(many, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert split == whole
    assert len(one) > 0


@settings(max_examples=40, deadline=None)
@given(edits=EDITS, segment=st.integers(1, 3000))
def test_a_file_read_a_window_at_a_time_gives_the_whole_files_index(tmp_path_factory, edits, segment):
    """frame_windows reads the file itself, a window at a time: each window no bigger than its
    segment and reach, and over all windows the frames of one pass over the bytes (file offsets =
    window offsets + base), counts included."""
    data = _edited(edits)
    path = tmp_path_factory.mktemp("windows") / "f.tlog"
    path.write_bytes(bytes(data))
    whole, windowed = TlogStats(), TlogStats()
    one = index_frames(bytes(data), whole, segment_bytes=len(data))
    starts, ends, stamps, packets = [], [], [], []
    for window, base, index in frame_windows(path, windowed, segment_bytes=segment):
        assert len(window) <= 8 + segment + 2 * REACH
        assert bytes(window) == bytes(data[base : base + len(window)])
        starts.append(index.start + base)
        ends.append(index.end + base)
        stamps.append(index.timestamp_us)
        packets += [bytes(window[a:b]) for a, b in zip(index.start.tolist(), index.end.tolist(), strict=True)]
    assert np.array_equal(np.concatenate(starts), one.start) and np.array_equal(np.concatenate(ends), one.end)
    assert np.array_equal(np.concatenate(stamps), one.timestamp_us)
    assert packets == [bytes(data[a:b]) for a, b in zip(one.start.tolist(), one.end.tolist(), strict=True)]
    assert windowed == whole


def test_a_scan_that_meets_a_frame_across_a_window_edge_finds_it(tmp_path):
    """Garbage (no start byte) up to each offset around the first window's edge, then records: the
    scan for a good frame crosses the edge, and the frame it meets — straddling the edge, or just
    past it with its timestamp before it — is found as in one pass."""
    segment = 700
    edge = segment + REACH  # where the first window's candidates end
    records = b"".join(RECORDS[:20])
    path = tmp_path / "f.tlog"
    for garbage in range(edge - 320, edge + 12):
        data = b"\x00" * garbage + records
        path.write_bytes(data)
        whole, windowed = TlogStats(), TlogStats()
        one = index_frames(data, whole, segment_bytes=len(data))
        windows = frame_windows(path, windowed, segment_bytes=segment)
        got = np.concatenate([index.start + base for _, base, index in windows])
        assert np.array_equal(got, one.start), garbage
        assert windowed == whole, garbage


def _unsigned(packet: bytes) -> bytes:
    """The packet without its signature (the CRC does not cover it; a flip there is not detected)."""
    return packet[:-13] if packet[0] == 0xFD and packet[2] & 1 else packet


def _unknown(packet: bytes) -> bool:
    """A frame whose id is outside the dialect (its CRC cannot be checked; counted as unknown)."""
    msgid = packet[7] | packet[8] << 8 | packet[9] << 16 if packet[0] == 0xFD else packet[5]
    return msgid not in CRC_EXTRA


def test_payload_columns_equal_pymavlinks_decode():
    """Every field of every message type in the file, MAVLink 1 and 2, trimmed payloads zero-filled."""
    from replay.mavio.columns import payloads_by_sender

    data = np.frombuffer(b"".join(RECORDS), dtype=np.uint8)
    index = index_frames(data)
    mav = mavlink2.MAVLink(None)
    decoded = [mav.decode(bytearray(r[8:])) for r in RECORDS]
    names = {m.get_type() for m in decoded}
    groups = payloads_by_sender(data, index, names)
    assert sum(len(arr) for arr, _ in groups.values()) == len(RECORDS)
    for (sender, name), (arr, order) in groups.items():
        for row, k in zip(arr, order.tolist(), strict=True):
            msg = decoded[k]
            assert (msg.get_type(), (msg.get_srcSystem(), msg.get_srcComponent())) == (name, sender)
            for field in arr.dtype.names:
                assert np.array_equal(np.asarray(row[field], float), np.asarray(getattr(msg, field), float))
