"""The route a posture-holding controller takes (issue 18, ocr.sim.route): the IK step is the
negative gradient of the posture-and-barrier potential, the fitted default path keeps that
route clear of the limits, and the controller then takes it."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

from ocr.control.constants import LIMIT_BAND
from ocr.control.nullspace import bounded_joints
from ocr.exceptions import TrajectoryError
from ocr.experiments.presets import (
    _route_reason,
    default_config,
    passes_singular,
    posture_route,
)
from ocr.experiments.runner import build_robot, initial_configuration, run_experiment
from ocr.kinematics import TaskKinematics
from ocr.robots import load_robot
from ocr.sim.feasibility import LIMIT_MARGIN, SINGULAR_RATIO, check_feasible
from ocr.sim.reach import estimate_workspace
from ocr.sim.route import ROUTE_MARGIN, Route, conditioning, posture_step, route_shortfall
from ocr.sim.trajectory_spec import make_trajectory

LIMIT_TOLERANCE = 1e-3  # [rad or m]


def potential(model: pin.Model, route: Route, q: np.ndarray) -> float:
    """φ of ocr.sim.route, written from its definition: ½ Σ w d² plus the barrier's potential,
    b(s) = ratio w (δ² ln(δ/s) − δ (δ − s)) in the band, continued linearly below δ/100."""
    d = pin.difference(model, q, route.rest)
    phi = 0.5 * float(np.sum(route.weights * d**2))
    iq, iv, lo, hi = bounded_joints(model)
    band = route.band * (hi - lo)
    for s in (q[iq] - lo, hi - q[iq]):
        k = route.ratio * route.weights[iv]
        floor = 0.01 * band
        held = np.maximum(s, floor)
        b = k * (band**2 * np.log(band / held) - band * (band - held))
        b += np.where(s < floor, k * (band**2 / floor - band) * (floor - s), 0.0)
        phi += float(np.sum(np.where(s < band, b, 0.0)))
    return phi


@pytest.mark.parametrize("arm", ["random-4", "random-12", "random-31", "panda"])
def test_the_route_step_is_the_negative_gradient_of_its_potential(arm):
    """On arms with continuous joints (nq != nv) and prismatic ones, at postures with joints in
    the barrier's band, near either limit and beyond the floor: central differences on the
    configuration manifold (pinocchio.integrate)."""
    robot = load_robot(arm)
    model = robot.model
    rng = np.random.default_rng(3)
    iq, iv, lo, hi = bounded_joints(model)
    route = Route(pin.randomConfiguration(model), rng.uniform(0.05, 1.0, model.nv))
    for share in (0.3, 0.05, 0.003):  # of the band: in it, deep in it, past its floor
        q = pin.randomConfiguration(model)
        near = rng.random(iq.size) < 0.5
        band = LIMIT_BAND * (hi - lo)
        q[iq] = np.where(near, lo + share * band, hi - share * band)
        step = posture_step(model, route, q, iq, iv, lo, hi)
        h = 1e-7
        grad = np.zeros(model.nv)
        for k in range(model.nv):
            dq = np.zeros(model.nv)
            dq[k] = h
            grad[k] = (potential(model, route, pin.integrate(model, q, dq))
                       - potential(model, route, pin.integrate(model, q, -dq))) / (2 * h)
        np.testing.assert_allclose(step, -grad, rtol=1e-5, atol=1e-6 * np.abs(step).max())


def test_a_start_closer_than_the_margin_is_allowed_and_the_route_may_not_close_in():
    lo, hi, iq = np.array([0.0, -1.0]), np.array([1.0, 1.0]), np.array([0, 1])
    names = ["a", "b"]
    start = np.array([0.02, 0.0])  # joint a 2 % of its range from its lower limit
    kept = np.array([[0.02, 0.0], [0.019, 0.5], [0.5, -0.85]])
    assert route_shortfall(kept, start, iq, lo, hi, names) is None
    closer = np.vstack([kept, [0.01, 0.0]])  # a closes in to 1 %: below 90 % of its start
    assert route_shortfall(closer, start, iq, lo, hi, names) == ("a", pytest.approx(0.01))
    deep = np.vstack([kept, [0.5, 0.97]])  # b within 1.5 % of its upper limit
    name, share = route_shortfall(deep, start, iq, lo, hi, names)
    assert name == "b" and share == pytest.approx(0.015) and share < ROUTE_MARGIN
    assert route_shortfall(deep, start, iq, lo, hi, names, margin=0.01) is None


def _route_of_default_path(arm: str):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config = default_config(arm, duration=4.0)
    robot = build_robot(config)
    q0 = initial_configuration(robot, config.robot)
    x0 = TaskKinematics(robot).position(q0)
    path = make_trajectory(config.trajectory, robot.m, x0)
    route = posture_route(robot, q0)
    return config, robot, q0, check_feasible(robot, path, 4.0, q0, route=route)


def test_the_default_path_keeps_the_posture_holding_route_clear_of_the_limits():
    """random-68's first fitted circle (radius 0.0967 m) was followed by the mid-range IK with
    every joint 10 % clear; pid+g+oc took its prismatic joint to 0.1 % of its range and lost to
    the PID. The route check refuses that circle; the one chosen keeps the route clear."""
    config, robot, q0, found = _route_of_default_path("random-68")
    assert config.trajectory["radius"] < 0.0967
    old = {"type": "circle", "center": [-0.43522238398705515, 0.09980084237929908,
                                        0.5888913906294433],
           "radius": 0.0967, "plane": [0, 2], "omega": 1.0, "phase": 2.5003118792410794}
    path = make_trajectory(old, robot.m, TaskKinematics(robot).position(q0))
    assert check_feasible(robot, path, 4.0, q0, margin=LIMIT_MARGIN).feasible  # the old check
    why = _route_reason(robot, path, 4.0, q0, posture_route(robot, q0))
    assert why == ("clear of joint5's limits (2.5% of its range) on the route that holds the "
                   "start posture"), why
    iq, iv, lo, hi = bounded_joints(robot.model)
    names = [robot.model.names[int(j) + 1] for j in iv]
    assert found.feasible and route_shortfall(found.q, q0, iq, lo, hi, names) is None


def test_a_route_past_a_near_singular_posture_is_refused():
    """random-75-zero's circle moved off the limits (radius 0.06 m) kept every joint clear on
    the route, but the route's σ_min(J)/reach fell from 0.092 to 0.005 (0.012 in the run) and
    pid+g+oc drifted to 13.5 mm (pid 48; 0.031 mm on the old path). The check refuses it; the
    fitted circle keeps the route as well conditioned as SINGULAR_RATIO."""
    config, robot, q0, found = _route_of_default_path("random-75-zero")
    moved = {"type": "circle", "center": [0.43705770613870054, -0.30189756634599163,
                                          1.1587058005655282],
             "radius": 0.06, "plane": [0, 2], "omega": 1.0, "phase": -1.5707963267948966}
    path = make_trajectory(moved, robot.m, TaskKinematics(robot).position(q0))
    route = posture_route(robot, q0)
    assert _route_reason(robot, path, 4.0, q0, route) == (
        "clear of singularities on the route that holds the start posture")
    reach, data = estimate_workspace(robot).r_max, robot.model.createData()
    ratios = [conditioning(robot, data, q, reach) for q in found.q]
    assert min(ratios) >= min(SINGULAR_RATIO, 0.5 * ratios[0])
    assert not passes_singular(robot, found.q)
    assert config.trajectory != moved


def test_a_non_redundant_arms_path_past_a_near_singular_posture_is_refused():
    """random-79-zero (3 joints, start moved off q = 0) tracked its 0.0155 m circle at 0.665 mm
    against pid 1.26 (under 10x): its only route dips to σ_min(J)/reach 0.014 (start 0.041).
    The fit refuses that circle; on the one it chooses the route stays clear."""
    config, robot, q0, _ = _route_of_default_path("random-79-zero")
    old = {"type": "circle", "center": [0.04063556661577828, 0.02289511703408832,
                                        0.7364149449129294],
           "radius": 0.0155, "plane": [0, 2], "omega": 1.0}
    x0 = TaskKinematics(robot).position(q0)
    found = check_feasible(robot, make_trajectory(old, robot.m, x0), 4.0, q0, margin=LIMIT_MARGIN)
    assert found.feasible and passes_singular(robot, found.q)
    assert config.trajectory["radius"] < 0.0155
    new = check_feasible(robot, make_trajectory(config.trajectory, robot.m, x0), 4.0, q0,
                         margin=LIMIT_MARGIN)
    assert new.feasible and not passes_singular(robot, new.q)


def test_a_non_redundant_arm_has_no_route_to_hold():
    robot = load_robot("paper-arm")
    assert posture_route(robot, robot.q_home) is None


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["random-68", "random-53", "random-75-zero"])
def test_the_controller_takes_the_route_the_fit_predicts(arm):
    """Before the route check pid+g+oc lost to the PID on both (random-68 12.1 mm against 6.0;
    random-53 476 mm against 114 on realistic-1f): now it meets the targets, its joints stay
    within the predicted route's margin, and its route is near the predicted one."""
    config, robot, q0, found = _route_of_default_path(arm)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config = default_config(arm, controllers=("pid", "pid+g", "pid+g+oc"), duration=4.0)
        run = run_experiment(config)
    s = run.summaries
    ours, pid, gravity = (s[c].worst_rms_second_half for c in ("pid+g+oc", "pid", "pid+g"))
    assert ours * 10 <= pid and ours <= gravity, (ours, pid, gravity)
    iq, _, lo, hi = bounded_joints(robot.model)
    q = run.results["pid+g+oc"].q
    assert np.all(q[:, iq] >= lo - LIMIT_TOLERANCE) and np.all(q[:, iq] <= hi + LIMIT_TOLERANCE)
    t = run.results["pid+g+oc"].t
    x0 = TaskKinematics(robot).position(q0)
    mid = check_feasible(robot, make_trajectory(config.trajectory, robot.m, x0), 4.0, q0,
                         margin=LIMIT_MARGIN)
    far = {}
    for label, ik in (("route", found), ("mid-range", mid)):
        guess = np.array([np.interp(t, ik.times, ik.q[:, j]) for j in range(robot.nq)]).T
        far[label] = float(np.max(np.abs(q - guess)[:, iq]))  # [rad or m]
    print(f"{arm}: largest joint distance to the run, route {far['route']:.2f}, mid-range IK "
          f"{far['mid-range']:.2f}")  # docs/comparison.md quotes these (pytest -s)
    assert far["route"] < 0.6 and far["route"] < far["mid-range"], far


def test_a_route_of_the_wrong_size_is_a_one_line_error():
    robot = load_robot("panda")
    x0 = TaskKinematics(robot).position(robot.q_home)
    path = make_trajectory({"type": "constant", "x": x0.tolist()}, robot.m, x0)
    bad = Route(robot.q_home[:3], np.ones(robot.nv))
    with pytest.raises(TrajectoryError, match="rest posture and weights must have 7 and 7"):
        check_feasible(robot, path, 1.0, robot.q_home, route=bad)
