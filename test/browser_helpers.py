"""Debian's Chromium driven by Playwright, for the console's browser tests and benchmark.

Never Playwright's own browser download: the machine's ``/usr/bin/chromium`` (``make test`` installs it
as root where it is missing). Where it is missing, the tests fail with the reason; they are not skipped.
The flags keep Chromium off the network (this machine refuses everything but loopback) and headless.
"""

import contextlib
import os
import pathlib

import pytest

CHROMIUM = pathlib.Path(os.environ.get("FF_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@contextlib.contextmanager
def chromium():
    """A headless Chromium (Playwright Browser); fails the caller if Debian's chromium is not installed."""
    if not CHROMIUM.is_file():
        pytest.fail(
            f"{CHROMIUM} not found: the console's browser tests need Debian's chromium "
            "(`make test` installs it when run as root; else `apt-get install chromium`)",
            pytrace=False,
        )
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


VIEWPORT = {"width": 1280, "height": 720}


@contextlib.contextmanager
def live_console(browser, suite):
    """A console page (:func:`console_page`) in a browser context of its own at the tests' viewport,
    closed after."""
    context = browser.new_context(viewport=VIEWPORT)
    try:
        yield console_page(context, suite)
    finally:
        context.close()


def console_page(context, suite):
    """A new page of the console in a browser context, loaded and live (robot drawn, status shown)."""
    page = context.new_page()
    page.errors = []
    page.requests = []
    page.on("console", lambda m: page.errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: page.errors.append(str(e)))
    page.on("requestfailed", lambda r: page.errors.append(f"failed: {r.url}"))
    page.on("request", lambda r: page.requests.append(r.url))
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    page.goto(suite.url)
    try:  # a set-up wait, not a bound: a loaded machine's software GL may take long to draw the first frames
        page.wait_for_function("() => window.ffConsole && ffConsole.stats.sceneUpdates > 3", timeout=90000)
    except PlaywrightTimeout:
        seen = page.evaluate(
            "() => window.ffConsole && { frames: ffConsole.stats.frames, scenes: ffConsole.stats.sceneUpdates,"
            " lastSceneAt: ffConsole.ui.lastSceneAt, now: performance.now(), hidden: document.hidden }"
        )
        raise AssertionError(
            f"the console page is not live after 90 s: {seen}, errors {page.errors}"
        ) from None
    page.wait_for_function(
        "() => document.getElementById('status-code').textContent.match(/^[A-Z_]+$/)", timeout=10000
    )
    page.bring_to_front()
    page.focus("#scene")
    return page
