"""Orientation and pose tasks downstream of the controllers (issue 20): the experiment file and
CLI, the orientation paths, the log, the summaries, the one-line errors, and closed-loop runs."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from ocr.cli import main
from ocr.exceptions import AxesError, OcrError, TrajectoryError
from ocr.experiments.config import parse_config
from ocr.experiments.presets import default_config
from ocr.experiments.summary import summarize
from ocr.robots import RobotRef
from ocr.sim.task_paths import KeyOrientations, make_orientation, make_task_trajectory
from ocr.sim.task_setup import build_task, default_task_axes, task_of

POSE_FILE = """
[experiment]
name = "pose"
duration = {duration}

[robot]
name = "panda"
task = "{task}"
{axes}

[trajectory]
type = "circle"
radius = 0.03
plane = [0, 2]

[trajectory.orientation]
type = "keys"
turns = [[0, 0, 0], [0, 0, 0.1]]
duration = 0.2

[plant]
substeps = 1

[[controllers]]
type = "pid+g"
"""


def _start(task, q):
    task.measure(q)
    return task.data.oMf[task.frame_id].copy()


@pytest.fixture(scope="module")
def panda():
    ref = RobotRef.create("panda", task="pose")
    return ref, ref.load()


# -- the task of a run -----------------------------------------------------------------------


def test_a_pose_task_defaults_to_the_position_axes_and_the_turning_ones(panda):
    ref, robot = panda
    assert robot.axes == "xyz" and ref.model_axes is None
    task = task_of(ref, robot)
    assert task.kind == "pose" and task.labels == ("x", "y", "z", "rx", "ry", "rz")
    assert task.units == ("m",) * 3 + ("rad",) * 3
    planar = RobotRef.create("planar-3dof", task="pose").load()  # xz, turns about world y
    assert default_task_axes(planar, "pose") == "x z ry"
    assert default_task_axes(planar, "orientation") == "ry"


def test_pose_axes_keep_the_linear_letters_for_the_robot_model():
    ref = RobotRef.create("panda", task="pose", axes="xz ry")
    robot = ref.load()
    assert robot.axes == "xz" and task_of(ref, robot).labels == ("x", "z", "ry")
    assert RobotRef.create("panda", task="position").task is None  # the default, not stored


@pytest.mark.parametrize("kind, axes, words", [
    ("posture", None, "did you mean"),            # a typo of a task type
    ("pose", "xyz rq", "x, y, z, rx, ry, rz"),    # a bad token
    ("pose", "xyz", "no rotation axis"),          # a pose task without rotation
    ("orientation", "rx ry rz rx", "distinct"),   # repeated
])
def test_a_bad_task_or_axes_is_one_line_naming_the_way_out(panda, kind, axes, words):
    _, robot = panda
    with pytest.raises(AxesError) as info:
        build_task(robot, kind, axes)
    text = str(info.value)
    assert isinstance(info.value, OcrError) and "\n" not in text and words in text, text
    assert "--task" in text or "--axes" in text or "choose" in text


def test_the_cli_refuses_a_bad_task_with_exit_2(capsys):
    assert main(["run", "panda", "--task", "posse", "--duration", "0.01", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "pose" in err and "--task" in err, err
    assert main(["run", "panda", "--task", "pose", "--axes", "xyz rw", "--duration", "0.01",
                 "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--axes" in err, err


# -- trajectories ----------------------------------------------------------------------------


def test_key_orientation_rates_match_finite_differences_of_their_rotations():
    rng = np.random.default_rng(3)
    keys = np.array([pin.exp3(rng.normal(0, 0.6, 3)) for _ in range(3)])
    path = KeyOrientations(keys, [0.7, 1.1], hold=0.2)
    h = 1e-5
    for t in np.linspace(0.0, path.duration + 0.3, 41):
        tg, before, after = path(t), path(t - h), path(t + h)
        # ω from the rotations: Ṙ Rᵀ = [ω]×, by a central difference on SO(3) (world axes)
        omega = pin.log3(after.rotation @ before.rotation.T) / (2 * h)
        assert np.allclose(tg.angular_velocity, omega, atol=1e-6 * (1 + np.abs(omega).max()))
        alpha = (after.angular_velocity - before.angular_velocity) / (2 * h)
        assert np.allclose(tg.angular_acceleration, alpha, atol=1e-4)
    for i, key in enumerate(keys[1:]):  # at rest on every key
        at = path(path.starts[i] + path.durations[i])
        assert np.allclose(at.rotation, key, atol=1e-12) and not at.angular_velocity.any()


def test_orientation_tables_hold_fix_or_key_the_start_orientation():
    start = pin.exp3(np.array([0.3, -0.2, 1.0]))
    assert np.allclose(make_orientation(None, start)(5.0).rotation, start)
    turn = make_orientation({"type": "fixed", "turn": [0, 0, 0.5]}, start)(1.0).rotation
    assert np.allclose(pin.log3(turn @ start.T), [0, 0, 0.5])
    rpy = make_orientation({"type": "fixed", "rpy": [0.1, 0.2, 0.3]}, start)(0.0).rotation
    assert np.allclose(rpy, pin.rpy.rpyToMatrix(0.1, 0.2, 0.3))
    keys = make_orientation({"type": "keys", "turns": [[0, 0, 0], [0.2, 0, 0]],
                             "duration": 2.0}, start)
    assert np.allclose(keys(0.0).rotation, start) and np.allclose(
        pin.log3(keys(2.0).rotation @ start.T), [0.2, 0, 0])
    for bad, words in [({"type": "keys", "turns": [[0, 0, 0]], "duration": 1.0}, "two"),
                       ({"type": "fixd"}, "fixed"),
                       ({"type": "fixed", "turn": [0, 1]}, "3 finite numbers"),
                       ({"type": "fixed", "turn": [0, 0, 1], "rpy": [0, 0, 1]}, "exactly one")]:
        with pytest.raises(TrajectoryError, match=words):
            make_orientation(bad, start)


def test_a_pose_target_joins_the_position_path_and_the_orientation(panda):
    ref, robot = panda
    task = task_of(ref, robot)
    start = _start(task, robot.q_home)
    path = make_task_trajectory({"type": "circle", "radius": 0.05, "plane": [0, 2]}, task, start)
    target = path(0.3)
    assert np.allclose(target.rotation, start.rotation) and not target.angular_velocity.any()
    circle = path.position(0.3)
    assert np.allclose(target.x, circle.x) and np.allclose(target.xd, circle.xd)
    with pytest.raises(TrajectoryError, match="task = \"pose\""):
        make_task_trajectory({"type": "circle", "orientation": {}},
                             build_task(robot, "position"), start)


# -- the experiment file ---------------------------------------------------------------------


def test_the_default_pose_experiment_round_trips_through_its_file(panda):
    ref, _ = panda
    config = default_config(ref, controllers=("pid",), duration=1.0)
    assert config.robot["task"] == "pose" and config.robot["axes"] == "x y z rx ry rz"
    assert config.trajectory["orientation"] == {"type": "hold"}
    from ocr.experiments.toml_writer import dumps_toml
    again = parse_config(dumps_toml({"robot": config.robot, "trajectory": config.trajectory,
                                     "controllers": [{"type": "pid"}]}))
    assert again.robot == config.robot and again.trajectory == config.trajectory
    again_ref = RobotRef.from_table(again.robot)
    assert again_ref == RobotRef.from_table(config.robot)
    assert task_of(again_ref, again_ref.load()).labels == ("x", "y", "z", "rx", "ry", "rz")


def test_an_unknown_task_in_a_file_is_refused_in_one_line():
    with pytest.raises(OcrError) as info:
        parse_config(POSE_FILE.format(duration=0.1, task="posse", axes=""), "bad.toml")
    assert "\n" not in str(info.value) and "'pose'" in str(info.value)


# -- the summary -----------------------------------------------------------------------------


def _pose_result(k: int = 5, labels=("x", "y", "z", "rx", "ry", "rz")):
    from ocr.sim.simulate import SimResult

    m, n = len(labels), 7
    zeros = np.zeros((k, m))
    e_true = np.tile([0.001, 0.0, 0.0, 0.0, 0.0, 0.02][-m:], (k, 1))
    return SimResult("c", np.arange(k) * 0.1, np.zeros((k, 9)), np.zeros((k, n)), zeros, zeros,
                     zeros, zeros, zeros, np.zeros((k, n)), np.zeros((k, n)), np.zeros((k, n)),
                     np.zeros((k, n), dtype=bool), np.zeros(k), meta={"task": {"scale": 0.1}},
                     e_true=e_true, pose_d=np.zeros((k, 12)), angle=np.full(k, 0.02))


def test_error_figures_have_angle_panels(tmp_path):
    from matplotlib.figure import Figure

    from ocr.experiments import plots

    shown = []
    real = plots._save
    plots._save = lambda fig, path: (shown.append(fig), real(fig, path))[1]
    try:
        plots.plot_errors({"c": _pose_result(labels=("z", "rz"))}, ("z", "rz"),
                          tmp_path / "errors.png")
    finally:
        plots._save = real
    (fig,) = shown
    assert isinstance(fig, Figure) and (tmp_path / "errors.png").stat().st_size > 0
    labels = [ax.get_ylabel() for ax in fig.axes[::2]]
    assert labels == ["e_z = z_d - z [mm]", "e_rz (log R_d Rᵀ) [mrad]", "|log(R_d Rᵀ)| [mrad]"]


def test_a_pose_summary_is_per_axis_label_with_the_rotation_angle():
    res = _pose_result()
    labels = ("x", "y", "z", "rx", "ry", "rz")
    s = summarize(res, labels)
    assert list(s.error) == list(labels) and s.rotation_angle.rms == pytest.approx(0.02)
    assert s.worst_of("m") == pytest.approx(0.001) and s.worst_of("rad") == pytest.approx(0.02)
    assert s.worst_rms_second_half == pytest.approx(0.002)  # 0.02 rad weighed as 0.1 m/rad
    record = s.to_dict()
    assert record["rotation_angle"]["rms"] == pytest.approx(0.02) and record["scale"] == 0.1


# -- closed-loop runs ------------------------------------------------------------------------


def test_a_pose_run_end_to_end_from_the_cli(tmp_path, capsys):
    out = tmp_path / "pose"
    assert main(["run", "panda", "--task", "pose", "--controller", "pid+g", "--duration", "0.2",
                 "--out", str(out), "--quiet", "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "pose task, axes x y z rx ry rz" in text and "rot rms [mrad]" in text
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["axes"] == ["x", "y", "z", "rx", "ry", "rz"]
    assert summary["units"]["axes"] == {"x": "m", "y": "m", "z": "m", "rx": "rad", "ry": "rad",
                                        "rz": "rad"} and summary["units"]["rotation_angle"] == "rad"
    entry = summary["controllers"]["pid+g"]
    assert set(entry["error"]) == {"x", "y", "z", "rx", "ry", "rz"} and entry["scale"] == 0.1
    assert 0 < entry["rotation_angle"]["max"] < 0.05  # [rad]: the start orientation is held
    from ocr.experiments.results import read_results
    res = read_results(out)["pid+g"]
    assert res.e_true.shape == (201, 6) and res.pose_d.shape == (201, 12)
    assert res.meta["task"]["kind"] == "pose" and res.meta["robot"]["task"] == "pose"
    # the error the controller saw (exact encoder, same kinematics) is the true one
    assert np.allclose(res.e, res.e_true, atol=1e-12)
    # the saved config reruns the same task
    config = (out / "config.toml").read_text(encoding="utf-8")
    assert 'task = "pose"' in config and "[trajectory.orientation]" in config
    again = tmp_path / "again"
    assert main(["run", str(out / "config.toml"), "--duration", "0.05", "--out", str(again),
                 "--quiet", "--no-plots"]) == 0
    rerun = json.loads((again / "summary.json").read_text(encoding="utf-8"))["controllers"]
    assert rerun["pid+g"]["error"]["rx"]["max"] == pytest.approx(
        res.e_true[:51, 3].__abs__().max(), rel=1e-9)


def test_a_position_run_is_unchanged_by_an_explicit_position_task(tmp_path):
    args = ["--controller", "pid", "--duration", "0.1", "--quiet", "--no-plots"]
    assert main(["run", "panda", *args, "--out", str(tmp_path / "a")]) == 0
    assert main(["run", "panda", "--task", "position", *args, "--out", str(tmp_path / "b")]) == 0
    a, b = (json.loads((tmp_path / d / "summary.json").read_text(encoding="utf-8"))
            for d in "ab")
    for s in (a, b):
        for entry in s["controllers"].values():
            entry.pop("wall_time")
            entry.pop("real_time_factor")
    assert a["controllers"] == b["controllers"] and a["axes"] == "xyz"
    assert "rotation_angle" not in a["controllers"]["pid"] and "axes" not in a["units"]
    import numpy as _np
    with _np.load(tmp_path / "a" / "pid.npz") as data:
        assert "e_true" not in data.files and "pose_d" not in data.files


def _drift(run) -> float:
    """Largest rotation of the tool from its start orientation over a run [rad]."""
    res, robot = next(iter(run.results.values())), run.robot
    data = robot.model.createData()

    def rotation(q):
        pin.framesForwardKinematics(robot.model, data, q)
        return data.oMf[robot.frame_id].rotation.copy()

    start = rotation(res.q[0])
    return max(float(np.linalg.norm(pin.log3(start @ rotation(q).T))) for q in res.q)


def test_a_pose_task_holds_the_orientation_that_a_position_task_lets_drift():
    """Panda (7 joints), the default circle, pid+g+oc for 1 s: with a position task the tool
    turns by 82 mrad as the null space drifts; a pose task holding the start orientation keeps
    it within 1.5 mrad (measured; the margin asks for 4x), the position error staying below
    0.1 mm in both (second half of the second: 0.014 mm and 0.005 mm; the pose task's was
    0.080 mm with the inertia metric and the joint damping, docs/method.md)."""
    from ocr.experiments.runner import run_experiment

    runs = {task: run_experiment(default_config(RobotRef.create("panda", task=task),
                                                controllers=("pid+g+oc",), duration=1.0))
            for task in (None, "pose")}
    free, held = _drift(runs[None]), _drift(runs["pose"])
    assert held * 4 < free, (held, free)
    for run in runs.values():
        assert next(iter(run.summaries.values())).worst_of("m") < 1e-4


def test_an_orientation_run_needs_no_position_path(tmp_path, capsys):
    out = tmp_path / "orientation"
    assert main(["run", "planar-3dof", "--task", "orientation", "--controller", "pid+g",
                 "--duration", "0.3", "--out", str(out), "--quiet", "--no-plots"]) == 0
    assert "orientation task, axes ry" in capsys.readouterr().out
    config = (out / "config.toml").read_text(encoding="utf-8")
    assert 'type = "keys"' in config and 'type = "circle"' not in config
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["axes"] == ["ry"] and summary["units"]["axes"] == {"ry": "rad"}


def test_a_pose_task_without_room_for_a_rotation_names_the_axes_to_give():
    robot = RobotRef.create("paper-arm").load()
    with pytest.raises(AxesError, match="--axes 'x ry'"):
        build_task(robot, "pose")


def test_the_viewer_draws_the_target_and_tool_frames_of_a_pose_run():
    from ocr.viz.recording import RecordingWindow, record_animation
    from ocr.viz.scene import ArmScene, require_meshcat

    ref = RobotRef.create("planar-3dof", task="pose")
    robot = ref.load()
    task = task_of(ref, robot)
    path = make_task_trajectory({"type": "circle", "radius": 0.01}, task,
                                _start(task, robot.q_home))
    res = _pose_result(k=3, labels=task.labels)
    res.q = np.tile(robot.q_home, (3, 1))
    res.v = np.zeros((3, robot.nv))
    res.pose_d = np.array([np.concatenate([tg.x, tg.rotation.reshape(9)])
                           for tg in (path(t) for t in res.t)])
    window = RecordingWindow()
    scene = ArmScene(robot, require_meshcat().Visualizer(window=window), meshes=False)
    record_animation(scene, res, fps=10.0)
    assert scene.frames  # the triads were drawn
    tool = scene.tool_pose(robot.q_home)
    assert np.allclose(tool[:3, :3], res.pose_d[0, 3:].reshape(3, 3))  # held: start orientation


@pytest.mark.slow
def test_verify_closed_loop_on_a_pose_task_passes_and_names_it():
    """The closed-loop rows of ``ocr verify --task``: S and the gradient of both update rules
    with the pose task's errors, J, N and H, against differences of the simulated loop."""
    from ocr.checks import verify_closed_loop
    from ocr.kinematics.tasks import PoseTask
    from ocr.robots import load_robot

    arm = load_robot("planar-3dof")
    rows = verify_closed_loop(arm, task=PoseTask(arm, "xz ry"))
    assert len(rows) == 6 and all(r.ok for r in rows), [(r.quantity, r.rel_error) for r in rows]
    assert all("on the pose task" in r.quantity for r in rows)


@pytest.mark.slow
def test_ocr_verify_kinova_task_pose_passes_every_row(capsys):
    """The issue's check on an arm with continuous joints (nq = 9, nv = 6)."""
    assert main(["verify", "kinova", "--task", "pose"]) == 0
    out = capsys.readouterr().out
    assert "closed-loop (gauss-newton, g) on the pose task S_q" in out
    assert "all checks passed" in out


def test_rotational_default_gains_are_not_capped_at_the_wrist_roll():
    """The rotational axes of a pose task keep their own task inertia (regularised only): a
    wrist's roll is far lighter than its pitch (ur10 at home: 6e-4 against 0.078 kg m²), and
    the cap of 10 the linear axes keep tied the pitch gains to the roll's, leaving ur10's
    orientation loop at 5 rad/s with a damping ratio of 0.35, which pid+g+oc's task force
    drove unstable (test_ur10_pose_pid_g_oc_holds_within_its_limits)."""
    from ocr.control.defaults import task_inertia
    from ocr.kinematics.tasks import PoseTask, PositionTask
    from ocr.robots import load_robot

    arm = load_robot("ur10")
    lam = task_inertia(arm, task=PoseTask(arm))
    assert lam[3:].max() > 50.0 * lam[3:].min(), lam
    assert lam[:3].max() <= 10.0 * lam[:3].min() * (1 + 1e-12)  # the linear cap stays
    position = task_inertia(arm, task=PositionTask(arm, axes="xyz"))
    capped = task_inertia(arm, task=PoseTask(arm), rotational_conditioning=10.0)
    np.testing.assert_array_equal(capped[:3], lam[:3])  # the cap acts within a kind only
    assert np.all(position > 0)


@pytest.mark.slow
def test_ur10_pose_pid_g_oc_holds_within_its_limits():
    """ur10, the default pose path (circle, start orientation held), 3 s: with the rotational
    gains capped at 10x the wrist roll's, pid+g+oc's wrist ran away from 1 s on (1.1 rad at
    1.5 s, past its limits by 2.8 s) while pid+g held; now it stays within its limits and
    below pid+g on both kinds of axes (measured over 10 s: 0.119 mm / 1.18 mrad against pid+g's
    0.199 mm / 1.57 mrad)."""
    from ocr.experiments.runner import run_experiment

    run = run_experiment(default_config(RobotRef.create("ur10", task="pose"),
                                        controllers=("pid+g", "pid+g+oc"), duration=3.0))
    ours, ref = run.summaries["pid+g+oc"], run.summaries["pid+g"]
    assert ours.completed and ref.completed
    assert ours.max_limit_excess is None, ours.max_limit_excess
    assert ours.worst_of("m") < ref.worst_of("m"), (ours.worst_of("m"), ref.worst_of("m"))
    assert ours.worst_of("rad") < ref.worst_of("rad"), (ours.worst_of("rad"),
                                                        ref.worst_of("rad"))
    assert ours.worst_of("rad") < 0.01  # 10 mrad; it was above 1 rad


def test_optimiser_defaults_on_a_redundant_pose_task_keep_joint_terms_out_of_the_task():
    """On a task with rotational axes the null space of a 7-joint arm is its self-motion: its
    projector defaults to the kinematic metric (J P = 0: no posture force on the task at the
    slow rates of a path) and the joint damping B to zero (the projected damper B_n damps the
    self-motion; B dragged the task). A position task keeps the inertia metric and B."""
    from ocr.control.registry import controller_type
    from ocr.kinematics.tasks import PoseTask
    from ocr.robots import load_robot

    arm = load_robot("xarm7")
    ctype = controller_type("pid+g+oc")
    spec = {"name": "pid+g+oc", "type": "pid+g+oc"}
    pose = ctype.effective(arm, spec, arm.q_home, PoseTask(arm))
    position = ctype.effective(arm, spec, arm.q_home, None)
    assert pose["null_metric"] == "identity" and not np.any(pose["joint_damping"])
    assert position["null_metric"] == "inertia"
    assert np.all(np.asarray(position["joint_damping"]) > 0)
    given = ctype.effective(arm, {**spec, "joint_damping": [1.0] * 7}, arm.q_home, PoseTask(arm))
    assert list(given["joint_damping"]) == [1.0] * 7  # a given value wins
    pid_g = controller_type("pid+g").effective(arm, {"name": "p", "type": "pid+g"}, arm.q_home,
                                               PoseTask(arm))
    assert np.all(np.asarray(pid_g["joint_damping"]) > 0)  # no null-space term: B stays


@pytest.mark.slow
def test_xarm7_pose_pid_g_oc_beats_pid_g():
    """xarm7, the default pose path, 3 s: with the inertia metric and the joint damping the
    error grew from the start (17 mm and 250 mrad at 2.5 s) and the light roll then went
    unstable; without them pid+g+oc is below pid+g on both kinds of axes."""
    from ocr.experiments.runner import run_experiment

    run = run_experiment(default_config(RobotRef.create("xarm7", task="pose"),
                                        controllers=("pid+g", "pid+g+oc"), duration=3.0))
    ours, ref = run.summaries["pid+g+oc"], run.summaries["pid+g"]
    assert ours.completed and ours.max_limit_excess is None
    assert ours.worst_of("m") < ref.worst_of("m"), (ours.worst_of("m"), ref.worst_of("m"))
    assert ours.worst_of("rad") < ref.worst_of("rad"), (ours.worst_of("rad"),
                                                        ref.worst_of("rad"))
    assert ours.worst_of("m") < 1e-3  # 1 mm; it was above 10 mm
