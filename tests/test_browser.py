"""The meshcat views in a real browser: headless Chromium (SwiftShader WebGL) through playwright.

Needs ``pip install playwright`` and ``apt-get install -y chromium`` (no ``playwright install``);
the tests fail, not skip, without them. ``OCR_SAVE_SCREENSHOT=1`` also saves the recording's
screenshot as ``docs/images/meshcat_paper_arm.png``.
"""

from __future__ import annotations

import base64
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
    """The page as the user sees it (RGB, int)."""
    return decode(page.screenshot())


def decode(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


# Renders the scene three times in one JavaScript task: all, without the arm, without anything
# ocr drew. Nothing the live server sends can land in between (the page's messages wait for the
# task), so the masks hold while the target and the trail move.
_GRAB = """() => {
  const find = path => viewer.scene_tree.find(path).object;
  const ocr = find(["meshcat", "ocr"]), arm = find(["meshcat", "ocr", "arm"]);
  const grab = () => { viewer.renderer.render(viewer.scene, viewer.camera);
                       return viewer.renderer.domElement.toDataURL("image/png"); };
  const full = grab(); arm.visible = false; const noArm = grab(); ocr.visible = false;
  const background = grab(); ocr.visible = true; arm.visible = true; viewer.set_dirty();
  return [full, noArm, background];
}"""


def masks(page) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rendered scene, the pixels of the arm, and the pixels of everything ocr drew."""
    full, no_arm, background = (decode(base64.b64decode(url.split(",", 1)[1]))
                                for url in page.evaluate(_GRAB))
    differs = lambda a, b: np.abs(a - b).max(axis=2) > 24  # noqa: E731
    return full, differs(full, no_arm), differs(full, background)


def arm_moved(arm_a: np.ndarray, arm_b: np.ndarray) -> int:
    """Pixels covered by the arm in one rendering and not in the other."""
    return int(np.logical_xor(arm_a, arm_b).sum())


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
    assert arm_moved(arm_a, arm_b) > 0.004 * a.shape[0] * a.shape[1], "the arm did not move"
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
    """The page draws the arm framed, and the arm moves while the run plays.

    The playback loops: 4 s of motion, then 1 s on the last frame. The poll renders every
    0.2 s for up to 30 s, so a slow renderer cannot sample one phase of the loop only.
    """
    page.goto(viewer.url)
    rendered(page)
    page.wait_for_function("() => viewer.num_messages_received > 20", timeout=20000)
    first, arm_first, scene_first = masks(page)
    check_drawn_and_framed(arm_first, scene_first)
    need = 0.004 * first.shape[0] * first.shape[1]
    start = time.monotonic()
    deadline, most, polls = start + 30.0, 0, 0
    while most <= need and time.monotonic() < deadline:  # playback is in real time: poll
        page.wait_for_timeout(200)
        polls += 1
        most = max(most, arm_moved(arm_first, masks(page)[1]))
    assert viewer.error is None, f"the playback failed: {viewer.error!r}"
    assert most > need, (
        f"the arm did not move in the live viewer: at most {most} of its pixels changed, "
        f"{need:.0f} needed ({polls} renderings in {time.monotonic() - start:.1f} s; playback "
        f"thread alive: {viewer.playing})")
    assert shot(page).std() > 1.0, "the page shows a blank canvas"
