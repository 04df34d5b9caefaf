"""A flight file estimated whole: ``apogee estimate FILE --out est.csv`` against its peers, as processes.

Simulates two flights with ``apogee simulate`` into a temporary folder — a 5-minute flight at
400 Hz (high-power preset, 100 s on the pad, ~123k HIGHRES_IMU, ~145k messages) and a 20-minute
flight at 1 kHz (to show how the cost grows with the file) — then, in the same run, times each
of these as a child process (wall clock, minimum and median of ``--repeat`` runs, and the
child's maximum RSS from ``os.wait4``):

- ours: the CLI as a user runs it, ``apogee estimate FILE --out est.csv`` (est.csv and
  est.events.json written, summary printed), with the kernels' ahead-of-time build
  (:mod:`estimator.native`, no numba in the process) when ``make native`` made one for these
  sources, and again with ``APOGEE_NATIVE=0`` (numba's JIT, kernels loaded from its cache);
- pymavlink: ``mavutil.mavlink_connection(FILE)`` and a ``recv_match()`` loop until None — merely
  reading the file, no estimate;
- ahrs: ``ahrs.filters.EKF`` (gyro + accelerometer quaternion EKF) on the file's IMU samples; the
  child reads the samples first and times the filter alone (on the long file only with
  ``--long-ahrs``: ~200 µs a sample, minutes a run).

Then where our time goes, in one child: interpreter + imports, reading the file, the estimator
(its first call includes loading the kernels — numba's cache or the build: the difference to a
second call on the same samples), writing est.csv.

Run: ``python -m bench estimate_file`` (or ``python -m bench.estimate_file --repeat 3
--long-repeat 3 --long-ahrs``, ``--no-long``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

APOGEE = Path(sys.executable).with_name("apogee")
GOAL_PYMAVLINK = 3.0
GOAL_AHRS = 15.0
GOAL_RSS_MB = 150.0

_PYMAVLINK_READ = """
import sys
from pymavlink import mavutil
conn = mavutil.mavlink_connection(sys.argv[1])  # a tlog this benchmark simulated
n = 0
while conn.recv_match() is not None:
    n += 1
print(n)
"""

_AHRS_EKF = """
import sys, time
import ahrs
from replay.mavio.decode import read_sensor_log
log = read_sensor_log(sys.argv[1])
rate = (len(log.imu_time_s) - 1) / (log.imu_time_s[-1] - log.imu_time_s[0])
t0 = time.perf_counter()
ahrs.filters.EKF(gyr=log.gyro_rps, acc=-log.accel_mps2, frequency=rate, frame="NED")
print(time.perf_counter() - t0)
"""

_PHASES = """
import json, sys, time
t0 = time.perf_counter()
from replay.estimate import estimate_file, write_estimate_csv
from replay.mavio.decode import read_sensor_log
from estimator.run import run
t1 = time.perf_counter()
log = read_sensor_log(sys.argv[1])
t2 = time.perf_counter()
est = run(log)
t3 = time.perf_counter()
run(log)
t4 = time.perf_counter()
write_estimate_csv(est, sys.argv[2])
t5 = time.perf_counter()
print(json.dumps({"imports": t1 - t0, "read": t2 - t1, "estimate (1st call)": t3 - t2,
                  "estimate (2nd call)": t4 - t3, "write est.csv": t5 - t4,
                  "numba imported": "numba" in sys.modules}))
"""


def _child(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float, str]:
    """Run ``cmd``; (wall s, its max RSS MB from ``os.wait4``, stdout). Raises when it fails."""
    with tempfile.TemporaryFile("w+") as out_f, tempfile.TemporaryFile("w+") as err_f:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=out_f, stderr=err_f, text=True, env=env)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out_f.seek(0)
        err_f.seek(0)
        out, err = out_f.read(), err_f.read()
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:3])} ... failed ({proc.returncode}): {err.strip()[-400:]}")
    return wall, usage.ru_maxrss / 1024.0, out


def _times(cmd: list[str], repeat: int, env: dict[str, str] | None = None) -> tuple[list[float], float, str]:
    walls, rss, out = [], 0.0, ""
    for _ in range(repeat):
        wall, r, out = _child(cmd, env)
        walls.append(wall)
        rss = max(rss, r)
    return walls, rss, out


def _simulate(path: Path, *, rate_hz: float, pad_s: float) -> None:
    truth = path.with_suffix(".truth.csv")
    cmd = [str(APOGEE), "simulate", "--out", str(path), "--truth", str(truth), "--quiet"]
    cmd += ["--imu-rate", f"{rate_hz:g}", "--pad-time", f"{pad_s:g}"]
    subprocess.run(cmd, check=True, capture_output=True)
    truth.unlink()


def _row(label: str, walls: list[float], rss: float, ours: float | None) -> str:
    """One line: minimum, median, runs, max RSS, and how many times ours is faster (minimum)."""
    best, med = min(walls), statistics.median(walls)
    ratio = f"{best / ours:8.2f}×" if ours is not None else f"{'':9s}"
    return f"{label:44s} {best:8.2f} {med:8.2f} {len(walls):3d} {rss:8.0f} {ratio}"


def _bench_file(path: Path, out_dir: Path, repeat: int, ahrs_repeat: int) -> dict[str, float]:
    size_mb = path.stat().st_size / 1e6
    est = out_dir / f"{path.stem}.est.csv"
    ours_cmd = [str(APOGEE), "estimate", str(path), "--out", str(est)]
    jit_env = {**os.environ, "APOGEE_NATIVE": "0"}
    _child(ours_cmd, jit_env)  # warm: numba cache written if this tree's kernels were never compiled
    ours, ours_rss, summary = _times(ours_cmd, repeat)
    jit, jit_rss, _ = _times(ours_cmd, repeat, jit_env)
    theirs, theirs_rss, count = _times([sys.executable, "-c", _PYMAVLINK_READ, str(path)], repeat)
    ahrs_times, ahrs_rss = [], 0.0
    for _ in range(ahrs_repeat):
        _, rss, out = _child([sys.executable, "-c", _AHRS_EKF, str(path)])
        ahrs_times.append(float(out))
        ahrs_rss = max(ahrs_rss, rss)
    imu = next((line.split()[1] for line in summary.splitlines() if line.startswith("samples")), "?")
    print(f"\n{path.name}: {size_mb:.1f} MB, {int(count):,} messages, {imu} IMU rows")
    print(f"{'':44s} {'min s':>8s} {'median':>8s} {'n':>3s} {'RSS MB':>8s} {'ours ×':>9s}")
    print(_row("ours: apogee estimate FILE --out est.csv", ours, ours_rss, None))
    print(_row("ours with APOGEE_NATIVE=0 (numba's JIT)", jit, jit_rss, min(ours)))
    print(_row("pymavlink: mavlink_connection + recv_match", theirs, theirs_rss, min(ours)))
    if ahrs_times:
        print(_row("ahrs.filters.EKF on the samples (filter only)", ahrs_times, ahrs_rss, min(ours)))
    t_ours = min(ours)
    return {
        "ours_s": t_ours,
        "pymavlink_ratio": min(theirs) / t_ours,
        "ahrs_ratio": min(ahrs_times) / t_ours if ahrs_times else float("nan"),
        "rss_mb": ours_rss,
        "imu_rows": float(imu) if imu.isdigit() else float("nan"),
    }


def _phases(path: Path, out_dir: Path) -> None:
    _, _, out = _child([sys.executable, "-c", _PHASES, str(path), str(out_dir / "phases.csv")])
    phases = json.loads(out)
    numba_imported = phases.pop("numba imported")
    total = sum(v for k, v in phases.items() if k != "estimate (2nd call)")
    loading = phases["estimate (1st call)"] - phases["estimate (2nd call)"]
    kernels = "numba's JIT, from its cache" if numba_imported else "the native build, numba never imported"
    print(f"\nwhere our time goes ({path.name}, one child, {total:.2f} s in all; kernels: {kernels}):")
    for key, value in phases.items():
        print(f"  {key:24s} {value:6.2f} s")
    print(f"  {'kernel loading':24s} {loading:6.2f} s (1st call − 2nd call of the estimator)")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m bench.estimate_file", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--repeat", type=int, default=3, help="runs of ours and pymavlink (default 3)")
    parser.add_argument(
        "--ahrs-repeat", type=int, default=3, help="runs of ahrs on the 5-min file (default 3)"
    )
    parser.add_argument("--long-repeat", type=int, default=3, help="runs on the 20-min file (default 3)")
    parser.add_argument("--no-long", action="store_true", help="skip the 20-minute 1 kHz file")
    parser.add_argument("--long-ahrs", action="store_true", help="also run ahrs on the 20-minute file (once)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="apogee-bench-") as tmp:
        tmp_dir = Path(tmp)
        short = tmp_dir / "flight_5min_400hz.tlog"
        _simulate(short, rate_hz=400.0, pad_s=100.0)
        r5 = _bench_file(short, tmp_dir, args.repeat, args.ahrs_repeat)
        _phases(short, tmp_dir)
        if not args.no_long:
            long = tmp_dir / "flight_20min_1khz.tlog"
            _simulate(long, rate_hz=1000.0, pad_s=1000.0)
            r20 = _bench_file(long, tmp_dir, args.long_repeat, 1 if args.long_ahrs else 0)
            growth = r20["ours_s"] / r5["ours_s"]
            rows = r20["imu_rows"] / r5["imu_rows"]
            print(f"\ncost growth: {rows:.1f}× the IMU rows took {growth:.1f}× the time (ours, minimum)")
        print(
            f"\ngoals (5-min file): ≥ {GOAL_PYMAVLINK:g}× pymavlink's read: {r5['pymavlink_ratio']:.2f}× "
            f"({'met' if r5['pymavlink_ratio'] >= GOAL_PYMAVLINK else 'NOT met'}); "
            f"≥ {GOAL_AHRS:g}× ahrs EKF: {r5['ahrs_ratio']:.1f}× "
            f"({'met' if r5['ahrs_ratio'] >= GOAL_AHRS else 'NOT met'}); "
            f"max RSS ≤ {GOAL_RSS_MB:g} MB: {r5['rss_mb']:.0f} MB "
            f"({'met' if r5['rss_mb'] <= GOAL_RSS_MB else 'NOT met'})"
        )


if __name__ == "__main__":
    main()
