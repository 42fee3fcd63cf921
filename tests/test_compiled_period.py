"""The compiled control period (issue 21, ocr.control.compiled) against the Python period: each
of 1000 samples from the same optimiser state, on the paper arm, planar-3dof, panda and kinova
(nq != nv), for every compiled configuration, with saturation active; its whitelist (anything
else runs Python under "auto" and raises under "compiled"); the backend choice; divergence
errors; and `ocr reproduce`'s summary on both backends.

Tests that need the extension skip when it is absent, and fail under CI (which builds it).
"""

from __future__ import annotations

import dataclasses
import os
import pickle

import numpy as np
import pytest
from conftest import robot

from ocr.control import OnlineOptimalController, Target
from ocr.control.base import task_jacobian
from ocr.control.compiled import unsupported
from ocr.control.constants import GUARD_RISES
from ocr.control.defaults import (
    default_gauss_newton_gains,
    default_joint_damping,
    default_nullspace_gains,
    default_optimal_gains,
    default_pid_gains,
)
from ocr.control.gains import PIDGains
from ocr.exceptions import BackendError, DivergenceError
from ocr.kinematics import TaskKinematics
from ocr.kinematics.tasks import PoseTask, PositionTask
from ocr.sim.plant import Plant

ARMS = ["paper-arm", "planar-3dof", "panda", "kinova"]
RTOL = 1e-12
RTOL_FULL = 1e-10
"""With full gain matrices: numpy's and Eigen's products sum in different orders, and the
Gauss-Newton step's solve amplifies that rounding (kinova's gradient: 5e-12 by sample 964)."""
SAMPLES = 1000


@pytest.fixture(autouse=True)
def _no_forced_backend(monkeypatch):
    """These tests choose the backend themselves, also in CI's OCR_BACKEND=python pass."""
    monkeypatch.delenv("OCR_BACKEND", raising=False)


def _controller(name: str, case: str, backend: str, **extra) -> OnlineOptimalController:
    """``case``: "paper" (pid+oc: gradient rule, no gravity), "gn+g" (Gauss-Newton, gravity, no
    null space), "gradient+g+limit" (gradient rule with gravity, an integral limit, reduced
    sensitivity, 2 substeps, no clamp), "gn+g+null" (the default pid+g+oc: the inertia metric),
    "gradient+null" (the identity metric); both null-space cases with the joint-limit barrier's
    band widened to 45 % of each range, so that it acts on most samples. A case ending in
    "+full" is that case with the full-matrix PD (K from the matrix Λ)."""
    arm = robot(name)
    full = case.endswith("+full")
    case = case.removesuffix("+full")
    pid = default_pid_gains(arm, shape="full" if full else "auto")
    kwargs: dict = {"joint_damping": default_joint_damping(arm)}
    if case == "gn+g":
        kwargs.update(update="gauss-newton", gauss_newton=default_gauss_newton_gains(),
                      gravity_feedforward=True)
    elif case in ("gn+g+null", "gradient+null"):
        gn = case == "gn+g+null"
        null = default_nullspace_gains(arm, metric="inertia" if gn else "identity")
        kwargs.update(nullspace=dataclasses.replace(null, limit_band=0.45))
        if gn:
            kwargs.update(update="gauss-newton", gauss_newton=default_gauss_newton_gains(),
                          gravity_feedforward=True)
    elif case == "gradient+g+limit":
        pid = PIDGains(pid.kp, pid.kd, pid.ki + 50.0, np.full(arm.m, 2e-4))  # (full: every entry)
        kwargs.update(gravity_feedforward=True, sensitivity="reduced", substeps=2,
                      clamp_tau_o=False, max_tau_o=1e30)
    kwargs.update(extra)
    return OnlineOptimalController(arm, pid, default_optimal_gains(arm, gamma=1.0),
                                   backend=backend, **kwargs)


def _samples(arm, steps: int, seed: int = 0):
    """Measurements along a wiggle about home, targets 2-4 cm off the start moving at 5 cm/s."""
    rng = np.random.default_rng(seed)
    x0 = TaskKinematics(arm).position(arm.q_home)
    for k in range(steps):
        q = arm.integrate(arm.q_home, 0.3 * np.sin(0.01 * k + np.arange(arm.nv)))
        target = Target(x0 + 0.02 + 0.02 * np.sin(0.003 * k), np.full(arm.m, 0.05))
        yield 1e-3 * k, q, 0.5 * rng.standard_normal(arm.nv), target


def _agree(a: np.ndarray, b: np.ndarray, what: str, rtol: float = RTOL) -> None:
    """Each sample's (first axis) arrays agree within ``rtol`` relative to the sample's
    largest."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} != {b.shape}"
    axes = tuple(range(1, a.ndim))
    scale = np.max(np.abs(a), axis=axes) if axes else np.abs(a)
    diff = np.max(np.abs(a - b), axis=axes) if axes else np.abs(a - b)
    rel = np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), diff)
    k = int(np.argmax(rel))
    assert rel[k] <= rtol, f"{what}: relative difference {rel[k]:.3g} > {rtol:g} at sample {k}"


FIELDS = ("tau", "e", "edot", "force", "tau_task", "tau_o", "cost", "gradient", "decision",
          "s_q", "s_v", "s_z", "z")


def _compare(name: str, case: str, **extra) -> int:
    """Run the Python controller over the samples; at each, the compiled period from the same
    state. Returns how many samples saturated."""
    rtol = RTOL_FULL if case.endswith("+full") else RTOL
    py = _controller(name, case, "python", **extra)
    cc = _controller(name, case, "compiled", **extra)
    assert (py.backend, cc.backend) == ("python", "compiled"), cc.backend_note
    ours: dict[str, list] = {f: [] for f in FIELDS + ("saturated",)}
    theirs: dict[str, list] = {f: [] for f in FIELDS + ("saturated",)}
    null, barrier = py.workspace.null, 0
    for t, q, v, target in _samples(py.robot, SAMPLES):
        if null is not None:
            barrier += bool(np.any(null.limit_torque(q)[0]))
        got, _ = cc._compiled(py.state, t, q, v, target)
        py.step(t, q, v, target)
        for out, (sig, state, grad) in ((theirs, (py.signals, py.state, py.gradient)),
                                        (ours, (got.signals, got.state, got.gradient))):
            for f in ("tau", "e", "edot", "force", "tau_task", "tau_o", "cost", "saturated"):
                out[f].append(getattr(sig, f))
            out["gradient"].append(grad)
            for f in ("decision", "s_q", "s_v", "s_z", "z"):
                out[f].append(getattr(state, f))
        assert got.state.samples == py.state.samples
        counts = (3, 7, 8)  # the guard's rise counts and its trip: equal; its sums and means close
        assert [got.state.guard[i] for i in counts] == [py.state.guard[i] for i in counts]
        np.testing.assert_allclose([got.state.guard[i] for i in (0, 1, 2, 4, 5, 6)],
                                   [py.state.guard[i] for i in (0, 1, 2, 4, 5, 6)], rtol=rtol)
    for f in FIELDS:
        _agree(np.array(theirs[f]), np.array(ours[f]), f"{name} {case} {f}", rtol)
    saturated = np.array(theirs["saturated"])
    np.testing.assert_array_equal(saturated, np.array(ours["saturated"]))
    assert float(np.max(np.abs(py.state.s_q))) > 0, "the sensitivities should grow"
    if null is not None:
        assert barrier >= SAMPLES // 10, f"the joint-limit barrier acted on {barrier} samples"
    return int(np.count_nonzero(saturated.any(axis=1)))


# (case, torque bound as a fraction of the effort limits: saturating on a good share of samples)
CASES = [("paper", None), ("gn+g", 0.15), ("gradient+g+limit", 0.15), ("gn+g+full", 0.15),
         ("gradient+g+limit+full", 0.15)]
NULL_CASES = [("gn+g+null", 0.15), ("gradient+null", None), ("gn+g+null+full", 0.15)]
REDUNDANT = ["planar-3dof", "panda", "kinova"]


@pytest.mark.parametrize(("name", "case", "bound"),
                         [(a, c, b) for a in ARMS for c, b in CASES]
                         + [(a, c, b) for a in REDUNDANT for c, b in NULL_CASES])
def test_compiled_period_equals_the_python_one(compiled, name, case, bound):
    extra = {}
    if bound is not None:
        extra["torque_limit"] = bound * np.asarray(robot(name).effort_limit, dtype=float)
    count = _compare(name, case, **extra)
    if bound is not None:
        assert count >= SAMPLES // 20, f"{name} {case}: saturated on {count} samples only"


# The cheaper sensitivity schemes (ocr.control.schemes): on every arm with saturation, and with
# 2 substeps (the Lie-group restart between substeps on kinova) and the null space.
SCHEME_CASES = ([(a, "gn+g", 0.15) for a in ARMS] + [("kinova", "gradient+g+limit", 0.15),
                                                      ("panda", "gn+g+null", 0.15)])


@pytest.mark.parametrize("scheme", ["heun", "rk4-frozen",
                                    pytest.param("euler", marks=pytest.mark.slow)])
@pytest.mark.parametrize(("name", "case", "bound"), SCHEME_CASES)
def test_compiled_period_equals_the_python_one_with_a_cheaper_scheme(compiled, name, case,
                                                                     bound, scheme):
    limit = bound * np.asarray(robot(name).effort_limit, dtype=float)
    count = _compare(name, case, torque_limit=limit, scheme=scheme)
    assert count >= SAMPLES // 20, f"{name} {case}: saturated on {count} samples only"


def _pid_oc(name: str, **kwargs) -> OnlineOptimalController:
    arm = robot(name)
    pid = kwargs.pop("pid", None) or default_pid_gains(arm)
    optimal = kwargs.pop("optimal", None) or default_optimal_gains(arm)
    return OnlineOptimalController(arm, pid, optimal, **kwargs)


def test_auto_runs_the_compiled_period_when_it_can(compiled, monkeypatch):
    assert _pid_oc("paper-arm").backend == "compiled"
    assert _pid_oc("paper-arm").backend_note == ""
    monkeypatch.setenv("OCR_BACKEND", "python")
    assert _pid_oc("paper-arm", backend="compiled").backend == "python"
    monkeypatch.setenv("OCR_BACKEND", "compiled")
    assert _pid_oc("paper-arm", backend="python").backend == "compiled"


def _outside(name: str) -> dict[str, dict]:
    """Configurations outside the whitelist, as controller keyword arguments (pose and
    orientation tasks are compiled: tests/test_compiled_tasks.py)."""
    arm = robot(name)

    class Local(PoseTask):
        pass

    pose = Local(arm)
    return {
        "a pose task subclass": {"task": pose, "pid": PIDGains.create(6, kp=100.0, kd=10.0),
                                 "optimal": default_optimal_gains(arm, task=pose)},
        "finite differences": {"scheme": "finite-difference"},
    }


@pytest.mark.parametrize("what", ["a pose task subclass", "finite differences"])
def test_a_configuration_outside_the_whitelist_runs_python_or_raises(compiled, what):
    kwargs = _outside("panda")[what]
    ctrl = _pid_oc("panda", **dict(kwargs))
    assert ctrl.backend == "python" and "not compiled" in ctrl.backend_note
    assert ctrl._compiled is None
    with pytest.raises(BackendError, match="the compiled control period does not support"):
        _pid_oc("panda", backend="compiled", **dict(kwargs))
    assert _pid_oc("panda", backend="python", **dict(kwargs)).backend_note == ""


def test_a_field_the_compiled_period_does_not_know_runs_python(compiled, monkeypatch):
    """A field added to the parameters later (simulated: one taken off the whitelist) is not
    compiled until the C++ learns it: Python under auto, an error under "compiled"."""
    from ocr.control import compiled as module
    from ocr.control.period import OptimiserParams, Workspace

    ctrl = _pid_oc("paper-arm")
    assert unsupported(ctrl.params, ctrl.workspace) is None
    for cls, name in ((OptimiserParams, "freeze"), (Workspace, "gravity")):
        with monkeypatch.context() as patch:
            patch.setitem(module._FIELDS, cls, module._FIELDS[cls] - {name})
            assert unsupported(ctrl.params, ctrl.workspace) == f"{cls.__name__} field(s) {name}"
            assert _pid_oc("paper-arm").backend == "python"
            with pytest.raises(BackendError, match=f"field.s. {name}"):
                _pid_oc("paper-arm", backend="compiled")

    @dataclasses.dataclass(frozen=True)
    class Extended(OptimiserParams):
        extra: float = 0.0

    fields = {f.name: getattr(ctrl.params, f.name) for f in dataclasses.fields(ctrl.params)
              if f.init}
    assert unsupported(Extended(**fields), ctrl.workspace) == "a Extended"


def test_a_task_subclass_is_not_compiled(compiled):
    class Shifted(PositionTask):
        pass

    arm = robot("paper-arm")
    assert _pid_oc("paper-arm", task=Shifted(arm)).backend == "python"


def test_a_runaway_raises_the_same_error_on_both_backends(compiled):
    """The C++ flags the sample; the Python period reruns it and raises its own message."""
    messages = []
    for backend in ("python", "compiled"):
        arm = robot("paper-arm")
        ctrl = OnlineOptimalController(arm, default_pid_gains(arm),
                                       default_optimal_gains(arm, gamma=1e6), max_tau_o=0.5,
                                       clamp_tau_o=False, backend=backend)
        assert ctrl.backend == backend
        with pytest.raises(DivergenceError) as info:
            for t, q, v, target in _samples(arm, 200):
                ctrl.step(t, q, v, target)
        messages.append((str(info.value), ctrl.state.samples))
    assert messages[0] == messages[1]
    assert "the optimiser ran away" in messages[0][0]


def test_a_non_finite_measurement_raises_the_same_error_on_both_backends(compiled):
    messages = []
    for backend in ("python", "compiled"):
        ctrl = _pid_oc("kinova", backend=backend)
        t, q, v, target = next(_samples(ctrl.robot, 1))
        v = v.copy()
        v[0] = np.nan
        with pytest.raises(DivergenceError) as info:
            ctrl.step(t, q, v, target)
        messages.append(str(info.value))
    assert messages[0] == messages[1]


def test_a_compiled_controller_pickles_and_continues_alike(compiled):
    ctrl = _pid_oc("kinova", update="gauss-newton", gravity_feedforward=True)
    samples = list(_samples(ctrl.robot, 20))
    for t, q, v, target in samples[:10]:
        ctrl.step(t, q, v, target)
    again = pickle.loads(pickle.dumps(ctrl))
    assert again.backend == "compiled" and again._compiled is not None
    for t, q, v, target in samples[10:]:
        np.testing.assert_array_equal(ctrl.step(t, q, v, target), again.step(t, q, v, target))
    np.testing.assert_array_equal(ctrl.s_q, again.s_q)


def test_a_python_controller_and_plant_pickle_and_continue_alike():
    """The Python backend's RK4 keeps its stages as views of one buffer: unpickled, they must
    share it again (pickled views come back as copies, and the sensitivities and the plant
    then advance from stale stages: found when a pickled Python plant stepped wrongly)."""
    ctrl = _pid_oc("kinova", update="gauss-newton", gravity_feedforward=True, backend="python")
    plant = Plant(ctrl.robot.model, substeps=2, backend="python")
    samples = list(_samples(ctrl.robot, 20))
    for t, q, v, target in samples[:10]:
        ctrl.step(t, q, v, target)
    again, plant2 = pickle.loads(pickle.dumps(ctrl)), pickle.loads(pickle.dumps(plant))
    assert again.backend == plant2.backend == "python"
    for t, q, v, target in samples[10:]:
        tau = ctrl.step(t, q, v, target)
        np.testing.assert_array_equal(tau, again.step(t, q, v, target))
        for a, b in zip(plant.step(q, v, tau, 1e-3), plant2.step(q, v, tau, 1e-3), strict=True):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ctrl.s_q, again.s_q)


def test_the_state_is_a_value_and_a_replaced_state_is_used(compiled):
    """The period's state arrays are fresh each period (the last sample's stay valid), and a
    state set from outside is the one the next period starts from."""
    ctrl = _pid_oc("panda", update="gauss-newton")
    ref = _pid_oc("panda", update="gauss-newton", backend="python")
    samples = list(_samples(ctrl.robot, 6))
    for t, q, v, target in samples[:3]:
        ctrl.step(t, q, v, target)
        ref.step(t, q, v, target)
    kept = ctrl.state
    copy = [np.array(a) for a in kept[:5]]
    ctrl.step(*samples[3])
    for a, b in zip(copy, kept[:5], strict=True):
        np.testing.assert_array_equal(a, b)
    ctrl.state = ref.state = kept._replace(decision=kept.decision + 0.1)
    for t, q, v, target in samples[4:]:
        _agree(ref.step(t, q, v, target)[None], ctrl.step(t, q, v, target)[None], "tau")
    _agree(ref.s_q[None], ctrl.s_q[None], "s_q")


def test_reproduce_summary_is_the_same_on_both_backends(compiled, monkeypatch):
    """`ocr reproduce` (2 s) with each backend forced: the records agree within the golden
    tolerance, and with the golden record."""
    import json

    from golden import differences, path, record

    records = {}
    for backend in ("python", "compiled"):
        monkeypatch.setenv("OCR_BACKEND", backend)  # "compiled": refuses what is not compiled
        records[backend] = record("reproduce-2s")
    assert not differences(records["compiled"], records["python"])
    expected = json.loads(path("reproduce-2s").read_text(encoding="utf-8"))
    assert not differences(records["compiled"], expected)


@pytest.mark.parametrize("name", ["panda", "kinova"])
def test_the_rest_posture_follows_reset_and_set_rest(compiled, name):
    """The null-space rest defaults to the start posture (reset(q)); set_rest moves it, metric
    and ε with it: the compiled period follows both."""
    py = _controller(name, "gn+g+null", "python")
    cc = _controller(name, "gn+g+null", "compiled")
    arm = py.robot
    start = arm.integrate(arm.q_home, np.full(arm.nv, 0.2))
    samples = list(_samples(arm, 30))
    for ctrl in (py, cc):
        ctrl.reset(start, np.zeros(arm.nv))
    for t, q, v, target in samples[:15]:
        _agree(py.step(t, q, v, target)[None], cc.step(t, q, v, target)[None], "tau")
    other = arm.integrate(arm.q_home, np.full(arm.nv, -0.1))
    for ctrl in (py, cc):
        null = ctrl.workspace.null
        null.set_rest(other, task_jacobian(ctrl.task, other))
    for t, q, v, target in samples[15:]:
        _agree(py.step(t, q, v, target)[None], cc.step(t, q, v, target)[None], "tau")
    _agree(py.s_q[None], cc.s_q[None], "s_q")


def test_the_default_pid_g_oc_on_panda_runs_compiled(compiled):
    from ocr.control.registry import build_controller

    arm = robot("panda")
    ctrl = build_controller(arm, {"type": "pid+g+oc"})
    assert ctrl.workspace.null is not None and ctrl.params.task_force
    assert ctrl.backend == "compiled", ctrl.backend_note


def test_a_replaced_python_function_runs_python(compiled, monkeypatch):
    """A test (or a user) that patches a function the C++ period is the image of gets the
    Python period, whose behaviour the patch changes."""
    from ocr.control import nullspace

    original = nullspace.GravityTerm.evaluate
    monkeypatch.setattr(nullspace.GravityTerm, "evaluate", lambda self, q: original(self, q))
    ctrl = _pid_oc("paper-arm", gravity_feedforward=True)
    assert ctrl.backend == "python"
    assert "GravityTerm.evaluate" in ctrl.backend_note


def _primed(ctrl: OnlineOptimalController, arm, **fields) -> None:
    """The controller's state replaced by one whose guard trips at the end of this window if
    the window's mean cost is above 1e-300 (any cost is): GUARD_RISES - 1 rises so far."""
    window = ctrl.params.guard_window
    state = ctrl.state._replace(samples=window - 1,
                                guard=(0.0, 1e-300, 1e-300, GUARD_RISES - 1, 0.0, 0.0, 0.0, 0,
                                       False), **fields)
    ctrl.state = state


@pytest.mark.parametrize("how", ["cost", "overflow"])
def test_the_guard_trips_and_hands_back_alike_on_both_backends(compiled, how):
    """The compiled period watches the cost with the Python guard; the sample it trips on and
    the hand-back after it (both in Python) are the Python backend's: the same trip time and
    torques for 200 samples after."""
    arm = robot("panda")
    ctrls = [_controller("panda", "gn+g+null", backend) for backend in ("python", "compiled")]
    assert ctrls[1].backend == "compiled", ctrls[1].backend_note
    for ctrl in ctrls:
        if how == "cost":
            _primed(ctrl, arm)
        else:  # S of order 1e200: the Gauss-Newton normal matrix overflows, the step is NaN
            ctrl.state = ctrl.state._replace(s_q=np.full((arm.nv, arm.m), 1e200),
                                             s_v=np.full((arm.nv, arm.m), 1e200))
    taus: list[list[np.ndarray]] = [[], []]
    with np.errstate(over="ignore", invalid="ignore"):
        for t, q, v, target in _samples(arm, 200):
            for out, ctrl in zip(taus, ctrls, strict=True):
                out.append(ctrl.step(t, q, v, target))
    py, cc = ctrls
    assert py.guard_time == 0.0 and cc.guard_time == 0.0  # tripped on the first sample
    assert py.guard_tripped and cc.guard_tripped
    _agree(np.array(taus[0]), np.array(taus[1]), f"torques after a trip on {how}")
    _agree(py.state.decision[None], cc.state.decision[None], "F_o after the hand-back")


def test_an_untripped_guard_lets_the_compiled_period_run(compiled):
    """A guard one rise short of tripping whose window does not end: the compiled period runs
    the sample and carries the guard's sums."""
    arm = robot("panda")
    cc = _controller("panda", "gn+g+null", "compiled")
    _primed(cc, arm)
    cc.state = cc.state._replace(samples=0)  # the window ends later
    t, q, v, target = next(_samples(arm, 1))
    cc.step(t, q, v, target)
    assert cc._state is None  # held packed: the compiled period ran
    assert not cc.guard_tripped and cc.state.guard[3] == GUARD_RISES - 1
    assert cc.state.guard[0] == pytest.approx(cc.signals.cost)


def test_a_patch_undone_before_the_first_controller_leaves_the_process_compiled(compiled,
                                                                                 tmp_path):
    """The functions the compiled period is the image of are recorded when ``ocr.control`` is
    imported: a test (or user) that patches one, builds its first controller and undoes the
    patch leaves later controllers compiled. (Recorded at the first controller instead, the
    whole process then ran Python: an xdist worker's study rows differed from a fresh
    process's in the last digits.)"""
    import subprocess
    import sys

    code = """
from ocr.control import nullspace
from ocr.control.registry import build_controller
from ocr.robots import load_robot

arm = load_robot("panda")
original = nullspace.GravityTerm.evaluate
nullspace.GravityTerm.evaluate = lambda self, q: original(self, q)
first = build_controller(arm, {"type": "pid+g+oc"})
nullspace.GravityTerm.evaluate = original
second = build_controller(arm, {"type": "pid+g+oc"})
print(first.backend, second.backend)
"""
    env = {k: v for k, v in os.environ.items() if k != "OCR_BACKEND"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True, timeout=120, cwd=tmp_path)  # (not the checkout)
    assert out.stdout.split()[-2:] == ["python", "compiled"], out.stdout + out.stderr
