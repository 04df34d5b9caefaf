"""What reaches a browser during a 400 Hz replay: frames/s, bytes/s per client, time to first rocket.

Runs the real ``apogee demo`` (a 400 Hz high-power flight) or ``apogee replay FILE``, opens the
dashboard in Debian's Chromium (the browser tests' flags: software WebGL), jumps to liftoff,
plays at 1× and measures over a window of flight:

- telemetry websocket: state frames/s and bytes/s the page received (``window.apogee``),
  against the station's own production of states (``/api/status`` worker counter) — the peer
  measured in the same run — and the 60 frames/s goal;
- viser websocket: messages/s and bytes/s received by the iframe (Playwright's websocket events);
- viser's rendered frames/s in the iframe (requestAnimationFrame count) — software WebGL here;
- time from page open to the first telemetry state, and to the first screenshot with the rocket's
  orange in the 3D view (screenshots are ~0.2–2 s apart on this machine: a bracket is printed);
- seek to state: paused, the page POSTs a seek to each of five points of the flight and times,
  in the page, until "seeking…" is gone with the state at the new cursor (goal ≤ 1 s).

Usage: ``python -m bench.browser [--file FLIGHT.tlog] [--window-s 15] [--screenshot docs/screenshot.png]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests" / "browser"))

from browser_util import (  # noqa: E402
    BROWSER_ARGS,
    CHROMIUM,
    rocket_pixel_count,
    start_station,
    viser_frame,
    wait_for,
)

ROCKET_PIXELS = 100


def _get(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.loads(r.read())


def _post(url: str, body: dict | None = None) -> dict:
    req = urllib.request.Request(
        url, data=json.dumps(body or {}).encode(), headers={"Content-Type": "application/json"}, method="POST"
    )
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read() or b"null")


def log(msg: str) -> None:
    print(f"[bench.browser] {msg}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", help="a .tlog to replay (default: the bundled demo flight)")
    ap.add_argument("--window-s", type=float, default=15.0, help="measuring window of flight (s)")
    ap.add_argument("--width", type=int, default=1024)
    ap.add_argument("--height", type=int, default=720)
    ap.add_argument(
        "--screenshot", metavar="PNG", help="after the window, pause and save the whole page here"
    )
    args = ap.parse_args(argv)

    from playwright.sync_api import sync_playwright

    work = Path(tempfile.mkdtemp(prefix="apogee-bench-browser-"))
    cmd = ["replay", args.file] if args.file else ["demo"]
    log(f"starting apogee {' '.join(cmd)}")
    station = start_station([*cmd, "--flights", str(work / "flights")], cwd=work, timeout_s=300.0)
    if station is None:
        print("apogee demo is not built", file=sys.stderr)
        return 1
    base = station.url.rstrip("/")
    try:
        log("waiting for the recording's events (station pre-pass)")
        events = wait_for(
            lambda: (
                (_get(base + "/api/replay").get("events") or {}).get("liftoff_s") is not None
                and _get(base + "/api/replay")["events"]
            ),
            timeout_s=300,
            interval_s=1.0,
            what="liftoff in GET /api/replay",
        )
        _post(base + "/api/replay/pause")
        _post(base + "/api/replay/jump", {"event": "liftoff", "lead_s": 1.0})
        _post(base + "/api/replay/speed", {"speed": 1.0})
        viser_port = _get(base + "/api/status")["viser_port"]

        with sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(
                str(work / "profile"),
                executable_path=str(CHROMIUM),
                args=BROWSER_ARGS,
                headless=True,
                viewport={"width": args.width, "height": args.height},
            )
            viser_ws = {"messages": 0, "bytes": 0}

            def on_ws(ws) -> None:
                if f":{viser_port}" not in ws.url:
                    return

                def on_frame(payload) -> None:
                    viser_ws["messages"] += 1
                    viser_ws["bytes"] += len(payload)

                ws.on("framereceived", on_frame)

            page = ctx.new_page()
            page.on("websocket", on_ws)
            t_open = time.monotonic()
            page.goto(station.url)
            wait_for(lambda: page.evaluate("window.apogee && window.apogee.stateFrames > 0"), timeout_s=120)
            first_state_s = page.evaluate("(window.apogee.firstStateAtMs - window.apogee.openedAtMs) / 1000")
            frame = viser_frame(page, timeout_s=120)
            box = page.locator("#viser").bounding_box()
            before = time.monotonic()
            rocket_at = None
            shots = 0
            while time.monotonic() - t_open < 120:
                shot_start = time.monotonic()
                png = page.screenshot(clip=box)
                shots += 1
                if rocket_pixel_count(png) > ROCKET_PIXELS:
                    rocket_at = (before - t_open, time.monotonic() - t_open)
                    break
                before = shot_start
            log(f"{shots} screenshots until the rocket showed")
            log("page open; playing the boost and coast")

            status0 = _get(base + "/api/status")
            _post(base + "/api/replay/play")
            t0 = time.monotonic()
            a0 = page.evaluate("({f: window.apogee.stateFrames, b: window.apogee.wsBytes})")
            v0 = dict(viser_ws)
            raf = frame.evaluate(
                """(ms) => new Promise((done) => { let n = 0; const t0 = performance.now();
                   const tick = () => { n++; if (performance.now() - t0 < ms) requestAnimationFrame(tick);
                   else done(n / ((performance.now() - t0) / 1000)); }; requestAnimationFrame(tick); })""",
                args.window_s * 1000,
            )
            elapsed = time.monotonic() - t0
            a1 = page.evaluate("({f: window.apogee.stateFrames, b: window.apogee.wsBytes})")
            v1 = dict(viser_ws)
            status1 = _get(base + "/api/status")
            before_seeks = _get(base + "/api/status")
            runner = (before_seeks["worker"] or {}).get("checkpoint_runner")
            seek_s = measure_seeks(page, before_seeks["replay"])
            if args.screenshot:
                _post(base + "/api/replay/pause")
                time.sleep(2.0)  # let the paused frame reach the page and the plots redraw
                page.screenshot(path=args.screenshot, full_page=True)
                log(f"screenshot of the paused replay at {page.evaluate('window.apogee.lastState.time_s')} s")
            ctx.close()
    finally:
        station.stop()

    produced = (status1["worker"]["states"] - status0["worker"]["states"]) / elapsed
    telemetry_fps = (a1["f"] - a0["f"]) / elapsed
    telemetry_bps = (a1["b"] - a0["b"]) / elapsed
    viser_mps = (v1["messages"] - v0["messages"]) / elapsed
    viser_bps = (v1["bytes"] - v0["bytes"]) / elapsed
    print(f"flight: {'demo' if not args.file else args.file}; window {elapsed:.1f} s from liftoff at 1x")
    print(f"  load average {' '.join(f'{x:.1f}' for x in os.getloadavg())} (1, 5, 15 min; 2 cores shared)")
    print(f"  liftoff {events.get('liftoff_s')} s, apogee {events.get('apogee_s')} s (vehicle time)")
    print(f"station produced           {produced:8.1f} states/s (estimator worker, 400 Hz IMU)")
    print(
        f"telemetry ws to browser    {telemetry_fps:8.1f} frames/s = {telemetry_fps / 60:.2f} x the 60 goal, "
        f"{telemetry_fps / max(produced, 1e-9):.3f} x produced"
    )
    print(f"viser ws to browser        {viser_mps:8.1f} messages/s = {viser_mps / 60:.2f} x 60")
    print(f"viser frames rendered      {raf:8.1f} frames/s (software WebGL, {args.width}x{args.height})")
    print(
        f"bytes per client           {(telemetry_bps + viser_bps) / 1000:8.1f} kB/s "
        f"(telemetry {telemetry_bps / 1000:.1f} kB/s + viser {viser_bps / 1000:.1f} kB/s)"
    )
    print(f"page open -> first state   {first_state_s:8.2f} s")
    if rocket_at is None:
        print("page open -> rocket        not seen within 120 s")
    else:
        print(f"page open -> rocket shown  {rocket_at[0]:8.2f} .. {rocket_at[1]:.2f} s (two screenshots)")
    if runner is not None:
        print(
            f"checkpoint runner          {runner['checkpoints']} checkpoints, "
            f"{'done' if runner['done'] else 'still running'} when the seeks began"
        )
    print(
        f"seek -> state (paused)     median {np.median(seek_s):5.2f} s, max {max(seek_s):.2f} s "
        f"= {max(seek_s):.2f} x the 1 s goal; each: {' '.join(f'{s:.2f}' for s in seek_s)}"
    )
    return 0


SEEK_JS = """async (t) => {
  const t0 = performance.now();
  await fetch("/api/replay/seek", {method: "POST", headers: {"Content-Type": "application/json"},
                                   body: JSON.stringify({time_s: t})});
  return await new Promise((done) => {
    const check = () => {
      const s = window.apogee.lastState;
      if (!window.apogee.seeking && s && Math.abs(s.time_s - t) < 0.3) done((performance.now() - t0) / 1000);
      else if (performance.now() - t0 > 30000) done(Infinity);
      else setTimeout(check, 5);
    };
    check();
  });
}"""


def measure_seeks(page, replay: dict) -> list[float]:
    """Seconds from a seek's POST to the page showing the state at the new cursor, paused."""
    page.evaluate("fetch('/api/replay/pause', {method: 'POST'})")
    start, end = replay["start_s"], replay["end_s"]
    out = []
    for frac in (0.5, 0.1, 0.9, 0.3, 0.7):
        target = start + frac * (end - start)
        out.append(page.evaluate(SEEK_JS, target))
        log(f"seek to {target:.1f} s: {out[-1]:.2f} s to its state")
    return out


if __name__ == "__main__":
    raise SystemExit(main())
