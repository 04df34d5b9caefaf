"""Sustained ingest without loss: HIGHRES_IMU at rising rates (+ GPS 10 Hz, baro 50 Hz) over UDP into
``apogee serve`` with a browser (websocket client) connected; goal 2,000 IMU msg/s. Reports the
highest rate held: every packet received (no sequence gap, no queue drop) and recorded.

The station runs as ``apogee serve`` in its own process (recording on, estimator worker on, viser
off). Each rate is sent for ``--seconds`` from pre-built packets, paced in 2 ms slices; then the
station's own counters (GET /api/status) are compared with what was sent. The estimator is allowed
to fall behind at rates beyond its speed (reported as "estimator behind"): ingest and recording
must not.

Peer, in the same run and on the same schedule: pymavlink's own ``mavutil.mavlink_connection(
"udpin:…")`` ``recv_msg()`` loop in its own process, counting what it receives.

Run: ``python -m bench ingest`` (or ``python -m bench.ingest --rates 1000 2000 4000 --seconds 3``).
"""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from bench.latency import (
    REPO,
    free_udp_port,
    get_status,
    read_frames,
    start_station,
    stop,
    wait_for_estimator,
)


def build_packets(rate_hz: float, seconds: float, *, t0_s: float, mav) -> list[tuple[float, bytes]]:
    """(send offset s, packet) for IMU at ``rate_hz`` + GPS 10 Hz + baro 50 Hz + heartbeat 1 Hz.

    ``mav`` (a pymavlink ``MAVLink``) carries the sequence numbers on from one burst to the next,
    so that a gap in them is a lost packet and nothing else.
    """

    def pack(msg) -> bytes:
        raw = bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
        return raw

    out: list[tuple[float, bytes]] = []
    n = int(rate_hz * seconds)
    for i in range(n):
        t = i / rate_hz
        tv = t0_s + t
        out.append(
            (
                t,
                pack(
                    mav.highres_imu_encode(
                        int(tv * 1e6),
                        0.01,
                        0.0,
                        -9.80665,
                        0.001,
                        0.0,
                        0.0,
                        0.2,
                        0.0,
                        0.4,
                        1013.25,
                        0,
                        0,
                        20,
                        0x3F,
                        0,
                    )  # fmt: skip
                ),
            )
        )
        k_prev, k = int((i - 1) * 50 / rate_hz), int(i * 50 / rate_hz)
        if i == 0 or k != k_prev:
            out.append((t, pack(mav.scaled_pressure_encode(int(tv * 1e3), 1013.25, 0.0, 2000))))
            if k % 5 == 0:
                out.append(
                    (
                        t,
                        pack(
                            mav.gps_raw_int_encode(
                                int(tv * 1e6), 3, 473977000, 85456000, 488000, 90, 120, 0, 0, 14
                            )
                        ),
                    )
                )
            if k % 50 == 0:
                out.append((t, pack(mav.heartbeat_encode(20, 0, 0, 0, 4))))
    return out


def send(packets: list[tuple[float, bytes]], port: int) -> float:
    """Send paced in 2 ms slices; returns the achieved send duration (s)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 * 1024 * 1024)
    addr = ("127.0.0.1", port)
    start = time.monotonic()
    i = 0
    n = len(packets)
    while i < n:
        now = time.monotonic() - start
        while i < n and packets[i][0] <= now:
            sock.sendto(packets[i][1], addr)
            i += 1
        time.sleep(0.002)
    sock.close()
    return time.monotonic() - start


def settle(url: str, timeout_s: float = 15.0) -> dict:
    """The station's status once its packet and recording counters have stopped moving."""
    deadline = time.monotonic() + timeout_s
    last = None
    while True:
        time.sleep(0.5)
        status = get_status(url)
        key = (status["link"]["packets"], status["recording"]["packets"], status["sources"][0]["packets"])
        if key == last or time.monotonic() > deadline:
            return status
        last = key


def peer_counter(udp_port: int) -> None:
    """pymavlink's recv loop; prints how many messages arrived in each burst (after 1 s of quiet)."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{udp_port}")
    print("ready", flush=True)
    count = 0
    last = time.monotonic()
    while True:
        m = conn.recv_msg()
        if m is not None:
            if m.get_type() != "BAD_DATA":
                count += 1
            last = time.monotonic()
            continue
        if count and time.monotonic() - last > 1.0:
            print(count, flush=True)
            count = 0
        time.sleep(0.0005)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench.ingest", description=__doc__.split("\n\n")[0])
    p.add_argument("--rates", type=float, nargs="+", default=[1000, 2000, 4000, 8000, 16000])
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--peer-counter", type=int, metavar="UDP_PORT", help=argparse.SUPPRESS)
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    if args.peer_counter:
        peer_counter(args.peer_counter)
        return 0

    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    warmup = build_packets(400.0, 2.0, t0_s=0.0, mav=mav)  # 2 s at 400 Hz while the estimator compiles
    bursts = []
    t0 = 10.0
    for rate in args.rates:
        bursts.append((rate, build_packets(rate, args.seconds, t0_s=t0, mav=mav)))
        t0 += args.seconds + 10.0
    print(
        f"ingest: IMU at {', '.join(f'{r:.0f}' for r in args.rates)} msg/s (+ GPS 10 Hz, baro 50 Hz), "
        f"{args.seconds:g} s each, one websocket client connected"
    )

    with tempfile.TemporaryDirectory() as tmp:
        port = free_udp_port()
        proc, url = start_station(port, Path(tmp))
        frames: list = []
        stop_event = threading.Event()
        reader = threading.Thread(
            target=read_frames,
            args=(url.replace("http://", "ws://") + "ws/telemetry", frames, stop_event),
            daemon=True,
        )
        reader.start()
        send(warmup, port)
        waited = wait_for_estimator(url)
        print(f"  (estimator ready {waited:.1f} s after 2 s of warm-up at 400 Hz)")
        peer_port = free_udp_port()
        peer = subprocess.Popen(
            [sys.executable, "-m", "bench.ingest", "--peer-counter", str(peer_port)],
            stdout=subprocess.PIPE,
            text=True,
            cwd=REPO,
        )
        assert peer.stdout.readline().strip() == "ready"
        held = None
        peer_held = None
        rows = []
        before = get_status(url)
        for rate, packets in bursts:
            took = send(packets, port)
            after = settle(url)
            received = after["link"]["packets"] - before["link"]["packets"]
            lost = after["link"]["lost"] - before["link"]["lost"]
            drops = after["sources"][0]["drops"] - before["sources"][0]["drops"]
            recorded = after["recording"]["packets"] - before["recording"]["packets"]
            behind = after["worker"]["behind"]
            ok = received == len(packets) and lost == 0 and drops == 0 and recorded == len(packets)
            held = rate if ok and (held is None or rate > held) else held
            took_peer = send(packets, peer_port)
            peer_count = int(peer.stdout.readline())
            peer_ok = peer_count == len(packets)
            peer_held = rate if peer_ok and (peer_held is None or rate > peer_held) else peer_held
            rows.append(
                (rate, len(packets), took, received, lost, drops, recorded, behind, peer_count, took_peer)
            )
            before = after
        stop_event.set()
        reader.join(3)
        peer.kill()
        stop(proc)

    print(
        f"  {'IMU/s':>7} {'sent':>7} {'recv':>7} {'lost':>5} {'drops':>5} {'recorded':>8} "
        f"{'estimator behind':>16} {'peer recv':>9}"
    )
    for rate, sent, took, received, lost, drops, recorded, behind, peer_count, _ in rows:
        print(
            f"  {rate:7.0f} {sent:7d} {received:7d} {lost:5d} {drops:5d} {recorded:8d} {behind:16d} "
            f"{peer_count:9d}   (sent in {took:.2f} s)"
        )
    states = sum(1 for _, f in frames if f.get("type") == "state")
    print(f"  websocket client received {states} state frames")
    print(
        f"  highest rate held without loss: apogee serve {held or 0:.0f} IMU msg/s "
        f"(goal 2000: {'met' if (held or 0) >= 2000 else 'NOT met'}); "
        f"peer mavutil recv loop {peer_held or 0:.0f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
