"""The compiled period on orientation and pose tasks (issue 21, src/native/task_kinematics.cpp)
against the Python period: each of 1000 samples from the same optimiser state, on the paper arm,
planar-3dof, panda and kinova (nq != nv), on axis subsets that fit each arm, both update rules,
with saturation, gravity, the integral limit and the null space (both metrics); a perturbed term
of the C++ task kinematics fails the comparison; one closed-loop run per task type on panda,
compiled against Python, within the golden tolerance.

Tests that need the extension skip when it is absent, and fail under CI (which builds it).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot
from test_compiled_period import FIELDS, RTOL, SAMPLES

from ocr.control import OnlineOptimalController
from ocr.control.defaults import (
    default_gauss_newton_gains,
    default_joint_damping,
    default_nullspace_gains,
    default_optimal_gains,
    default_pid_gains,
)
from ocr.control.gains import PIDGains
from ocr.kinematics.tasks import OrientationTask, PoseTask
from ocr.kinematics.tasks.targets import OrientationTarget, PoseTarget

TASKS = {  # (arm, kind): axes that fit the arm (a planar arm turns about world y only)
    ("paper-arm", "orientation"): "ry", ("paper-arm", "pose"): "x ry",
    ("planar-3dof", "orientation"): "ry", ("planar-3dof", "pose"): "xz ry",
    ("panda", "orientation"): "rx ry rz", ("panda", "pose"): "x y z rx ry rz",
    ("kinova", "orientation"): "rx ry", ("kinova", "pose"): "x y z rx ry rz",
}
SUBSET = ("panda", "pose", "xz ry rz")  # a mixed subset on a redundant arm
DECISION_RTOL = 1e-11
"""Tolerance of the Gauss-Newton decision F_o (every other quantity: RTOL = 1e-12). Its step is
ill-conditioned in J and N while saturation removes directions from G: noise of 1e-16 relative
(half an ulp) on the Python task's J and N moves the Python period's next F_o by up to 5.8e-13
relative on panda's `xz ry rz` task (sample 3; test_the_decision_is_this_sensitive_to_rounding),
and the C++ J and N, rounded differently, by 1.7e-12 there."""


@pytest.fixture(autouse=True)
def _no_forced_backend(monkeypatch):
    """These tests choose the backend themselves, also in CI's OCR_BACKEND=python pass."""
    monkeypatch.delenv("OCR_BACKEND", raising=False)


def _task(name: str, kind: str, axes: str):
    arm = robot(name)
    return (OrientationTask if kind == "orientation" else PoseTask)(arm, axes)


def _controller(name: str, kind: str, axes: str, case: str, backend: str, **extra
                ) -> OnlineOptimalController:
    """The cases of tests/test_compiled_period.py on the task: "paper" (gradient rule, no
    gravity), "gn+g" (Gauss-Newton with gravity), "gradient+g+limit" (gravity, an integral
    limit, reduced sensitivity, 2 substeps, no clamp), "gn+g+null" (inertia metric) and
    "gradient+null" (identity metric), the barrier's band at 45 % of each range."""
    arm = robot(name)
    task = _task(name, kind, axes)
    pid = default_pid_gains(arm, task=task)
    kwargs: dict = {"joint_damping": default_joint_damping(arm, task=task), "task": task}
    if case in ("gn+g", "gn+g+null"):
        kwargs.update(update="gauss-newton", gauss_newton=default_gauss_newton_gains(),
                      gravity_feedforward=True)
    if case in ("gn+g+null", "gradient+null"):
        metric = "inertia" if case == "gn+g+null" else "identity"
        null = default_nullspace_gains(arm, metric=metric, task=task)
        assert null is not None, f"{name} {axes}: no redundancy"
        kwargs.update(nullspace=dataclasses.replace(null, limit_band=0.45))
    elif case == "gradient+g+limit":
        pid = PIDGains(pid.kp, pid.kd, pid.ki + 50.0, np.full(task.m, 2e-4))
        kwargs.update(gravity_feedforward=True, sensitivity="reduced", substeps=2,
                      clamp_tau_o=False, max_tau_o=1e30)
    kwargs.update(extra)
    return OnlineOptimalController(arm, pid, default_optimal_gains(arm, gamma=1.0, task=task),
                                   backend=backend, **kwargs)


def _samples(arm, task, steps: int, seed: int = 0):
    """Measurements along a wiggle about home; targets a turn of 0.1-0.3 rad about a tilted axis
    (and 2-4 cm) off the start, turning at 0.3 rad/s (and moving at 5 cm/s)."""
    rng = np.random.default_rng(seed)
    held = PoseTask(arm, "x").hold(arm.q_home)  # the full pose (any arm has an x axis)
    axis = np.array([0.3, 1.0, -0.2]) / np.linalg.norm([0.3, 1.0, -0.2])
    omega = 0.3 * axis
    for k in range(steps):
        q = arm.integrate(arm.q_home, 0.3 * np.sin(0.01 * k + np.arange(arm.nv)))
        angle = 0.2 + 0.1 * np.sin(0.003 * k)
        rotation = pin.exp3(angle * axis) @ held.rotation
        if isinstance(task, OrientationTask):
            target = OrientationTarget(rotation, omega)
        else:
            target = PoseTarget(held.x + 0.02 + 0.02 * np.sin(0.003 * k), np.full(3, 0.05), None,
                                rotation, omega)
        yield 1e-3 * k, q, 0.5 * rng.standard_normal(arm.nv), target


def _agree(a: np.ndarray, b: np.ndarray, what: str, rtol: float = RTOL) -> None:
    """Each sample's (first axis) arrays agree within ``rtol`` relative to the sample's largest
    (tests/test_compiled_period.py's check, with the tolerance as an argument)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} != {b.shape}"
    axes = tuple(range(1, a.ndim))
    scale = np.max(np.abs(a), axis=axes) if axes else np.abs(a)
    diff = np.max(np.abs(a - b), axis=axes) if axes else np.abs(a - b)
    rel = np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), diff)
    k = int(np.argmax(rel))
    assert rel[k] <= rtol, f"{what}: relative difference {rel[k]:.3g} > {rtol:g} at sample {k}"


def _compare(name: str, kind: str, axes: str, case: str, patch=None, samples: int = SAMPLES,
             **extra) -> int:
    """The Python controller over the samples; at each, the compiled period from the same state.
    Returns how many samples saturated. ``patch``: called once both controllers are built (it
    changes what the Python period computes, not the C++)."""
    py = _controller(name, kind, axes, case, "python", **extra)
    cc = _controller(name, kind, axes, case, "compiled", **extra)
    assert (py.backend, cc.backend) == ("python", "compiled"), cc.backend_note
    if patch is not None:
        patch()
    ours: dict[str, list] = {f: [] for f in FIELDS + ("saturated",)}
    theirs: dict[str, list] = {f: [] for f in FIELDS + ("saturated",)}
    null, barrier = py.workspace.null, 0
    for t, q, v, target in _samples(py.robot, py.task, samples):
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
        counts = (3, 7, 8)  # the guard's rise counts and its trip
        assert [got.state.guard[i] for i in counts] == [py.state.guard[i] for i in counts]
    label = f"{name} {kind} {axes!r} {case}"
    for f in FIELDS:
        rtol = DECISION_RTOL if f == "decision" and py.params.task_force else RTOL
        _agree(np.array(theirs[f]), np.array(ours[f]), f"{label} {f}", rtol)
    saturated = np.array(theirs["saturated"])
    np.testing.assert_array_equal(saturated, np.array(ours["saturated"]))
    assert float(np.max(np.abs(py.state.s_q))) > 0, "the sensitivities should grow"
    if null is not None:
        assert barrier >= samples // 10, f"the joint-limit barrier acted on {barrier} samples"
    return int(np.count_nonzero(saturated.any(axis=1)))


def _bound(name: str) -> np.ndarray:
    return 0.15 * np.asarray(robot(name).effort_limit, dtype=float)


QUICK = {"gn+g"}
"""Cases of every (arm, kind) in the quick suite; the others, and the mixed subset's gradient
null-space case, are marked slow (the module is about 2.5 min on one core)."""


def _cases() -> list:
    """(arm, kind, axes, case, saturating): pose tasks on every case; orientation tasks on both
    rules (saturating) and the null space; the mixed subset on both null-space cases. Not the
    paper arm's null space: its ry task leaves one joint of redundancy, and the barrier's
    widened band saturates both joints on every sample (the sensitivities stay zero)."""
    out = []
    for (name, kind), axes in TASKS.items():
        cases = ["paper", "gn+g", "gradient+g+limit"] if kind == "pose" else ["gn+g", "paper"]
        redundant = robot(name).nv > len(axes.replace(" ", "").replace("r", ""))
        if redundant and name != "paper-arm":
            cases += ["gn+g+null", "gradient+null"] if kind == "pose" else ["gradient+null"]
        out += [(name, kind, axes, c, c in ("gn+g", "gradient+g+limit", "gn+g+null"))
                for c in cases]
    out += [(*SUBSET, c, c == "gn+g+null") for c in ("gn+g+null", "gradient+null")]
    quick = [("kinova", "pose", TASKS["kinova", "pose"], "gn+g+null"), (*SUBSET, "gn+g+null")]
    return [case if case[3] in QUICK or case[:4] in quick else
            pytest.param(*case, marks=pytest.mark.slow) for case in out]


@pytest.mark.parametrize(("name", "kind", "axes", "case", "saturating"), _cases())
def test_compiled_period_equals_the_python_one_on_rotations(compiled, name, kind, axes, case,
                                                           saturating):
    extra = {"torque_limit": _bound(name)} if saturating else {}
    count = _compare(name, kind, axes, case, **extra)
    if saturating:
        assert count >= SAMPLES // 20, f"{name} {kind} {case}: saturated on {count} samples"


def test_the_rotation_tasks_run_compiled_under_auto(compiled):
    for (name, kind), axes in TASKS.items():
        ctrl = _controller(name, kind, axes, "gn+g", "auto")
        assert ctrl.backend == "compiled", ctrl.backend_note


def test_a_rotation_task_subclass_is_not_compiled(compiled):
    class Local(PoseTask):
        pass

    arm = robot("panda")
    task = Local(arm)
    ctrl = OnlineOptimalController(arm, default_pid_gains(arm, task=task),
                                   default_optimal_gains(arm, task=task), task=task)
    assert ctrl.backend == "python" and "Local" in ctrl.backend_note


def test_a_replaced_so3_function_runs_python(compiled, monkeypatch):
    from ocr.kinematics.tasks import so3

    original = so3.log_coefficients
    monkeypatch.setattr(so3, "log_coefficients", lambda theta: original(theta))
    ctrl = _controller("panda", "pose", TASKS["panda", "pose"], "gn+g", "auto")
    assert ctrl.backend == "python" and "so3.log_coefficients" in ctrl.backend_note


PERTURBED = {  # a term of the Python task, scaled by 1 + 1e-9: the comparison must see it
    "D = dA/dphi (H, N)": ("inv_right_jacobian_derivative", lambda out: (out[0], out[1] * SCALE)),
    "the log map's coefficient c (A, J)": ("log_coefficients",
                                           lambda out: (out[0] * SCALE, out[1])),
}
SCALE = 1.0 + 1e-9


@pytest.mark.parametrize("term", sorted(PERTURBED))
def test_a_perturbed_term_fails_the_comparison(compiled, monkeypatch, term):
    """The C++ task kinematics against a Python reference with one term off by 1e-9 relative:
    the comparison fails (so it can fail), and it names a compared quantity."""
    from ocr.kinematics.tasks import orientation, so3

    name, change = PERTURBED[term]
    module = orientation if name == "inv_right_jacobian_derivative" else so3
    original = getattr(module, name)

    def patch() -> None:
        monkeypatch.setattr(module, name, lambda *a: change(original(*a)))

    with pytest.raises(AssertionError, match="relative difference"):
        _compare("panda", "pose", TASKS["panda", "pose"], "gn+g+null", patch=patch, samples=200)


@pytest.mark.parametrize("kind", ["position", "orientation", "pose"])
def test_a_closed_loop_run_is_the_same_on_both_backends(compiled, monkeypatch, kind):
    """`ocr run panda --task KIND --controller pid+g+oc` (0.5 s) with each backend forced
    ("compiled" refuses a configuration it does not compile): the summaries agree within the
    golden tolerance."""
    from golden import differences, record

    argv = ["run", "panda", "--task", kind, "--controller", "pid+g+oc", "--duration", "0.5"]
    records = {}
    for backend in ("python", "compiled"):
        monkeypatch.setenv("OCR_BACKEND", backend)
        records[backend] = record(kind, argv)
    assert not differences(records["compiled"], records["python"])


def test_the_decision_is_this_sensitive_to_rounding(compiled):
    """DECISION_RTOL's ground: half-ulp noise on the Python task's J and N alone moves the Python
    period's next F_o by more than 1e-13 relative within 12 samples of the comparison's case,
    so 1e-12 is within rounding of the task terms for this quantity."""
    from ocr.control.period import optimal_period

    name, kind, axes = SUBSET
    py = _controller(name, kind, axes, "gn+g+null", "python", torque_limit=_bound(name))
    rng = np.random.default_rng(1)
    task = py.workspace.task
    exact = task.evaluate

    def noisy(q, v, target):
        state = exact(q, v, target)
        return state._replace(J=state.J * (1 + 1e-16 * rng.standard_normal(state.J.shape)),
                              N=state.N * (1 + 1e-16 * rng.standard_normal(state.N.shape)))

    worst = 0.0
    for t, q, v, target in _samples(py.robot, task, 12):
        state = py.state
        task.evaluate = noisy
        try:
            moved = optimal_period(py.params, py.workspace, state, t, q, v, target).state.decision
        finally:
            del task.evaluate
        py.step(t, q, v, target)
        a = py.state.decision
        worst = max(worst, float(np.max(np.abs(a - moved)) / max(np.max(np.abs(a)), 1e-300)))
    assert 1e-13 < worst < DECISION_RTOL
