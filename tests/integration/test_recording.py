"""Recorder (byte-exact tlog, flushed ≤ 100 ms, survives kill -9) and the SQLite flight library."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mavtools import PacketMaker, pad_stream, read_tlog_raw, write_tlog

from server.exports import gps_track, kml_document, write_kml
from server.library import FlightLibrary, inside, sanitize_upload_name
from server.recorder import Recorder, default_flights_dir, session_path

REPO = Path(__file__).resolve().parents[2]


def test_recorder_writes_every_packet_byte_for_byte(tmp_path: Path) -> None:
    packets = [raw for _, raw in pad_stream(0.5)]
    rec = Recorder(tmp_path / "s.tlog")
    t0 = 1_765_000_000.0
    for i, raw in enumerate(packets):
        rec.put(raw, t0 + i * 0.001)
    rec.close()
    back = read_tlog_raw(tmp_path / "s.tlog")
    assert [raw for _, raw in back] == packets
    assert [ts for ts, _ in back] == [int((t0 + i * 0.001) * 1e6) for i in range(len(packets))]
    assert rec.status()["packets"] == len(packets)


def test_recorder_flushes_within_100_ms_while_open(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "live.tlog")
    raw = PacketMaker().heartbeat()
    rec.put(raw, time.time())
    deadline = time.monotonic() + 0.1 + 0.3  # the promise plus scheduling slack on a shared 2-core machine
    while time.monotonic() < deadline and (tmp_path / "live.tlog").stat().st_size == 0:
        time.sleep(0.005)
    size = (tmp_path / "live.tlog").stat().st_size
    rec.close()
    assert size == 8 + len(raw), f"file had {size} bytes shortly after one packet, expected {8 + len(raw)}"


_CHILD = textwrap.dedent(
    """
    import sys, time
    sys.path.insert(0, sys.argv[2])
    from mavtools import PacketMaker
    from server.recorder import Recorder
    rec = Recorder(sys.argv[1])
    maker = PacketMaker()
    n = 0
    t_next = time.monotonic()
    while True:
        rec.put(maker.highres_imu(n * 0.001), time.time())
        n += 1
        if n % 20 == 0:
            print(n, time.monotonic(), flush=True)
        t_next += 0.001
        time.sleep(max(0.0, t_next - time.monotonic()))
    """
)


def test_kill_9_loses_at_most_the_last_flush(tmp_path: Path) -> None:
    path = tmp_path / "killed.tlog"
    child = subprocess.Popen(
        [sys.executable, "-c", _CHILD, str(path), str(Path(__file__).parent)],
        stdout=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    reports: list[tuple[int, float]] = []
    try:
        while True:
            line = child.stdout.readline()
            n, t = line.split()
            reports.append((int(n), float(t)))
            if reports[-1][1] - reports[0][1] > 1.0:
                break
    finally:
        t_kill = time.monotonic()
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    back = read_tlog_raw(path)
    maker = PacketMaker()
    expected = [maker.highres_imu(i * 0.001) for i in range(len(back))]
    assert [raw for _, raw in back] == expected, "the file must be an intact prefix of what was put"
    # Everything put more than 100 ms (+ 150 ms slack for a loaded machine) before the kill is on disk.
    must_have = max((n for n, t in reports if t < t_kill - 0.25), default=0)
    assert len(back) >= must_have, (
        f"read back {len(back)} packets, but {must_have} were put ≥ 250 ms before kill"
    )


def test_session_paths_and_default_folder(tmp_path: Path, monkeypatch) -> None:
    import datetime as dt

    when = dt.datetime(2026, 7, 4, 12, 0, 5, tzinfo=dt.UTC)
    first = session_path(tmp_path, when)
    first.write_bytes(b"")
    assert first.name == "2026-07-04T12-00-05Z.tlog"
    assert session_path(tmp_path, when).name == "2026-07-04T12-00-05Z-2.tlog"
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    assert default_flights_dir() == tmp_path / "xdg" / "apogee" / "flights"


def test_library_rows_survive_a_restart_and_interrupted_sessions_are_marked(tmp_path: Path) -> None:
    lib = FlightLibrary(tmp_path)
    f = tmp_path / "a.tlog"
    f.write_bytes(b"")
    fid = lib.add(file=f, source="udpin:0.0.0.0:14550", status="recording")
    lib.update(fid, duration_s=12.5, max_altitude_m=812.0, packets=4000)
    lib.close()
    lib = FlightLibrary(tmp_path)  # the server died while recording
    row = lib.get(fid)
    assert row["status"] == "interrupted" and row["max_altitude_m"] == 812.0 and row["file"] == "a.tlog"
    assert lib.path_of(row) == tmp_path / "a.tlog"
    assert [r["id"] for r in lib.list()] == [fid]
    with pytest.raises(ValueError, match="not inside the flights folder"):
        lib.add(file=tmp_path.parent / "elsewhere.tlog", source="x", status="uploaded")


def test_an_interrupted_session_gets_its_packets_and_duration_from_its_file(tmp_path: Path) -> None:
    lib = FlightLibrary(tmp_path)
    f = tmp_path / "killed.tlog"
    n = write_tlog(f, pad_stream(2.0))
    fid = lib.add(file=f, source="udpin:0.0.0.0:14550", status="recording")
    lib.update(fid, packets=17)  # what the row said when the server was killed
    lib.close()
    row = FlightLibrary(tmp_path).get(fid)
    times = [ts for ts, _ in read_tlog_raw(f)]
    assert row["status"] == "interrupted" and row["packets"] == n > 17
    assert row["duration_s"] == pytest.approx((times[-1] - times[0]) / 1e6)


@pytest.mark.parametrize(
    ("name", "safe"),
    [
        ("flight.tlog", "flight.tlog"),
        ("../../etc/passwd.tlog", "passwd.tlog"),
        ("..\\..\\win\\x.tlog", "x.tlog"),
        ("my flight (1).tlog", "my_flight_1_.tlog"),
        (".hidden.tlog", "hidden.tlog"),
    ],
)
def test_upload_names_are_sanitised(name: str, safe: str) -> None:
    assert sanitize_upload_name(name) == safe


@pytest.mark.parametrize("name", ["passwd", "../..", ".tlog", "uploads/", "a.TXT", ""])
def test_upload_names_rejected(name: str) -> None:
    with pytest.raises(ValueError, match="must be a file name ending in .tlog"):
        sanitize_upload_name(name)


def test_upload_paths_stay_inside(tmp_path: Path) -> None:
    lib = FlightLibrary(tmp_path)
    p = lib.upload_path("../../../x.tlog")
    assert inside(tmp_path / "uploads", p) and p.name.endswith("_x.tlog")
    (tmp_path / "uploads" / "link.tlog").symlink_to("/etc/hostname")
    assert not inside(tmp_path, tmp_path / "uploads" / "link.tlog")


def test_kml_track_from_gps_fixes(tmp_path: Path) -> None:
    maker = PacketMaker()
    recs = [(i * 0.1, maker.gps_raw_int(i * 0.1, 47.0 + i * 1e-5, 8.0, 400.0 + 10 * i)) for i in range(20)]
    write_tlog(tmp_path / "g.tlog", recs)
    track = gps_track(tmp_path / "g.tlog")
    assert len(track) == 20 and track[5] == pytest.approx((8.0, 47.00005, 450.0), abs=1e-6)
    n = write_kml(tmp_path / "g.tlog", tmp_path / "g.kml", name="test <flight>")
    text = (tmp_path / "g.kml").read_text()
    assert n == 20 and "test &lt;flight&gt;" in text and "8.0000000,47.0001900,590.0" in text
    import xml.etree.ElementTree as ET

    ET.fromstring(text.encode())  # well-formed
    assert "<coordinates>\n\n</coordinates>" in kml_document("empty", [])
