"""The full-matrix Cartesian PD (K_p, K_d, K_i as symmetric (m, m) matrices, issue 18).

Where the diagonal default K = ω² diag(Λ) is unstable as sampled, the default is K = ω² Λ
(ocr.control.defaults.pd_shape); anyone may give matrices. Checked here: the modes it places
(all at ω on an arm with n = m, unregularised), its validation (one-line GainError, a config
error naming the key), its closed-loop sensitivities and gradient against central differences
of the simulated loop (ocr verify's check) on arms with continuous joints (nq ≠ nv), a
prismatic one and redundant ones, and a run that uses it. The compiled periods' agreement
with the Python ones under full gains is in test_compiled_period.py and test_compiled_pid.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from ocr.checks.closed_loop import verify_closed_loop
from ocr.control.defaults import default_pid_gains, pd_shape, task_inertia_matrix
from ocr.control.gains import PIDGains
from ocr.control.loop_modes import loop_modes
from ocr.exceptions import ConfigError, GainError, OcrError
from ocr.experiments.config import parse_config
from ocr.experiments.runner import run_experiment
from ocr.experiments.toml_writer import dumps_toml
from ocr.kinematics import TaskKinematics
from ocr.robots import load_robot


@pytest.mark.parametrize("arm", ["paper-arm", "random-219", "random-382"])
def test_the_unregularised_full_pd_puts_every_task_mode_at_the_design_frequency(arm):
    """n = m, B = 0: Λ ẍ + 2ω Λ ẋ + ω² Λ x = 0 is ẍ + 2ω ẋ + ω² x = 0 on every axis: all 2m
    eigenvalues at −ω (a critically damped double root, to the root's conditioning)."""
    robot = load_robot(arm)
    q = robot.q_home
    lam = task_inertia_matrix(robot, q, regularisation=0.0)
    modes = loop_modes(robot, 625.0 * lam, 50.0 * lam, q)
    np.testing.assert_allclose(modes.eigenvalues.real, -25.0, rtol=1e-5)
    np.testing.assert_allclose(modes.eigenvalues.imag, 0.0, atol=1e-3)


@pytest.mark.parametrize(("value", "match"), [
    ([[1.0, 2.0], [0.0, 1.0]], "must be a symmetric matrix"),
    ([[1.0, 2.0], [2.0, 1.0]], "must be positive definite, but has the eigenvalue -1"),
    ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], "is a 2x3 matrix but needs 2x2"),
    ([[1.0, np.nan], [np.nan, 1.0]], "has a non-finite entry"),
])
def test_a_bad_gain_matrix_is_one_clear_line(value, match):
    with pytest.raises(GainError, match=match) as caught:
        PIDGains.create(2, value, 1.0)
    assert isinstance(caught.value, OcrError) and "\n" not in str(caught.value)


def test_a_semi_definite_damping_matrix_is_taken_and_an_integral_matrix_of_any_sign():
    g = PIDGains.create(2, [[2.0, 1.0], [1.0, 2.0]], [[1.0, 1.0], [1.0, 1.0]],
                        [[-1.0, 0.5], [0.3, 0.0]])
    assert g.full and g.kp.shape == g.kd.shape == g.ki.shape == (2, 2)
    assert not PIDGains.create(2, 1.0, 1.0).full


def _hold(arm, controllers, **control):
    robot = load_robot(arm)
    return {"experiment": {"duration": 0.2}, "control": control, "robot": {"name": arm},
            "trajectory": {"type": "constant",
                           "x": (TaskKinematics(robot).position(robot.q_home) + 0.01).tolist()},
            "controllers": controllers}


def test_a_config_takes_gain_matrices_and_says_which_key_is_wrong():
    robot = load_robot("planar-3dof")
    kp = (625.0 * task_inertia_matrix(robot)).tolist()
    table = _hold("planar-3dof", [{"type": "pid+g", "name": "full", "kp": kp,
                                   "kd": (np.asarray(kp) * 0.08).tolist()},
                                  {"type": "pid+g+oc", "name": "ours", "pd_shape": "full"}])
    run = run_experiment(parse_config(dumps_toml(table), source="full.toml"))
    assert all(s.status == "completed" for s in run.summaries.values())
    assert np.asarray(run.results["ours"].meta["controller"]["kp"]).shape == (2, 2)
    again = parse_config(run.effective, source="effective.toml")  # what ran, re-runnable
    assert np.asarray(again.controllers[1]["kp"]).shape == (2, 2)
    bad = _hold("planar-3dof", [{"type": "pid", "kp": [[1.0, 2.0], [3.0, 4.0]]}])
    with pytest.raises(ConfigError, match=r"controller 'pid'.*kp must be a symmetric matrix"):
        run_experiment(parse_config(dumps_toml(bad), source="bad.toml"))
    with pytest.raises(ConfigError, match=r"pd_shape.*must be one of 'auto', 'diagonal', 'full'"):
        parse_config(dumps_toml(_hold("planar-3dof", [{"type": "pid", "pd_shape": "round"}])),
                     source="bad.toml")


def test_the_shape_follows_the_sample_time_and_can_be_forced():
    robot = load_robot("random-382")
    assert pd_shape(robot, sample_time=1e-3) == "full"
    assert pd_shape(robot, sample_time=5e-4) == "diagonal"
    assert pd_shape(robot, sample_time=None) == "diagonal"
    assert default_pid_gains(robot, shape="diagonal").kp.ndim == 1
    assert default_pid_gains(load_robot("panda"), shape="full").kp.shape == (3, 3)
    with pytest.raises(GainError, match="pd_shape = 'round'"):
        pd_shape(robot, shape="round")


@pytest.mark.parametrize("arm", ["paper-arm", "planar-3dof", "kinova", "random-293",
                                 "random-382"])
def test_the_closed_loop_sensitivities_with_a_full_pd_are_the_finite_differences(arm):
    """ocr verify's rows (S_q, S_v, the gradient; the gradient rule and the scale-free one with
    gravity and, on the redundant arms, the null space) with K from the matrix Λ: kinova and
    random-293 have continuous joints (nq ≠ nv), random-382 prismatic ones."""
    robot = load_robot(arm)
    rows = verify_closed_loop(robot, pid=default_pid_gains(robot, shape="full"))
    assert len(rows) >= 6 and all(r.ok for r in rows), rows


def test_a_task_with_rotational_axes_keeps_the_diagonal_pd_and_the_run_warns():
    """random-4 on the pose task: the diagonal PD is unstable as sampled at 1 ms, but the full
    matrix was mixed on the pose family (docs/method.md), so auto stays diagonal there and the
    run's warning names the way out."""
    from ocr.control.defaults import task_inertia
    from ocr.control.loop_modes import SampledLoopWarning, sampled_radius, warn_sampled_loop
    from ocr.kinematics.tasks.registry import make_task

    robot = load_robot("random-4")
    task = make_task("pose", robot, "x y z rx ry rz")
    q = robot.q_home
    lam = task_inertia(robot, q, task=task)
    assert sampled_radius(robot, 625.0 * lam, 50.0 * lam, 1e-3, q, task=task) > 1.5
    assert pd_shape(robot, q, task, 1e-3) == "diagonal"
    full = default_pid_gains(robot, q=q, task=task, shape="full")
    assert sampled_radius(robot, full.kp, full.kd, 1e-3, q, task=task) <= 1 + 1e-6
    with pytest.warns(SampledLoopWarning, match='set pd_shape = "full"'):
        warn_sampled_loop(robot, "pid+g+oc", 625.0 * lam, 50.0 * lam, 1e-3, q, task=task)


def _study(tmp_path, controller, duration, cases):
    """A study file of one controller over ``cases`` (label: the robot table as TOML)."""
    first = next(iter(cases.values())).split('"')[1]
    lines = ['name = "scripts"', "[base.experiment]", f"duration = {duration}", "[base.robot]",
             f'name = "{first}"', "[grid]", f'controller = ["{controller}"]']
    for label, robot in cases.items():
        lines += ["[[grid.case]]", f'label = "{label}"', f"robot = {robot}"]
    study = tmp_path / "study.toml"
    study.write_text("\n".join(lines) + "\n")
    return study


def _script(name, *args, code=0):
    """scripts/NAME run with ``args`` in a subprocess; its exit code must be ``code``."""
    import subprocess
    import sys

    from conftest import REPO

    done = subprocess.run([sys.executable, str(REPO / "scripts" / name), *map(str, args)],
                          capture_output=True, text=True)
    assert done.returncode == code, done.stdout + done.stderr
    return done


def test_the_survey_script_names_the_cases_where_auto_chooses_the_full_matrix(tmp_path):
    """scripts/pd_shape_survey.py on a study of random-382 (position and pose) and panda: auto
    is full on random-382's position case only; ``--unstable`` also names the pose case of an
    arm whose diagonal pose PD is unstable as sampled (random-4)."""
    study = _study(tmp_path, "pid", 0.1, {"random-382": '{name = "random-382"}',
                                           "panda": '{name = "panda"}',
                                           "random-4-pose": '{name = "random-4", task = "pose", '
                                                            'axes = "x y z rx ry rz"}'})
    out = _script("pd_shape_survey.py", study).stdout
    assert out.strip().endswith("3 cases, full-matrix PD on 1: random-382"), out
    out = _script("pd_shape_survey.py", "--unstable", study).stdout
    assert out.strip().endswith("diagonal PD unstable as sampled on 2: random-382, "
                                "random-4-pose"), out


def test_the_loop_terms_script_prints_the_growth_rate_with_each_term_removed(tmp_path):
    """scripts/loop_terms.py (docs/comparison.md, random-263-zero) on a short planar-3dof run:
    one row per time, with |F_o| and four rates; a stable loop at rest is not growing; a case
    that is not in the study is a one-line error with exit code 2."""
    study = _study(tmp_path, "pid+g+oc", 0.2, {"planar": '{name = "planar-3dof"}'})
    done = _script("loop_terms.py", study, "planar", "default", "0.0", "0.1")
    rows = [line.split() for line in done.stdout.splitlines()[1:]]
    assert [r[0] for r in rows] == ["0.00", "0.10"], done.stdout
    assert all(len(r) == 6 for r in rows), done.stdout
    assert float(rows[0][2]) <= 1e-6, done.stdout  # at rest on its start: nothing grows
    forces = _script("loop_terms.py", "--forces", study, "planar", "default", "0.1").stdout
    stiff = [line for line in forces.splitlines() if "self-motion stiffness" in line]
    pulls = [line for line in forces.splitlines() if "joint damping (" in line]
    assert len(stiff) == 1 and len(pulls) == 1, forces
    assert float(stiff[0].split(":")[1].split(",")[0]) > 0, forces  # the posture holds it
    missing = _script("loop_terms.py", study, "nothing", "default", "0.1", code=2)
    assert missing.returncode == 2 and "no pid+g+oc run of nothing" in missing.stderr
    absent = _script("loop_terms.py", tmp_path / "none.toml", "planar", "default", "0.1", code=2)
    assert absent.stderr.startswith("loop_terms: ") and "Traceback" not in absent.stderr
