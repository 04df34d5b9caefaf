"""Browser tests: Debian's Chromium driven by Playwright, against a ground station on loopback.

Chromium is ``/usr/bin/chromium`` (``.ci/system-deps`` installs it), launched with the flags of
docs/pitfalls.md and a fresh user-data-dir per browser; never a browser download. Where a browser
test cannot run (no Chromium, no Playwright) it is skipped — except in CI (``CI=true``),
where it fails instead.

The ground station is the real ``apogee replay`` (a subprocess on an ephemeral port) of a
flight made by ``apogee simulate``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from browser_util import BROWSER_ARGS, CHROMIUM, Station, simulated_tlog, start_station

REPO = Path(__file__).resolve().parents[2]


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


@pytest.fixture(scope="session")
def station(playwright_instance, tmp_path_factory) -> Iterator[Station]:
    """One real ground station for the whole browser session: ``apogee replay`` of a simulated flight.

    The small "model" rocket with 15 s on the pad (not the 270 s demo flight): the station's
    pre-pass and catch-up after seeks stay short on a busy 2-core machine. Tests set the
    replay state they need.
    """
    work = tmp_path_factory.mktemp("station")
    tlog = simulated_tlog(work)
    st = start_station(["replay", str(tlog), "--flights", str(work / "flights")], cwd=work)
    assert st is not None, "apogee replay is not built"
    st.tlog = tlog
    yield st
    st.stop()
