"""Shared pieces of the browser tests: chromium, the shipped maps, screenshots (artifacts)."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest
from PIL import Image
from playwright.sync_api import expect

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "api"))
from live_server import REPO  # the real-server helpers of tests/api

from server.worlds.shipped import MAPS_DIR

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
"""Debian's chromium, headless in a container: no sandbox, GPU, updates or first-run UI."""
SHARED_MAPS = MAPS_DIR
ARTIFACTS = Path(os.environ.get("VANTAGE_ARTIFACTS", REPO / "tests" / "web" / "artifacts"))
DOC_SCREENSHOTS = REPO / "docs" / "screenshots"
DOC_SCREENSHOT_LIMIT_BYTES = 300_000
DESKTOP = {"width": 1280, "height": 800}
TABLET = {"width": 768, "height": 1024}


def launch_chromium(playwright):
    """Debian's chromium, or a skip (outside CI) / failure (in CI) when it is missing."""
    if not CHROMIUM.exists():
        if os.environ.get("CI") == "true":
            pytest.fail(f"{CHROMIUM} is missing in CI: .ci/run should apt-install chromium")
        pytest.skip(f"browser tests need {CHROMIUM} (apt-get install chromium)")
    return playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)


def screenshot(page, name: str, full_page: bool = False) -> Path:
    """Save a screenshot under VANTAGE_ARTIFACTS (default tests/web/artifacts).

    With VANTAGE_UPDATE_SCREENSHOTS=1 it also refreshes docs/screenshots/<name>.png (the
    README's images), reduced to a 256-colour palette when that keeps it under 300 kB.
    """
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path), full_page=full_page, timeout=60_000)
    if os.environ.get("VANTAGE_UPDATE_SCREENSHOTS") == "1":
        DOC_SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        target = DOC_SCREENSHOTS / path.name
        Image.open(path).convert("RGB").quantize(256).save(target, optimize=True)
    return path


def house_map_files() -> tuple[Path, Path]:
    yaml_path = SHARED_MAPS / "small_house.yaml"
    image_path = SHARED_MAPS / "small_house.pgm"
    assert yaml_path.exists() and image_path.exists(), f"missing {SHARED_MAPS}/small_house.*"
    return yaml_path, image_path


def open_frame(page, mission_id: int):
    """Open the page's 3D view tab; (frame locator, seconds to the first drawn frame)."""
    page.click("#tab-viewer")
    t0 = time.monotonic()
    frame = page.frame_locator("#viewer-frame")
    expect(frame.get_by_text("Connected", exact=True)).to_be_visible(timeout=60_000)
    # viser's client adds ?websocket=... to its own URL.
    viser = next(f for f in page.frames if f"/viewer/missions/{mission_id}/" in f.url)
    viser.wait_for_function(
        """() => [...document.querySelectorAll('canvas')].some(c => c.width > 0 && c.height > 0)""",
        timeout=60_000,
    )
    return frame, time.monotonic() - t0


def unfold_panel(frame) -> None:
    """Unfold viser's control panel by its "Connected" title. The frame renders WebGL in
    software, so on a busy machine the click's input events can wait on it well past
    Playwright's default 30 s (CI once failed so)."""
    frame.get_by_text("Connected", exact=True).click(timeout=90_000)
