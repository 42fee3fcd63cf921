"""Desired trajectories, the reachability check, and plant-model mismatch."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot

from ocr.exceptions import ConfigError, OcrError, TrajectoryError
from ocr.sim.mismatch import Mismatch, perturb_model, scale_masses
from ocr.sim.reach import (
    ReachabilityWarning,
    check_reachable,
    ensure_reachable,
    estimate_workspace,
)
from ocr.sim.trajectories import (
    Circle,
    Constant,
    FigureEight,
    FunctionTrajectory,
    MinimumJerk,
    PaperSine,
)
from ocr.sim.trajectory_spec import TRAJECTORY_TYPES, make_trajectory

TRAJECTORIES = {
    "paper": lambda: PaperSine(x0=0.12, y_offset=-0.05, amplitude=0.08, omega=1.7),
    "circle": lambda: Circle([0.1, -0.05, 0.3], 0.07, 2.3, plane=(2, 0), phase=0.4),
    "figure8": lambda: FigureEight([0.2, 0.1], 0.06, 1.3),
    "minjerk": lambda: MinimumJerk([[0.0, 0.1], [0.2, -0.1], [0.25, 0.05]], [1.0, 0.7], hold=0.2),
    "minjerk-split": lambda: MinimumJerk([[0.1, 0.0, 0.2], [0.3, 0.1, 0.2], [0.0, 0.0, 0.0]], 2.5),
    "constant": lambda: Constant([0.3, -0.2]),
    "function": lambda: FunctionTrajectory(
        lambda t: (np.array([np.sin(t), t**3]), np.array([np.cos(t), 3 * t**2])), 2),
}


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
def test_derivatives_match_central_differences(name):
    traj = TRAJECTORIES[name]()
    h = 1e-5
    for t in np.linspace(0.013, 3.1, 23):
        target = traj(t)
        lo, hi = traj(t - h), traj(t + h)
        assert target.x.shape == target.xd.shape == target.xdd.shape == (traj.m,)
        np.testing.assert_allclose(target.xd, (hi.x - lo.x) / (2 * h), atol=1e-7, rtol=1e-6)
        np.testing.assert_allclose(target.xdd, (hi.xd - lo.xd) / (2 * h), atol=2e-6, rtol=1e-5)


def test_paper_sine_values():
    traj = PaperSine()
    start, quarter = traj(0.0), traj(np.pi / 2)
    np.testing.assert_allclose(start.x, [0.15, -0.1])
    np.testing.assert_allclose(start.xd, [0.0, 0.1])
    np.testing.assert_allclose(quarter.x, [0.15, 0.0], atol=1e-15)
    np.testing.assert_allclose(quarter.xd, [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(quarter.xdd, [0.0, -0.1])


def test_circle_radius_constant_and_start():
    center = np.array([0.1, 0.2, -0.3])
    traj = Circle(center, 0.05, 1.9, plane=(0, 2))
    np.testing.assert_allclose(traj(0.0).x, center + [0.05, 0.0, 0.0])
    xs, xds, _ = traj.sample(np.linspace(0.0, 7.0, 101))
    np.testing.assert_allclose(np.linalg.norm(xs - center, axis=1), 0.05, rtol=1e-12)
    np.testing.assert_allclose(xs[:, 1], 0.2)
    np.testing.assert_allclose(np.linalg.norm(xds, axis=1), 0.05 * 1.9, rtol=1e-12)


def test_circle_needs_two_axes():
    with pytest.raises(TrajectoryError, match="at least 2 task axes"):
        Circle([0.1], 0.05, 1.0)
    with pytest.raises(TrajectoryError, match="plane"):
        Circle([0.1, 0.2], 0.05, 1.0, plane=(0, 0))
    with pytest.raises(TrajectoryError, match="radius"):
        Circle([0.1, 0.2], -0.05, 1.0)


def test_figure_eight_shape():
    traj = FigureEight([0.0, 0.0], 0.1, 1.0)
    xs, _, _ = traj.sample(np.linspace(0.0, 2 * np.pi, 401))
    np.testing.assert_allclose(xs[0], [0.0, 0.0], atol=1e-15)
    assert np.isclose(xs[:, 0].max(), 0.1, rtol=1e-4) and np.isclose(xs[:, 1].max(), 0.05,
                                                                      rtol=1e-4)


def test_minimum_jerk_passes_waypoints_at_rest():
    points = np.array([[0.0, 0.1], [0.2, -0.1], [0.25, 0.05]])
    traj = MinimumJerk(points, [1.0, 0.5], hold=0.3)
    assert traj.duration == pytest.approx(1.5 + 3 * 0.3)
    for t, point in ((0.0, 0), (0.3, 0), (1.3, 1), (1.6, 1), (2.1, 2), (9.0, 2)):
        target = traj(t)
        np.testing.assert_allclose(target.x, points[point], atol=1e-12)
        np.testing.assert_allclose(target.xd, 0.0, atol=1e-12)
        np.testing.assert_allclose(target.xdd, 0.0, atol=1e-9)
    mid = traj(0.3 + 0.5)  # half-way through the first segment: fastest, on the segment
    np.testing.assert_allclose(mid.x, points[:2].mean(axis=0))
    np.testing.assert_allclose(mid.xd, (points[1] - points[0]) * 1.875)


def test_minimum_jerk_split_by_distance():
    traj = MinimumJerk([[0.0, 0.0], [0.3, 0.0], [0.3, 0.1]], 2.0)
    np.testing.assert_allclose(traj.durations, [1.5, 0.5])
    with pytest.raises(TrajectoryError, match="same point"):
        MinimumJerk([[0.1, 0.1], [0.1, 0.1]], 1.0)
    with pytest.raises(TrajectoryError, match="durations"):
        MinimumJerk([[0.0, 0.0], [0.3, 0.0]], [1.0, 2.0])


def test_function_trajectory_shape_errors():
    with pytest.raises(TrajectoryError, match=r"xd of shape \(3,\)"):
        FunctionTrajectory(lambda t: (np.zeros(2), np.zeros(3)), 2)(0.0)
    with pytest.raises(TrajectoryError, match=r"\(x, xd\) or \(x, xd, xdd\)"):
        FunctionTrajectory(lambda t: np.zeros(2), 2)(0.0)
    with pytest.raises(TrajectoryError, match="callable"):
        FunctionTrajectory("sin", 2)
    three = FunctionTrajectory(lambda t: (np.ones(2), np.zeros(2), np.full(2, 3.0)), 2)
    np.testing.assert_allclose(three(1.0).xdd, 3.0)


def test_make_trajectory_types_and_defaults():
    home = np.array([0.2, -0.1])
    assert set(TRAJECTORY_TYPES) == {"paper", "circle", "figure8", "minjerk", "constant"}
    paper = make_trajectory({"type": "paper"}, 2, home)
    np.testing.assert_allclose(paper(np.pi / 2).x, PaperSine()(np.pi / 2).x)
    circle = make_trajectory({"type": "circle"}, 2, home)
    np.testing.assert_allclose(circle(0.0).x, home + [0.05, 0.0])
    eight = make_trajectory({"type": "figure8", "size": 0.1, "omega": 2}, 2, home)
    np.testing.assert_allclose(eight(0.0).x, home)
    jerk = make_trajectory({"type": "minjerk", "waypoints": [[0, 0], [0.1, 0]], "duration": 1,
                            "relative": True}, 2, home)
    np.testing.assert_allclose(jerk(5.0).x, home + [0.1, 0.0])
    constant = make_trajectory({"type": "constant"}, 2, home)
    np.testing.assert_allclose(constant(3.0).x, home)


@pytest.mark.parametrize(("spec", "suggestion"), [
    ({"type": "cirle"}, "'circle'"),
    ({"type": "figure-8"}, "'figure8'"),
    ({"type": "circle", "raduis": 0.1}, "'radius'"),
    ({"type": "minjerk", "waypoint": [[0, 0], [1, 1]], "duration": 1}, "'waypoints'"),
    ({"type": "paper", "omgea": 2.0}, "'omega'"),
])
def test_make_trajectory_suggests_the_closest(spec, suggestion):
    with pytest.raises(TrajectoryError) as info:
        make_trajectory(spec, 2, np.zeros(2))
    message = str(info.value)
    assert suggestion in message and "\n" not in message
    key = next((k for k in spec if k != "type"), None)
    assert repr(key or spec["type"]) in message


def test_make_trajectory_bad_values():
    with pytest.raises(TrajectoryError, match="2 task axes"):
        make_trajectory({"type": "paper"}, 3, np.zeros(3))
    with pytest.raises(TrajectoryError, match="center"):
        make_trajectory({"type": "circle", "center": [0, 0, 0]}, 2, np.zeros(2))
    with pytest.raises(TrajectoryError, match="exactly one"):
        make_trajectory({"type": "minjerk", "waypoints": [[0, 0], [1, 1]]}, 2, np.zeros(2))
    with pytest.raises(TrajectoryError, match="rows of 2"):
        make_trajectory({"type": "minjerk", "waypoints": [0, 0, 1, 1], "duration": 1}, 2,
                        np.zeros(2))
    with pytest.raises(TrajectoryError, match="radius"):
        make_trajectory({"type": "circle", "radius": "big"}, 2, np.zeros(2))


# --- reachability ------------------------------------------------------------------------------


def test_paper_trajectory_is_reachable():
    arm = robot("paper-arm")
    assert check_reachable(arm, PaperSine(), 20.0) == []
    space = estimate_workspace(arm)
    assert space.r_max == pytest.approx(0.305, abs=2e-3)
    assert space.r_min == pytest.approx(0.045, abs=2e-3)
    np.testing.assert_allclose(space.upper, 0.305, atol=2e-3)


def test_large_circle_is_flagged():
    arm = robot("paper-arm")
    problems = check_reachable(arm, Circle([0.0, 0.0], 0.5, 1.0), 10.0)
    assert problems and "reach" in problems[0] and "t = 0.000 s" in problems[0]
    assert "x = 0.500" in problems[0]
    with pytest.warns(ReachabilityWarning) as record:
        ensure_reachable(arm, Circle([0.0, 0.0], 0.5, 1.0), 10.0, strict=False)
    assert [str(w.message) for w in record] == problems
    with pytest.raises(TrajectoryError, match="drop --strict"):
        ensure_reachable(arm, Circle([0.0, 0.0], 0.5, 1.0), 10.0, strict=True)


def test_reach_flags_late_and_inner_targets():
    arm = robot("paper-arm")
    late = MinimumJerk([[0.2, 0.0], [0.4, 0.0]], [1.0], hold=1.0)
    problems = check_reachable(arm, late, 3.0)
    assert problems and "t = 1." in problems[0]
    inner = check_reachable(arm, Constant([0.01, 0.0]), 1.0)
    assert inner and "inner" in inner[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert ensure_reachable(arm, PaperSine(), 20.0, strict=True) == []


def test_reach_wrong_axes_count():
    with pytest.raises(TrajectoryError, match="2 axes"):
        check_reachable(robot("paper-arm"), Constant([0.1, 0.0, 0.1]), 1.0)


def test_reach_on_a_3d_arm_with_continuous_joints():
    arm = robot("kinova")
    home = arm.model.createData()
    pin.framesForwardKinematics(arm.model, home, arm.q_home)
    x_home = home.oMf[arm.frame_id].translation[arm.axis_index]
    assert check_reachable(arm, Circle(x_home, 0.05, 1.0), 7.0) == []
    assert check_reachable(arm, Constant(x_home + [3.0, 0.0, 0.0]), 1.0)


# --- plant-model mismatch ----------------------------------------------------------------------


def _masses(model):
    return np.array([model.inertias[j].mass for j in range(1, model.njoints)])


def test_mismatch_seeded_and_reproducible():
    model = robot("planar-3dof").model
    a = perturb_model(model, mass=0.2, inertia=0.3, com=0.1, seed=7)
    b = Mismatch(mass=0.2, inertia=0.3, com=0.1, seed=7).apply(model)
    c = perturb_model(model, mass=0.2, inertia=0.3, com=0.1, seed=8)
    q = np.array([0.3, -0.4, 0.9])
    np.testing.assert_array_equal(pin.crba(a, a.createData(), q), pin.crba(b, b.createData(), q))
    assert not np.allclose(_masses(a), _masses(c))


def test_zero_mismatch_is_identical_and_original_untouched():
    model = robot("kinova").model
    before = [(model.inertias[j].mass, np.array(model.inertias[j].lever)) for j in
              range(1, model.njoints)]
    same = perturb_model(model, seed=3)
    q = robot("kinova").random_configuration(np.random.default_rng(1), spread=np.pi)
    np.testing.assert_array_equal(pin.crba(same, same.createData(), q),
                                  pin.crba(model, model.createData(), q))
    perturbed = perturb_model(model, mass=0.5, inertia=0.5, com=0.5, seed=3)
    assert not np.allclose(_masses(perturbed), _masses(model))
    for j, (mass, lever) in enumerate(before, start=1):
        assert model.inertias[j].mass == mass
        np.testing.assert_array_equal(model.inertias[j].lever, lever)


@pytest.mark.parametrize("distribution", ["uniform", "normal"])
def test_mismatch_bounds_and_positive_definite(distribution):
    model = robot("kinova").model
    nominal = _masses(model)
    levers = [np.linalg.norm(model.inertias[j].lever) for j in range(1, model.njoints)]
    arm, rng = robot("kinova"), np.random.default_rng(0)
    for seed in range(20):
        out = perturb_model(model, mass=0.3, inertia=0.4, com=0.2, seed=seed,
                            distribution=distribution)
        ratio = _masses(out) / nominal
        assert np.all((ratio >= 0.7 - 1e-12) & (ratio <= 1.3 + 1e-12))
        for j in range(1, model.njoints):
            shift = np.linalg.norm(out.inertias[j].lever - model.inertias[j].lever)
            assert shift <= 0.2 * levers[j - 1] + 1e-12
            assert np.all(np.linalg.eigvalsh(out.inertias[j].matrix()) > 0)
        q = arm.random_configuration(rng, spread=np.pi)
        mass_matrix = pin.crba(out, out.createData(), q)
        mass_matrix = np.triu(mass_matrix) + np.triu(mass_matrix, 1).T
        assert np.all(np.linalg.eigvalsh(mass_matrix) > 0)


def test_scale_masses():
    model = robot("paper-arm").model
    q = np.array([0.4, -1.1])
    heavy = scale_masses(model, 1.5)
    np.testing.assert_allclose(pin.crba(heavy, heavy.createData(), q),
                               1.5 * pin.crba(model, model.createData(), q))
    np.testing.assert_allclose(_masses(scale_masses(model, 2.0, inertia=False)),
                               2.0 * _masses(model))
    with pytest.raises(ConfigError, match="positive"):
        scale_masses(model, 0.0)


@pytest.mark.parametrize("kwargs", [{"mass": 1.0}, {"inertia": -0.1}, {"com": float("nan")},
                                    {"mass": "a lot"}, {"seed": -1}, {"distribution": "cauchy"}])
def test_mismatch_validation(kwargs):
    with pytest.raises(ConfigError) as info:
        Mismatch(**kwargs)
    assert isinstance(info.value, OcrError) and "\n" not in str(info.value)
    with pytest.raises(ConfigError):
        perturb_model(robot("paper-arm").model, **kwargs)


def test_tilted_circle_lies_in_its_plane_with_exact_derivatives():
    from ocr.sim.trajectories import TiltedCircle

    normal = np.array([0.0, 1.0, 1.0]) / np.sqrt(2.0)
    circle = make_trajectory({"type": "circle", "radius": 0.07, "omega": 1.3,
                              "normal": [0.0, 1.0, 1.0]}, 3, np.array([0.3, 0.0, 0.5]))
    assert isinstance(circle, TiltedCircle)
    h = 1e-6
    for t in np.linspace(0.0, 5.0, 11):
        target = circle(t)
        offset = target.x - np.array([0.3, 0.0, 0.5])
        assert np.isclose(np.linalg.norm(offset), 0.07, atol=1e-14)
        assert abs(offset @ normal) < 1e-14 and abs(target.xd @ normal) < 1e-14
        np.testing.assert_allclose(target.xd, (circle(t + h).x - circle(t - h).x) / (2 * h),
                                   atol=1e-8)
        np.testing.assert_allclose(target.xdd, (circle(t + h).xd - circle(t - h).xd) / (2 * h),
                                   atol=1e-8)
    with pytest.raises(TrajectoryError, match="3 task axes"):
        make_trajectory({"type": "circle", "normal": [0, 0, 1]}, 2, np.zeros(2))
    with pytest.raises(TrajectoryError, match="not both"):
        make_trajectory({"type": "circle", "normal": [0, 0, 1], "plane": [0, 1]}, 3, np.zeros(3))
