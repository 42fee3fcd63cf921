"""Redundancy metrics against hand-computable runs (synthetic SimResults) and one real pair."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import robot

from ocr.control.baselines import OperationalSpaceController, OSCGains
from ocr.exceptions import ResultsError, RobotError
from ocr.kinematics import TaskKinematics
from ocr.sim import Plant, SimResult, simulate
from ocr.studies import (
    joint_limit_margin,
    manipulability,
    null_space_drift,
    redundancy_metrics,
    torque_effort,
)
from ocr.studies.metrics import null_space_projectors

L1, L2 = 0.175, 0.130  # paper arm link lengths [m]
DT = 1e-3


def synthetic(q: np.ndarray, v: np.ndarray | None = None, tau: np.ndarray | None = None,
              m: int = 2, dt: float = DT) -> SimResult:
    """A SimResult with the given joint series (other series zero)."""
    k, nv = q.shape[0], (v.shape[1] if v is not None else q.shape[1])
    zeros_m, zeros_n = np.zeros((k, m)), np.zeros((k, nv))
    return SimResult(controller="synthetic", t=dt * np.arange(k), q=q,
                     v=zeros_n if v is None else v, x=zeros_m, x_d=zeros_m, xd_d=zeros_m,
                     e=zeros_m, edot=zeros_m, tau=zeros_n if tau is None else tau,
                     tau_task=zeros_n, tau_o=zeros_n, saturated=np.zeros((k, nv), dtype=bool),
                     cost=np.zeros(k))


def integrate_run(arm, velocity, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Euler-integrated (q, v) from the home pose with v_k = velocity(k, q_k)."""
    qs, vs = [arm.q_home.copy()], []
    for k in range(steps):
        vs.append(velocity(k, qs[-1]))
        if k + 1 < steps:
            qs.append(arm.integrate(qs[-1], DT * vs[-1]))
    return np.array(qs), np.array(vs)


def test_range_space_motion_has_no_self_motion():
    """v = J⁺ u lies in the row space of J: orthogonal to the null space."""
    arm = robot("planar-3dof")
    kin = TaskKinematics(arm)

    def velocity(k, q):
        u = 0.1 * np.array([np.cos(3.0 * k * DT), np.sin(3.0 * k * DT)])
        return np.linalg.pinv(kin.jacobian(q)) @ u

    q, v = integrate_run(arm, velocity, 1000)
    drift = null_space_drift(synthetic(q, v), arm)
    assert drift.path_length > 0.3
    assert drift.self_motion < 1e-10 * drift.path_length
    assert drift.fraction < 1e-10


def test_pure_self_motion_is_all_null_space():
    """Moving along the self-motion manifold at 0.5 rad/s for 0.8 s: self motion = 0.4 rad."""
    arm = robot("planar-3dof")
    kin = TaskKinematics(arm)
    speed, steps = 0.5, 801

    def velocity(k, q):
        p = null_space_projectors(kin.jacobian(q)[None])[0] @ np.array([1.0, -1.0, 1.0])
        return speed * p / np.linalg.norm(p)

    q, v = integrate_run(arm, velocity, steps)
    # The tip stayed put (up to the Euler step), so the crafted run really is self-motion.
    assert np.linalg.norm(kin.position(q[-1]) - kin.position(q[0])) < 1e-3
    drift = null_space_drift(synthetic(q, v), arm)
    np.testing.assert_allclose(drift.self_motion, speed * (steps - 1) * DT, rtol=1e-9)
    np.testing.assert_allclose(drift.path_length, drift.self_motion, rtol=1e-9)
    np.testing.assert_allclose(drift.fraction, 1.0, rtol=1e-9)
    chord = np.linalg.norm(arm.difference(q[0], q[-1]))
    assert 0.9 * chord < drift.net <= chord + 1e-12


def test_non_redundant_arm_has_no_null_space(rng):
    arm = robot("paper-arm")
    q = rng.uniform(0.3, 2.5, (50, 2))  # q2 away from 0 and π: never singular
    drift = null_space_drift(synthetic(q, rng.standard_normal((50, 2))), arm)
    assert drift.self_motion == pytest.approx(0.0, abs=1e-12)
    assert drift.net == pytest.approx(0.0, abs=1e-12) and drift.path_length > 0


def test_joint_limit_margin_hand_cases():
    panda = robot("panda")
    q = np.tile(panda.q_home, (5, 1))
    j4 = panda.joint_names.index("panda_joint4")
    q[3, j4] = panda.model.upperPositionLimit[j4]
    margin = joint_limit_margin(synthetic(q, m=3), panda)
    assert margin.margin == 0.0 and margin.fraction == 0.0
    assert margin.joint == "panda_joint4" and margin.time == pytest.approx(3 * DT)
    assert margin.joints == 7
    q[3, j4] += 0.1  # beyond the limit: negative margin
    assert joint_limit_margin(synthetic(q, m=3), panda).margin == pytest.approx(-0.1)

    arm = robot("paper-arm")  # limits ±π on both joints
    margin = joint_limit_margin(synthetic(np.tile([0.5, -1.0], (4, 1))), arm)
    assert margin.margin == pytest.approx(np.pi - 1.0) and margin.joint == "joint2"
    assert margin.fraction == pytest.approx((np.pi - 1.0) / (2 * np.pi))


def test_joint_limit_margin_skips_continuous_joints():
    kinova = robot("kinova")  # 3 of its 6 joints are continuous (nq = 9, nv = 6)
    q = np.tile(kinova.q_home, (3, 1))
    margin = joint_limit_margin(synthetic(q, np.zeros((3, 6)), m=3), kinova)
    assert margin.joints == 3 and margin.margin > 0


def test_manipulability_of_the_paper_arm_is_closed_form(rng):
    arm = robot("paper-arm")
    q = np.column_stack([rng.uniform(-np.pi, np.pi, 40), rng.uniform(-np.pi, np.pi, 40)])
    q[7, 1] = 0.0  # fully stretched: singular
    expected = L1 * L2 * np.abs(np.sin(q[:, 1]))
    result = manipulability(synthetic(q), arm)
    assert result.min == pytest.approx(0.0, abs=1e-12) and result.time_of_min == 7 * DT
    np.testing.assert_allclose([result.mean, result.final], [expected.mean(), expected[-1]],
                               rtol=1e-10)


def test_torque_effort_is_the_held_torque_integral():
    tau = np.tile([1.0, -2.0], (2001, 1))  # 2 s at 1 kHz
    effort = torque_effort(synthetic(np.zeros((2001, 2)), tau=tau))
    assert effort.integral == pytest.approx(5.0 * 2.0)
    assert effort.rms == pytest.approx(np.sqrt(5.0)) and effort.peak == 2.0
    ramp = np.column_stack([np.arange(4.0), np.zeros(4)])  # τ_k = k over [t_k, t_k+1)
    effort = torque_effort(synthetic(np.zeros((4, 2)), tau=ramp, dt=0.5))
    assert effort.integral == pytest.approx(0.5 * (0 + 1 + 4)) and effort.peak == 3.0
    assert torque_effort(synthetic(np.zeros((1, 2)), tau=ramp[:1])).rms is None


def test_errors_name_the_problem():
    arm = robot("paper-arm")
    with pytest.raises(RobotError, match="nq = 3"):
        null_space_drift(synthetic(np.zeros((3, 3))), arm)
    with pytest.raises(ResultsError, match="no samples"):
        torque_effort(synthetic(np.zeros((0, 2))))


def test_null_space_posture_shows_in_the_metrics_of_real_runs():
    """OSC on the redundant planar arm: the posture term removes most net self-motion drift."""
    arm = robot("planar-3dof")
    kin = TaskKinematics(arm)
    x0 = kin.position(arm.q_home)

    def target(t):
        from ocr.control import Target

        c, s = np.cos(np.pi * t), np.sin(np.pi * t)
        return Target(x0 + 0.03 * np.array([c - 1.0, s]), 0.03 * np.pi * np.array([-s, c]),
                      -0.03 * np.pi**2 * np.array([c, s]))

    rows = []
    for null_bandwidth in (0.0, 5.0):
        gains = OSCGains.from_bandwidth(arm, bandwidth=20.0, null_bandwidth=null_bandwidth)
        result = simulate(Plant(arm.model, substeps=2), OperationalSpaceController(arm, gains),
                          target, 2.0, arm.q_home, task_position=kin.position)
        rows.append(redundancy_metrics(result, arm))
    free, held = rows
    assert held["null_net"] < 0.2 * free["null_net"]
    text = json.dumps(held, allow_nan=False)  # flat and JSON-serialisable
    assert json.loads(text) == held
    assert held["redundancy"] == 1 and held["controller"] == "osc"
    assert all(v is None or isinstance(v, int | float | str) for v in held.values())
    assert held["limit_joints"] == 3 and 0 < held["limit_fraction"] < 0.5
    assert held["manipulability_min"] <= held["manipulability_mean"]
