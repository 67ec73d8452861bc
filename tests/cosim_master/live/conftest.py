"""Fixtures of the live-view tests: headless Chromium (Debian's), skipped saying why if absent."""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from typing import Any

import pytest

# What Chromium must not do on a machine without internet, and as root in a container.
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


def chromium_path() -> tuple[str | None, str]:
    """Debian's chromium, and why there is none."""
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        return None, "no chromium on PATH (apt-get install chromium; .ci/run does)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return None, "playwright is not installed (pip install -e '.[test]')"
    return path, ""


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """A headless Chromium with a fresh profile, driven by Playwright."""
    path, why = chromium_path()
    if path is None:
        pytest.skip(f"needs headless Chromium: {why}")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p, tempfile.TemporaryDirectory(prefix="cosim-chromium-") as profile:
        context = p.chromium.launch_persistent_context(
            profile, executable_path=path, headless=True, args=CHROMIUM_ARGS,
            viewport={"width": 1400, "height": 1000})
        try:
            yield context
        finally:
            context.close()
