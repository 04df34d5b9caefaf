"""`apogee serve` / `apogee replay` as a user runs them: a subprocess, its printed URL, signals."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from mavtools import PacketMaker, read_tlog_raw, write_tlog
from stationkit import REPO, wait_until
from test_station_live import boost_stream

APOGEE = Path(sys.executable).with_name("apogee")
URL = re.compile(r"^http://127\.0\.0\.1:(\d+)/$")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(*args: str, env_extra: dict | None = None) -> tuple[subprocess.Popen, str]:
    exe = [str(APOGEE)] if APOGEE.exists() else [sys.executable, "-m", "server.cli.main"]
    env = {**os.environ, "XDG_DATA_HOME": "/nonexistent-apogee-test", **(env_extra or {})}
    proc = subprocess.Popen(
        [*exe, *args, "--port", "0", "--no-viser"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
        env=env,
    )
    line = proc.stdout.readline().strip()
    if not URL.match(line):
        proc.kill()
        raise AssertionError(
            f"first stdout line {line!r} is not the URL; stderr: {proc.stderr.read()[-2000:]}"
        )
    return proc, line


def test_serve_prints_its_url_answers_status_and_sigterm_closes_the_recording(tmp_path) -> None:
    port = free_udp_port()
    proc, url = start("serve", "--source", f"udpin:127.0.0.1:{port}", "--record", str(tmp_path))
    try:
        status = httpx.get(url + "api/status", timeout=5).json()
        assert status["mode"] == "live" and status["sources"][0]["conn"] == f"udpin:127.0.0.1:{port}"
        maker = PacketMaker()
        sent = [maker.highres_imu(i * 0.0025) for i in range(400)]
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for raw in sent:
            tx.sendto(raw, ("127.0.0.1", port))
        wait_until(
            lambda: httpx.get(url + "api/status").json()["link"]["packets"] == len(sent), what="ingest"
        )
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(20) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
    tlogs = list(tmp_path.glob("*.tlog"))
    assert len(tlogs) == 1 and [raw for _, raw in read_tlog_raw(tlogs[0])] == sent
    with sqlite3.connect(tmp_path / "library.sqlite3") as db:
        rows = db.execute("SELECT status, packets, file FROM flights").fetchall()
    assert rows == [("complete", len(sent), tlogs[0].name)]


def test_kill_9_during_recording_keeps_all_but_the_last_flush(tmp_path) -> None:
    port = free_udp_port()
    proc, url = start("serve", "--source", f"udpin:127.0.0.1:{port}", "--record", str(tmp_path))
    maker = PacketMaker()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent: list[tuple[float, bytes]] = []
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.5:  # 1 kHz of IMU packets
            raw = maker.highres_imu(len(sent) * 0.001)
            tx.sendto(raw, ("127.0.0.1", port))
            sent.append((time.monotonic(), raw))
            time.sleep(0.001)
        children = subprocess.run(
            ["pgrep", "-P", str(proc.pid)], capture_output=True, text=True
        ).stdout.split()
        t_kill = time.monotonic()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    (tlog,) = tmp_path.glob("*.tlog")
    back = [raw for _, raw in read_tlog_raw(tlog)]
    assert back == [raw for _, raw in sent[: len(back)]], "the file is an intact, byte-identical prefix"
    # Flushed every 100 ms: what was sent up to 100 ms (+ 150 ms slack on a shared machine) before is on disk.
    must = sum(1 for t, _ in sent if t < t_kill - 0.25)
    assert len(back) >= must, f"{len(back)} packets on disk, {must} were sent ≥ 250 ms before the kill"
    assert children, "the estimator worker is a child process of the server"
    wait_until(
        lambda: not any(Path(f"/proc/{pid}").exists() for pid in children), 5.0, "the orphaned worker to exit"
    )


def test_replay_command_serves_the_file(tmp_path) -> None:
    flight = tmp_path / "flight.tlog"
    write_tlog(flight, boost_stream(3.0))
    proc, url = start("replay", str(flight), "--speed", "max", "--flights", str(tmp_path / "lib"))
    try:
        status = httpx.get(url + "api/status", timeout=5).json()
        assert status["mode"] == "replay" and status["replay"]["file"] == str(flight)
        assert status["replay"]["as_fast_as_possible"] is True
        r = httpx.post(url + "api/replay/seek", json={"time_s": 1.0})
        assert r.status_code == 200 and r.json()["cursor_s"] == 1.0
        proc.send_signal(signal.SIGINT)
        assert proc.wait(20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["serve", "--source", "bogus"], "not a connection string"),
        (["serve", "--source", "/dev/ttyNOPE0,57600"], "cannot open serial port"),
        (["replay", "missing.tlog"], "no such file"),
        (["replay", "x.tlog", "--speed", "99"], "outside 0.1-20"),
        (["serve", "--source", "udpin:127.0.0.1:0", "--axis", "+w"], "--axis = '+w' is not one of"),
        (["serve", "--source", "udpin:127.0.0.1:0", "--out", "tcp:1.2.3.4:5"], "expected udp:HOST:PORT"),
        (["serve", "--source", "udpin:127.0.0.1:0", "--calibration", "missing.json"], "No such file"),
        (["serve", "--source", "udpin:127.0.0.1:0", "--calibration", "bad.json"], "bad.json: model must be"),
    ],
)
def test_bad_input_is_one_clear_line(args, message, tmp_path) -> None:
    (tmp_path / "bad.json").write_text('{"model": "a = b"}')
    exe = [str(APOGEE)] if APOGEE.exists() else [sys.executable, "-m", "server.cli.main"]
    result = subprocess.run(
        [*exe, *args, "--port", "0", "--no-viser"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
        env={**os.environ, "XDG_DATA_HOME": str(tmp_path)},
    )
    assert result.returncode == 1, result
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("apogee: error: ") and message in lines[0], lines


def test_status_json_is_strict(tmp_path) -> None:
    """NaN never reaches the browser (JSON.parse rejects it)."""
    port = free_udp_port()
    proc, url = start(
        "serve", "--source", f"udpin:127.0.0.1:{port}", "--no-record", "--flights", str(tmp_path)
    )
    try:
        text = httpx.get(url + "api/status", timeout=5).text
        json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c} in status"))
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(20)
