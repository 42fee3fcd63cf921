"""The controller: closed-loop sensitivities, gradient, PID equivalence, saturation, gains."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import BUILTINS, robot

from ocr.checks.closed_loop import compare_sensitivities
from ocr.control import (
    CartesianPID,
    OnlineOptimalController,
    OptimalGains,
    PIDGains,
    Target,
)
from ocr.control.defaults import (
    default_joint_damping,
    default_optimal_gains,
    default_pid_gains,
)
from ocr.exceptions import DivergenceError, GainError
from ocr.kinematics import TaskKinematics
from ocr.sim import Plant, simulate


def _rel(value, reference):
    return float(np.max(np.abs(value - reference)) / np.max(np.abs(reference)))


# (robot, torque limit [N m] or None); the limits make saturation active part of the time.
# The closed loop is not differentiable where a torque crosses its bound; a limit for which a
# sample lands within ±h of the bound would compare S with a difference across that kink, so
# the limits are chosen where no sample does (kinova at 3.0 N m has one: relative error 3e-5).
SENSITIVITY_CASES = [
    ("paper-arm", None), ("paper-arm", 1.0),
    ("planar-3dof", None), ("planar-3dof", 0.8),
    ("panda", None), pytest.param("panda", 5.0, marks=pytest.mark.slow),
    ("kinova", None), pytest.param("kinova", 4.0, marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("name", "limit"), SENSITIVITY_CASES)
def test_sensitivities_match_closed_loop_finite_differences(name, limit):
    """Test 1: γ = 0, τ_o frozen at ±h; after 0.5 s, FD of q, q̇ equals S_q, S_v."""
    arm = robot(name)
    cmp = compare_sensitivities(arm, torque_limit=limit, duration=0.5)
    if limit is None:
        assert cmp.saturated_fraction == 0.0
    else:
        assert cmp.saturated_fraction > 0.1  # saturation really is active
    assert np.max(np.abs(cmp.fd_s_q)) > 1e-6  # not a trivially zero comparison
    assert _rel(cmp.s_q, cmp.fd_s_q) < 1e-5
    assert _rel(cmp.s_v, cmp.fd_s_v) < 1e-5
    # Test 2: ∂I/∂τ_o against the finite difference of I.
    assert _rel(cmp.gradient, cmp.fd_gradient) < 1e-5


def test_sensitivities_without_joint_damping_on_a_redundant_arm():
    """The damping term enters T_v; check S with it off as well (it is on by default)."""
    cmp = compare_sensitivities(robot("planar-3dof"), joint_damping=0.0)
    assert _rel(cmp.s_q, cmp.fd_s_q) < 1e-5
    assert _rel(cmp.s_v, cmp.fd_s_v) < 1e-5


def test_sensitivities_with_finer_plant_integration():
    """The plant taking 4 RK4 substeps per period, the controller 1: still within 1e-5."""
    cmp = compare_sensitivities(robot("planar-3dof"), plant_substeps=4)
    assert _rel(cmp.s_q, cmp.fd_s_q) < 1e-5
    assert _rel(cmp.s_v, cmp.fd_s_v) < 1e-5


def test_finite_difference_reference_scheme_agrees_with_analytic():
    arm = robot("paper-arm")
    rk4 = compare_sensitivities(arm, duration=0.2, h=1e-4)
    fd = compare_sensitivities(arm, duration=0.2, h=1e-4, scheme="finite-difference")
    assert _rel(fd.s_q, rk4.s_q) < 1e-6
    assert _rel(fd.s_v, rk4.s_v) < 1e-6


def test_reduced_sensitivity_differs_from_closed_loop():
    """The ablation drops the PID feedback from D, so it is not the closed-loop derivative."""
    arm = robot("paper-arm")
    reduced = compare_sensitivities(arm, duration=0.3, sensitivity="reduced")
    assert _rel(reduced.s_q, reduced.fd_s_q) > 1e-2


def _paper_loop(controller, duration=1.0):
    arm = controller.robot
    kin = TaskKinematics(arm)

    def trajectory(t):
        return Target(np.array([0.15, 0.1 * np.sin(t) - 0.1]), np.array([0.0, 0.1 * np.cos(t)]))

    return simulate(Plant(arm.model), controller, trajectory, duration, np.radians([-90.0, 0.0]),
                    task_position=kin.position)


def test_zero_optimal_part_gives_exactly_the_pid_torques():
    """Test 3: γ = 0 and τ_o = 0: identical torques, bit for bit on the Python backend (the
    compiled periods' Eigen products round differently from BLAS's: within 1e-12 there; the
    compiled PID of a whole compiled run likewise)."""
    arm = robot("paper-arm")
    pid = PIDGains.create(2, [600, 900], 90, -4.8)
    zero = OptimalGains.create(2, 2, [17, 4], [17, 4], 0.0)
    a = _paper_loop(CartesianPID(arm, pid, torque_limit=3.5, backend="python"))
    b = _paper_loop(OnlineOptimalController(arm, pid, zero, torque_limit=3.5, backend="python"))
    np.testing.assert_array_equal(a.tau, b.tau)
    np.testing.assert_array_equal(b.tau_o, 0.0)
    np.testing.assert_array_equal(a.tau_task, b.tau_task)
    c = _paper_loop(OnlineOptimalController(arm, pid, zero, torque_limit=3.5))
    np.testing.assert_array_equal(c.tau_o, 0.0)
    np.testing.assert_allclose(c.tau, a.tau, rtol=1e-12, atol=1e-12)


def test_saturation_mask_zeroes_saturated_channels_of_D(monkeypatch):
    """Test 4: the rows of D = ∂τ/∂τ_o on saturated joints are zero, the others are not."""
    arm = robot("planar-3dof")
    ctrl = OnlineOptimalController(arm, default_pid_gains(arm),
                                   OptimalGains.create(2, 3, 1.0, 5.0, 0.1), torque_limit=0.4,
                                   backend="python")  # spies on the Python propagator
    seen = []
    original = ctrl.propagator.step

    def spy(q, v, tau, s_q, s_v, d, dt):
        seen.append((d.copy(), np.abs(tau) >= ctrl.tau_max))  # the mask of this sample
        return original(q, v, tau, s_q, s_v, d, dt)

    monkeypatch.setattr(ctrl.propagator, "step", spy)
    kin = TaskKinematics(arm)
    x0 = kin.position(arm.q_home)
    far = Target(x0 + np.array([0.05, -0.05]), np.zeros(2))
    simulate(Plant(arm.model), ctrl, lambda t: far, 0.3, arm.q_home, task_position=kin.position)
    mixed = [(d, sat) for d, sat in seen if sat.any() and not sat.all()]
    assert mixed, "the scenario must saturate some joints but not all"
    for d, sat in mixed:
        assert np.all(d[sat] == 0.0)
        assert np.all(np.abs(d[~sat]).sum(axis=1) > 0.0)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"pid": {"kp": [1, 2, 3]}},  # wrong size
        {"pid": {"kp": -1.0}},  # negative proportional gain
        {"pid": {"kd": -0.1}},
        {"pid": {"integral_limit": 0.0}},
        {"opt": {"gamma": -0.3}},  # negative γ ascends the cost
        {"opt": {"gamma": [0.1, 0.2, 0.3]}},  # one per joint: 2 on the paper arm
        {"opt": {"k_o": [1, 2, 3]}},
        {"opt": {"alpha": float("nan")}},
        {"opt": {"gamma_units": "per-second"}},
        {"pid": {"kp": "stiff"}},  # not a number
        {"opt": {"gamma": [0.1, None]}},
    ],
)
def test_bad_gains_are_refused_at_construction(kwargs):
    """Test 5."""
    pid_kw = {"kp": 600.0, "kd": 90.0, "ki": 0.0} | kwargs.get("pid", {})
    opt_kw = {"k_o": 1.0, "alpha": 1.0, "gamma": 0.1} | kwargs.get("opt", {})
    with pytest.raises(GainError) as info:
        OnlineOptimalController(robot("paper-arm"), PIDGains.create(2, **pid_kw),
                                OptimalGains.create(2, 2, **opt_kw))
    assert "\n" not in str(info.value)


def test_bad_torque_limits_are_refused():
    for limit in (-1.0, [1.0, 2.0, 3.0], "high", 0.0):
        with pytest.raises(GainError, match="torque limit"):
            CartesianPID(robot("paper-arm"), PIDGains.create(2, 600, 90), torque_limit=limit)


def test_gains_sized_for_another_arm_are_refused():
    with pytest.raises(GainError, match="axes"):
        CartesianPID(robot("panda"), PIDGains.create(2, 600, 90))
    with pytest.raises(GainError, match="n = "):
        OnlineOptimalController(robot("planar-3dof"), PIDGains.create(2, 600, 90),
                                OptimalGains.create(2, 2, 1, 1, 0.1))
    with pytest.raises(GainError, match="sample_time"):
        CartesianPID(robot("paper-arm"), PIDGains.create(2, 600, 90), sample_time=0.0)


def test_anti_windup_clamps_the_integral():
    arm = robot("paper-arm")
    pid = PIDGains.create(2, 600, 90, 100.0, integral_limit=1e-3)
    ctrl = CartesianPID(arm, pid, torque_limit=3.5)
    kin = TaskKinematics(arm)
    far = Target(np.array([0.25, 0.15]), np.zeros(2))  # out of reach: the error persists
    simulate(Plant(arm.model), ctrl, lambda t: far, 0.5, arm.q_home, task_position=kin.position)
    assert np.all(np.abs(ctrl.z) <= 1e-3 + 1e-15)
    assert np.isclose(np.max(np.abs(ctrl.z)), 1e-3)


def test_runaway_gradient_flow_stops_with_time_and_quantity():
    arm = robot("paper-arm")
    ctrl = OnlineOptimalController(arm, PIDGains.create(2, [600, 900], 90, -4.8),
                                   OptimalGains.create(2, 2, [17, 4], [17, 4], [0.3, 0.5],
                                                       gamma_units="per-sample"),
                                   torque_limit=3.5, clamp_tau_o=False)
    with pytest.raises(DivergenceError, match=r"t = \d+\.\d+ s") as info:
        _paper_loop(ctrl, duration=5.0)
    assert "tau_o" in str(info.value) or "velocity" in str(info.value)


@pytest.mark.slow
def test_optimal_part_improves_the_paper_task():
    """On the paper's task, the optimal part lowers the steady-state x error of the PID."""
    arm = robot("paper-arm")
    pid = PIDGains.create(2, [600, 900], 90, -4.8)
    a = _paper_loop(CartesianPID(arm, pid, torque_limit=3.5), duration=8.0)
    b = _paper_loop(OnlineOptimalController(
        arm, pid, OptimalGains.create(2, 2, [17, 4], [17, 4], [3.0, 5.0]), torque_limit=3.5),
        duration=8.0)
    late = a.t >= 4.0
    rms_a = np.sqrt(np.mean(a.true_error[late] ** 2, axis=0))
    rms_b = np.sqrt(np.mean(b.true_error[late] ** 2, axis=0))
    assert rms_b[0] < 0.7 * rms_a[0]
    assert np.any(np.abs(b.tau_o[-1]) > 1e-3)


@pytest.mark.parametrize("name", [*BUILTINS, "planar-10"])
def test_every_builtin_arm_tracks_a_reachable_target(name):
    """Test 6: PID + OC with default gains, 1.5 s on a 2 cm circle around home.

    The bound is loose on purpose: without gravity compensation the Cartesian PID sags by
    about a centimetre on the heavy arms until its integral catches up.
    """
    arm = robot(name)
    kin = TaskKinematics(arm)
    x0 = kin.position(arm.q_home)
    radius, omega = 0.02, 2.0
    u = np.zeros(arm.m)
    u[0] = 1.0
    w = np.zeros(arm.m)
    w[-1] = 1.0

    def circle(t):
        return Target(x0 + radius * (np.cos(omega * t) - 1) * u + radius * np.sin(omega * t) * w,
                      radius * omega * (-np.sin(omega * t) * u + np.cos(omega * t) * w))

    ctrl = OnlineOptimalController(arm, default_pid_gains(arm), default_optimal_gains(arm),
                                   joint_damping=default_joint_damping(arm))
    res = simulate(Plant(arm.model, substeps=2), ctrl, circle, 1.5, arm.q_home,
                   task_position=kin.position)
    assert res.status == "completed"
    err = np.linalg.norm(res.true_error, axis=1)
    assert np.all(np.isfinite(res.tau))
    assert err.max() < 0.05, f"max error {err.max():.3f} m"
    assert err[res.t >= 0.75].mean() < 0.025
