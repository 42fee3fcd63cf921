"""A mesh shared by many visuals is embedded once in an HTML recording and still drawn by every
visual, in a real browser (issue 19, item 7; headless Chromium as in test_browser.py)."""

from __future__ import annotations

import struct

import numpy as np
from conftest import REPO
from test_browser import browser, new_page, rendered  # noqa: F401 - the module's fixture

from ocr.robots import load_robot
from ocr.sim import SimResult
from ocr.viz.recording import write_html

VISUALS = 12
TRIANGLES = 36  # a box, each face's triangles three times: over the 1 KB sharing threshold


def _box_stl(size: tuple[float, float, float]) -> bytes:
    sx, sy, sz = (s / 2 for s in size)
    corners = [(x, y, z) for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)]
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)] * 3
    body = b"".join(struct.pack("<12fH", 0, 0, 0, *corners[a], *corners[b], *corners[c], 0)
                    for a, b, c in faces)
    return b"ocr test box".ljust(80, b" ") + struct.pack("<I", len(faces)) + body


def _arm(tmp_path):
    (tmp_path / "box.stl").write_bytes(_box_stl((0.03, 0.03, 0.03)))
    visuals = "".join(f'<visual><origin xyz="{0.015 * k} 0 0"/><geometry><mesh '
                      'filename="box.stl"/></geometry></visual>' for k in range(VISUALS))
    text = (REPO / "robots" / "paper_arm.urdf").read_text(encoding="utf-8")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(text.replace('<link name="link1">', '<link name="link1">' + visuals, 1),
                    encoding="utf-8")
    return load_robot(str(urdf))


def test_a_shared_mesh_is_embedded_once_and_drawn_by_every_visual(browser, tmp_path):  # noqa: F811
    arm = _arm(tmp_path)
    k = 30
    q = np.tile(arm.q_home, (k, 1))
    x = np.zeros((k, arm.m))
    res = SimResult(controller="pid", t=np.linspace(0, 1, k), q=q, v=np.zeros_like(q), x=x,
                    x_d=x, xd_d=x, e=x, edot=x, tau=np.zeros_like(q), tau_task=np.zeros_like(q),
                    tau_o=np.zeros_like(q), saturated=np.zeros_like(q, dtype=bool),
                    cost=np.zeros(k), wall_time=0.0, status="completed", message="", meta={})
    html = write_html(arm, res, tmp_path / "rec.html")
    text = html.read_text(encoding="utf-8")
    stl_b64_len = len(_box_stl((0.03, 0.03, 0.03))) * 4 // 3
    assert text.count("ocr-mesh:0") == 0  # the placeholders are inside the base64 commands
    assert stl_b64_len < len(text.split("var meshes = ", 1)[1].split(";", 1)[0]) < 2 * stl_b64_len
    with new_page(browser) as page:
        page.goto(html.as_uri())
        rendered(page)
        drawn = page.evaluate(
            "() => { let n = 0; viewer.scene_tree.find(['meshcat', 'ocr', 'arm']).object"
            ".traverse(o => { if (o.isMesh && o.geometry.attributes.position && "
            f"o.geometry.attributes.position.count == {3 * TRIANGLES}) n++; }}); return n; }}")
    assert drawn == VISUALS
