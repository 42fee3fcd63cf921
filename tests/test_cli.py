"""The command line through ``main(argv)``: subcommands, and bad input as one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import DATA, REPO

from ocr.cli import main
from ocr.experiments.toml_writer import dumps_toml
from ocr.kinematics import TaskKinematics
from ocr.robots import load_robot

PAPER_URDF = (REPO / "robots" / "paper_arm.urdf").read_text()


def _error(capsys) -> str:
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1, captured.err  # one line, no traceback
    assert lines[0].startswith("ocr: error: ")
    assert "Traceback" not in captured.err + captured.out
    return lines[0]


def test_robots_lists_every_builtin(capsys):
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    for name in ("paper-arm", "planar-3dof", "panda", "kinova", "ur5", "double_pendulum"):
        assert name in out
    assert "panda_hand_tcp" in out  # default frame shown


def test_inspect_shows_joints_frames_and_masses(capsys):
    assert main(["inspect", "kinova"]) == 0
    out = capsys.readouterr().out
    assert "nq = 9, nv = 6" in out and "j2s6s200_joint_1" in out and "RUBZ" in out
    assert "frames (" in out and "j2s6s200_end_effector" in out


@pytest.mark.parametrize("robot", ["paper-arm", pytest.param("kinova", marks=pytest.mark.slow),
                                   pytest.param(str(DATA / "mixed_joints.urdf"),
                                                marks=pytest.mark.slow)])
def test_verify_passes_on_sound_arms(robot, capsys):
    assert main(["verify", robot, "--samples", "2"]) == 0
    out = capsys.readouterr().out
    assert "closed-loop S_q" in out and "all checks passed" in out


def test_verify_fails_when_a_derivative_is_wrong(monkeypatch, capsys):
    """Break N on purpose: verify must notice and exit 1."""
    from ocr.kinematics import task

    original = task.TaskKinematics.compute

    def broken(self, q, v):
        state = original(self, q, v)
        return state._replace(N=state.N * 1.01)

    monkeypatch.setattr(task.TaskKinematics, "compute", broken)
    assert main(["verify", "paper-arm", "--samples", "2", "--no-closed-loop"]) == 1
    out = capsys.readouterr().out
    assert "FAIL" in out and "FAILED: N = d(J qdot)/dq" in out
    assert "try: an analytical derivative disagrees" in out


def _write(tmp_path: Path, text: str, name: str = "arm.urdf") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


BAD_URDFS = {
    "empty": ("", "empty"),
    "not-xml": ("this is not a robot", "XML"),
    "truncated": (PAPER_URDF[: len(PAPER_URDF) // 2], "line"),
    "dangling-parent": (PAPER_URDF.replace('<parent link="link1" />', '<parent link="lnk1" />'),
                        "lnk1"),
    "no-movable-joint": (PAPER_URDF.replace('type="revolute"', 'type="fixed"'), "movable"),
    "negative-mass": (PAPER_URDF.replace('<mass value="0.6" />', '<mass value="-0.6" />'), "mass"),
    "zero-axis": (PAPER_URDF.replace('<axis xyz="0 -1 0" />', '<axis xyz="0 0 0" />', 1), "axis"),
    "nan": (PAPER_URDF.replace('<mass value="0.7" />', '<mass value="nan" />'), "nan"),
    "bomb": ('<?xml version="1.0"?><!DOCTYPE r [<!ENTITY a "aaaaaaaaaa">'
             '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]><robot name="r">&b;</robot>',
             "entit"),
}


@pytest.mark.parametrize("case", sorted(BAD_URDFS))
def test_bad_urdf_is_a_one_line_error_with_exit_code_2(case, tmp_path, capsys):
    text, word = BAD_URDFS[case]
    assert text != PAPER_URDF  # the mutation really applied
    assert main(["inspect", _write(tmp_path, text)]) == 2
    assert word.lower() in _error(capsys).lower()


def test_non_positive_definite_inertia(tmp_path, capsys):
    text = PAPER_URDF.replace('iyy="0.01684"', 'iyy="-0.01684"', 1)
    assert text != PAPER_URDF
    assert main(["verify", _write(tmp_path, text)]) == 2
    assert "inertia" in _error(capsys).lower()


def test_missing_file(capsys):
    assert main(["inspect", "/nonexistent/arm.urdf"]) == 2
    assert "arm.urdf" in _error(capsys)


def test_unknown_robot_lists_close_names(capsys):
    assert main(["inspect", "pandaa"]) == 2
    assert "panda" in _error(capsys)


def test_unknown_frame_lists_frames(capsys):
    assert main(["inspect", "paper-arm", "--frame", "tool"]) == 2
    message = _error(capsys)
    assert "'tool'" in message and "tip" in message and "link2" in message


@pytest.mark.parametrize(("axes", "word"), [("xw", "subset"), ("xyz", "at most 2"),
                                            ("xx", "subset")])
def test_bad_task_axes(axes, word, capsys):
    assert main(["inspect", "paper-arm", "--axes", axes]) == 2
    assert word in _error(capsys)


def test_bad_lock_joint(capsys):
    assert main(["inspect", "panda", "--lock", "elbow"]) == 2
    assert "elbow" in _error(capsys)


def test_run_robot_end_to_end(tmp_path, capsys):
    out = tmp_path / "res"
    assert main(["run", "paper-arm", "--duration", "0.5", "--out", str(out), "--quiet",
                 "--no-plots"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["controllers"]) == {"pid", "pid+oc"}
    # Never overwritten silently: the second run refuses before simulating.
    assert main(["run", "paper-arm", "--duration", "0.5", "--out", str(out), "--quiet"]) == 2
    assert "--overwrite" in _error(capsys)


def test_run_raw_urdf_and_config_file(tmp_path, capsys):
    out = tmp_path / "raw"
    assert main(["run", str(DATA / "mixed_joints.urdf"), "--duration", "0.3", "--out",
                 str(out), "--quiet", "--no-plots", "--controller", "pid+g"]) == 0
    config = out / "config.toml"
    assert config.exists()
    again = tmp_path / "again"
    assert main(["run", str(config), "--out", str(again), "--quiet", "--no-plots",
                 "--duration", "0.3"]) == 0
    assert (again / "pid+g.csv").exists() or (again / "pid_g.csv").exists()


def test_run_config_with_unknown_key_is_refused(tmp_path, capsys):
    from ocr.experiments.presets import paper_config

    bad = paper_config().text.replace("sample_time = 0.001", "sample_tim = 0.001")
    path = tmp_path / "bad.toml"
    path.write_text(bad)
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "did you mean 'sample_time'" in _error(capsys)


def test_reproduce_end_to_end_on_a_short_horizon(tmp_path, capsys):
    out = tmp_path / "paper"
    assert main(["reproduce", "--out", str(out), "--duration", "1.0", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "pid+oc" in text and "vs pid" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controllers"]["pid+oc"]["status"] == "completed"
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert {"path.png", "errors.png", "torques.png"} <= set(figures)


def test_unknown_controller_type(capsys):
    assert main(["run", "paper-arm", "--controller", "lqr", "--out", "/tmp/never"]) == 2
    assert "lqr" in _error(capsys)


def test_run_panda_end_to_end(tmp_path):
    out = tmp_path / "panda"
    assert main(["run", "panda", "--duration", "0.3", "--out", str(out), "--quiet",
                 "--no-plots", "--controller", "pid+oc,osc"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["axes"] == "xyz" and len(summary["joints"]) == 7
    assert summary["controllers"]["osc"]["status"] == "completed"


def test_ctrl_c_keeps_what_was_computed(tmp_path, monkeypatch, capsys):
    """Interrupt the first controller's run: its samples so far are saved, exit code 130."""
    from ocr.experiments.results import read_results
    from ocr.sim.plant import Plant

    original, calls = Plant.step, {"n": 0}

    def interrupted(self, q, v, tau, dt):
        calls["n"] += 1
        if calls["n"] == 300:
            raise KeyboardInterrupt
        return original(self, q, v, tau, dt)

    monkeypatch.setattr(Plant, "step", interrupted)
    out = tmp_path / "partial"
    assert main(["reproduce", "--out", str(out), "--duration", "2.0", "--quiet",
                 "--no-plots"]) == 130
    results = read_results(out)
    assert list(results) == ["pid"]  # the second controller was not started
    assert results["pid"].status == "interrupted" and len(results["pid"].t) == 300
    assert "interrupted" in capsys.readouterr().err


@pytest.mark.parametrize("robot", ["paper-arm", "panda", str(DATA / "mixed_joints.urdf")])
def test_run_with_an_html_recording(robot, tmp_path):
    """`ocr run ROBOT --html FILE` on a bundled arm, a meshed arm and a raw URDF path."""
    html = tmp_path / "run.html"
    assert main(["run", robot, "--duration", "0.3", "--out", str(tmp_path / "r"), "--quiet",
                 "--no-plots", "--controller", "pid+oc", "--html", str(html)]) == 0
    text = html.read_text()
    assert "<html" in text.lower() and "animation" in text.lower()
    assert html.stat().st_size > 10_000


@pytest.mark.parametrize(
    ("argv", "word"),
    [
        (["run", "paper-arm", "--q0", "a,b"], "--q0"),
        (["run", "paper-arm", "--q0", "1,2,3"], "2 numbers"),
        (["run", "paper-arm", "--sample-time", "0"], "sample_time"),
        (["run", "paper-arm", "--duration", "0"], "duration"),
        (["run", "paper-arm", "--torque-limit", "-2"], "torque limit"),
        (["run", "paper-arm", "--radius", "-1"], "radius"),
        (["run", "paper-arm", "--gravity", "1,2"], "--gravity"),
        (["run", "paper-arm", "--trajectory", "paper", "--axes", "x"], "2 task axes"),
        (["reproduce", "--duration", "-1"], "duration"),
        (["run", "missing.toml"], "no such configuration file"),
        (["inspect", "/"], "directory"),
        (["replay", "/nonexistent-results"], "does not exist"),
        (["sweep", "no-such-study"], "unknown study"),
    ],
)
def test_bad_command_line_values_are_one_line_errors(argv, word, tmp_path, capsys):
    assert main([*argv, *(["--out", str(tmp_path / "o")] if argv[0] in ("run", "reproduce")
                          else [])]) == 2
    assert word in _error(capsys)
    assert not (tmp_path / "o").exists()  # nothing written


def test_detail_prints_axes_joints_and_redundancy_in_100_columns(tmp_path, capsys):
    assert main(["run", "planar-3dof", "--duration", "0.3", "--controller", "pid,pid+g+oc",
                 "--detail", "--out", str(tmp_path / "d"), "--quiet", "--no-plots"]) == 0
    out = capsys.readouterr().out
    assert "tau_peak [N m]" in out and "self-motion [rad]" in out and "rms 2nd half" in out
    assert max(len(line) for line in out.splitlines() if not line.startswith("results")) <= 100


@pytest.mark.parametrize("robot", ["planar-3dof", "kinova"])
def test_verify_shows_gravity_and_null_space_rows(robot, capsys):
    assert main(["verify", robot, "--samples", "2", "--no-closed-loop"]) == 0
    out = capsys.readouterr().out
    assert "dg/dq (gravity feed-forward)" in out
    assert "d(tau_n)/dq (null space, projector derivative)" in out


@pytest.mark.parametrize(("target", "row"), [
    ("ocr.control.nullspace.GravityTerm", "dg/dq"),
    ("ocr.control.nullspace.NullSpaceTerm", "d(tau_n)/dq"),
])
def test_verify_fails_when_gravity_or_the_projector_derivative_is_wrong(target, row, monkeypatch,
                                                                         capsys):
    """Scale the analytical derivative of one term by 1.01: its row must fail."""
    import importlib

    module, name = target.rsplit(".", 1)
    cls = getattr(importlib.import_module(module), name)
    original = cls.evaluate

    def broken(self, *args):
        value, derivative, *rest = original(self, *args)
        return (value, derivative * 1.01, *rest)

    monkeypatch.setattr(cls, "evaluate", broken)
    assert main(["verify", "planar-3dof", "--samples", "2", "--no-closed-loop"]) == 1
    out = capsys.readouterr().out
    assert f"FAILED: {row}" in out


MIMIC_ARM = """<robot name="mimic">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><origin xyz="0.1 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><mass value="1"/><origin xyz="0.1 0 0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l3"><inertial><mass value="0.5"/><origin xyz="0.05 0 0"/>
    <inertia ixx="0.005" iyy="0.005" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.2 0 0"/><axis xyz="0 1 0"/><mimic joint="j2" multiplier="-1"/>
    <limit lower="-2" upper="2" effort="10" velocity="5"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0.1 0 0"/></joint>
</robot>
"""


def test_the_yourdfpy_crosscheck_moves_mimic_joints_as_ocr_does(tmp_path):
    """ocr moves a mimic joint on its own (with a warning); the second parser must too, or the
    frames differ by the mimic joint's stroke (baxter's finger tips: 1.59 m)."""
    import warnings

    from ocr.checks.crosscheck import crosscheck_forward_kinematics
    from ocr.robots import load_robot

    path = tmp_path / "mimic.urdf"
    path.write_text(MIMIC_ARM)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        arm = load_robot(str(path), frame="tip")
    check = crosscheck_forward_kinematics(arm)
    assert check is not None and check.ok, check


def test_run_says_when_the_defaults_lengthen_the_time_constant(tmp_path, capsys):
    """random-219 (n = m) has a slow PD mode: the default T_c is 73 ms, and `ocr run` says so;
    rerun from the written config, the value is given and nothing is said."""
    out = tmp_path / "r"
    assert main(["run", "random-219", "--controller", "pid,pid+g+oc", "--duration", "0.05",
                 "--out", str(out), "--quiet", "--no-plots"]) == 0
    said = [line for line in capsys.readouterr().out.splitlines()
            if line.startswith("time constant:")]
    assert len(said) == 1 and "pid+g+oc 73 ms" in said[0], said
    assert main(["run", str(out / "config.toml"), "--out", str(tmp_path / "again"), "--quiet",
                 "--no-plots"]) == 0
    assert "time constant:" not in capsys.readouterr().out
    assert main(["run", "paper-arm", "--controller", "pid+g+oc", "--duration", "0.05",
                 "--out", str(tmp_path / "p"), "--quiet", "--no-plots"]) == 0
    assert "time constant:" not in capsys.readouterr().out


def test_inspect_gives_the_default_pds_slowest_mode_and_time_constant(capsys):
    assert main(["inspect", "random-219"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("default PD"))
    assert "8.25 rad/s" in line and "2.72/s" in line and "73 ms" in line, line
    assert main(["inspect", "panda"]) == 0  # redundant: 20 ms whatever its modes
    out = capsys.readouterr().out
    assert "time constant 20 ms; stable as sampled at 1 ms" in out


def _diagonal_382(tmp_path, *controllers):
    """An experiment file: random-382 holding its home, ``controllers`` with the diagonal PD."""
    robot = load_robot("random-382")
    table = {"experiment": {"duration": 0.05}, "robot": {"name": "random-382"},
             "trajectory": {"type": "constant",
                            "x": TaskKinematics(robot).position(robot.q_home).tolist()},
             "controllers": [{"type": c, "name": c, "pd_shape": "diagonal"} if c != "osc"
                             else {"type": c, "name": c} for c in controllers]}
    path = tmp_path / "diagonal.toml"
    path.write_text(dumps_toml(table))
    return path


def test_inspect_and_run_say_when_a_pd_is_unstable_as_sampled(capsys, tmp_path):
    """random-382: the diagonal PD has a damping mode at 3.1/T_s (docs/comparison.md), so the
    default is the full matrix, and inspect says both; a run given the diagonal one warns per
    controller and goes on; the default run does not warn."""
    assert main(["inspect", "random-382"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("default PD"))
    assert "ms; stable as sampled at 1 ms; full-matrix K from Λ, as the diagonal one is " \
           "UNSTABLE as sampled at 1 ms (x2.1 per period; stable from 0.64 ms)" in line, line
    assert main(["run", str(_diagonal_382(tmp_path, "pid", "osc")), "--out",
                 str(tmp_path / "r"), "--quiet", "--no-plots"]) == 0
    said = [x for x in capsys.readouterr().err.splitlines() if "unstable as sampled" in x]
    assert len(said) == 1 and said[0].startswith("ocr: warning: controller 'pid': "), said
    assert said[0].endswith("or the sample time to 0.64 ms or less"), said  # (osc: no Cartesian PD)
    assert main(["run", "random-382", "--controller", "pid,pid+g+oc", "--duration", "0.05",
                 "--out", str(tmp_path / "d"), "--quiet", "--no-plots"]) == 0
    said = capsys.readouterr()
    assert "unstable as sampled" not in said.err
    assert "PD: the full matrix K = ω² Λ(q0) for pid, pid+g+oc (the diagonal default is " \
           "unstable as sampled on this arm" in said.out, said.out
    assert main(["run", str(_diagonal_382(tmp_path, "pid")), "--out", str(tmp_path / "g"),
                 "--quiet", "--no-plots"]) == 0
    assert "PD: the full matrix" not in capsys.readouterr().out  # pd_shape given: not said


def test_verify_says_when_it_softens_a_pd_unstable_as_sampled_and_passes(capsys, tmp_path):
    assert main(["verify", str(_diagonal_382(tmp_path, "pid+g+oc")), "--samples", "2"]) == 0
    out = capsys.readouterr().out
    assert "closed-loop check: the PD is unstable as sampled at 1 ms here; its bandwidth is " \
           "halved 1x" in out, out
    assert "all checks passed" in out, out
    assert main(["verify", "random-382", "--samples", "2"]) == 0  # the default: full, stable
    out = capsys.readouterr().out
    assert "softens" not in out and "halved" not in out and "all checks passed" in out, out
