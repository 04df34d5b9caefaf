"""Fan-out: MQTT subscribers on a broker (1 → 1000) against the station's own websocket clients (1 → 200).

One run, one station: ``apogee replay`` of a simulated flight (the ``model`` preset, real
estimator, viser off) publishing to a real Mosquitto (``--mqtt``, 20 states/s) in its own process.
For each count of subscribers (in this process, one thread reading all their sockets:
``tests/mqtt_broker.py`` ``Subscribers``) and of websocket clients (``?rate_hz=20``, the same
rate, asyncio in another process: ``tests/integration/stationkit.py`` ``reader_process``) it
prints the state frames each received per second (min and median over the clients) and the CPU
the station's process used (``/proc/PID/stat``, utime + stime), less its CPU with no client at
all, per client; and the broker's CPU. The station's cost of MQTT does not grow with the
subscribers (the broker carries them); each websocket client costs the station its sends.

Run: ``python -m bench fanout`` (or ``python -m bench.fanout --seconds 10``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / "tests"), str(REPO / "tests" / "integration")]

from mqtt_broker import Mosquitto, Subscribers  # noqa: E402
from stationkit import reader_process  # noqa: E402

MQTT_COUNTS = (1, 10, 100, 1000)
WS_COUNTS = (1, 10, 50, 200)
RATE_HZ = 20.0
TICK_S = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    """CPU seconds (user + system) a process has used (``/proc/PID/stat`` fields 14 and 15)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK_S


def start_station(tlog: Path, broker_url: str, work: Path) -> tuple[subprocess.Popen, str]:
    apogee = Path(sys.executable).with_name("apogee")
    cmd = [str(apogee), "replay", str(tlog), "--flights", str(work / "flights"), "--no-viser"]
    cmd += ["--port", "0", "--mqtt", broker_url, "--mqtt-station", "bench", "--mqtt-rate", str(RATE_HZ)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    for line in proc.stdout:
        m = re.search(r"(http://[0-9.]+:\d+/)", line)
        if m:
            return proc, m.group(1)
    raise RuntimeError(f"{' '.join(cmd)} printed no URL")


def states_published(station_url: str) -> int:
    """The state frames the station has published to the broker (``/api/status`` ``mqtt.vehicles``)."""
    with urllib.request.urlopen(station_url + "api/status", timeout=10) as r:
        rows = json.loads(r.read())["mqtt"]["vehicles"]
    return sum(row["states"] for row in rows)


def measure_mqtt(
    url: str, n: int, seconds: float, station_pid: int, broker_pid: int, station_url: str
) -> dict:
    subs = Subscribers(url, "apogee/bench/+/state", n, keep_payload=False)
    subs.wait_connected(60)
    time.sleep(1.0)
    before, p0 = list(subs.counts), states_published(station_url)
    c0, b0, m0, t0 = cpu_s(station_pid), cpu_s(broker_pid), time.process_time(), time.monotonic()
    time.sleep(seconds)
    after = list(subs.counts)
    c1, b1, m1, t1 = cpu_s(station_pid), cpu_s(broker_pid), time.process_time(), time.monotonic()
    p1 = states_published(station_url)
    subs.close()
    rates = (np.array(after) - np.array(before)) / (t1 - t0)
    return {
        "rates": rates,
        "station_cpu": (c1 - c0) / (t1 - t0),
        "broker_cpu": (b1 - b0) / (t1 - t0),
        "readers_cpu": (m1 - m0) / (t1 - t0),
        "sent": (p1 - p0) / (t1 - t0),
    }


def measure_ws(url: str, n: int, seconds: float, station_pid: int) -> dict:
    ws = url.replace("http://", "ws://") + f"ws/telemetry?rate_hz={RATE_HZ:g}"
    proc = reader_process(ws, n, seconds)
    connected = 0
    while connected < n:
        line = proc.stdout.readline()
        if not line:
            raise RuntimeError("the websocket readers stopped before all connected")
        connected += line.strip() == "connected"
    c0, t0 = cpu_s(station_pid), time.monotonic()
    out = proc.stdout.readline()
    c1, t1 = cpu_s(station_pid), time.monotonic()
    proc.wait(30)
    rates = []
    for times in json.loads(out):
        times = [t for t in times if times[0] + 0.5 <= t]  # after the first burst of the newest frames
        rates.append((len(times) - 1) / (times[-1] - times[0]) if len(times) > 2 else 0.0)
    return {"rates": np.array(rates), "station_cpu": (c1 - c0) / (t1 - t0)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench fanout", description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=6.0, help="measuring time per step (default 6)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="apogee-fanout-") as tmp:
        work = Path(tmp)
        tlog = work / "model.tlog"
        apogee = Path(sys.executable).with_name("apogee")
        subprocess.run(
            [str(apogee), "simulate", "--out", str(tlog), "--truth", str(work / "t.csv")]
            + ["--preset", "model"],
            check=True,
            capture_output=True,
        )
        with Mosquitto(work / "broker") as broker:
            station, url = start_station(tlog, broker.url, work)
            try:
                return _run(url, broker, station.pid, args.seconds)
            finally:
                station.terminate()
                station.wait(20)


def idle_cpu(station_pid: int, seconds: float) -> float:
    """The station's CPU (cores) with no client, measured just before a step (its load varies)."""
    c0, t0 = cpu_s(station_pid), time.monotonic()
    time.sleep(seconds)
    return (cpu_s(station_pid) - c0) / (time.monotonic() - t0)


def _run(url: str, broker: Mosquitto, station_pid: int, seconds: float) -> int:
    time.sleep(8.0)  # the estimator's start (and its compile after an update)
    print(
        f"station {url}: {RATE_HZ:g} states/s to the broker and per websocket client; "
        f"{seconds:g} s per step; CPU in cores (1.0 = one core busy); per client = (CPU - CPU with no "
        f"client just before) / clients; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    print(
        f"{'clients':>22} {'frames/s min':>13} {'median':>7} {'station CPU':>12} {'no client':>10} "
        f"{'per client':>12} {'broker CPU':>11}"
    )
    per_client = {}
    for kind, counts in (("mqtt", MQTT_COUNTS), ("ws", WS_COUNTS)):
        for n in counts:
            idle = idle_cpu(station_pid, seconds / 2)
            if kind == "mqtt":
                r = measure_mqtt(broker.url, n, seconds, station_pid, broker.process.pid, url)
                label, extra = f"{n} MQTT subscribers", f"{r['broker_cpu']:11.3f}"
                extra += f"   (states the station sent {r['sent']:.1f}/s; the subscribers' own CPU"
                extra += f" {r['readers_cpu']:.2f})"
            else:
                r = measure_ws(url, n, seconds, station_pid)
                label, extra = f"{n} websocket clients", f"{'-':>11}"
            per_client[(kind, n)] = (r["station_cpu"] - idle) / n
            print(
                f"{label:>22} {r['rates'].min():13.1f} {np.median(r['rates']):7.1f} {r['station_cpu']:12.3f} "
                f"{idle:10.3f} {per_client[(kind, n)] * 1e3:8.2f} m-c {extra}",
                flush=True,
            )
    mqtt_top, ws_top = per_client[("mqtt", MQTT_COUNTS[-1])], per_client[("ws", WS_COUNTS[-1])]
    print(
        f"station CPU per client: websocket ({WS_COUNTS[-1]} clients) {ws_top * 1e3:.2f} m-cores, "
        f"MQTT ({MQTT_COUNTS[-1]} subscribers) {mqtt_top * 1e3:.3f} m-cores"
        + (f": ratio {ws_top / mqtt_top:.0f}x" if mqtt_top > 0 else " (within the noise of no client)")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
