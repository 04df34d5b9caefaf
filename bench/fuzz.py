"""Noise into a live flight: 10⁶ fuzzed UDP datagrams mixed into a 400 Hz simulated flight sent at
2× real time into ``apogee serve`` on loopback (issue 14). Goals: 0 fake packets recorded, ≥ 99.9 %
of the valid frames recorded, 0 crashes, states keep coming and the landing is found.

The station runs as ``apogee serve`` in its own process (recording on, the real estimator, viser
off), as a user starts it. This process sends the ``model`` preset's flight (pad 5 s) at twice its
pace and, spread evenly between its packets, the noise of ``tests/fuzz/noise.py``: random
datagrams, frame-like datagrams (a start marker and a length that fits), and one valid packet in
ten with random bytes in front of it (that packet must still be recorded). Afterwards the session
tlog is compared with what was sent: a recorded packet that was never sent is a fake.

Peer, in the same run: the same datagrams (regenerated from the seed) through pymavlink's own
parser (``MAVLink.parse_buffer`` in robust mode, what ``mavutil`` and MAVProxy use) and through
Apogee's :class:`server.framing.PacketParser`, offline: fake packets, valid frames kept, and µs
to get through one noise datagram (the noise alone, parsed a second time).

Run: ``python -m bench fuzz`` (or ``python -m bench.fuzz --datagrams 200000 --speed 2``).
"""

from __future__ import annotations

import argparse
import random
import socket
import sys
import tempfile
import time
from pathlib import Path

from bench.latency import REPO, flight_records, free_udp_port, get_status, start_station, stop

sys.path.insert(0, str(REPO / "tests" / "fuzz"))
from noise import noise_before, noisy_datagram  # noqa: E402  (the tests' noise, one definition)


def udp_rcvbuf_errors() -> int | None:
    """The kernel's count of UDP datagrams dropped for a full receive buffer (Linux, all sockets)."""
    try:
        lines = Path("/proc/net/snmp").read_text().splitlines()
    except OSError:
        return None
    udp = [line.split() for line in lines if line.startswith("Udp:")]
    return int(udp[1][udp[0].index("RcvbufErrors")]) if len(udp) == 2 else None


def mixed_datagrams(records, n_noise: int, seed: int):
    """(send offset s, datagram, valid packet inside or None): the flight with noise spread over it."""
    rng = random.Random(seed)
    per_packet = n_noise / max(1, len(records))
    owed = 0.0
    for t, raw, _ in records:
        owed += per_packet
        while owed >= 1.0:
            owed -= 1.0
            yield t, noisy_datagram(rng), None
        yield t, (noise_before(rng, raw) if rng.random() < 0.1 else raw), raw


def send_live(records, port: int, *, n_noise: int, seed: int, speed: float) -> tuple[list[bytes], int, float]:
    """Send the mix at ``speed`` × the flight's pace; returns (valid packets sent, datagrams, seconds)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 * 1024 * 1024)
    addr = ("127.0.0.1", port)
    valid: list[bytes] = []
    count = 0
    start = time.monotonic()
    for t, datagram, raw in mixed_datagrams(records, n_noise, seed):
        delay = start + t / speed - time.monotonic()
        if delay > 0.002:
            time.sleep(delay)
        try:
            sock.sendto(datagram, addr)
        except OSError:
            continue
        count += 1
        if raw is not None:
            valid.append(raw)
    sock.close()
    return valid, count, time.monotonic() - start


def read_session(record_dir: Path) -> list[bytes]:
    from replay.mavio.tlog import read_tlog

    tlogs = sorted(record_dir.glob("*.tlog"))
    return [rec.raw for path in tlogs for rec in read_tlog(path)]


def offline_peer(records, n_noise: int, seed: int) -> dict:
    """The same datagrams through pymavlink's parser and Apogee's: fakes, valid kept, µs a datagram."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from server.framing import PacketParser

    datagrams = list(mixed_datagrams(records, n_noise, seed))
    sent = {raw for _, _, raw in datagrams if raw is not None}
    out = {}
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    ours = PacketParser(datagrams=True)

    def pymavlink_parse(d: bytes) -> list[bytes]:
        msgs = mav.parse_buffer(d) or []
        return [bytes(m.get_msgbuf()) for m in msgs if not isinstance(m, mavlink.MAVLink_bad_data)]

    def apogee_parse(d: bytes) -> list[bytes]:
        return [p.raw for p in ours.feed(d)]

    noise_only = [d for _, d, raw in datagrams if raw is None]
    for name, parse in (("pymavlink", pymavlink_parse), ("apogee", apogee_parse)):
        got = [g for _, d, _ in datagrams for g in parse(d)]
        kept = set(got) & sent
        t0 = time.perf_counter()
        for d in noise_only:
            parse(d)
        dt = time.perf_counter() - t0
        out[name] = {
            "fakes": sum(1 for g in got if g not in sent),
            "valid_pct": 100.0 * len(kept) / len(sent),
            "us_per_noise_datagram": 1e6 * dt / len(noise_only),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench.fuzz", description=__doc__.split("\n\n")[0])
    p.add_argument("--datagrams", type=int, default=1_000_000, help="noise datagrams in all")
    p.add_argument("--speed", type=float, default=2.0, help="flight pace (2 = twice real time)")
    p.add_argument("--seed", type=int, default=14)
    p.add_argument("--peer-datagrams", type=int, default=100_000, help="noise datagrams for the offline peer")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)

    records = flight_records(1e9)
    flight_s = records[-1][0]
    print(
        f"fuzz: {len(records)} packets of a {flight_s:.0f} s flight (IMU 400 Hz) at {args.speed:g}x "
        f"with {args.datagrams:,} noise datagrams mixed in"
    )
    with tempfile.TemporaryDirectory() as tmp:
        record_dir = Path(tmp)
        port = free_udp_port()
        proc, url = start_station(port, record_dir)
        try:
            # Warm-up: the pad part once without noise, so the numba compile is not timed as noise.
            pad = [r for r in records if r[0] < 3.0]
            send_live(pad, port, n_noise=0, seed=args.seed, speed=1.0)
            drops_before = udp_rcvbuf_errors()
            flight = [(t + 3.0, raw, imu) for t, raw, imu in records if t >= 3.0]
            valid, sent, seconds = send_live(
                flight, port, n_noise=args.datagrams, seed=args.seed, speed=args.speed
            )
            valid = [raw for _, raw, _ in pad] + valid
            drops = None if drops_before is None else udp_rcvbuf_errors() - drops_before
            time.sleep(3.0)
            status = get_status(url)
            alive = proc.poll() is None
        finally:
            stop(proc)
        recorded = read_session(record_dir)
    sent_set = set(valid)
    fakes = sum(1 for r in recorded if r not in sent_set)
    kept = len(set(recorded) & sent_set)
    source = status["sources"][0]
    worker = status.get("worker") or {}
    events = status.get("events") or {}
    print(f"  sent {sent:,} datagrams in {seconds:.1f} s: {sent / seconds:,.0f} datagrams/s handled")
    print(f"  kernel receive-buffer drops (RcvbufErrors): {drops}; buffer {source.get('rcvbuf_bytes')} B")
    own = source.get("kernel_drops")
    lost = len(sent_set) - kept
    if own is not None:  # the station's socket's own count (SO_RXQ_OVFL): the machine's other sockets aside
        share = len(sent_set) / max(1, sent)
        print(
            f"  the station's socket: {own:,} datagrams dropped by the kernel; valid frames lost {lost:,}, "
            f"~{own * share:,.0f} of them in those drops (valid share of the datagrams {100 * share:.1f} %)"
        )
    print(f"  fake packets recorded: {fakes}   (goal 0)")
    print(
        f"  valid frames recorded: {kept:,} of {len(sent_set):,} = {100.0 * kept / len(sent_set):.3f} %"
        "   (goal >= 99.9 %)"
    )
    print(
        f"  station alive: {alive}; worker restarts: {worker.get('restarts')}; "
        f"states: {worker.get('states')}; landing_s: {events.get('landing_s')}; phase: {status.get('phase')}"
    )
    print(
        f"  parser: bad_crc {source['bad_crc']:,}, unknown kept {source.get('unknown')}, "
        f"unknown refused {source.get('unknown_refused'):,}, senders listed {len(status['link']['senders'])}"
    )

    peer = offline_peer(records, args.peer_datagrams, args.seed + 1)
    print(f"  offline, the same {args.peer_datagrams:,} noise datagrams + the flight's packets:")
    for name, row in peer.items():
        print(
            f"    {name:9s}: fake packets {row['fakes']:6d}, valid kept {row['valid_pct']:7.3f} %, "
            f"{row['us_per_noise_datagram']:6.1f} us a noise datagram"
        )
    ratio = peer["pymavlink"]["us_per_noise_datagram"] / peer["apogee"]["us_per_noise_datagram"]
    print(f"    apogee rejects noise {ratio:.1f}x faster than pymavlink's parser")
    return 0


if __name__ == "__main__":
    sys.exit(main())
