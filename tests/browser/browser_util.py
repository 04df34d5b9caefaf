"""Helpers shared by the browser tests and bench/browser.py: Chromium's flags, pixel counts, polling."""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

try:
    from playwright.sync_api import Error as PlaywrightError
except ImportError:  # the browser tests skip (conftest) where Playwright is missing

    class PlaywrightError(Exception):
        """Stands in for Playwright's error where it is not installed."""


CHROMIUM = Path(os.environ.get("APOGEE_CHROMIUM", "/usr/bin/chromium"))
"""Debian's Chromium (``APOGEE_CHROMIUM`` overrides the path, e.g. to check the skip/fail logic)."""
BROWSER_ARGS = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]
"""The launch flags of docs/pitfalls.md for Debian's Chromium (software WebGL)."""
URL_RE = re.compile(r"(http://[0-9.]+:\d+/)")
HIDE_VISER_NOTICES = ".mantine-Notifications-root { display: none !important; }"
"""CSS hiding viser's toasts (its orange "software WebGL" notice) from screenshots."""


def _hsv(png: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from PIL import Image

    hsv = np.asarray(Image.open(io.BytesIO(png)).convert("RGB").convert("HSV")).astype(int)
    return hsv[..., 0] * 360 / 255, hsv[..., 1], hsv[..., 2]


def rocket_mask(png: bytes) -> np.ndarray:
    """Pixels of the rocket body's orange (hue 10–24°, saturated, bright) in a screenshot."""
    hue, sat, val = _hsv(png)
    return (hue >= 10) & (hue <= 24) & (sat > 150) & (val > 80)


def nose_mask(png: bytes) -> np.ndarray:
    """Pixels of the nose cone's violet (hue 255–290°, saturated)."""
    hue, sat, val = _hsv(png)
    return (hue >= 255) & (hue <= 290) & (sat > 90) & (val > 60)


def companion_mask(png: bytes) -> np.ndarray:
    """Pixels of the second vehicle's teal body (web/scene.py COMPANION_COLORS[0], hue ≈ 176°)."""
    hue, sat, val = _hsv(png)
    return (hue >= 165) & (hue <= 190) & (sat > 150) & (val > 60)


def rocket_pixel_count(png: bytes) -> int:
    """How many rocket-orange pixels a screenshot has."""
    return int(np.count_nonzero(rocket_mask(png)))


def wait_for(predicate, *, timeout_s: float = 15.0, interval_s: float = 0.1, what: str = "condition"):
    """Poll ``predicate()`` until it returns a truthy value; fail with ``what`` after the timeout."""
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        last = predicate()
        if last:
            return last
        time.sleep(interval_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what} (last value {last!r})")


@dataclass
class Station:
    url: str
    command: list[str]
    stop: Callable[[], None]
    tlog: Path | None = None
    """The recording being replayed, when the command replays a file."""


def start_station(args: list[str], *, cwd: Path, timeout_s: float = 90.0) -> Station | None:
    """Run ``apogee ARGS --host 127.0.0.1 --port 0`` and wait for the URL it prints.

    Returns None when the command says it is not built yet.
    """
    apogee = Path(sys.executable).with_name("apogee")
    cmd = [str(apogee), *args, "--host", "127.0.0.1", "--port", "0"]
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    found: list[str] = []
    ready = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            m = URL_RE.search(line)
            if m and not found:
                found.append(m.group(1))
                ready.set()
        ready.set()

    def drain_stderr() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            errors.append(line)

    errors: list[str] = []
    threading.Thread(target=read, daemon=True).start()
    threading.Thread(target=drain_stderr, daemon=True).start()
    ready.wait(timeout=timeout_s)
    if not found:
        proc.kill()
        proc.wait(timeout=10)
        err = "".join(errors)
        if "not built yet" in err or "not available in this build" in err:
            return None
        raise RuntimeError(
            f"{' '.join(cmd)} printed no URL within {timeout_s} s; stdout={lines!r} stderr={err[-2000:]}"
        )

    def stop() -> None:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)

    return Station(url=found[0], command=cmd, stop=stop)


def free_udp_port() -> int:
    """A UDP port on loopback nothing listens on (for a live station's ``udpin:`` source)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_live_station(port: int, folder: Path) -> Station | None:
    """``apogee serve`` listening on UDP ``port`` of loopback, recording into ``folder/flights``."""
    args = [
        "serve",
        "--source",
        f"udpin:127.0.0.1:{port}",
        "--no-viser",
        "--flights",
        str(folder / "flights"),
    ]
    return start_station(args, cwd=folder)


def simulated_tlog(folder: Path, *, preset: str = "model", pad_time_s: float = 15.0) -> Path:
    """A flight from ``apogee simulate`` (the stand-in while ``apogee demo`` has no bundled flight)."""
    apogee = Path(sys.executable).with_name("apogee")
    tlog = folder / f"{preset}.tlog"
    subprocess.run(
        [
            str(apogee),
            "simulate",
            "--out",
            str(tlog),
            "--truth",
            str(folder / "truth.csv"),
            "--preset",
            preset,
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    return tlog


def viser_frame(page, *, timeout_s: float = 60.0):
    """The viser client's frame inside the dashboard's iframe, once it has loaded its page.

    ``content_frame()`` is a round trip to the browser: polling ``page.frames`` alone would read a
    stale URL, since the sync API handles navigation events only during calls.
    """
    iframe = page.locator("#viser").element_handle()

    def loaded():
        frame = iframe.content_frame()
        return frame if frame is not None and frame.url.startswith("http") else None

    frame = wait_for(loaded, timeout_s=timeout_s, what="the viser iframe to load its page")
    frame.wait_for_selector("canvas", timeout=timeout_s * 1000)
    frame.add_style_tag(content=HIDE_VISER_NOTICES)
    return frame


def post(station, path: str, body: dict | None = None) -> dict:
    req = urllib.request.Request(
        station.url.rstrip("/") + path,
        data=json.dumps(body or {}).encode(),
        headers={"Content-Type": "application/json"},
        method="POST",
    )
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read() or b"null")


def choose_camera(frame, mode: str) -> None:
    """Pick a camera mode in viser's GUI (the "Camera" select of this browser's panel)."""
    expand = frame.get_by_label("Expand panel")
    if expand.count() and expand.first.is_visible():
        expand.first.click()
    frame.get_by_role("combobox").first.click()
    frame.get_by_role("option", name=mode, exact=True).click()
    frame.get_by_label("Minimize panel").first.click()  # fold it again: it covers the view
