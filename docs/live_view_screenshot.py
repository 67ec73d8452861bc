"""Make ``docs/live_view_scenario2.png``: the live view half-way through Scenario Two.

Runs ``cosim run build/scenario2_native.ssp --live`` (``scenario2.ssp`` without the
native FMUs), opens the page in headless Chromium (Debian's ``chromium``), takes a
screenshot when the scan is half done, then presses Stop::

    python docs/live_view_screenshot.py [--fraction 0.5] [--output docs/live_view_scenario2.png]
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def main() -> None:
    from playwright.sync_api import sync_playwright

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fraction", type=float, default=0.5)
    parser.add_argument("--output", type=Path, default=Path("docs/live_view_scenario2.png"))
    args = parser.parse_args()
    ssp = Path("build/scenario2_native.ssp")
    ssp = ssp if ssp.exists() else Path("build/scenario2.ssp")
    with tempfile.TemporaryDirectory() as out, tempfile.TemporaryDirectory() as profile:
        run = subprocess.Popen([sys.executable, "-m", "cosim_master.cli", "run", str(ssp),
                                "--quiet", "--output-dir", out, "--live"],
                               stderr=subprocess.PIPE, text=True)
        url = re.search(r"http://\S+", run.stderr.readline()).group(0)
        with sync_playwright() as p:
            browser = p.chromium.launch_persistent_context(
                profile, executable_path="/usr/bin/chromium", headless=True, args=ARGS,
                viewport={"width": 1400, "height": 900})
            page = browser.new_page()
            page.goto(url)
            page.wait_for_function(
                "f => window.cosimLive && window.cosimLive.last && window.cosimLive.last"
                ".progress && window.cosimLive.last.progress.fraction >= f",
                arg=args.fraction, timeout=300000)
            page.wait_for_timeout(500)  # the frame drawn
            page.screenshot(path=str(args.output), full_page=True)
            page.click("#stop")
            browser.close()
        run.wait(120)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
