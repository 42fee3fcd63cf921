"""The compiled PID period (ocr.control.compiled_pid, src/native/pid.cpp) against the Python
CartesianPID: each of 1000 samples from the same integral state on the paper arm, planar-3dof,
panda and kinova (nq != nv), pid and pid+g, with joint damping, an integral limit and
saturation; on orientation and pose tasks (full axes and a subset); what it does not compile; a
non-finite torque handed back.

Tests that need the extension skip when it is absent, and fail under CI (which builds it).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import robot
from test_compiled_period import _agree, _samples

from ocr.backend import compiled_module
from ocr.control import CartesianPID
from ocr.control.compiled_pid import native_pid, unsupported
from ocr.control.defaults import default_joint_damping, default_pid_gains
from ocr.control.gains import PIDGains
from ocr.exceptions import BackendError
from ocr.kinematics.tasks import PoseTask

ARMS = ["paper-arm", "planar-3dof", "panda", "kinova"]
SAMPLES = 1000


@pytest.fixture(autouse=True)
def _no_forced_backend(monkeypatch):
    monkeypatch.delenv("OCR_BACKEND", raising=False)


def _pid(name: str, gravity: bool, shape: str = "auto", **kwargs) -> CartesianPID:
    arm = robot(name)
    g = default_pid_gains(arm, shape=shape)  # full: K_p, K_d and K_i (+ 50 each entry) matrices
    gains = PIDGains(g.kp, g.kd, g.ki + 50.0, np.full(arm.m, 2e-4))
    return CartesianPID(arm, gains, torque_limit=0.15 * np.asarray(arm.effort_limit),
                        gravity_compensation=gravity, joint_damping=default_joint_damping(arm),
                        **kwargs)


@pytest.mark.parametrize("shape", ["auto", "full"])
@pytest.mark.parametrize("gravity", [False, True])
@pytest.mark.parametrize("name", ARMS)
def test_the_compiled_pid_equals_the_python_pid(compiled, name, gravity, shape):
    ctrl = _pid(name, gravity, shape)
    assert ctrl.backend == "compiled", ctrl.backend_note
    native = native_pid(compiled_module(), ctrl)
    n, m = ctrl.n, ctrl.m
    ours: dict[str, list] = {k: [] for k in ("tau", "e", "edot", "force", "tau_task", "z")}
    theirs: dict[str, list] = {k: [] for k in ours}
    sat_ours, sat_theirs, clamped = [], [], 0
    for t, q, v, target in _samples(ctrl.robot, SAMPLES):
        z = ctrl.z.copy()
        nxt, sig = np.empty(m), np.empty(native.signal_size)
        saturated = np.empty(n, dtype=bool)
        assert native.step(q, v, target.x, target.xd, z, nxt, sig, saturated) == 0
        ctrl.step(t, q, v, target)
        s = ctrl.signals
        parts = np.split(sig[:3 * m + 3 * n], np.cumsum([m, m, m, n, n]))
        for key, got, ref in (("e", parts[0], s.e), ("edot", parts[1], s.edot),
                              ("force", parts[2], s.force), ("tau_task", parts[3], s.tau_task),
                              ("tau", parts[5], s.tau), ("z", nxt, ctrl.z)):
            ours[key].append(got)
            theirs[key].append(ref)
        assert not parts[4].any() and sig[3 * m + 3 * n] == 0.0
        sat_ours.append(saturated)
        sat_theirs.append(s.saturated)
        clamped += bool(np.any(np.abs(ctrl.z) >= 2e-4))
    for key in ours:
        _agree(np.array(theirs[key]), np.array(ours[key]), f"{name} {key}")
    np.testing.assert_array_equal(np.array(sat_ours), np.array(sat_theirs))
    assert np.array(sat_theirs).any(axis=1).sum() >= SAMPLES // 20, "saturation should act"
    assert clamped >= SAMPLES // 10, "the integral limit should act"


ROTATIONS = [("panda", "pose", "x y z rx ry rz"), ("panda", "pose", "xz ry rz"),
             ("panda", "orientation", "rx ry rz"), ("kinova", "pose", "x y z rx ry rz"),
             ("kinova", "orientation", "rx ry"), ("planar-3dof", "pose", "xz ry")]


@pytest.mark.parametrize(("name", "kind", "axes"), ROTATIONS)
def test_the_compiled_pid_equals_the_python_pid_on_rotations(compiled, name, kind, axes):
    """Orientation and pose tasks (e by the log map, J = A J_w): pid+g with saturation, 1000
    samples of tests/test_compiled_tasks.py (0.1-0.3 rad from the target), within 1e-12."""
    from test_compiled_tasks import _samples as rotation_samples

    from ocr.control.compiled import _target_arrays
    from ocr.kinematics.tasks import OrientationTask

    arm = robot(name)
    task = (OrientationTask if kind == "orientation" else PoseTask)(arm, axes)
    ctrl = CartesianPID(arm, default_pid_gains(arm, task=task), task=task,
                        torque_limit=0.15 * np.asarray(arm.effort_limit),
                        gravity_compensation=True, joint_damping=default_joint_damping(arm))
    assert ctrl.backend == "compiled", ctrl.backend_note
    native = native_pid(compiled_module(), ctrl)
    n, m, code = ctrl.n, ctrl.m, 1 if kind == "orientation" else 2
    buffers = (np.empty(9 if code == 1 else 12), np.empty(3 if code == 1 else 6))
    ours: dict[str, list] = {k: [] for k in ("tau", "e", "edot", "tau_task", "z")}
    theirs: dict[str, list] = {k: [] for k in ours}
    sat_ours, sat_theirs = [], []
    for t, q, v, target in rotation_samples(arm, task, SAMPLES):
        z = ctrl.z.copy()
        nxt, sig = np.empty(m), np.empty(native.signal_size)
        saturated = np.empty(n, dtype=bool)
        value, rate = _target_arrays(code, target, buffers)
        assert native.step(q, v, value, rate, z, nxt, sig, saturated) == 0
        ctrl.step(t, q, v, target)
        s = ctrl.signals
        parts = np.split(sig[:3 * m + 3 * n], np.cumsum([m, m, m, n, n]))
        for key, got, ref in (("e", parts[0], s.e), ("edot", parts[1], s.edot),
                              ("tau_task", parts[3], s.tau_task), ("tau", parts[5], s.tau),
                              ("z", nxt, ctrl.z)):
            ours[key].append(got)
            theirs[key].append(ref)
        sat_ours.append(saturated)
        sat_theirs.append(s.saturated)
    for key in ours:
        _agree(np.array(theirs[key]), np.array(ours[key]), f"{name} {axes} {key}")
    np.testing.assert_array_equal(np.array(sat_ours), np.array(sat_theirs))
    assert np.array(sat_theirs).any(axis=1).sum() >= SAMPLES // 20, "saturation should act"


def test_what_the_compiled_pid_does_not_take(compiled, monkeypatch):
    arm = robot("panda")

    class MyPose(PoseTask):
        pass

    pose = MyPose(arm)
    ctrl = CartesianPID(arm, PIDGains.create(6, kp=100.0, kd=10.0), task=pose)
    assert ctrl.backend == "python" and "MyPose" in ctrl.backend_note
    with pytest.raises(BackendError, match="the compiled PID period does not support"):
        CartesianPID(arm, PIDGains.create(6, kp=100.0, kd=10.0), task=pose, backend="compiled")
    assert CartesianPID(arm, PIDGains.create(6, kp=100.0, kd=10.0),
                        task=PoseTask(arm)).backend == "compiled"

    class Mine(CartesianPID):
        pass

    assert unsupported(Mine(arm, default_pid_gains(arm))) == "a Mine"
    plain = _pid("panda", False)
    plain.extra = 1.0
    assert unsupported(plain) == "CartesianPID attribute(s) extra"
    from ocr.control import pid

    monkeypatch.setattr(pid, "pid_force", lambda *a: 0.0)
    assert unsupported(_pid("panda", False)) == "a replaced pid.pid_force"


def test_a_non_finite_torque_is_handed_back(compiled):
    ctrl = _pid("kinova", True)
    native = native_pid(compiled_module(), ctrl)
    t, q, v, target = next(_samples(ctrl.robot, 1))
    v = v.copy()
    v[0] = np.nan
    out = (np.empty(ctrl.m), np.empty(native.signal_size), np.empty(ctrl.n, dtype=bool))
    assert native.step(q, v, target.x, target.xd, np.zeros(ctrl.m), *out) == 1
