"""The stabilising PD as sampled (ocr.control.loop_modes.sampled_radius and its warning).

The one-period matrix is checked against central differences of the nonlinear arm integrated
over one period with the PD held (configurations moved with pin.integrate, gravity cancelled by
g(q) throughout, as the matrix assumes), on arms with prismatic joints (random-382), continuous ones
(random-293, nq ≠ nv) and redundant ones (planar-3dof, kinova); the radius against the
growth of a disturbance in the simulation itself; and what ``ocr verify`` does with it (and
with a check whose central differences are truncated, not wrong).
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

from ocr.checks.closed_loop import (
    SHORT_CHECK,
    compare_sensitivities,
    sampled_softening,
    verify_closed_loop,
)
from ocr.control.defaults import (
    default_joint_damping,
    default_pid_gains,
    pd_shape,
    task_inertia_matrix,
)
from ocr.control.loop_modes import (
    SAMPLED_TOLERANCE,
    SampledLoopWarning,
    loop_modes,
    sampled_radius,
    stable_sample_time,
    warn_sampled_loop,
)
from ocr.control.types_basic import pid_defaults
from ocr.experiments.config import parse_config
from ocr.experiments.presets import default_start
from ocr.experiments.runner import run_experiment
from ocr.experiments.toml_writer import dumps_toml
from ocr.kinematics import TaskKinematics
from ocr.robots import load_robot

STEP = 1e-7
SUBSTEPS = 40  # RK4 steps over one period for the reference


def _gains(robot, q, shape="diagonal"):
    """The diagonal default PD (random-382's is unstable as sampled), or ``shape``'s."""
    d = pid_defaults(robot, q, integral=False, shape=shape)
    return np.asarray(d["kp"]), np.asarray(d["kd"]), d["joint_damping"]


def _times(gain, x):
    return gain * x if gain.ndim == 1 else gain @ x


def _period_matrix(robot, q, kp, kd, damping, ts):
    """∂(δq, v)_{k+1}/∂(δq, v)_k of the arm over one period with the PD held, by central
    differences, of shape (2n, 2n)."""
    model, data = robot.model, robot.model.createData()
    kin = TaskKinematics(robot)
    x0, n = kin.position(q), model.nv

    def period(state):
        qk = pin.integrate(model, q, state[:n])
        vk = state[n:].copy()
        jac = kin.jacobian(qk)
        force = -_times(kp, kin.position(qk) - x0) - _times(kd, jac.dot(vk))
        tau = jac.T.dot(force) - damping * vk
        h = ts / SUBSTEPS
        qq, vv = qk, vk
        for _ in range(SUBSTEPS):  # RK4 on (q, v) with the PD's τ held, gravity cancelled
            def f(qs, vs):
                grav = pin.computeGeneralizedGravity(model, data, qs)
                return vs, pin.aba(model, data, qs, vs, tau + grav)
            k1 = f(qq, vv)
            k2 = f(pin.integrate(model, qq, 0.5 * h * k1[0]), vv + 0.5 * h * k1[1])
            k3 = f(pin.integrate(model, qq, 0.5 * h * k2[0]), vv + 0.5 * h * k2[1])
            k4 = f(pin.integrate(model, qq, h * k3[0]), vv + h * k3[1])
            qq = pin.integrate(model, qq, h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]))
            vv = vv + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        return np.concatenate([pin.difference(model, q, qq), vv])

    cols = []
    for i in range(2 * n):
        d = np.zeros(2 * n)
        d[i] = STEP
        cols.append((period(d) - period(-d)) / (2 * STEP))
    return np.array(cols).T


@pytest.mark.parametrize("shape", ["diagonal", "full"])
@pytest.mark.parametrize("arm", ["random-382", "random-293", "planar-3dof", "kinova"])
def test_the_radius_is_the_one_period_map_s_by_central_differences(arm, shape):
    robot = load_robot(arm)  # 382: three prismatic joints; 293, kinova: nq ≠ nv
    q = pin.integrate(robot.model, robot.q_home, np.full(robot.nv, 0.05))
    kp, kd, damping = _gains(robot, q, shape)
    for ts in (1e-3, 4e-4):
        reference = np.max(np.abs(np.linalg.eigvals(
            _period_matrix(robot, q, kp, kd, damping, ts))))
        assert sampled_radius(robot, kp, kd, ts, q, damping) == pytest.approx(reference,
                                                                                rel=2e-3)


def test_the_diagonal_pd_of_random_382_is_unstable_as_sampled_at_1_ms_and_stable_faster():
    """Three near-coplanar prismatic joints: Λ strongly oblique, a damping mode past 2/T_s."""
    robot = load_robot("random-382")
    q = robot.q_home
    kp, kd, damping = _gains(robot, q)
    assert sampled_radius(robot, kp, kd, 1e-3, q, damping) > 1.5
    t_ok = stable_sample_time(robot, kp, kd, 1e-3, q, damping)
    assert 2e-4 < t_ok < 1e-3
    assert sampled_radius(robot, kp, kd, t_ok, q, damping) <= 1 + SAMPLED_TOLERANCE
    assert sampled_radius(robot, kp, kd, 1.05 * t_ok, q, damping) > 1 + SAMPLED_TOLERANCE


@pytest.mark.parametrize("arm", ["paper-arm", "planar-3dof", "panda", "ur5", "random-0"])
def test_the_default_pd_of_other_arms_is_diagonal_and_stable_as_sampled(arm):
    robot = load_robot(arm)
    kp, kd, damping = _gains(robot, robot.q_home, "auto")
    assert kp.ndim == 1 and pd_shape(robot, sample_time=1e-3) == "diagonal"
    assert sampled_radius(robot, kp, kd, 1e-3, robot.q_home, damping) <= 1 + SAMPLED_TOLERANCE
    assert stable_sample_time(robot, kp, kd, 1e-3, robot.q_home, damping) == 1e-3


def test_the_default_pd_of_random_382_is_the_full_matrix_and_stable_as_sampled():
    """Where the diagonal PD cannot run, the default is K = ω² Λ: every mode near ω at home
    (the regularisation slows the heavy direction), none past 2/T_s; at T_s = 0.5 ms, where
    the diagonal one is stable, the default stays diagonal."""
    robot = load_robot("random-382")
    q = robot.q_home
    kp, kd, damping = _gains(robot, q, "auto")
    assert kp.shape == (3, 3) and kd.shape == (3, 3)
    np.testing.assert_allclose(kp, 625.0 * task_inertia_matrix(robot, q), rtol=1e-12)
    assert sampled_radius(robot, kp, kd, 1e-3, q, damping) <= 1 + SAMPLED_TOLERANCE
    modes = loop_modes(robot, kp, kd, q, damping)
    assert 24.0 < np.max(-modes.eigenvalues.real) < 26.0  # the diagonal one's: 3 080/s
    assert modes.decay > 5.0  # the diagonal one's slowest: 2.1/s
    assert pd_shape(robot, q, sample_time=5e-4) == "diagonal"
    assert pid_defaults(robot, q, sample_time=5e-4)["kp"].ndim == 1


def _pid_error(arm, sample_time, disturbance):
    """The pid+g run of ``arm`` holding the task position of its home, started
    ``disturbance`` (each joint coordinate, rad or m) off it: the error norm per sample."""
    robot = load_robot(arm)
    q0 = pin.integrate(robot.model, robot.q_home, np.full(robot.nv, disturbance))
    x_home = TaskKinematics(robot).position(robot.q_home)
    table = {"experiment": {"duration": 30 * sample_time},
             "control": {"sample_time": sample_time, "backend": "python"},
             "plant": {"substeps": 4},
             "robot": {"name": arm, "q0": q0.tolist()},
             "trajectory": {"type": "constant", "x": x_home.tolist()},
             "controllers": [{"type": "pid+g", "name": "pid+g", "ki": 0.0,
                              "pd_shape": "diagonal"}]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = run_experiment(parse_config(dumps_toml(table), source=arm))
    res = run.results["pid+g"]
    return np.linalg.norm(res.x_d - res.x, axis=1)


def test_a_disturbance_grows_in_the_simulation_as_the_radius_says():
    """random-382's default pid+g holding its home: at 1 ms a 1e-13 disturbance grows by ρ per
    period once its dominant mode leads (here from about the 15th period, until the torques
    reach their bounds near the 28th); at half the stable sample time it decays."""
    robot = load_robot("random-382")
    kp, kd, damping = _gains(robot, robot.q_home)
    rho = sampled_radius(robot, kp, kd, 1e-3, robot.q_home, damping)
    err = _pid_error("random-382", 1e-3, 1e-13)
    growth = (err[27] / err[15]) ** (1 / 12)
    assert growth == pytest.approx(rho, rel=1e-2)
    t_half = 0.5 * stable_sample_time(robot, kp, kd, 1e-3, robot.q_home, damping)
    calm = _pid_error("random-382", t_half, 1e-13)
    assert calm[-1] < calm[1]


def test_the_warning_names_the_controller_and_the_sample_time_that_is_stable():
    robot = load_robot("random-382")
    kp, kd, damping = _gains(robot, robot.q_home)
    with pytest.warns(SampledLoopWarning, match=r"controller 'pid': .* unstable as sampled at "
                      r"T_s = 1 ms .* sample time to 0\.\d+ ms or less"):
        warn_sampled_loop(robot, "pid", kp, kd, 1e-3, robot.q_home, damping)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warn_sampled_loop(robot, "pid", kp, kd, 2e-4, robot.q_home, damping)


def test_ocr_verify_softens_a_pd_unstable_as_sampled_and_then_is_exact():
    """random-382: with the diagonal PD the check's loop grows 2.1x per period and its
    differences overflow (1e93 before); halved once, the PD is stable and every row exact.
    The default (full-matrix) PD needs no softening, and is exact too."""
    robot = load_robot("random-382")
    q0 = robot.q_home
    base = default_pid_gains(robot, q=q0, shape="diagonal")
    softened, halvings = sampled_softening(robot, base, q0)
    assert halvings == 1
    np.testing.assert_allclose(softened.kd, base.kd / 2)
    assert sampled_radius(robot, softened.kp, softened.kd, 1e-3, q0,
                          default_joint_damping(robot, q=q0)) <= 1 + SAMPLED_TOLERANCE
    for pid in (base, None):
        rows = verify_closed_loop(robot, q0=q0, pid=pid)
        assert len(rows) == 6 and all(r.ok for r in rows), rows
        assert max(r.rel_error for r in rows) < 1e-6
    assert sampled_softening(robot, default_pid_gains(robot, q=q0), q0)[1] == 0


def test_richardson_removes_the_truncation_of_a_strongly_nonlinear_check():
    """random-470-zero from its moved start (8 joints, nq ≠ nv, |S| about 2000): the plain
    central difference's error scales as h² and misses 1e-5 at h = 1e-5; extrapolated, it is
    orders of magnitude below, so verify's retry tells truncation from a wrong derivative."""
    robot = load_robot("random-470-zero")
    q0, _ = default_start(robot)
    rel = {}
    for richardson in (False, True):
        c = compare_sensitivities(robot, q0=q0, update="gradient", richardson=richardson)
        rel[richardson] = np.max(np.abs(c.s_q - c.fd_s_q)) / np.max(np.abs(c.fd_s_q))
    assert 3e-6 < rel[False] < 1e-4, rel  # truncation, at the check's own h
    assert rel[True] < 1e-2 * rel[False] and rel[True] < 1e-7, rel


def test_a_wrong_closed_loop_sensitivity_still_fails_after_the_extrapolated_retry(monkeypatch):
    """S_q scaled by 1 + 1e-4: above the tolerance whatever the reference's accuracy."""
    from ocr.control import OnlineOptimalController

    original = OnlineOptimalController.sample_sensitivities.fget

    def broken(self):
        s_q, s_v, s_z = original(self)
        return s_q * (1 + 1e-4), s_v, s_z

    monkeypatch.setattr(OnlineOptimalController, "sample_sensitivities", property(broken))
    rows = verify_closed_loop(load_robot("paper-arm"))
    failed = [r.quantity for r in rows if not r.ok]
    assert failed == ["closed-loop S_q = dq/dtau_o", "closed-loop (gauss-newton, g) S_q = dq/dF_o"]


def test_a_loop_too_sensitive_for_differences_is_checked_over_a_shorter_horizon():
    """random-485 (an 11 g, 0.0035 N m wrist) from its start: over 0.5 s the frozen pid+oc's
    S_q reaches 1.4e6 and no usable step's difference is linear; over SHORT_CHECK every row
    is exact, and the rows say which horizon they are."""
    robot = load_robot("random-485")
    q0, _ = default_start(robot)
    rows = verify_closed_loop(robot, q0=q0)
    assert all(r.ok for r in rows), rows
    assert all(f"over {SHORT_CHECK:g} s" in r.quantity for r in rows), rows
    assert max(r.rel_error for r in rows) < 1e-6


def test_only_the_cartesian_pid_family_is_checked_as_sampled():
    """OSC's kp, kd are a task acceleration's gains [1/s², 1/s], not a force through Jᵀ: given
    the very numbers of random-382's unstable PD, the OSC run must not warn, the pid run must."""
    robot = load_robot("random-382")
    kp, kd, _ = _gains(robot, robot.q_home)
    gains = {"kp": kp.tolist(), "kd": kd.tolist()}
    table = {"experiment": {"duration": 0.01}, "robot": {"name": "random-382"},
             "trajectory": {"type": "constant",
                            "x": TaskKinematics(robot).position(robot.q_home).tolist()},
             "controllers": [{"type": "osc", "name": "osc", **gains},
                             {"type": "pid", "name": "pid", **gains}]}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run_experiment(parse_config(dumps_toml(table), source="random-382"),
                       on_divergence="stop")
    said = [str(w.message) for w in caught if issubclass(w.category, SampledLoopWarning)]
    assert len(said) == 1 and said[0].startswith("controller 'pid'"), said
