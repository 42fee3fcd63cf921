"""The random-arm family (``random-SEED``): reproducible, physically valid, covering what issue 18
lists, sized from gravity, and usable by name everywhere a robot is named."""

from __future__ import annotations

import hashlib
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections import Counter
from functools import cache

import numpy as np
import pinocchio as pin
import pytest
from conftest import REPO

from ocr.exceptions import OcrError, RobotError, UnknownRobotError
from ocr.robots import get_spec, load_robot
from ocr.robots.random_arm import (
    DEFAULT_FAMILY,
    RandomArmFamily,
    random_arm,
    random_arm_urdf,
    random_family,
)
from ocr.robots.urdf_check import check_urdf_text

SEEDS = range(100)
# The sha256 of random-0's URDF text. If this changes, either the generator changed on purpose
# (update it and say so in CHANGELOG.md: the family's arms are different) or a numpy/Pinocchio
# version or platform draws differently, which breaks the promise "same seed, same arm".
RANDOM_0_SHA256 = "ddeb6223bb17c5874b95908d1f1ecd343968f6e3148c25bde90c2fa70d8a24e3"


@cache
def arms():
    return [random_arm(s) for s in SEEDS]


@cache
def model(seed: int) -> pin.Model:
    return pin.buildModelFromXML(random_arm(seed).urdf)


def tangent_bounds(m: pin.Model) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = [], []
    for j in range(1, m.njoints):
        joint = m.joints[j]
        if joint.nq == 2:  # continuous
            lo.append(-np.pi)
            hi.append(np.pi)
        else:
            lo.append(m.lowerPositionLimit[joint.idx_q])
            hi.append(m.upperPositionLimit[joint.idx_q])
    return np.array(lo), np.array(hi)


def position_sigma(m: pin.Model, v: np.ndarray) -> float:
    data = m.createData()
    q = pin.integrate(m, pin.neutral(m), np.asarray(v, dtype=float))
    jac = pin.computeFrameJacobian(m, data, q, m.getFrameId("tool"), pin.LOCAL_WORLD_ALIGNED)
    return float(np.linalg.svd(jac[:3], compute_uv=False)[-1])


def test_the_same_seed_gives_the_same_text_and_other_seeds_differ():
    from ocr.robots.random_arm import _cached

    text = random_arm_urdf(0)
    assert _cached.__wrapped__(0, DEFAULT_FAMILY).urdf == text  # drawn again, past the cache
    assert hashlib.sha256(text.encode()).hexdigest() == RANDOM_0_SHA256
    texts = {random_arm_urdf(s) for s in range(10)}
    assert len(texts) == 10
    assert random_arm(3) is random_arm(3)  # cached: the registry asks often


@pytest.mark.parametrize("seed", SEEDS)
def test_every_arm_is_valid(seed):
    arm = random_arm(seed)
    check_urdf_text(arm.urdf, arm.name)  # ocr's own URDF validation
    m = model(seed)
    assert m.nv == arm.dof == len(arm.home) and 3 <= arm.dof <= 8
    assert m.existFrame("tool")
    for j in range(1, m.njoints):
        inertia = m.inertias[j]
        assert inertia.mass > 0
        moments = np.linalg.eigvalsh(inertia.inertia)
        assert moments[0] > 1e-9 * moments[-1], f"joint{j}: not positive definite"
        a, b, c = moments
        assert a + b >= c * (1 - 1e-9) and a + c >= b and b + c >= a, f"joint{j}: triangle"
    lo, hi = tangent_bounds(m)
    assert np.all(lo < hi)
    bounded = np.array([m.joints[j].nq == 1 for j in range(1, m.njoints)])
    assert np.all(lo[bounded] < 0) and np.all(hi[bounded] > 0)  # q = 0 is inside
    margin = DEFAULT_FAMILY.home_margin * (hi - lo)
    home = np.array(arm.home)
    assert np.all(home[bounded] >= (lo + margin)[bounded] - 1e-6)
    assert np.all(home[bounded] <= (hi - margin)[bounded] + 1e-6)
    for axis in ET.fromstring(arm.urdf).iter("axis"):
        v = np.array([float(x) for x in axis.get("xyz").split()])
        assert abs(np.linalg.norm(v) - 1.0) < 1e-12
    assert np.all(m.effortLimit > 0) and np.all(m.velocityLimit > 0)
    assert 0.4 <= arm.reach <= 1.5
    assert position_sigma(m, home) == pytest.approx(arm.sigma_home, rel=1e-9)
    assert arm.sigma_home >= 0.02 * arm.reach


def test_the_family_covers_the_issue_list():
    all_arms = arms()
    kinds = Counter(k for a in all_arms for k in a.kinds)
    joints = sum(kinds.values())
    assert 0.08 <= kinds["prismatic"] / joints <= 0.25
    assert 0.05 <= kinds["continuous"] / joints <= 0.25
    assert kinds["revolute"] / joints >= 0.5
    assert set(Counter(a.dof for a in all_arms)) == set(range(3, 9))
    straight = [a for a in all_arms if a.straight]
    assert 15 <= len(straight) <= 25
    for arm in all_arms:
        assert arm.singular_at_zero == arm.straight
        if arm.straight:
            assert position_sigma(model(arm.seed), np.zeros(arm.dof)) < 1e-12
        else:
            assert arm.sigma_zero > 1e-4
    rpy, oblique, full = [], [], []
    for arm in all_arms:
        root = ET.fromstring(arm.urdf)
        for joint in root.iter("joint"):
            if joint.get("type") != "fixed":
                rpy.append(joint.find("origin").get("rpy") != "0.0 0.0 0.0")
                axis = np.abs([float(x) for x in joint.find("axis").get("xyz").split()])
                oblique.append(np.sort(axis)[1] > 1e-3)  # two components at least
        for inertia in root.iter("inertia"):
            full.append(any(float(inertia.get(k)) != 0.0 for k in ("ixy", "ixz", "iyz")))
    assert np.mean(rpy) > 0.4 and np.mean(oblique) > 0.3 and np.mean(full) > 0.9
    # Asymmetric limits, prismatic ranges of sensible size [m].
    asymmetric = []
    for arm in all_arms:
        m = model(arm.seed)
        lo, hi = tangent_bounds(m)
        for kind, a, b in zip(arm.kinds, lo, hi, strict=True):
            if kind == "prismatic":
                assert 0.05 <= b - a <= 0.6
            if kind != "continuous":
                asymmetric.append(abs(a + b) > 0.05 * (b - a))
    assert np.mean(asymmetric) > 0.7


def test_efforts_are_sized_from_the_worst_gravity_load():
    weak_wrist = []
    for arm in arms():
        m = model(arm.seed)
        data = m.createData()
        effort = np.array(arm.effort)
        np.testing.assert_allclose(m.effortLimit, effort)
        for j, posture in enumerate(arm.gravity_postures):
            q = pin.integrate(m, pin.neutral(m), np.array(posture))
            ratio = abs(pin.computeGeneralizedGravity(m, data, q)[j]) / effort[j]
            if arm.gravity_sized[j]:
                assert 0.5 * (1 - 1e-3) <= ratio <= 0.7 * (1 + 1e-3), (arm.name, j)  # 4 digits
            else:  # a yaw or a roll: no more than 70 %, and it can accelerate its inertia
                assert ratio <= 0.7 * (1 + 1e-3), (arm.name, j)
                inertia = max(pin.crba(m, data, pin.integrate(m, pin.neutral(m), np.array(p)))[
                    j, j] for p in arm.gravity_postures)
                assert effort[j] >= DEFAULT_FAMILY.min_acceleration * inertia * (1 - 1e-3)
        weak_wrist.append(effort[-1] < effort[: arm.dof // 2].max())
        assert sum(arm.gravity_sized) >= 1
    assert np.mean(weak_wrist) >= 0.9
    # Nowhere inside the limits does gravity need more than 70 % (sampled on 20 arms).
    rng = np.random.default_rng(7)
    for arm in arms()[:20]:
        m = model(arm.seed)
        data = m.createData()
        lo, hi = tangent_bounds(m)
        loads = np.array([pin.computeGeneralizedGravity(m, data, pin.integrate(
            m, pin.neutral(m), v)) for v in rng.uniform(lo, hi, size=(200, m.nv))])
        assert np.all(np.abs(loads).max(axis=0) <= 0.7 * np.array(arm.effort) * (1 + 1e-3))


def test_names_resolve_in_the_registry_the_loader_and_the_cli(capsys):
    arm = random_arm(5)
    robot = load_robot("random-5")
    assert robot.nv == arm.dof and robot.frame == "tool" and robot.axes == "xyz"
    assert robot.urdf_path is None and robot.urdf_text == arm.urdf
    np.testing.assert_allclose(robot.effort_limit, arm.effort)
    np.testing.assert_allclose(robot.difference(pin.neutral(robot.model), robot.q_home),
                               arm.home, atol=1e-12)
    zero = load_robot("random-5-zero")
    np.testing.assert_array_equal(zero.q_home, pin.neutral(zero.model))
    assert get_spec("random-5").source == "random" and get_spec("random-5").dof == arm.dof
    assert random_family(3, start=10) == ["random-10", "random-11", "random-12"]
    assert random_family(2, zero=True) == ["random-0-zero", "random-1-zero"]
    with pytest.raises(RobotError):
        random_family(2, start=999_999)
    from ocr.cli import main

    assert main(["robots"]) == 0
    listing = capsys.readouterr().out
    assert "random-SEED " in listing and "random-SEED-zero" in listing
    done = subprocess.run([sys.executable, "-m", "ocr.cli", "inspect", "random-5"], cwd=REPO,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "frame 'tool'" in done.stdout and "RevoluteUnbounded" in done.stdout


def test_a_study_axis_over_the_family():
    from ocr.experiments.runner import build_robot
    from ocr.studies.study_file import parse_study

    names = random_family(2, start=3) + ["random-3-zero"]
    listed = ", ".join(f'"{n}"' for n in names)
    study = parse_study(f'[base.robot]\nname = "paper-arm"\n[grid]\n"robot.name" = [{listed}]\n'
                        'controller = ["pid"]\n')
    loaded = [build_robot(run.config()) for run in study.runs()]
    assert [r.name for r in loaded] == names


@pytest.mark.parametrize("name", ["random--1", "random-99999999", "random-1000000", "random-007",
                                  "random-x", "random-1-zero-zero", "random-"])
def test_names_outside_the_family_are_one_line_unknown_robot_errors(name, capsys):
    from ocr.cli import main

    with pytest.raises(UnknownRobotError) as info:
        load_robot(name)
    message = str(info.value)
    assert "\n" not in message and "random-SEED" in message
    assert main(["inspect", name]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("ocr: error: unknown robot")


def test_the_family_parameters_are_validated_and_can_be_changed():
    for bad in ({"joints": (2, 5)}, {"joints": (5, 4)}, {"prismatic_share": 1.5},
                {"prismatic_share": 0.6, "continuous_share": 0.6}, {"reach": (1.0, 0.5)},
                {"effort_ratio": (0.5, 1.2)}, {"home_margin": 0.5}):
        with pytest.raises(RobotError):
            RandomArmFamily(**bad)
    for seed in (-1, 10**6, 1.5, True):
        with pytest.raises(OcrError):
            random_arm(seed)
    family = RandomArmFamily(joints=(3, 3), straight_share=1.0, prismatic_share=0.0)
    arm = random_arm(11, family)
    assert arm.dof == 3 and arm.straight and arm.singular_at_zero
    assert "prismatic" not in arm.kinds


def test_the_writer_script_dumps_a_random_arm_that_loads_as_a_file(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_robots", REPO / "scripts" /
                                                  "make_robots.py")
    make_robots = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_robots)
    assert make_robots.main(["--random", "4", "--out-dir", str(tmp_path)]) == 0
    path = tmp_path / "random-4.urdf"
    assert path.read_text(encoding="utf-8") == random_arm_urdf(4)
    from_file, by_name = load_robot(path), load_robot("random-4")
    assert from_file.frame == "tool" and from_file.nv == by_name.nv
    np.testing.assert_array_equal(from_file.effort_limit, by_name.effort_limit)
    assert make_robots.main(["--random", "4", "--out-dir", str(tmp_path)]) == 1  # no overwrite
