"""Headless Chromium for the viewer's browser tests, driven by Playwright with the system's
browser (never Playwright's own download: the tests run without internet)."""

from __future__ import annotations

import contextlib
import io
import shutil
import tempfile
from pathlib import Path

import numpy as np

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
VIEWPORT = {"width": 1100, "height": 760}


def require_chromium() -> Path:
    """The browser, or a failure saying how to install it (these tests never skip)."""
    if not CHROMIUM.is_file():
        raise AssertionError(f"{CHROMIUM} is missing: install Debian's package (as root: apt-get install -y chromium; "
                             "scripts/test does it when run as root)")
    return CHROMIUM


@contextlib.contextmanager
def page_at(url: str):
    """A fresh headless Chromium (empty profile) showing ``url``, its page yielded."""
    from playwright.sync_api import sync_playwright

    executable = require_chromium()
    profile = Path(tempfile.mkdtemp(prefix="swarm-view-chromium-"))
    try:
        with sync_playwright() as p:
            context = p.chromium.launch_persistent_context(
                str(profile), executable_path=str(executable), headless=True, args=CHROMIUM_ARGS,
                viewport=VIEWPORT, device_scale_factor=1)
            try:
                page = context.new_page()
                page.goto(url)
                yield page
            finally:
                context.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def wait_for_frame(page, after_t_s: float | None = None, timeout_ms: float = 120_000) -> None:
    """Until the page has drawn a frame (later than ``after_t_s``)."""
    page.wait_for_function(
        "t => { const d = window.swarmView && window.swarmView.drawn(); return d && d.aircraft.length > 0 && "
        "(t === null || d.t_s > t); }", arg=after_t_s, timeout=timeout_ms)


def held_screenshot(page, path: Path) -> tuple[dict, dict, np.ndarray]:
    """Hold the drawing, take the canvas's picture, release: (what was drawn, the world-to-pixel
    transform, the RGB pixels)."""
    from PIL import Image

    drawn = page.evaluate("window.swarmView.hold()")
    transform = page.evaluate("window.swarmView.transform()")
    png = page.locator("#plane").screenshot(path=str(path))
    page.evaluate("window.swarmView.release()")
    return drawn, transform, np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def project(transform: dict, x_m: float, y_m: float) -> tuple[int, int]:
    """A world point's pixel (column, row) on the canvas."""
    s = transform["scale_px_per_m"]
    return round(transform["origin_x_px"] + s * x_m), round(transform["origin_y_px"] - s * y_m)


def hex_rgb(colour: str) -> np.ndarray:
    return np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)])


def colour_near(pixels: np.ndarray, column: int, row: int, colour: str, radius_px: int = 3, tolerance: int = 40) -> bool:
    """Whether a pixel within ``radius_px`` of (column, row) has ``colour``."""
    patch = pixels[max(0, row - radius_px):row + radius_px + 1, max(0, column - radius_px):column + radius_px + 1]
    return bool((np.abs(patch.astype(int) - hex_rgb(colour)).max(axis=-1) <= tolerance).any())
