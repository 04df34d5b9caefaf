"""Real MAVLink packets for the service tests, built with pymavlink's own encoder.

Also a sender: ``python tests/integration/mavtools.py send FILE.tlog udp:HOST:PORT [--speed N]``
reads a tlog (``[u64 big-endian µs][packet]``) and sends its packets as UDP datagrams at the
recorded pace times N (``--speed 0`` = as fast as possible), optionally dropping a fraction
(``--loss 0.2``) and sprinkling garbage datagrams (``--garbage 0.05``). It runs as a separate
process in the tests so that the server's receive path sees real traffic.
"""

from __future__ import annotations

import argparse
import os
import random
import socket
import struct
import sys
import threading
import time
from collections.abc import Iterator

from pymavlink.dialects.v20 import ardupilotmega as mavlink


class PacketMaker:
    """Builds MAVLink 2 packets for one (system_id, component_id) with running sequence numbers."""

    def __init__(self, system_id: int = 1, component_id: int = 1) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)

    def _pack(self, msg) -> bytes:
        raw = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return raw

    def heartbeat(self) -> bytes:
        return self._pack(
            self.mav.heartbeat_encode(mavlink.MAV_TYPE_ROCKET, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, 4)
        )

    def highres_imu(self, time_s: float, accel=(0.0, 0.0, -9.80665), gyro=(0.0, 0.0, 0.0)) -> bytes:
        return self._pack(
            self.mav.highres_imu_encode(
                int(round(time_s * 1e6)),
                *accel,
                *gyro,
                0.2,
                0.0,
                0.4,
                101325.0 / 100.0,
                0.0,
                0.0,
                20.0,
                0b1_1111_1111_1111,
                0,
            )
        )

    def scaled_pressure(self, time_s: float, pressure_pa: float = 101325.0) -> bytes:
        return self._pack(self.mav.scaled_pressure_encode(int(time_s * 1e3), pressure_pa / 100.0, 0.0, 2000))

    def gps_raw_int(self, time_s: float, lat_deg=47.0, lon_deg=8.0, alt_m=400.0, sats=12) -> bytes:
        return self._pack(
            self.mav.gps_raw_int_encode(
                int(time_s * 1e6),
                3,
                int(lat_deg * 1e7),
                int(lon_deg * 1e7),
                int(alt_m * 1e3),
                100,
                150,
                0,
                0,
                sats,
            )
        )

    def radio_status(self, rssi: int = 200) -> bytes:
        return self._pack(self.mav.radio_status_encode(rssi, 190, 40, 35, 80, 3, 0))

    def attitude_quaternion(self, time_s: float, q=(1.0, 0.0, 0.0, 0.0)) -> bytes:
        return self._pack(self.mav.attitude_quaternion_encode(int(time_s * 1e3), *q, 0.0, 0.0, 0.0))


def pad_stream(
    duration_s: float, *, imu_hz: float = 400.0, maker: PacketMaker | None = None, t0_s: float = 0.0
) -> Iterator[tuple[float, bytes]]:
    """(vehicle time s, packet) of a rocket standing still on the pad: IMU, baro 50 Hz, GPS 10 Hz, HB 1 Hz."""
    maker = maker or PacketMaker()
    n = int(round(duration_s * imu_hz))
    for i in range(n):
        t = t0_s + i / imu_hz
        if i % int(imu_hz) == 0:
            yield t, maker.heartbeat()
        yield t, maker.highres_imu(t)
        if i % max(1, int(imu_hz / 50)) == 0:
            yield t, maker.scaled_pressure(t)
        if i % max(1, int(imu_hz / 10)) == 0:
            yield t, maker.gps_raw_int(t)


def write_tlog(path, records) -> int:
    """Write (time_s, packet) records as a tlog; returns the count."""
    n = 0
    with open(path, "wb") as f:
        for t, raw in records:
            f.write(struct.pack(">Q", int(round(t * 1e6)) + 1_700_000_000_000_000))
            f.write(raw)
            n += 1
    return n


def read_tlog_raw(path) -> list[tuple[int, bytes]]:
    """Split a tlog into (timestamp µs, packet bytes) by the MAVLink length byte (test oracle)."""
    with open(path, "rb") as f:
        data = f.read()
    out: list[tuple[int, bytes]] = []
    i = 0
    while i + 8 + 2 <= len(data):
        (ts,) = struct.unpack_from(">Q", data, i)
        start = i + 8
        marker = data[start]
        if marker == 0xFD:
            length = 12 + data[start + 1] + (13 if data[start + 2] & 1 else 0)
        elif marker == 0xFE:
            length = 8 + data[start + 1]
        else:
            raise ValueError(f"{path}: no MAVLink start marker at byte {start}")
        if start + length > len(data):
            break  # truncated tail (the last, unflushed write)
        out.append((ts, data[start : start + length]))
        i = start + length
    return out


def send_main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="mavtools.py send")
    p.add_argument("tlog")
    p.add_argument("target", help="udp:HOST:PORT")
    p.add_argument("--speed", type=float, default=1.0, help="pace × N; 0 = as fast as possible")
    p.add_argument("--loss", type=float, default=0.0)
    p.add_argument("--garbage", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--start-delay", type=float, default=0.0)
    args = p.parse_args(argv)
    host, _, port = args.target.removeprefix("udp:").rpartition(":")
    rng = random.Random(args.seed)
    records = read_tlog_raw(args.tlog)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    time.sleep(args.start_delay)
    t_wall0 = time.monotonic()
    t_rec0 = records[0][0] if records else 0
    sent = dropped = garbage = 0
    for ts, raw in records:
        if args.speed > 0:
            due = t_wall0 + (ts - t_rec0) / 1e6 / args.speed
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        if args.garbage and rng.random() < args.garbage:
            junk = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 80)))
            sock.sendto(junk, (host, int(port)))
            garbage += 1
        if args.loss and rng.random() < args.loss:
            dropped += 1
            continue
        sock.sendto(raw, (host, int(port)))
        sent += 1
    print(f"sent={sent} dropped={dropped} garbage={garbage}", flush=True)
    return 0


class PtyRadio:
    """A USB radio stand-in: the master end of a real pseudo-terminal pair, into which a thread
    writes a 100 Hz boost's packets (HIGHRES_IMU, HEARTBEAT, system 7) until stopped; the station
    opens the other end, :attr:`path`, as a serial port."""

    def __init__(self) -> None:
        self.master, self.slave = os.openpty()
        self.path = os.ttyname(self.slave)
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> PtyRadio:
        self._thread.start()
        return self

    def _run(self) -> None:
        maker = PacketMaker(system_id=7, component_id=1)
        t, dt = 0.0, 0.01
        while not self._stop.is_set():
            up = 3 * 9.80665 if t > 1.0 else 0.0
            chunk = maker.highres_imu(t, accel=(0.0, 0.0, -9.80665 - up))
            if self.sent % 10 == 0:
                chunk += maker.heartbeat()
            try:
                os.write(self.master, chunk)
            except OSError:
                return
            self.sent += 1
            t += dt
            time.sleep(dt)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2)
        for fd in (self.master, self.slave):
            os.close(fd)


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "send":
        sys.exit(send_main(sys.argv[2:]))
    print(__doc__)
    sys.exit(2 if len(sys.argv) > 1 else 0)
