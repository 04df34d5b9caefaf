"""Helpers shared by the browser tests and bench/browser.py: Chromium's flags, pixel counts, polling."""

from __future__ import annotations

import io
import os
import time
from pathlib import Path

import numpy as np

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
"""DESIGN.md's launch flags for Debian's Chromium (software WebGL)."""
HIDE_VISER_NOTICES = ".mantine-Notifications-root { display: none !important; }"
"""CSS hiding viser's toasts (its orange "software WebGL" notice) from screenshots."""


def rocket_pixel_count(png: bytes) -> int:
    """Pixels of the rocket body's orange (hue 10–24°, saturated, bright) in a screenshot."""
    from PIL import Image

    hsv = np.asarray(Image.open(io.BytesIO(png)).convert("RGB").convert("HSV")).astype(int)
    hue_deg = hsv[..., 0] * 360 / 255
    return int(np.count_nonzero((hue_deg >= 10) & (hue_deg <= 24) & (hsv[..., 1] > 150) & (hsv[..., 2] > 80)))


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
