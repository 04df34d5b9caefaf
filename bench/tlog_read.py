"""Reading tlogs: Apogee's readers against pymavlink's own ``mavlink_connection(path).recv_msg()`` loop.

Writes a tlog of 240k HIGHRES_IMU messages (400 Hz × 10 min) into a temporary folder, then times,
in the same run and on the same file:

- pymavlink: ``mavutil.mavlink_connection(path)`` + ``recv_msg()`` until None (the peer);
- ``replay.mavio.tlog.read_tlog`` (a pymavlink message object per record; goal >= 150k msg/s);
- ``replay.mavio.tlog.read_tlog`` + ``replay.mavio.decode.Decoder`` (the streaming path of replay);
- ``replay.mavio.decode.read_sensor_log`` (bulk, to a SensorLog).

Each Apogee figure is the best of ``--repeat`` runs (pymavlink's of ``--peer-repeat``, default 1:
it takes ~10 s a run). Then the real radio log of ``../shared/data`` (when
present): message counts of ours and pymavlink's, and the bad frames each saw.

Run: ``python -m bench tlog_read`` (or ``python -m bench.tlog_read --n 240000 --repeat 3``).
"""

from __future__ import annotations

import argparse
import collections
import tempfile
import time
from pathlib import Path

import numpy as np
from pymavlink import mavutil

from estimator.samples import SensorLog
from replay.mavio.decode import Decoder, DecodeStats, read_sensor_log
from replay.mavio.encode import write_sensor_log
from replay.mavio.tlog import TlogStats, read_tlog

REAL_TLOGS = [
    Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "tlog" / "dronekit_flight.tlog"
]


def _pymavlink_count(path: Path) -> collections.Counter:
    conn = mavutil.mavlink_connection(str(path))  # a file this benchmark wrote, or the shared data
    counts: collections.Counter = collections.Counter()
    try:
        while (m := conn.recv_msg()) is not None:
            counts[m.get_type()] += 1
    finally:
        conn.close()
    return counts


def _read_tlog_count(path: Path) -> int:
    return sum(1 for _ in read_tlog(path))


def _decoder_count(path: Path) -> int:
    decoder = Decoder()
    decode = decoder.decode
    return sum(1 for r in read_tlog(path) if decode(r.msg) is not None)


def _read_sensor_log_count(path: Path) -> int:
    return len(read_sensor_log(path).imu_time_s)


def _best(func, path: Path, repeat: int) -> tuple[float, object]:
    best = float("inf")
    result = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = func(path)
        best = min(best, time.perf_counter() - t0)
    return best, result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m bench.tlog_read", description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=240_000, help="HIGHRES_IMU messages (default 240000)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per Apogee reader, best kept (default 3)")
    parser.add_argument("--peer-repeat", type=int, default=1, help="runs of pymavlink's loop (default 1)")
    args = parser.parse_args(argv)

    rng = np.random.default_rng(0)
    n = args.n
    log = SensorLog(
        imu_time_s=60.0 + np.arange(n) / 400.0,
        accel_mps2=rng.normal(0, 20, size=(n, 3)),
        gyro_rps=rng.normal(0, 5, size=(n, 3)),
    )
    with tempfile.TemporaryDirectory(prefix="apogee-bench-") as tmp:
        path = Path(tmp) / "imu240k.tlog"
        t0 = time.perf_counter()
        written = write_sensor_log(log, path, heartbeat_hz=0.0)
        t_write = time.perf_counter() - t0
        size_mb = path.stat().st_size / 1e6
        print(
            f"file: {written} HIGHRES_IMU messages, {size_mb:.1f} MB; "
            f"write_sensor_log {written / t_write:,.0f} msg/s"
        )

        t_peer, counts = _best(_pymavlink_count, path, args.peer_repeat)
        n_peer = sum(counts.values())
        rows = [("pymavlink mavlink_connection().recv_msg()", t_peer, n_peer)]
        for label, func in (
            ("replay.mavio.tlog.read_tlog", _read_tlog_count),
            ("read_tlog + replay.mavio.decode.Decoder", _decoder_count),
            ("replay.mavio.decode.read_sensor_log", _read_sensor_log_count),
        ):
            t, count = _best(func, path, args.repeat)
            rows.append((label, t, int(count)))
        print(f"{'reader':44s} {'messages':>9s} {'time s':>8s} {'msg/s':>10s} {'× pymavlink':>12s}")
        for label, t, count in rows:
            print(f"{label:44s} {count:9d} {t:8.3f} {count / t:10,.0f} {t_peer / t * count / n_peer:12.2f}")
        for label, _, count in rows:
            assert count == n, f"{label} read {count} of {n} messages"
        rate = rows[1][2] / rows[1][1]
        print(
            f"goal read_tlog >= 150,000 msg/s: {'met' if rate >= 150_000 else 'NOT met'} ({rate:,.0f} msg/s)"
        )

    for real in REAL_TLOGS:
        if not real.exists():
            print(f"(skipped: {real} not found)")
            continue
        t0 = time.perf_counter()
        theirs = _pymavlink_count(real)
        t_theirs = time.perf_counter() - t0
        stats = TlogStats()
        t0 = time.perf_counter()
        ours = collections.Counter(r.msg.get_type() for r in read_tlog(real, stats=stats))
        t_ours = time.perf_counter() - t0
        bad = theirs.pop("BAD_DATA", 0)
        same = "equal" if ours == theirs else f"DIFFER: {(ours - theirs) + (theirs - ours)}"
        dstats = DecodeStats()
        read_sensor_log(real, stats=dstats)
        print(
            f"{real.name}: ours {sum(ours.values())} messages + {stats.bad_crc} bad-CRC frames "
            f"({stats.bad_bytes} bad bytes, {stats.truncated_tail_bytes} tail bytes) in {t_ours:.2f} s; "
            f"pymavlink {sum(theirs.values())} messages + {bad} BAD_DATA in {t_theirs:.2f} s; "
            f"per-type counts {same}"
        )
        print(
            f"  vehicle {dstats.vehicle}, others {sorted(dstats.others)}, IMU {dstats.imu_source}, "
            f"boots {dstats.boots} (read #{dstats.boot}): "
            f"{dstats.imu} IMU, {dstats.gps} GPS, {dstats.baro} baro"
        )


if __name__ == "__main__":
    main()
