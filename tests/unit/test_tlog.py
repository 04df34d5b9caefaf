"""replay.mavio.tlog: the crash-safe writer and the corruption-tolerant reader, on real pymavlink packets."""

from __future__ import annotations

import collections
import struct
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from estimator.samples import BaroSample, GpsSample, ImuSample
from replay.mavio.encode import MavlinkEncoder
from replay.mavio.tlog import TlogStats, TlogWriter, read_tlog

REAL_CUT = Path(__file__).resolve().parents[1] / "data" / "tlog" / "dronekit_flight_cut.tlog"
T0_US = 1_780_272_000_000_000


def _packets(n: int, seed: int = 1) -> list[bytes]:
    """n real MAVLink 2 packets of mixed types from one encoder."""
    rng = np.random.default_rng(seed)
    enc = MavlinkEncoder(system_id=3, component_id=1)
    out = []
    for i in range(n):
        t = 0.01 * i
        kind = i % 10
        if kind == 0:
            out.append(enc.heartbeat())
        elif kind == 5:
            out.append(enc.gps_raw_int(GpsSample(t, 47.0 + 1e-5 * i, 8.0, 500.0, rng.normal(size=3), 3, 9)))
        elif kind == 7:
            out.append(enc.scaled_pressure(BaroSample(t, 95000.0 + i, 20.0)))
        else:
            out.append(enc.highres_imu(ImuSample(t, rng.normal(size=3), rng.normal(size=3))))
    return out


def _tlog_bytes(packets: list[bytes], t0_us: int = T0_US, step_us: int = 10_000) -> bytes:
    return b"".join(struct.pack(">Q", t0_us + i * step_us) + p for i, p in enumerate(packets))


def _read_all(path, **kw):
    stats = TlogStats()
    records = list(read_tlog(path, stats=stats, **kw))
    return records, stats


def test_writer_round_trip_new_file(tmp_path):
    packets = _packets(200)
    path = tmp_path / "new.tlog"
    assert not path.exists()
    with TlogWriter(path) as w:
        for i, p in enumerate(packets):
            w.write(p, T0_US + i)
    records, stats = _read_all(path)
    assert [r.raw for r in records] == packets
    assert [r.timestamp_us for r in records] == [T0_US + i for i in range(200)]
    assert stats.messages == stats.yielded == 200
    assert (stats.bad_bytes, stats.bad_crc, stats.truncated_tail_bytes, stats.resyncs) == (0, 0, 0, 0)
    assert records[5].msg.get_type() == "GPS_RAW_INT" and records[5].msg.get_srcSystem() == 3
    assert path.stat().st_size == sum(len(p) + 8 for p in packets)


def test_writer_appends_and_stamps_now(tmp_path):
    path = tmp_path / "a.tlog"
    packets = _packets(4)
    with TlogWriter(path) as w:
        w.write(packets[0], T0_US)
    before = time.time_ns() // 1000
    with TlogWriter(path) as w:
        w.write(packets[1])
    after = time.time_ns() // 1000
    records, _ = _read_all(path)
    assert [r.raw for r in records] == packets[:2], "the second writer must append, not replace"
    assert before <= records[1].timestamp_us <= after


def test_writer_flushes_on_its_own_within_the_interval(tmp_path):
    path = tmp_path / "quiet.tlog"
    w = TlogWriter(path, flush_interval_s=0.05)
    try:
        packet = _packets(1)[0]
        w.write(packet, T0_US)
        deadline = time.monotonic() + 2.0
        while path.stat().st_size < len(packet) + 8 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert path.stat().st_size == len(packet) + 8, "a record waited past the flush interval"
    finally:
        w.close()
    w.close()  # twice is fine
    with pytest.raises(ValueError, match="closed"):
        w.write(packet, T0_US)


def test_writer_rejects_bad_input(tmp_path):
    with TlogWriter(tmp_path / "x.tlog") as w:
        with pytest.raises(ValueError, match="empty"):
            w.write(b"", T0_US)
        with pytest.raises(ValueError, match="bytes"):
            w.write("text", T0_US)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="timestamp_us"):
            w.write(b"\xfd", -1)
    with pytest.raises(ValueError, match="flush_interval_s"):
        TlogWriter(tmp_path / "y.tlog", flush_interval_s=0)


def test_writer_loses_nothing_from_many_threads(tmp_path):
    path = tmp_path / "threads.tlog"
    packets = _packets(400)
    with TlogWriter(path, flush_interval_s=0.001) as w:

        def send(k: int) -> None:
            for i in range(k, len(packets), 4):
                w.write(packets[i], T0_US + i)

        threads = [threading.Thread(target=send, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    records, stats = _read_all(path)
    assert stats.bad_bytes == 0 and stats.truncated_tail_bytes == 0
    assert sorted((r.timestamp_us, r.raw) for r in records) == [(T0_US + i, p) for i, p in enumerate(packets)]


def test_garbage_between_records_is_skipped_and_counted(tmp_path):
    rng = np.random.default_rng(7)
    packets = _packets(500)
    chunks, inserted = [], 0
    for i, p in enumerate(packets):
        if rng.random() < 0.2:
            garbage = rng.integers(0, 256, size=int(rng.integers(1, 300)), dtype=np.uint8).tobytes()
            if rng.random() < 0.5:  # make it nasty: magic bytes in the garbage
                garbage = b"\xfd\xfe" + garbage + b"\xfd"
            chunks.append(garbage)
            inserted += len(garbage)
        chunks.append(struct.pack(">Q", T0_US + 10_000 * i) + p)
    path = tmp_path / "garbage.tlog"
    path.write_bytes(b"".join(chunks))
    records, stats = _read_all(path)
    assert [r.raw for r in records] == packets, "every intact message must be read, in order"
    assert [r.timestamp_us for r in records] == [T0_US + 10_000 * i for i in range(500)]
    assert stats.bad_bytes == inserted, f"bad_bytes {stats.bad_bytes} != {inserted} garbage bytes spliced in"
    assert stats.messages == 500 and stats.bad_timestamps == 0


def test_random_bytes_spliced_into_records_lose_only_those_records(tmp_path):
    rng = np.random.default_rng(11)
    packets = _packets(600, seed=3)
    records_bytes = [struct.pack(">Q", T0_US + 10_000 * i) + p for i, p in enumerate(packets)]
    damaged = set(rng.choice(len(packets), size=40, replace=False).tolist())
    chunks = []
    for i, rec in enumerate(records_bytes):
        if i in damaged:
            cut = int(rng.integers(9, len(rec)))  # inside the packet: header, payload or CRC
            rec = (
                rec[:cut]
                + rng.integers(0, 256, size=int(rng.integers(1, 40)), dtype=np.uint8).tobytes()
                + rec[cut:]
            )
        chunks.append(rec)
    path = tmp_path / "spliced.tlog"
    path.write_bytes(b"".join(chunks))
    records, stats = _read_all(path)
    expected = [p for i, p in enumerate(packets) if i not in damaged]
    got = [r.raw for r in records]
    missing = [p for p in expected if p not in set(got)]
    assert not missing, f"{len(missing)} intact messages were lost"
    assert set(got) <= set(packets), "a message was read that was never written"
    assert stats.messages == len(got) == len(expected)
    assert stats.bad_bytes == len(b"".join(chunks)) - sum(
        len(records_bytes[i]) for i in range(600) if i not in damaged
    )
    assert 1 <= stats.resyncs <= 2 * len(damaged)


def test_truncated_tail(tmp_path):
    packets = _packets(50)
    data = _tlog_bytes(packets)
    for lost in (1, 5, len(packets[-1]) + 8 - 3):
        path = tmp_path / f"tail{lost}.tlog"
        path.write_bytes(data[:-lost])
        records, stats = _read_all(path)
        assert [r.raw for r in records] == packets[:-1]
        assert stats.truncated_tail_bytes == len(packets[-1]) + 8 - lost
        assert stats.bad_bytes == 0


def test_bad_crc_frame_is_skipped(tmp_path):
    packets = _packets(30)
    data = bytearray(_tlog_bytes(packets))
    k = 12
    offset = sum(len(p) + 8 for p in packets[:k]) + 8 + 14  # a payload byte of record k
    data[offset] ^= 0x55
    path = tmp_path / "crc.tlog"
    path.write_bytes(bytes(data))
    records, stats = _read_all(path)
    assert [r.raw for r in records] == packets[:k] + packets[k + 1 :]
    assert stats.bad_crc == 1
    assert stats.bad_bytes == len(packets[k]) + 8


def test_implausible_timestamp_is_replaced_by_the_previous_one(tmp_path):
    packets = _packets(10)
    data = bytearray(_tlog_bytes(packets))
    k = 6
    offset = sum(len(p) + 8 for p in packets[:k])
    data[offset : offset + 8] = b"\xff" * 8
    path = tmp_path / "ts.tlog"
    path.write_bytes(bytes(data))
    records, stats = _read_all(path)
    assert [r.raw for r in records] == packets
    assert stats.bad_timestamps == 1
    assert records[k].timestamp_us == records[k - 1].timestamp_us == T0_US + 10_000 * (k - 1)
    assert records[k + 1].timestamp_us == T0_US + 10_000 * (k + 1)


def test_mavlink1_signed_and_unknown_frames(tmp_path):
    mav = mavlink2.MAVLink(None, srcSystem=9, srcComponent=2)
    v1 = mav.heartbeat_encode(2, 3, 0, 0, 4).pack(mav, force_mavlink1=True)
    mav.signing.secret_key = bytes(range(32))
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 4
    signed = mav.attitude_encode(1000, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(mav)
    assert signed[2] == 1 and len(signed) == 10 + signed[1] + 2 + 13, "a signed MAVLink 2 frame"
    unknown = bytearray(b"\xfd\x03\x00\x00\x07\x09\x02" + (40000).to_bytes(3, "little") + b"abc\x00\x00")
    packets = [v1, signed, bytes(unknown), _packets(1)[0]]
    path = tmp_path / "mixed.tlog"
    path.write_bytes(_tlog_bytes(packets))
    records, stats = _read_all(path)
    assert [r.raw for r in records] == packets
    assert [r.msg.get_type() for r in records] == ["HEARTBEAT", "ATTITUDE", "UNKNOWN_40000", "HEARTBEAT"]
    assert records[0].msg.type == 2 and records[0].msg.get_srcSystem() == 9
    assert (
        records[1].msg.roll == pytest.approx(0.1, abs=1e-6)
        and records[1].msg.get_header().incompat_flags == 1
    )
    assert stats.unknown_messages == 1


def test_types_filter(tmp_path):
    packets = _packets(100)
    path = tmp_path / "f.tlog"
    path.write_bytes(_tlog_bytes(packets))
    records, stats = _read_all(path, types={"GPS_RAW_INT", "SCALED_PRESSURE"})
    assert [r.msg.get_type() for r in records] == ["GPS_RAW_INT", "SCALED_PRESSURE"] * 10
    assert stats.messages == 100 and stats.yielded == 20
    assert stats.by_type == {"HEARTBEAT": 10, "HIGHRES_IMU": 70, "GPS_RAW_INT": 10, "SCALED_PRESSURE": 10}
    with pytest.raises(ValueError, match="NOT_A_MESSAGE"):
        list(read_tlog(path, types={"NOT_A_MESSAGE"}))


def test_decoded_fields_equal_pymavlinks_own_decode():
    """Our fast path builds the same message objects as pymavlink's MAVLink.decode."""
    mav = mavlink2.MAVLink(None)
    records, _ = _read_all(REAL_CUT)
    for r in records:
        theirs = mav.decode(bytearray(r.raw))
        assert r.msg.to_dict() == theirs.to_dict(), r.msg.get_type()
        assert r.msg.get_header().__dict__ == theirs.get_header().__dict__
        assert r.msg.get_crc() == theirs.get_crc() and bytes(r.msg.get_msgbuf()) == r.raw


def _pymavlink_counts(path) -> collections.Counter:
    conn = mavutil.mavlink_connection(str(path))  # an existing file in tests/data: safe here
    counts: collections.Counter = collections.Counter()
    try:
        while (m := conn.recv_msg()) is not None:
            counts[m.get_type()] += 1
    finally:
        conn.close()
    return counts


def test_real_radio_log_cut_matches_pymavlinks_parser():
    theirs = _pymavlink_counts(REAL_CUT)
    records, stats = _read_all(REAL_CUT)
    mine = collections.Counter(r.msg.get_type() for r in records)
    bad = theirs.pop("BAD_DATA", 0)
    assert mine == theirs, f"per-type counts differ: ours-theirs {mine - theirs}, theirs-ours {theirs - mine}"
    assert stats.bad_crc == bad > 10, f"bad CRC frames: ours {stats.bad_crc}, pymavlink's BAD_DATA {bad}"
    assert stats.truncated_tail_bytes > 0, "the cut ends mid-record"
    senders = {(r.msg.get_srcSystem(), r.msg.get_srcComponent()) for r in records}
    assert {(1, 1), (255, 0), (51, 68)} <= senders
    ts = np.array([r.timestamp_us for r in records])
    assert np.all(np.diff(ts) >= 0) and stats.bad_timestamps == 0


def test_timestamps_on_another_clock_re_anchor(tmp_path):
    """A log appended on a boot clock (µs since power-on) is re-anchored after three records."""
    packets = _packets(20)
    data = _tlog_bytes(packets[:10]) + _tlog_bytes(packets[10:], t0_us=5_000_000)
    path = tmp_path / "clocks.tlog"
    path.write_bytes(data)
    records, stats = _read_all(path)
    assert [r.raw for r in records] == packets
    assert stats.bad_timestamps == 2
    assert [r.timestamp_us for r in records[12:]] == [5_000_000 + 10_000 * i for i in range(2, 10)]


def test_writer_flushes_at_interpreter_exit_without_close(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "exit.tlog"
    packet = _packets(1)[0]
    code = (
        "from replay.mavio.tlog import TlogWriter\n"
        f"w = TlogWriter({str(path)!r}, flush_interval_s=3600)\n"
        f"w.write({packet!r}, {T0_US})\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[2])
    records, _ = _read_all(path)
    assert [r.raw for r in records] == [packet]


def test_random_flips_inserts_and_deletions_never_invent_messages(tmp_path):
    """Seeded fuzzing: each mutation costs at most the two records it touches; nothing is invented."""
    rng = np.random.default_rng(2024)
    packets = _packets(2000, seed=9)
    data = bytearray(_tlog_bytes(packets))
    mutations = 150
    for _ in range(mutations):
        at = int(rng.integers(0, len(data)))
        kind = rng.integers(0, 3)
        if kind == 0:
            data[at] ^= int(rng.integers(1, 256))
        elif kind == 1:
            data[at:at] = rng.integers(0, 256, size=int(rng.integers(1, 20)), dtype=np.uint8).tobytes()
        else:
            del data[at : at + int(rng.integers(1, 20))]
    path = tmp_path / "fuzz.tlog"
    path.write_bytes(bytes(data))
    records, stats = _read_all(path)
    written = set(packets)
    # A frame whose message id was hit is not in the dialect, so its CRC cannot be checked: it is
    # yielded as UNKNOWN_<id> (as pymavlink does) only at a confirmed record boundary, and counted.
    unknown = [r for r in records if r.msg.get_type().startswith("UNKNOWN_")]
    assert len(unknown) == stats.unknown_messages <= 3
    invented = [r.raw for r in records if r.raw not in written and r not in unknown]
    assert not invented, f"{len(invented)} messages read that were never written"
    assert len(records) >= len(packets) - 2 * mutations, f"read {len(records)} of {len(packets)}"
    assert stats.bad_bytes + stats.truncated_tail_bytes + sum(len(r.raw) + 8 for r in records) >= len(
        data
    ) - 8 * (stats.bad_timestamps), "every byte is either in a record or counted as skipped"
