"""meshcat scene, HTML recording, live server and ``ocr replay`` (no browser here)."""

from __future__ import annotations

import base64
import json
import re
import socket
import time
import urllib.request
import warnings

import numpy as np
import pinocchio as pin
import psutil
import pytest
from conftest import REPO, paper_circle_run, robot

from ocr.cli import main
from ocr.cli.viz_args import add_viz_arguments, visualize_from_args
from ocr.exceptions import ResultsError, VisualizationError
from ocr.kinematics import TaskKinematics
from ocr.viz.live import serve
from ocr.viz.recording import RecordingWindow, build_html, write_html
from ocr.viz.scene import ArmScene, home_position, require_meshcat, task_to_world


def recorded(arm, **kwargs):
    meshcat = require_meshcat()
    window = RecordingWindow()
    scene = ArmScene(arm, meshcat.Visualizer(window=window), **kwargs)
    return window, scene


def unpack(blob: bytes) -> dict:
    import umsgpack

    return umsgpack.unpackb(blob)


def html_commands(text: str) -> list[dict]:
    match = re.search(r"var commands = (\[.*?\]);", text, re.S)
    assert match, "no command list in the page"
    return [unpack(base64.b64decode(c)) for c in json.loads(match.group(1))]


def node(window: RecordingWindow, path: str):
    current = window.root
    for name in filter(None, path.split("/")):
        current = current.children[name]
    return current


def test_task_to_world_fills_the_missing_axes_with_home():
    arm = robot("paper-arm")
    home = np.array([0.1, 0.25, -0.2])
    assert np.allclose(task_to_world(arm, np.array([1.0, 2.0]), home), [1.0, 0.25, 2.0])
    pts = task_to_world(arm, np.array([[1.0, 2.0], [3.0, 4.0]]), home)
    assert pts.shape == (2, 3) and np.allclose(pts[:, 1], 0.25) and np.allclose(pts[1], [3, .25, 4])
    with pytest.raises(VisualizationError, match="coordinates"):
        task_to_world(arm, np.zeros(3), home)


def test_paper_arm_scene_poses_every_geometry_like_pinocchio():
    arm = robot("paper-arm")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        window, scene = recorded(arm)
    geom = arm.visual_model()
    assert len(scene.nodes) == geom.ngeoms and not scene.fallback
    q = arm.q_home + np.array([0.3, -0.5])
    scene.set_configuration(q)
    data, gdata = arm.model.createData(), geom.createData()
    pin.updateGeometryPlacements(arm.model, data, geom, gdata, q)
    for i, obj in enumerate(geom.geometryObjects):
        sent = unpack(node(window, f"/meshcat/ocr/arm/{obj.name}").transform)
        matrix = np.array(sent["matrix"]).reshape(4, 4).T
        assert np.allclose(matrix, gdata.oMg[i].homogeneous), obj.name
    link = unpack(node(window, "/meshcat/ocr/arm/link1_0/shape").object)
    assert link["object"]["geometries"][0]["type"] == "BoxGeometry"
    colour = link["object"]["materials"][0]["color"]
    assert colour == (191 << 16) | (196 << 8) | 204  # the URDF's rgba 0.75 0.77 0.80


@pytest.mark.slow
def test_panda_scene_sends_its_meshes():
    arm = robot("panda")
    window, scene = recorded(arm)
    assert len(scene.nodes) == arm.visual_model().ngeoms >= 8
    mesh = unpack(node(window, f"/meshcat/ocr/{scene.nodes[0]}/shape").object)["object"]
    geometry = mesh["geometries"][0]
    assert geometry["type"] == "_meshfile" and geometry["format"] == "dae"
    assert len(geometry["data"]) > 1000


def _urdf_with_missing_mesh(tmp_path):
    text = (REPO / "robots" / "paper_arm.urdf").read_text()
    text = text.replace('<box size="0.175 0.02 0.02" />',
                        '<mesh filename="package://nowhere/meshes/link1.stl" />')
    path = tmp_path / "missing_mesh.urdf"
    path.write_text(text)
    return path


def test_missing_meshes_warn_once_and_draw_the_rest_and_a_stick_figure(tmp_path):
    from ocr.robots import load_robot

    arm = load_robot(_urdf_with_missing_mesh(tmp_path))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        window, scene = recorded(arm)
        scene.set_configuration(arm.q_home)
    assert len(caught) == 1 and "could not be loaded" in str(caught[0].message)
    names = set(scene.nodes)
    kept = sorted(n for n in names if not n.startswith("arm/stick_"))
    assert len(kept) == robot("paper-arm").visual_model().ngeoms - 1  # all but the lost mesh
    assert {"arm/stick_link2", "arm/stick_tip"} <= names  # link-to-link cylinders
    stick = unpack(node(window, "/meshcat/ocr/arm/stick_link2/shape").object)
    assert stick["object"]["geometries"][0]["type"] == "CylinderGeometry"
    assert stick["object"]["geometries"][0]["height"] == pytest.approx(0.175)


def test_html_recording_holds_the_animation_and_refuses_to_overwrite(tmp_path):
    arm, res = paper_circle_run()
    out = tmp_path / "run.html"
    assert write_html(arm, res, out, fps=20, speed=2.0) == out
    text = out.read_text(encoding="utf-8")
    assert "MeshCat.Viewer" in text and "viewer.connect" not in text
    commands = html_commands(text)
    assert commands[-1]["type"] == "set_animation" and commands[-1]["options"]["play"]
    clips = {a["path"]: a["clip"] for a in commands[-1]["animations"]}
    frames = int(np.floor((res.t[-1] - res.t[0]) / 2.0 * 20 + 1e-9)) + 1  # speed 2, 20 fps
    tip = clips["/meshcat/ocr/arm/tip_0"]
    assert tip["fps"] == 20
    positions = next(t for t in tip["tracks"] if t["name"] == ".position")["keys"]
    assert len(positions) == frames
    # The tip follows the run: its last key is the end-effector at the last sample.
    scene_tip = TaskKinematics(arm).full_position(res.q[-1])
    assert np.allclose(positions[-1]["value"], scene_tip, atol=1e-6)
    assert "/meshcat/ocr/target" in clips
    assert any(p.startswith("/meshcat/ocr/trail_rec/") for p in clips)
    camera = [c for c in commands if c["path"] == "/Cameras/default/rotated/<object>"]
    assert {c["property"] for c in camera} >= {"position"}
    with pytest.raises(ResultsError, match="already exists"):
        write_html(arm, res, out)
    write_html(arm, res, out, overwrite=True, fps=5)
    assert html_commands(out.read_text(encoding="utf-8"))[-1]["animations"][0]["clip"]["fps"] == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.html"]  # no temporary left


def test_recording_rejects_bad_playback_settings(tmp_path):
    arm, res = paper_circle_run()
    with pytest.raises(VisualizationError, match="speed"):
        write_html(arm, res, tmp_path / "a.html", speed=0.0)
    with pytest.raises(VisualizationError, match="robot the run used"):
        write_html(robot("panda"), res, tmp_path / "b.html")
    assert not list(tmp_path.iterdir())


def test_camera_frames_the_path_centre_at_the_orbit_target():
    arm, res = paper_circle_run()
    window, scene = recorded(arm)
    world = task_to_world(arm, res.x_d, home_position(arm))
    centre = scene.frame(world)
    shift = np.array(unpack(node(window, "/meshcat/ocr").transform)["matrix"]).reshape(4, 4).T
    assert np.allclose(shift[:3, 3], -centre)
    lo, hi = world.min(axis=0), world.max(axis=0)
    assert np.all(centre >= lo - 1e-9) and np.all(centre <= hi + 1e-9)
    position = unpack(node(window, "/Cameras/default/rotated/<object>").properties[0])["value"]
    eye = np.array([position[0], -position[2], position[1]])  # rotated frame -> world
    assert eye[1] < 0 and abs(eye[1]) > abs(eye[0])  # an x-z task is seen from -y


def _listening(pid: int) -> list:
    return [c.laddr for c in psutil.Process(pid).net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN]


def test_live_server_binds_loopback_only_and_close_stops_it():
    arm, res = paper_circle_run()
    viewer = serve(arm, res, loop=True)
    try:
        assert viewer.url == f"http://127.0.0.1:{viewer.port}/static/"
        listening = _listening(viewer.process.pid)
        assert listening and {a.ip for a in listening} == {"127.0.0.1"}
        assert viewer.port in {a.port for a in listening}
        with urllib.request.urlopen(viewer.url, timeout=10) as page:
            assert b"MeshCat.Viewer" in page.read()
        assert viewer.playing and viewer.error is None
    finally:
        viewer.close()
    assert viewer.process.poll() is not None
    assert not psutil.pid_exists(viewer.process.pid)
    viewer.close()  # idempotent


def test_live_server_takes_the_next_port_when_one_is_in_use():
    arm, res = paper_circle_run()
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        taken = busy.getsockname()[1]
        viewer = serve(arm, res, port=taken)
        try:
            assert viewer.port != taken and taken < viewer.port <= taken + 100
            viewer.wait(timeout=10)
            assert not viewer.playing and viewer.error is None  # played once to the end
        finally:
            viewer.close()


def test_live_playback_waits_for_a_browser_then_streams_frames():
    import asyncio

    import tornado.websocket

    arm, res = paper_circle_run()
    viewer = serve(arm, res, wait_for_browser=True)
    try:
        time.sleep(0.5)
        assert viewer.playing and viewer.error is None  # still waiting: nobody connected

        async def count_messages(seconds: float) -> int:
            socket_ = await tornado.websocket.websocket_connect(f"ws://127.0.0.1:{viewer.port}/")
            count, end = 0, time.monotonic() + seconds
            while time.monotonic() < end:
                try:
                    await asyncio.wait_for(socket_.read_message(), timeout=0.2)
                    count += 1
                except asyncio.TimeoutError:
                    pass
            socket_.close()
            return count

        received = asyncio.run(count_messages(1.5))
        scene_size = 2 * len(viewer.scene.nodes)  # objects and transforms, sent on connection
        assert received > scene_size + 30  # then frames: arm transforms, target, trail
        assert viewer.wait(timeout=10) and viewer.error is None
    finally:
        viewer.close()


def test_serve_rejects_a_bad_port():
    arm, res = paper_circle_run()
    with pytest.raises(VisualizationError, match="port"):
        serve(arm, res, port=70000)


def _results_folder(tmp_path):
    from ocr.experiments.results import write_results

    arm, res = paper_circle_run()
    return write_results(tmp_path / "results", {"pid+g": res}, axes=arm.axes,
                         joint_names=arm.joint_names)


def test_replay_writes_a_recording_from_a_results_folder(tmp_path, capsys):
    folder = _results_folder(tmp_path)
    out = tmp_path / "replay.html"
    assert main(["replay", str(folder), "--html", str(out), "--speed", "0.5"]) == 0
    commands = html_commands(out.read_text(encoding="utf-8"))
    assert commands[-1]["type"] == "set_animation"
    assert main(["replay", str(folder), "--html", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["replay", str(folder), "--html", str(out), "--overwrite"]) == 0
    assert main(["replay", str(folder), "--controller", "nope", "--html", str(out)]) == 2
    assert "pid+g" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "missing")]) == 2


def test_visualize_from_args_writes_html_and_serves(tmp_path, monkeypatch, capsys):
    import argparse

    from ocr.viz.live import LiveViewer

    parser = argparse.ArgumentParser()
    add_viz_arguments(parser)
    arm, res = paper_circle_run()
    args = parser.parse_args(["--html", str(tmp_path / "v.html"), "--viz", "--speed", "3"])
    assert args.speed == 3.0 and args.port is None
    served = []
    monkeypatch.setattr(LiveViewer, "block", lambda self: (served.append(self), self.close()))
    visualize_from_args(args, arm, res)
    assert (tmp_path / "v.html").is_file()
    assert served and served[0].process.poll() is not None
    assert served[0].url in capsys.readouterr().out
    with pytest.raises(SystemExit):
        parser.parse_args(["--speed", "-1"])


def test_static_html_builder_runs_commands_in_order():
    meshcat = require_meshcat()
    mg = meshcat.geometry
    window = RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    vis["a/b"].set_object(mg.Box([1, 1, 1]))
    vis["a/b"].set_transform(np.eye(4))
    vis["a/c"].set_object(mg.Sphere(1.0))
    vis["a/c"].delete()
    kinds = [(c["type"], c["path"]) for c in html_commands(build_html(window))]
    assert kinds == [("set_object", "/meshcat/a/b"), ("set_transform", "/meshcat/a/b")]
