"""Defaults that fit the arm (issue 18): the joint-limit feasibility of a path (bounded IK), the
default path fitted inside the limits, the warning and --strict on a user's path, and the
singular start."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import REPO, robot

from ocr.cli import main
from ocr.exceptions import ConfigError, TrajectoryError
from ocr.experiments.config import tomllib
from ocr.experiments.presets import default_config, fit_circle
from ocr.experiments.runner import build_robot, initial_configuration
from ocr.kinematics import TaskKinematics
from ocr.robots import load_robot
from ocr.sim.feasibility import (
    LIMIT_MARGIN,
    FeasibilityWarning,
    check_feasible,
    ensure_feasible,
)
from ocr.sim.posture import SingularStartWarning, start_conditioning, warn_singular_start
from ocr.sim.trajectories import Circle
from ocr.sim.trajectory_spec import make_trajectory

PAPER_URDF = REPO / "robots" / "paper_arm.urdf"
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p)}

# Revolute (about y) - prismatic (along the link) - revolute (about y), in the x-z plane.
RPR_URDF = """<?xml version="1.0"?>
<robot name="rpr">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.1 0 0"/><mass value="1.0"/>
    <inertia ixx="0.001" iyy="0.004" izz="0.004" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.1 0 0"/><mass value="0.6"/>
    <inertia ixx="0.001" iyy="0.003" izz="0.003" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.1 0 0"/><mass value="0.4"/>
    <inertia ixx="0.001" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tip"/>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="50" velocity="3"/></joint>
  <joint name="slide" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.2 0 0"/><axis xyz="1 0 0"/>
    <limit lower="{lo}" upper="{hi}" effort="100" velocity="1"/></joint>
  <joint name="wrist" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.2 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="20" velocity="3"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0.2 0 0"/></joint>
</robot>
"""


def _default_path(name: str):
    """The arm, start posture and trajectory of `ocr run NAME`'s default experiment."""
    cfg = default_config(name)
    arm = build_robot(cfg)
    q0 = initial_configuration(arm, cfg.robot)
    return arm, q0, make_trajectory(cfg.trajectory, arm.m, TaskKinematics(arm).position(q0)), cfg


def _narrowed(arm, joint: str, half: float):
    """The arm with one joint's limits narrowed to home ± half [rad or m]."""
    model = arm.model.copy()
    i = model.joints[model.getJointId(joint)].idx_q
    lo, hi = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    lo[i], hi[i] = arm.q_home[i] - half, arm.q_home[i] + half
    model.lowerPositionLimit, model.upperPositionLimit = lo, hi
    return arm.with_model(model)


def _rpr(tmp_path: Path, lo: float = -0.15, hi: float = 0.15):
    path = tmp_path / f"rpr_{lo}_{hi}.urdf"
    path.write_text(RPR_URDF.format(lo=lo, hi=hi), encoding="utf-8")
    return load_robot(path, axes="xz", q_home=np.array([0.3, 0.0, 0.8]))


@pytest.mark.parametrize("name", ["paper-arm", "planar-3dof", "panda"])
def test_the_default_circle_of_a_bundled_arm_is_feasible_with_its_margin(name):
    arm, q0, path, cfg = _default_path(name)
    found = check_feasible(arm, path, cfg.duration, q0, margin=LIMIT_MARGIN)
    assert found.feasible and found.miss < 1e-3, found.describe()
    assert found.margin >= LIMIT_MARGIN - 1e-9 and found.joint is None
    assert found.q.shape == (200, arm.nq) and found.errors.shape == found.times.shape == (200,)
    # the bundled default was already feasible: kept as it was (the golden records agree)
    assert cfg.experiment["description"].endswith(" m through the start position")
    assert "q0" not in cfg.robot and "start" not in cfg.experiment


def test_the_check_costs_a_bounded_number_of_kinematics_evaluations(monkeypatch):
    """The IK's work: at most 40 Newton steps at the first sample and 6 at each later one, and
    on a path it follows, about one per sample (it stops once the miss is 5 % of the
    tolerance: 433 kinematics evaluations for 200 samples on Panda). A count, not a timing
    (speed is for benchmarks; about 0.1 s on Panda)."""
    import ocr.sim.feasibility as feasibility

    arm, q0, path, cfg = _default_path("panda")
    calls = []
    error = feasibility._Solver.error
    monkeypatch.setattr(feasibility._Solver, "error",
                        lambda self, q, target: calls.append(1) or error(self, q, target))
    found = check_feasible(arm, path, cfg.duration, q0)
    samples = len(found.times)
    assert found.feasible and 0 < len(calls) <= (1 + 40) + (samples - 1) * (1 + 6)
    assert len(calls) <= 3 * samples, f"{len(calls)} evaluations for {samples} samples"


def test_tightened_limits_make_the_path_infeasible_and_name_the_joint():
    arm, q0, path, cfg = _default_path("paper-arm")
    found = check_feasible(_narrowed(arm, "joint1", 0.05), path, cfg.duration, q0)
    assert not found.feasible and found.miss > 0.02
    assert found.joint == "joint1" and found.side in ("lower", "upper") and found.overshoot > 0.1
    assert "joint1" in found.describe() and "mm at t = " in found.describe()
    panda, q0, path, cfg = _default_path("panda")
    tight = panda.model.copy()
    tight.lowerPositionLimit = np.maximum(tight.lowerPositionLimit, panda.q_home - 0.05)
    tight.upperPositionLimit = np.minimum(tight.upperPositionLimit, panda.q_home + 0.05)
    found = check_feasible(panda.with_model(tight), path, cfg.duration, q0)
    assert not found.feasible and found.joint in panda.joint_names


def test_continuous_joints_nq_differs_from_nv():
    arm, q0, path, cfg = _default_path("kinova")
    assert arm.nq != arm.nv
    found = check_feasible(arm, path, cfg.duration, q0, margin=LIMIT_MARGIN)
    assert found.feasible and found.q.shape[1] == arm.nq
    pairs = [j.idx_q for j in arm.model.joints[1:] if j.nq == 2]
    assert pairs  # (cos, sin) of each continuous joint stay unit through the IK's integration
    for i in pairs:
        assert np.allclose(np.linalg.norm(found.q[:, i:i + 2], axis=1), 1.0)


def test_a_prismatic_joint_at_its_limit_is_named_in_metres(tmp_path):
    arm = _rpr(tmp_path)
    x0 = TaskKinematics(arm).position(arm.q_home)
    small = Circle(x0 - np.array([0.03, 0.0]), 0.03, 1.0)
    assert check_feasible(arm, small, 7.0, arm.q_home).feasible
    short = _rpr(tmp_path, -0.005, 0.005)
    radial = (x0 - np.array([0.0, 0.0])) / np.linalg.norm(x0)
    outward = Circle(x0 + 0.1 * radial, 0.1, 1.0, phase=float(np.arctan2(-radial[1], -radial[0])))
    found = check_feasible(short, outward, 7.0, short.q_home)
    assert not found.feasible and found.joint == "slide", found
    with pytest.warns(FeasibilityWarning, match=r"slide is at its upper limit .* m more"):
        ensure_feasible(short, outward, 7.0, short.q_home)
    with pytest.raises(TrajectoryError, match="slide.*--strict"):
        ensure_feasible(short, outward, 7.0, short.q_home, strict=True)


def test_fit_circle_shrinks_until_feasible_and_refuses_when_nothing_fits():
    arm = _narrowed(robot("paper-arm"), "joint1", 0.2)
    x0 = TaskKinematics(arm).position(arm.q_home)
    table, text = fit_circle(arm, x0, 0.0305, 10.0)
    assert table["radius"] < 0.0305 and "shrunk from 0.0305 m" in text and "joint1" in text
    path = make_trajectory(table, arm.m, x0)
    assert check_feasible(arm, path, 10.0, arm.q_home, margin=LIMIT_MARGIN).feasible
    stuck = _narrowed(robot("paper-arm"), "joint1", 1e-4)
    with pytest.raises(ConfigError, match=r"--radius.*--q0") as info:
        fit_circle(stuck, x0, 0.0305, 10.0)
    assert "\n" not in str(info.value)


def _narrow_paper_file(tmp_path: Path) -> Path:
    """A configuration on a copy of the paper arm whose shoulder has ±0.05 rad about q0."""
    text = PAPER_URDF.read_text(encoding="utf-8").replace(
        'lower="-3.141592653589793" upper="3.141592653589793"', 'lower="-1.1" upper="-1.0"', 1)
    (tmp_path / "narrow.urdf").write_text(text, encoding="utf-8")
    config = tmp_path / "narrow.toml"
    config.write_text('[experiment]\nduration = 2.0\n[robot]\npath = "narrow.urdf"\n'
                      'q0 = [-1.05, 1.5708]\n[trajectory]\ntype = "circle"\nradius = 0.03\n'
                      'plane = [0, 1]\n[[controllers]]\ntype = "pid"\n', encoding="utf-8")
    return config


def test_strict_refuses_an_infeasible_file_in_one_line(tmp_path):
    config = _narrow_paper_file(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "ocr.cli", "run", str(config), "--strict",
                           "--quiet", "--no-plots", "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, env=ENV, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("ocr: error: the path cannot be followed inside the joint limits")
    assert "joint1" in lines[0] and "t = " in lines[0] and not (tmp_path / "out").exists()


def test_an_infeasible_file_warns_with_the_joint_and_the_run_goes_on(tmp_path, capsys):
    config = _narrow_paper_file(tmp_path)
    code = main(["run", str(config), "--quiet", "--no-plots", "--duration", "0.2",
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 0 and (tmp_path / "out" / "summary.json").exists()
    assert "ocr: warning: the path cannot be followed inside the joint limits" in err
    assert "joint1 is at its" in err and "t = " in err


def test_a_stretched_default_start_is_moved_and_written_to_the_config(tmp_path, capsys):
    arm = load_robot(PAPER_URDF)
    assert start_conditioning(arm, pin.neutral(arm.model)).kind == "arm stretched"
    code = main(["run", str(PAPER_URDF), "--controller", "pid", "--duration", "0.1", "--quiet",
                 "--no-plots", "--out", str(tmp_path / "out")])
    out = capsys.readouterr()
    assert code == 0 and "warning" not in out.err
    line = next(x for x in out.out.splitlines() if x.startswith("start: "))
    assert line.startswith("start: moved from q = 0 (singular: arm stretched) to q = (")
    assert line.endswith(")") and "\n" not in line
    saved = tomllib.loads((tmp_path / "out" / "config.toml").read_text(encoding="utf-8"))
    q0 = np.array(saved["robot"]["q0"])
    assert not start_conditioning(arm, q0).singular
    lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    margin = LIMIT_MARGIN * (hi - lo)
    assert np.all(q0 >= lo + margin) and np.all(q0 <= hi - margin)


def test_a_users_singular_q0_warns_and_is_kept(tmp_path, capsys):
    code = main(["run", "planar-3", "--q0", "0,0,0", "--controller", "pid", "--duration", "0.1",
                 "--quiet", "--no-plots", "--out", str(tmp_path / "out")])
    out = capsys.readouterr()
    assert code == 0 and "start: " not in out.out
    assert "ocr: warning: the start posture q = 0 is singular (arm stretched" in out.err
    assert "--q0 " in out.err
    saved = tomllib.loads((tmp_path / "out" / "config.toml").read_text(encoding="utf-8"))
    assert saved["robot"]["q0"] == [0.0, 0.0, 0.0]
    arm = robot("planar-3")
    with pytest.warns(SingularStartWarning):
        assert warn_singular_start(arm, pin.neutral(arm.model)).singular
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not warn_singular_start(arm, arm.q_home).singular


def test_an_arm_poorly_conditioned_everywhere_keeps_its_home_and_says_so():
    """random-163 (seed held out from the defaults' development): two parallel z joints leave
    one task direction weak everywhere, σ_min/reach at most 0.028 over 300 random postures and
    0.028 at home. Moving the start gains nothing: it is kept, with a note, and the warning
    does not suggest a --q0 that is no better."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cfg = default_config("random-163")
    assert "q0" not in cfg.robot
    assert cfg.experiment["start"].startswith("kept at q = (1.95, -0.562, 1.58")
    assert "no posture tried near it is better conditioned" in cfg.experiment["start"]
    arm = load_robot("random-163")
    with pytest.warns(SingularStartWarning, match="no posture tried near it reaches 0.05"):
        warn_singular_start(arm, arm.q_home)


def test_a_start_moved_but_still_singular_says_how_singular():
    """random-120-zero (held out) is stretched at q = 0; the best posture found near it is at
    σ_min/reach 0.040, better than 0 but below 0.05: the note says so."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cfg = default_config("random-120-zero")
    note = cfg.experiment["start"]
    assert note.startswith("moved from q = 0 (singular: arm stretched)") and "q0" in cfg.robot
    assert "still singular (σ_min/reach 0.040, home 0.000)" in note
