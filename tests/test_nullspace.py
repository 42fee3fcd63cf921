"""Gravity feed-forward, null-space posture and joint-limit terms: torques and their exact
derivatives T_q, T_v against central differences (configurations moved with pin.integrate)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot

from ocr.control.nullspace import GravityTerm, NullSpaceGains, NullSpaceTerm, bounded_joints
from ocr.exceptions import GainError
from ocr.kinematics import TaskKinematics

ARMS = ["planar-3dof", "panda", "kinova", "ur5", "random-4"]


def _rel(value, reference):
    return float(np.max(np.abs(value - reference)) / np.max(np.abs(reference)))


def _term(arm, limit_stiffness=50.0, band=0.45, metric="identity", limit_damping=6.0):
    """A term whose barrier and its damper are active at a random posture (a wide band),
    rest = home."""
    gains = NullSpaceGains.create(arm.nv, 30.0, 4.0, limit_stiffness, band, metric=metric,
                                  limit_damping=limit_damping)
    jac = TaskKinematics(arm).jacobian(arm.q_home)
    return NullSpaceTerm(arm.model, gains, arm.q_home, jac)


def _sample(arm, seed=3):
    rng = np.random.default_rng(seed)
    return arm.random_configuration(rng, 0.6), rng.normal(0.0, 1.0, arm.nv)


def _fd_q(fn, model, q, h=1e-6):
    cols = []
    for k in range(model.nv):
        delta = np.zeros(model.nv)
        delta[k] = h
        cols.append((fn(pin.integrate(model, q, delta)) - fn(pin.integrate(model, q, -delta)))
                    / (2 * h))
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("metric", ["identity", "inertia"])
@pytest.mark.parametrize("name", ARMS)
def test_null_space_torque_derivatives_match_finite_differences(name, metric):
    arm = robot(name)
    term, kin = _term(arm, metric=metric), TaskKinematics(arm)
    q, v = _sample(arm)
    iq, iv, lo, hi = bounded_joints(arm.model)
    q[iq[0]] = lo[0] + 0.3 * 0.45 * (hi[0] - lo[0])  # where the barrier's damper grows,
    v[iv[0]] = -abs(v[iv[0]]) - 0.1  # approaching the lower limit
    state = kin.compute(q, v)
    tau, t_q, t_v = term.evaluate(q, v, state.J, state.H)

    def torque(qq, vv=v):
        s = kin.compute(qq, vv)
        return term.evaluate(qq, vv, s.J, s.H)[0]

    assert np.max(np.abs(tau)) > 1e-3
    assert np.any(term.limit_damper(q, v)[1] != 0)  # the barrier's damper varies with q here
    assert _rel(t_q, _fd_q(torque, arm.model, q)) < 1e-6
    fd_v = np.stack([(torque(q, v + 1e-6 * e) - torque(q, v - 1e-6 * e)) / 2e-6
                     for e in np.eye(arm.nv)], axis=1)
    assert _rel(t_v, fd_v) < 1e-6


def test_frozen_projector_is_not_the_derivative():
    """Dropping (∂P/∂q) u is measurably wrong: the test above can fail."""
    arm = robot("panda")
    term, kin = _term(arm), TaskKinematics(arm)
    q, v = _sample(arm)
    s = kin.compute(q, v)
    _, t_q, _ = term.evaluate(q, v, s.J, s.H)
    proj, _ = term.projector(s.J)
    u_l, du = term.limit_torque(q)
    frozen = proj @ (-np.diag(term.gains.stiffness) + np.diag(du))
    assert _rel(frozen, t_q) > 1e-2


@pytest.mark.parametrize("name", ARMS)
def test_projector_maps_into_the_null_space(name):
    """J P = ε A⁻¹ J is small: the posture term acts in the null space only."""
    arm = robot(name)
    term, kin = _term(arm), TaskKinematics(arm)
    q, _ = _sample(arm)
    jac = kin.jacobian(q)
    proj, _ = term.projector(jac)
    assert np.linalg.norm(jac @ proj, 2) < 1e-2 * np.linalg.norm(jac, 2)
    np.testing.assert_allclose(proj, proj.T, atol=1e-12)


@pytest.mark.parametrize("name", ["panda", "kinova", "random-18"])
def test_inertia_metric_gives_the_tool_no_acceleration_at_rest(name):
    """W = M⁻¹(q_rest): J M⁻¹ τ_n ≈ 0 at the rest posture (dynamically consistent), where the
    kinematic projector's torque accelerates the tool (the reason for the metric)."""
    arm = robot(name)
    kin = TaskKinematics(arm)
    jac = kin.jacobian(arm.q_home)
    minv = np.linalg.inv(arm.mass_matrix(arm.q_home))
    u = np.random.default_rng(0).normal(0.0, 1.0, arm.nv)
    accel = {}
    for metric in ("identity", "inertia"):
        term = _term(arm, metric=metric)
        proj, _ = term.projector(jac)
        accel[metric] = np.linalg.norm(jac @ minv @ proj @ u)
    scale = np.linalg.norm(jac @ minv @ u)
    assert accel["inertia"] < 1e-2 * scale
    assert accel["identity"] > 10 * accel["inertia"]


def test_inertia_metric_is_m_inverse_with_unit_mean_diagonal():
    arm = robot("kinova")
    term = _term(arm, metric="inertia")
    minv = np.linalg.inv(arm.mass_matrix(arm.q_home))
    np.testing.assert_allclose(term.metric, minv / np.mean(np.diag(minv)), rtol=1e-9,
                               atol=1e-12)


def test_barrier_pushes_away_from_limits_and_only_near_them():
    arm = robot("panda")
    term = _term(arm, limit_stiffness=100.0, band=0.1)
    iq, iv, lo, hi = bounded_joints(arm.model)
    assert iq.size == arm.nv
    mid = 0.5 * (lo + hi)
    u, _ = term.limit_torque(mid)
    np.testing.assert_array_equal(u, 0.0)
    near_hi = mid.copy()
    near_hi[1] = hi[1] - 0.01 * (hi[1] - lo[1])
    near_lo = mid.copy()
    near_lo[1] = lo[1] + 0.01 * (hi[1] - lo[1])
    assert term.limit_torque(near_hi)[0][1] < 0.0 < term.limit_torque(near_lo)[0][1]


def test_barrier_damper_acts_in_the_inner_half_of_the_band_and_is_held():
    """c = c_l (δ_d/s − 1) with δ_d = δ/2 (LIMIT_DAMPING_BAND): zero in the outer half of the
    band and at δ_d, c_l/3 at 3δ/8, held at c_l below δ/4 (LIMIT_DAMPING_HOLD); its derivative
    is the slope of c in q (positive towards the upper limit, where s shrinks as q grows). It
    damps only a joint approaching the limit."""
    from ocr.control.constants import LIMIT_DAMPING_BAND, LIMIT_DAMPING_HOLD

    assert (LIMIT_DAMPING_BAND, LIMIT_DAMPING_HOLD) == (0.5, 0.25)  # the shares below
    arm = robot("panda")
    term = _term(arm, limit_stiffness=100.0, band=0.1, limit_damping=3.0)
    iq, iv, lo, hi = bounded_joints(arm.model)
    mid, span = 0.5 * (lo + hi), hi - lo
    c_of, up, down = {}, np.full(arm.nv, 0.2), np.full(arm.nv, -0.2)
    for share in (0.3, 0.08, 0.05, 0.0375, 0.025, 0.01):
        q = mid.copy()
        q[1] = hi[1] - share * span[1]
        c_of[share] = term.limit_damper(q, up)  # towards the upper limit
        assert not term.limit_damper(q, down)[0].any()  # away from it: no damper
    assert not c_of[0.3][0].any() and not c_of[0.08][0].any()
    assert c_of[0.05][0][1] == pytest.approx(0.0, abs=1e-9)
    assert c_of[0.0375][0][1] == pytest.approx(1.0)
    assert c_of[0.025][0][1] == pytest.approx(3.0) == c_of[0.01][0][1]  # held
    assert c_of[0.0375][1][1] == pytest.approx(3.0 * 0.05 * span[1] / (0.0375 * span[1]) ** 2)
    assert c_of[0.01][1][1] == 0.0
    q = mid.copy()
    q[1] = lo[1] + 0.0375 * span[1]
    c, dc = term.limit_damper(q, down)
    assert c[1] == pytest.approx(1.0) and dc[1] < 0.0  # q up: away from the lower limit
    assert not term.limit_damper(q, up)[0].any()


def test_default_barrier_damper_keeps_its_damping_ratio():
    """The default c_l is LIMIT_DAMPING √(k_l/K_n) B_n: deep in the band the barrier's damping
    ratio is LIMIT_DAMPING / 2 times the posture's."""
    from ocr.control.constants import LIMIT_DAMPING
    from ocr.control.defaults import default_nullspace_gains

    arm = robot("panda")
    g = default_nullspace_gains(arm)
    np.testing.assert_allclose(g.limit_damping,
                               LIMIT_DAMPING * np.sqrt(g.limit_stiffness / g.stiffness)
                               * g.damping)


def test_continuous_joints_have_no_limit_term():
    arm = robot("kinova")
    iq, iv, _, _ = bounded_joints(arm.model)
    assert arm.model.nq != arm.nv
    assert iv.size < arm.nv  # the continuous joints are skipped


@pytest.mark.parametrize("name", ["paper-arm", "kinova", "panda"])
def test_gravity_derivative_matches_finite_differences(name):
    arm = robot(name)
    term = GravityTerm(arm.model)
    q, _ = _sample(arm)
    g, dg = term.evaluate(q)
    fd = _fd_q(lambda qq: GravityTerm(arm.model).evaluate(qq)[0], arm.model, q)
    assert np.max(np.abs(g)) > 1e-3
    assert _rel(dg, fd) < 1e-6


@pytest.mark.parametrize("kwargs", [{"stiffness": -1.0}, {"damping": [1.0, 2.0]},
                                    {"limit_band": 0.5}, {"regularisation": 0.0},
                                    {"limit_stiffness": float("nan")}, {"metric": "mass"},
                                    {"limit_damping": -1.0}])
def test_bad_null_space_gains_are_refused(kwargs):
    args = {"stiffness": 1.0, "damping": 1.0} | kwargs
    with pytest.raises(GainError):
        NullSpaceGains.create(3, **args)
