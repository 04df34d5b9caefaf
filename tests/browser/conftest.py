"""Browser tests: Debian's Chromium driven by Playwright, against a ground station on loopback.

Chromium is ``/usr/bin/chromium`` (``.ci/system-deps`` installs it), launched with the flags of
DESIGN.md and a fresh user-data-dir per browser; never a browser download. Where a browser
test cannot run (no Chromium, no Playwright) it is skipped — except in CI (``CI=true``),
where it fails instead.

The ground station is the real ``apogee replay`` (a subprocess on an ephemeral port) of a
flight made by ``apogee simulate``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from browser_util import BROWSER_ARGS, CHROMIUM

REPO = Path(__file__).resolve().parents[2]
URL_RE = re.compile(r"(http://[0-9.]+:\d+/)")


def unavailable(reason: str) -> None:
    """Skip a browser test that cannot run here; in CI that is a failure."""
    if os.environ.get("CI") == "true":
        pytest.fail(f"browser test cannot run in CI: {reason}", pytrace=False)
    pytest.skip(reason)


@pytest.fixture(scope="session")
def playwright_instance():
    if not CHROMIUM.exists():
        unavailable(f"{CHROMIUM} is missing (run 'make system-deps' or apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as exc:
        unavailable(f"playwright is not installed: {exc}")
    with sync_playwright() as p:
        yield p


@pytest.fixture(scope="session")
def launch_browser(playwright_instance, tmp_path_factory):
    """``launch(viewport=...)`` → a new Chromium (persistent context on a fresh profile dir)."""
    contexts = []

    def launch(*, width: int = 1024, height: int = 720, **kwargs):
        profile = tmp_path_factory.mktemp("chromium-profile")
        ctx = playwright_instance.chromium.launch_persistent_context(
            str(profile),
            executable_path=str(CHROMIUM),
            args=BROWSER_ARGS,
            headless=True,
            viewport={"width": width, "height": height},
            **kwargs,
        )
        contexts.append(ctx)
        return ctx

    yield launch
    for ctx in contexts:
        ctx.close()


@pytest.fixture(scope="session")
def browser(launch_browser):
    return launch_browser()


@dataclass
class Station:
    url: str
    command: list[str]
    stop: Callable[[], None]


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


@pytest.fixture(scope="session")
def station(playwright_instance, tmp_path_factory) -> Iterator[Station]:
    """One real ground station for the whole browser session: ``apogee replay`` of a simulated flight.

    The small "model" rocket with 15 s on the pad (not the 270 s demo flight): the station's
    pre-pass and catch-up after seeks stay short on a busy 2-core machine. Tests set the
    replay state they need.
    """
    work = tmp_path_factory.mktemp("station")
    st = start_station(["replay", str(simulated_tlog(work)), "--flights", str(work / "flights")], cwd=work)
    assert st is not None, "apogee replay is not built"
    yield st
    st.stop()
