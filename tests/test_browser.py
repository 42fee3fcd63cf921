"""The meshcat views in a real browser: headless Chromium (SwiftShader WebGL) through playwright.

Needs ``pip install playwright`` and ``apt-get install -y chromium`` (no ``playwright install``);
the tests fail, not skip, without them. ``OCR_SAVE_SCREENSHOT=1`` also saves the recording's
screenshot as ``docs/images/meshcat_paper_arm.png``.
"""

from __future__ import annotations

import io
import os
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, paper_circle_run

from ocr.viz.live import serve
from ocr.viz.recording import write_html

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
        "--enable-unsafe-swiftshader", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"]
VIEWPORT = {"width": 960, "height": 600}
SCREENSHOT = REPO / "docs" / "images" / "meshcat_paper_arm.png"


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium, or the message saying what to install (the tests then fail)."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        yield ("playwright is not installed: pip install playwright (its browser download is "
               "not needed)")
        return
    if not CHROMIUM.is_file():
        yield f"{CHROMIUM} not found: install Chromium with `apt-get install -y chromium`"
        return
    with sync_playwright() as pw:
        chromium = pw.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield chromium
        chromium.close()


@contextmanager
def new_page(browser):
    """A page in a fresh context; fails the test if the browser is missing or the page errs."""
    if isinstance(browser, str):
        pytest.fail(browser)
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    try:
        yield page
    finally:
        context.close()
    assert not errors, f"JavaScript errors: {errors}"


def rendered(page) -> None:
    """Wait until the viewer exists and WebGL has drawn a few frames."""
    page.wait_for_function("() => window.viewer !== undefined && document.querySelector('canvas')"
                           " && viewer.renderer.info.render.frame > 2", timeout=20000)


def settle(page) -> None:
    """Mark the scene dirty and wait two animation frames (a render happens in between)."""
    page.evaluate("() => new Promise(done => { viewer.set_dirty(); requestAnimationFrame(() => "
                  "requestAnimationFrame(() => done())); })")


def shot(page) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB")).astype(int)


def show(page, path: list[str], visible: bool) -> None:
    page.evaluate("([path, visible]) => { viewer.scene_tree.find(path).object.visible = visible; "
                  "}", [path, visible])
    settle(page)


def masks(page) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Screenshot, the pixels of the arm, and the pixels of everything ocr drew."""
    full = shot(page)
    show(page, ["meshcat", "ocr", "arm"], False)
    no_arm = shot(page)
    show(page, ["meshcat", "ocr"], False)
    background = shot(page)
    show(page, ["meshcat", "ocr"], True)
    show(page, ["meshcat", "ocr", "arm"], True)
    differs = lambda a, b: np.abs(a - b).max(axis=2) > 24  # noqa: E731
    return full, differs(full, no_arm), differs(full, background)


def bbox(mask: np.ndarray) -> tuple[int, int, int, int]:
    rows, cols = np.nonzero(mask)
    return rows.min(), rows.max(), cols.min(), cols.max()


def inside(mask: np.ndarray, margin: int = 3) -> bool:
    """Whether the mask's bounding box keeps off the image border."""
    h, w = mask.shape
    top, bottom, left, right = bbox(mask)
    return top > margin and left > margin and bottom < h - margin and right < w - margin


def check_drawn_and_framed(arm_mask: np.ndarray, scene_mask: np.ndarray) -> None:
    h, w = arm_mask.shape
    assert arm_mask.sum() > 0.01 * h * w, "the arm covers almost no pixels"
    assert inside(arm_mask) and inside(scene_mask), (
        f"the scene touches the border: its box is {bbox(scene_mask)} in {h} x {w}")
    top, bottom, left, right = bbox(scene_mask)
    assert (bottom - top) * (right - left) > 0.08 * h * w, "the scene is framed too small"


def moved(first: np.ndarray, second: np.ndarray, region: np.ndarray) -> int:
    """Pixels of the region that differ between two screenshots."""
    return int((np.abs(first - second).max(axis=2) > 24)[region].sum())


def region(*arm_masks: np.ndarray) -> np.ndarray:
    union = np.logical_or.reduce(arm_masks)
    top, bottom, left, right = bbox(union)
    out = np.zeros_like(union)
    out[top:bottom + 1, left:right + 1] = True
    return out


@pytest.mark.slow
def test_recording_plays_in_the_browser(browser, tmp_path):
    arm, res = paper_circle_run(2.0)
    html = write_html(arm, res, tmp_path / "paper_arm.html")
    with new_page(browser) as page:
        check_recording(page, html)


def check_recording(page, html: Path) -> None:
    page.goto(html.as_uri())
    rendered(page)
    page.wait_for_function("() => viewer.animator.duration > 1.9")
    page.evaluate("() => viewer.animator.pause()")
    frames = {}
    for t in (0.25, 1.25):
        page.evaluate("t => viewer.animator.seek(t)", t)
        settle(page)
        frames[t] = masks(page)
    for _, arm_mask, scene_mask in frames.values():
        check_drawn_and_framed(arm_mask, scene_mask)
    (a, arm_a, _), (b, arm_b, _) = frames.values()
    assert moved(a, b, region(arm_a, arm_b)) > 0.004 * a.shape[0] * a.shape[1], "no motion"
    if os.environ.get("OCR_SAVE_SCREENSHOT"):
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOT))


@pytest.mark.slow
def test_live_server_page_shows_the_moving_arm(browser):
    arm, res = paper_circle_run(2.0)
    with new_page(browser) as page:
        viewer = serve(arm, res, speed=0.5, loop=True, wait_for_browser=True)
        try:
            check_live(page, viewer)
        finally:
            viewer.close()


def check_live(page, viewer) -> None:
    page.goto(viewer.url)
    rendered(page)
    page.wait_for_function("() => viewer.num_messages_received > 20", timeout=20000)
    settle(page)
    first, arm_first, scene_first = masks(page)
    check_drawn_and_framed(arm_first, scene_first)
    need = 0.004 * first.shape[0] * first.shape[1]
    deadline, changed = time.monotonic() + 6.0, False
    while not changed and time.monotonic() < deadline:  # playback is in real time: poll
        page.wait_for_timeout(300)
        second, arm_second, _ = masks(page)
        changed = moved(first, second, region(arm_first, arm_second)) > need
    assert changed, "the arm did not move in the live viewer"
    assert viewer.error is None
