"""Open a page in headless Chromium (Playwright driving the system's browser) and report what is wrong.

Tests skip, with the reason, where Playwright or a Chromium binary cannot be had (``.ci/run`` installs
Debian's ``chromium``).  The browser runs with the flags this closed network needs (no background
networking, no component updates) and every request that leaves the page's own file is refused and
recorded: a self-contained page makes none.
"""

from __future__ import annotations

import os
import shutil
from contextlib import contextmanager
from pathlib import Path

import pytest

ARTIFACTS = Path(os.environ.get("VTFIC_TEST_ARTIFACTS", Path(__file__).resolve().parents[1] / "test-artifacts"))
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]

#: whether a Plotly figure is drawn: its SVG laid out, and a line with points or a heat map's raster in it
DRAWN = """p => {
    const svg = p.querySelector('svg.main-svg');
    const lines = Array.from(p.querySelectorAll('.scatterlayer path.js-line'));
    const rasters = Array.from(p.querySelectorAll('.heatmaplayer image'));
    return !!svg && svg.getBoundingClientRect().width > 0 &&
           (lines.some(l => (l.getAttribute('d') || '').length > 20) ||
            rasters.some(i => (i.getAttribute('href') || '').length > 100));
  }"""

#: what the page is asked, once it has loaded; each entry a list of what is wrong (empty: all well)
PROBE = """() => {
  const plots = Array.from(document.querySelectorAll('.plotly-graph-div'));
  const drawn = """ + DRAWN + """;
  const anchors = sel => Array.from(document.querySelectorAll(sel))
      .map(a => a.getAttribute('href')).filter(h => h && h.startsWith('#'));
  return {
    undecoded_images: Array.from(document.images).filter(i => !i.complete || i.naturalWidth === 0)
        .map(i => i.alt || i.src.slice(0, 40)),
    undrawn_figures: plots.filter(p => !drawn(p)).map(p => p.id),
    figures: plots.length,
    images: document.images.length,
    broken_claim_links: anchors('table.claims a').filter(h => !document.getElementById(h.slice(1))),
    claim_links: anchors('table.claims a').length,
    broken_links: anchors('a').filter(h => !document.getElementById(h.slice(1))),
  };
}"""


def chromium() -> str:
    """The browser's path, or skip the test with the reason."""
    pytest.importorskip("playwright.sync_api", reason="Playwright is not installed (the test extra has it)")
    path = os.environ.get("VTFIC_CHROMIUM") or next(
        (p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
    if not path:
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium; or set VTFIC_CHROMIUM)")
    return path


@contextmanager
def _page(page_path: Path):
    """A browser page with ``page_path`` loaded; console errors, uncaught exceptions and refused requests
    are collected in ``page.vtfic_errors`` and ``page.vtfic_requests``."""
    from playwright.sync_api import sync_playwright
    exe = chromium()
    url = Path(page_path).resolve().as_uri()
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=FLAGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.vtfic_errors, page.vtfic_requests = [], []
            page.on("console", lambda m: page.vtfic_errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda exc: page.vtfic_errors.append(f"uncaught: {exc}"))

            def route(r):
                if r.request.url == url or r.request.url.startswith("data:"):
                    return r.continue_()
                page.vtfic_requests.append(r.request.url)
                return r.abort()
            page.route("**/*", route)
            page.goto(url, wait_until="load", timeout=120_000)
            yield page
        finally:
            browser.close()


def inspect(page_path: Path, screenshot: str | None = None, wait_for_figures: bool = True) -> dict:
    """Load ``page_path`` and return the probe's findings plus ``console_errors`` (console messages of
    type error and uncaught exceptions) and ``requests`` (every request beyond the page's own file);
    ``screenshot``: a file name under ``ARTIFACTS`` for a full-page PNG."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout
    with _page(page_path) as page:
        if wait_for_figures:   # Plotly draws as it loads; a figure still blank after this is undrawn
            try:
                page.wait_for_function("() => Array.from(document.querySelectorAll('.plotly-graph-div'))"
                                       f".every({DRAWN})", timeout=30_000)
            except PlaywrightTimeout:
                pass
        found = page.evaluate(PROBE)
        if screenshot:
            ARTIFACTS.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / screenshot), full_page=True)
            found["screenshot"] = str(ARTIFACTS / screenshot)
        return {**found, "console_errors": page.vtfic_errors, "requests": page.vtfic_requests}


def zoom(page_path: Path, div_id: str) -> tuple[list, list]:
    """Drag across the middle fifth of a figure's first panel, as a user zooms; its x range before and after."""
    with _page(page_path) as page:
        plot = page.locator(f"#{div_id} .nsewdrag").first
        plot.scroll_into_view_if_needed()
        before = page.evaluate(f"() => document.getElementById('{div_id}')._fullLayout.xaxis.range.slice()")
        box = plot.bounding_box()
        y = box["y"] + box["height"] / 2
        page.mouse.move(box["x"] + 0.4 * box["width"], y)
        page.mouse.down()
        page.mouse.move(box["x"] + 0.5 * box["width"], y, steps=5)
        page.mouse.move(box["x"] + 0.6 * box["width"], y, steps=5)
        page.mouse.up()
        page.wait_for_timeout(300)
        after = page.evaluate(f"() => document.getElementById('{div_id}')._fullLayout.xaxis.range.slice()")
    return before, after


def assert_clean(found: dict) -> None:
    """Everything the issue asks of a page: no console error, no request, every image decoded, every
    interactive figure drawn, every in-page link (the claims' included) pointing at an anchor."""
    for key in ("console_errors", "requests", "undecoded_images", "undrawn_figures", "broken_claim_links",
                "broken_links"):
        assert not found[key], f"{key}: {found[key]}"
