"""The Gauss-Newton guard (issue 18, docs/method.md "The guard"): when the optimiser's own
prediction fails (the cost I grows persistently past every earlier level, or the sensitivities
overflow), F_o relaxes to zero and the stabilising part keeps the loop; it never trips on a
healthy run, and the paper's gradient path does not have it."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot

from ocr.control import OnlineOptimalController, Target
from ocr.control.constants import GUARD_INTEGRAL_TIME, GUARD_RISES
from ocr.control.defaults import (
    default_gauss_newton_gains,
    default_joint_damping,
    default_nullspace_gains,
    default_optimal_gains,
    default_pid_gains,
)
from ocr.control.period import optimal_period
from ocr.control.updates import GUARD_OFF, GaussNewtonGains, guard_step, tripped_guard
from ocr.exceptions import GainError
from ocr.experiments.config import parse_config
from ocr.experiments.presets import default_config
from ocr.experiments.runner import run_experiment
from ocr.experiments.toml_writer import dumps_toml
from ocr.kinematics import TaskKinematics


def _run(costs, window=4):
    """The guard fed window means ``costs`` (each held over a window); the window it trips in,
    or None."""
    guard, k = GUARD_OFF, 0
    for i, c in enumerate(costs):
        for _ in range(window):
            guard = guard_step(guard, c, k, window)
            k += 1
        if guard[-1]:
            return i
    return None


def test_the_guard_trips_on_a_persistent_growth_past_every_earlier_level():
    start = [1e-2, 1e-4, 1e-6]
    assert _run(start + [1e-6 * 3**i for i in range(12)]) == 3 + 9  # 3^9 e-6 > 1e-2
    # a growth as steep that stays below the start's transient: a healthy path's cycle
    assert _run(start + [1e-9 * 3**i for i in range(12)]) is None
    # past the record but not rising in a row: a single jump, then flat
    assert _run(start + [1e-1] * 8) is None
    # rising by less than GUARD_GROWTH per window
    assert _run(start + [1e-6 * 1.9**i for i in range(40)]) is None


def _samples(costs, window, fast):
    """The guard fed one cost per sample, windows of ``window`` and ``fast`` samples: the
    sample it trips at and its tripped state, or None."""
    guard = GUARD_OFF
    for k, c in enumerate(costs):
        guard = guard_step(guard, c, k, window, fast)
        if guard[-1]:
            return k, guard
    return None


def test_the_fast_windows_catch_a_burst_the_long_ones_catch_late():
    """A start transient, a quiet stretch, then a cost tripling every 12 samples (a burst):
    windows of 40 samples need three of their own rises (120 samples); windows of 12 trip
    more than a long window sooner, and the tripped state holds the tripping fast window's
    mean."""
    costs = [1e-4] * 40 + [1e-6] * 200 + [1e-6 * 3 ** (i / 12) for i in range(240)]
    slow = _samples(costs, 40, 0)
    quick = _samples(costs, 40, 12)
    assert slow is not None and quick is not None
    assert quick[0] + 40 < slow[0], (quick[0], slow[0])
    k = quick[0]
    assert quick[1][1] == pytest.approx(np.mean(costs[k - 11:k + 1]))
    assert tripped_guard(quick[1])[1] == quick[1][1]


def test_a_slow_growth_is_still_caught_by_the_long_windows():
    """A cost that grows 2.2x per long window (1.27x per fast one, never a fast rise) trips the
    long windows whether or not the fast ones watch too, at the same sample."""
    costs = [1e-2] * 40 + [1e-6] * 200 + [1e-6 * 2.2 ** (i / 40) for i in range(1200)]
    slow, both = _samples(costs, 40, 0), _samples(costs, 40, 12)
    assert slow is not None and both is not None and slow[0] == both[0]


def test_the_guard_needs_its_rises_in_a_row():
    costs = [1.0, 0.01]
    for _ in range(3):
        costs += [0.02 * 3**i for i in range(GUARD_RISES - 1)] + [0.01]  # broken each time
    assert _run(costs) is None
    assert _run(costs + [0.05 * 3**i for i in range(GUARD_RISES + 1)]) is not None


def test_guard_settings_are_validated_and_the_window_is_in_time_constants():
    assert GaussNewtonGains.create(0.02).guard_window(1e-3) == 100
    assert GaussNewtonGains.create(0.002).guard_window(1e-3) == 10
    assert default_gauss_newton_gains().guard
    with pytest.raises(GainError, match="guard"):
        GaussNewtonGains.create(0.02, guard="yes")
    assert GaussNewtonGains.create(0.02, window=1.5).guard_window(1e-3) == 30
    assert GaussNewtonGains.create(0.02).guard_fast_window(1e-3) == 30  # 1.5 T_c by default
    assert GaussNewtonGains.create(0.02, fast_window=0.0).guard_fast_window(1e-3) == 0
    for bad in (-1.0, float("nan")):
        with pytest.raises(GainError, match="guard_fast_window"):
            GaussNewtonGains.create(0.02, fast_window=bad)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(GainError, match="guard_window"):
            GaussNewtonGains.create(0.02, window=bad)


def test_the_guard_window_key_reaches_both_backends():
    """``guard_window`` (in T_c) sets the period's window; the compiled period still takes the
    configuration (its guard reads the window from the parameters)."""
    from ocr.control.compiled import unsupported
    from ocr.control.controller_type import BuildContext
    from ocr.control.registry import controller_type
    from ocr.experiments.presets import default_config
    from ocr.experiments.runner import build_robot, initial_configuration

    config = default_config("panda", controllers=("pid+g+oc",))
    robot = build_robot(config)
    q0 = initial_configuration(robot, config.robot)
    table = {**config.controllers[0], "guard_window": 1.5}
    ctrl = controller_type("pid+g+oc").build(robot, table, BuildContext(1e-3, q0=q0))
    assert ctrl.params.guard_window == round(1.5 * ctrl.params.gauss_newton.time_constant / 1e-3)
    assert unsupported(ctrl.params, ctrl.workspace) is None
    with pytest.raises(GainError, match="guard_window"):
        controller_type("pid+g+oc").build(robot, {**table, "guard_window": 0.0},
                                          BuildContext(1e-3, q0=q0))


def _controller(name, guard=True):
    arm = robot(name)
    return OnlineOptimalController(
        arm, default_pid_gains(arm), default_optimal_gains(arm), update="gauss-newton",
        gauss_newton=GaussNewtonGains.create(guard=guard),
        joint_damping=default_joint_damping(arm), gravity_feedforward=True,
        nullspace=default_nullspace_gains(arm))


@pytest.mark.parametrize("name", ["panda", "kinova"])
def test_overflowing_sensitivities_hand_the_loop_back_instead_of_a_nan_torque(name):
    """S of order 1e200: the Gauss-Newton normal matrix overflows and the step is NaN."""
    arm = robot(name)
    target = Target(TaskKinematics(arm).position(arm.q_home) + 0.01, np.full(arm.m, 0.05))
    v = np.full(arm.nv, 0.1)
    for guard in (True, False):
        ctrl = _controller(name, guard)
        state = ctrl.state._replace(decision=np.full(arm.m, 2.0),
                                    s_q=np.full((arm.nv, arm.m), 1e200),
                                    s_v=np.full((arm.nv, arm.m), 1e200))
        out = optimal_period(ctrl.params, ctrl.workspace, state, 0.5, arm.q_home, v, target)
        if guard:
            assert out.state.guard[-1]
            np.testing.assert_allclose(out.state.decision, 2.0 * (1 - 1e-3 / 0.02))
            assert not out.state.s_q.any() and not out.state.s_v.any()
            assert not out.state.z.any()  # the PID's integral starts at the trip
            assert out.state.guard[0] == 1.0  # the null-space torque's share, then fading
            after = optimal_period(ctrl.params, ctrl.workspace, out.state, 0.501, arm.q_home,
                                   v, target)  # F_o keeps relaxing, the integral takes over
            ki = ctrl.params.pid.kp / GUARD_INTEGRAL_TIME
            np.testing.assert_allclose(after.state.z, 1e-3 * after.signals.e)
            np.testing.assert_allclose(after.state.decision, 2.0 * (1 - 1e-3 / 0.02) ** 2
                                       + ki * after.state.z)
            assert after.state.guard[0] == pytest.approx(1 - 1e-3 / 0.02)
            q1 = pin.integrate(arm.model, arm.q_home, np.full(arm.nv, 0.05))  # off the rest
            null, (J, H) = ctrl.workspace.null, _jh(ctrl, q1)
            tau_n = null.evaluate(q1, v, J, H)[0]
            kept = null.projector(J)[0].dot(null.limit_torque(q1)[0] - (
                null.gains.damping + null.limit_damper(q1, v)[0]) * v)  # barrier and dampers
            assert np.abs(tau_n - kept).max() > 1e-6  # the posture spring is not zero here
            full = optimal_period(ctrl.params, ctrl.workspace, out.state._replace(
                guard=(1.0, *out.state.guard[1:])), 0.501, q1, v, target)
            half = optimal_period(ctrl.params, ctrl.workspace, out.state._replace(
                guard=(0.5, *out.state.guard[1:])), 0.501, q1, v, target)
            np.testing.assert_allclose(full.signals.tau_task - half.signals.tau_task,
                                       0.5 * (tau_n - kept), atol=1e-12)  # the spring fades
        else:
            assert not np.isfinite(out.state.decision).all()


def _jh(ctrl, q):
    ks = ctrl.task.evaluate(q, np.zeros(ctrl.robot.nv), Target(np.zeros(ctrl.m), np.zeros(ctrl.m)))
    return ks.J, ks.H


OLD_PATHS = {
    "random-80-zero": {"type": "circle", "center": [-0.23722029120293386, -0.2187971155075434,
                                                    1.1436528829599542],
                       "radius": 0.1283, "plane": [0, 2], "omega": 1.0,
                       "phase": 1.7971347928178525},
    "random-53": {"type": "circle", "center": [-0.32820580802902505, 0.4161633127540132,
                                               0.4702262309831888],
                  "radius": 0.1073, "plane": [0, 2], "omega": 1.0},
}
"""The default circles these arms had before the fit checked the controller's route (issue 18,
ocr.sim.route): the route check now gives them paths on which the guard need not act, so the
guard's tests keep the paths that made it trip (random-80-zero's for a 1.2 s run)."""


def _arm_run(arm, duration, guard_off=False, handbacks=()):
    """pid and pid+g+oc (``guard_off``: without its guard; ``handbacks``: one more pid+g+oc
    per hand-back, named handback-HANDBACK) on ARM's default start, on its path of
    :data:`OLD_PATHS` if it has one, else its default path."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        config = default_config(arm, controllers=("pid", "pid+g+oc"), duration=duration)
        if guard_off or handbacks or arm in OLD_PATHS:
            import tomllib
            data = tomllib.loads(config.text)
            if arm in OLD_PATHS:
                data["trajectory"] = OLD_PATHS[arm]
            ours = next(c for c in data["controllers"] if c["type"] == "pid+g+oc")
            if guard_off:
                ours["guard"] = False
            data["controllers"] += [{**ours, "name": f"handback-{h}", "guard_handback": h}
                                    for h in handbacks]
            config = parse_config(dumps_toml(data), source="guard-variants")
        return run_experiment(config, on_divergence="stop")


def _excess(run, name):
    """How far the run's joints went past their limits at most [rad or m] (<= 0: inside)."""
    from ocr.control.nullspace import bounded_joints

    iq, _, lo, hi = bounded_joints(run.robot.model)
    q = run.results[name].q[:, iq]
    return float(np.max(np.maximum(lo - q, q - hi)))


@pytest.mark.slow
def test_random_80_zero_completes_where_its_sensitivities_overflowed():
    """random-80-zero from its moved start: a 0.045 N m wrist chatters in and out of saturation,
    the sampled loop's linearisation is unstable and S grows by 1e7 every 40 ms while the loop
    stays bounded; without the guard the Gauss-Newton step turns NaN before 1.2 s."""
    without = _arm_run("random-80-zero", 1.2, guard_off=True).summaries["pid+g+oc"]
    assert without.status == "diverged"
    run = _arm_run("random-80-zero", 1.2)
    s = run.summaries
    assert s["pid+g+oc"].completed
    assert s["pid+g+oc"].worst_rms_second_half <= s["pid"].worst_rms_second_half


@pytest.mark.slow
def test_random_53_is_no_longer_worse_than_the_pid_and_stays_inside_its_limits():
    """random-53: a 0.023 N m wrist driven into its limit band, then the whip (224 mm against
    pid's 118 mm without the guard, 4 s); the guard trips at 2.7-3.0 s. The default hand-back
    keeps the null-space limit barrier and damper: the joints stay inside their limits (1.24
    mm); the hand-back that fades every null-space term lets joint 7 drift 0.15 rad past its
    limit 0.2 s after the trip (1.87 mm)."""
    run = _arm_run("random-53", 4.0, handbacks=("pid",))
    ours, pid = (run.summaries[c].worst_rms_second_half for c in ("pid+g+oc", "pid"))
    assert ours * 10 <= pid, (ours, pid)
    assert 2.5 < run.results["pid+g+oc"].meta["guard_tripped_at"] < 3.2
    assert "guard_tripped_at" not in run.results["pid"].meta
    assert _excess(run, "pid+g+oc") <= 1e-3
    assert _excess(run, "handback-pid") > 0.1  # the hand-back without the barrier
    assert run.summaries["handback-pid"].worst_rms_second_half * 10 <= pid


def _tripped(ctrl, arm, share):
    """The controller's state just after a trip, with the null-space share ``share``."""
    return ctrl.state._replace(guard=(share, 0.0, 0.0, 0, 0.0, 0.0, 0.0, 0, True))


@pytest.mark.parametrize("name", ["panda", "planar-3dof"])
def test_the_barrier_hand_back_keeps_the_limit_barrier_and_the_null_space_damper(name):
    """``guard_handback = "barrier"``: once the posture spring has faded (share 0) the torque
    still holds P (u_l − (B_n + c_l) q̇), the barrier and dampers of a joint inside its limit
    band; the ``"pid"`` hand-back holds none of it, ``"nullspace"`` all of τ_n."""
    arm = robot(name)
    lo, hi = arm.model.lowerPositionLimit, arm.model.upperPositionLimit
    q = arm.q_home.copy()
    q[0] = hi[0] - 0.02 * (hi[0] - lo[0])  # inside the 10 % band of joint 0
    v = np.linspace(0.1, -0.2, arm.nv)
    target = Target(TaskKinematics(arm).position(q) + 0.01, np.full(arm.m, 0.05))
    tau = {}
    for handback in ("pid", "barrier", "nullspace"):
        ctrl = _controller(name)
        params = ctrl.params
        params = type(params)(**{**{f: getattr(params, f) for f in (
            "pid", "optimal", "rule", "sample_time", "tau_max", "joint_damping", "sensitivity",
            "clamp", "freeze", "max_tau_o", "weights")},
            "gauss_newton": GaussNewtonGains.create(handback=handback)})
        out = optimal_period(params, ctrl.workspace, _tripped(ctrl, arm, 0.0), 1.0, q, v, target)
        tau[handback] = out.signals.tau_task
    null = _controller(name).workspace.null
    J, H = _jh(_controller(name), q)
    proj = null.projector(J)[0]
    u_l, c_l = null.limit_torque(q)[0], null.limit_damper(q, v)[0]
    assert np.abs(u_l).max() > 0 and c_l[0] > 0  # the barrier and its damper act
    np.testing.assert_allclose(tau["barrier"] - tau["pid"],
                               proj.dot(u_l - (null.gains.damping + c_l) * v), atol=1e-12)
    np.testing.assert_allclose(tau["nullspace"] - tau["pid"], null.evaluate(q, v, J, H)[0],
                               atol=1e-12)
    with pytest.raises(GainError, match="guard_handback"):
        GaussNewtonGains.create(handback="none")
