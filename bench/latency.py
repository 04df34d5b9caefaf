"""End-to-end latency: a MAVLink packet sent over UDP → the state frame computed from it received on
the telemetry websocket, at 400 Hz IMU (goal: p99 <= 20 ms).

The station runs as ``apogee serve`` in its own process (recording on, viser off), exactly as a
user starts it; this process sends a simulated flight (the ``model`` preset) at real time and reads
the websocket. A frame's ``time_s`` is the vehicle time of the IMU sample it came from, so its
latency is (frame received) − (that IMU packet sent), both on this machine's monotonic clock.
Frames are decimated (estimator worker ≤ 100 Hz, websocket ≤ 60 Hz per client); each frame that
arrives is measured.

Peer, in the same run: a minimal relay — pymavlink's own ``mavutil.mavlink_connection("udpin:…")``
``recv_match`` loop forwarding each HIGHRES_IMU's time over a ``websockets`` server — the floor of
"pymavlink + websocket" without decoding, estimator process, recording or decimation.

``--load N`` adds N processes spinning on the CPU during both runs (this machine has few cores: a
browser rendering the 3D view beside the station is such a load).

Run: ``python -m bench latency`` (or ``python -m bench.latency --seconds 20 --load 1``).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PREROLL_S = 3.0
"""Pad seconds sent before measuring (the estimator aligns and compiles meanwhile)."""


# ------------------------------------------------------------------------------------------------
# shared helpers (ingest.py uses them too)
# ------------------------------------------------------------------------------------------------
def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_station(udp_port: int, record_dir: Path, *extra: str) -> tuple[subprocess.Popen, str]:
    """``apogee serve`` on ``udpin:127.0.0.1:udp_port``; returns the process and its URL."""
    cmd = [sys.executable, "-m", "server.cli.main", "serve", "--source", f"udpin:127.0.0.1:{udp_port}"]
    cmd += ["--port", "0", "--no-viser", "--record", str(record_dir), "--flights", str(record_dir), *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=REPO)
    line = proc.stdout.readline().strip()
    if not re.match(r"^http://[^/]+:\d+/$", line):
        proc.kill()
        raise RuntimeError(f"apogee serve did not print its URL (got {line!r})")
    return proc, line


def stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(15)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def get_status(url: str) -> dict:
    import httpx

    return httpx.get(url + "api/status", timeout=10).json()


def percentiles_ms(latencies_s: list[float]) -> dict:
    a = np.asarray(latencies_s) * 1e3
    if a.size == 0:
        return {"n": 0, "p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    return {
        "n": int(a.size),
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


# ------------------------------------------------------------------------------------------------
# the flight and the sender
# ------------------------------------------------------------------------------------------------
def flight_records(seconds: float) -> list[tuple[float, bytes, int | None]]:
    """(vehicle time s, packet, HIGHRES_IMU time_usec or None) of a simulated flight's first seconds."""
    from replay.mavio.encode import write_sensor_log
    from replay.mavio.tlog import read_tlog
    from replay.sim.simulate import simulate

    flight = simulate("model", seed=0, pad_time_s=5.0, imu_rate_hz=400.0)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "flight.tlog"
        write_sensor_log(flight.log, path)
        out = []
        t0 = None
        for rec in read_tlog(path):
            t0 = rec.timestamp_us if t0 is None else t0
            t = (rec.timestamp_us - t0) / 1e6
            if t > seconds:
                break
            imu_us = rec.msg.time_usec if rec.msg.get_type() == "HIGHRES_IMU" else None
            out.append((t, rec.raw, imu_us))
    return out


def wait_for_estimator(url: str, timeout_s: float = 180.0) -> float:
    """Wait until the station's estimator has sent a state (its first samples compile the numba
    kernels: seconds, more on a loaded machine); returns the seconds waited."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if get_status(url)["worker"]["states"] > 0:
            return time.monotonic() - t0
        time.sleep(0.2)
    raise RuntimeError(f"the estimator sent no state within {timeout_s} s")


def send_paced(records, port: int, sent_at: dict[int, float]) -> None:
    """Send at real time; remember when each IMU packet left (monotonic)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t_start = time.monotonic() + 0.2 - (records[0][0] if records else 0.0)
    for t, raw, imu_us in records:
        delay = t_start + t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        if imu_us is not None:
            sent_at[imu_us] = time.monotonic()
        sock.sendto(raw, ("127.0.0.1", port))
    sock.close()


def read_frames(url: str, out: list[tuple[float, dict]], stop_event: threading.Event) -> None:
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    try:
        with connect(url, max_size=2**22, open_timeout=20) as ws:
            while not stop_event.is_set():
                try:
                    text = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                out.append((time.monotonic(), json.loads(text)))
    except ConnectionClosed:
        pass
    except OSError as exc:
        print(f"  websocket reader: {exc}", file=sys.stderr)


def latencies(frames, sent_at: dict[int, float], *, skip_s: float) -> list[float]:
    out = []
    for t_recv, f in frames:
        if f.get("type") != "state" or f["time_s"] < skip_s:
            continue
        key = int(round(f["time_s"] * 1e6))
        if key in sent_at:
            out.append(t_recv - sent_at[key])
    return out


# ------------------------------------------------------------------------------------------------
# the peer: pymavlink recv loop → websocket
# ------------------------------------------------------------------------------------------------
def peer_relay(udp_port: int, ws_port: int) -> None:
    """pymavlink mavutil udpin + recv_match → every HIGHRES_IMU's time to a websockets client."""
    import asyncio

    from pymavlink import mavutil
    from websockets.asyncio.server import serve

    clients: set = set()

    async def handler(ws):
        clients.add(ws)
        try:
            await ws.wait_closed()
        finally:
            clients.discard(ws)

    async def main() -> None:
        loop = asyncio.get_running_loop()
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{udp_port}")

        def broadcast(text: str) -> None:
            for ws in list(clients):
                asyncio.ensure_future(ws.send(text))

        def pump() -> None:
            while True:
                m = conn.recv_match(type="HIGHRES_IMU", blocking=True, timeout=1.0)
                if m is not None:
                    text = json.dumps({"type": "state", "time_s": round(m.time_usec / 1e6, 6)})
                    loop.call_soon_threadsafe(broadcast, text)

        threading.Thread(target=pump, daemon=True).start()
        async with serve(handler, "127.0.0.1", ws_port):
            print("ready", flush=True)
            await asyncio.Future()

    asyncio.run(main())


def run_once(records, *, seconds: float, peer: bool) -> dict:
    port = free_udp_port()
    sent_at: dict[int, float] = {}
    frames: list[tuple[float, dict]] = []
    stop_event = threading.Event()
    with tempfile.TemporaryDirectory() as tmp:
        if peer:
            with socket.socket() as s:
                s.bind(("127.0.0.1", 0))
                ws_port = s.getsockname()[1]
            proc = subprocess.Popen(
                [sys.executable, "-m", "bench.latency", "--peer-relay", str(port), str(ws_port)],
                stdout=subprocess.PIPE,
                text=True,
                cwd=REPO,
            )
            assert proc.stdout.readline().strip() == "ready"
            url = f"ws://127.0.0.1:{ws_port}/"
        else:
            proc, http = start_station(port, Path(tmp))
            url = http.replace("http://", "ws://") + "ws/telemetry"
        reader = threading.Thread(target=read_frames, args=(url, frames, stop_event), daemon=True)
        reader.start()
        # Pre-roll: the first PREROLL_S of the pad, then wait for the estimator's first state.
        split = next(i for i, r in enumerate(records) if r[0] >= PREROLL_S)
        send_paced(records[:split], port, sent_at)
        if not peer:
            wait_for_estimator(http)
        send_paced(records[split:], port, sent_at)
        time.sleep(0.5)
        stop_event.set()
        reader.join(3)
        status = None if peer else get_status(http)
        stop(proc)
    lat = latencies(frames, sent_at, skip_s=PREROLL_S + 0.5)
    result = percentiles_ms(lat)
    span = frames[-1][0] - frames[0][0] if len(frames) > 1 else float("nan")
    result["frames_per_s"] = sum(1 for _, f in frames if f.get("type") == "state") / span
    if status is not None:
        result["link_lost"] = status["link"]["lost"]
        result["worker_restarts"] = status["worker"]["restarts"]
        if not lat:
            print(
                f"  no state frame measured: {len(frames)} frames; station link "
                f"{status['link']['packets']} packets, worker {status['worker']}, hub {status['hub']}",
                file=sys.stderr,
            )
    return result


def start_load(n: int) -> list[subprocess.Popen]:
    """N processes that each keep one CPU busy (killed by :func:`stop`)."""
    code = "while True: pass"
    return [subprocess.Popen([sys.executable, "-c", code]) for _ in range(n)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench.latency", description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=20.0, help="flight seconds to send (pad 5 s)")
    p.add_argument("--load", type=int, default=0, help="CPU-spinning processes during both runs")
    p.add_argument("--peer-relay", nargs=2, type=int, metavar=("UDP_PORT", "WS_PORT"), help=argparse.SUPPRESS)
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    if args.peer_relay:
        peer_relay(*args.peer_relay)
        return 0
    os.environ.setdefault("XDG_DATA_HOME", tempfile.gettempdir())
    records = flight_records(args.seconds)
    # The measuring side must not pause: no cyclic collections in this process while it sends and reads.
    gc.collect()
    gc.disable()
    n_imu = sum(1 for r in records if r[2] is not None)
    print(
        f"latency: {args.seconds:.0f} s of a simulated flight at 400 Hz IMU "
        f"({n_imu} IMU, {len(records)} packets), {args.load} CPU-spinning processes beside it "
        f"on {os.cpu_count()} CPUs"
    )
    load = start_load(args.load)
    try:
        station = run_once(records, seconds=args.seconds, peer=False)
        peer = run_once(records, seconds=args.seconds, peer=True)
    finally:
        for proc in load:
            stop(proc)
    for name, r in (
        ("apogee serve (estimator, recording, ≤60 Hz frames)", station),
        ("peer: mavutil + ws", peer),
    ):
        print(
            f"  {name:52s} p50 {r['p50']:6.2f} ms  p99 {r['p99']:6.2f} ms  max {r['max']:7.2f} ms  "
            f"({r['n']} frames measured, {r['frames_per_s']:.0f} frames/s)"
        )
    print(
        f"  ratio p99 station/peer: {station['p99'] / peer['p99']:.1f}×   goal p99 <= 20 ms: "
        f"{'met' if station['p99'] <= 20 else 'NOT met'}"
    )
    if station.get("link_lost") or station.get("worker_restarts"):
        print(f"  note: lost {station['link_lost']} packets, worker restarts {station['worker_restarts']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
