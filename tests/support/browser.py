"""A survey report's index.html in a real headless browser: Debian's
chromium driven by Playwright from PyPI through its executable_path (no
browser download). Every picture must load, every link must name a file of
the report, and the page must log no error."""

import os
import shutil
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def browser_path():
    """The chromium to drive; a missing one skips the test, or fails it where
    tests/run-all.sh (which installs it) says a browser is required."""
    missing = pytest.fail if os.environ.get("FLEET_TESTS_REQUIRE_BROWSER") else pytest.skip
    path = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    if path is None:
        missing("chromium is not installed (tests/run-all.sh installs it: apt-get install chromium)")
    import importlib.util
    if importlib.util.find_spec("playwright") is None:
        missing("playwright is not installed (pip install -r tests/requirements.txt)")
    return path


def check_report_page(out: Path, min_images: int):
    """Opens out/index.html; returns the sources of its pictures."""
    path = browser_path()
    from playwright import sync_api

    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=path, args=ARGS)
        try:
            page = browser.new_page()
            errors, failed = [], []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("requestfailed", lambda r: failed.append(r.url))
            page.goto((out / "index.html").as_uri())
            page.wait_for_load_state("load")
            images = page.eval_on_selector_all(
                "img", "els => els.map(e => [e.getAttribute('src'), e.complete, e.naturalWidth])")
            assert len(images) >= min_images, images
            for src, complete, width in images:
                assert complete and width > 0, f"{src} did not load"
            links = page.eval_on_selector_all("a", "els => els.map(e => e.getAttribute('href'))")
            assert links, "no links"
            for href in links:
                assert "://" not in href and not href.startswith("/"), href
                assert (out / href).is_file(), f"broken link {href}"
            names = {p.name for p in out.iterdir()}
            assert names - {"index.html"} <= set(links), names - set(links)
            assert "Survey report" in page.title()
            assert not errors, errors
            assert not failed, failed
            return [src for src, _, _ in images]
        finally:
            browser.close()
