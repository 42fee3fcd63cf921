"""The whole run in compiled chunks on orientation and pose tasks (issue 21, ocr.sim.compiled_run
and ocr.sim.compiled_log): to the bit against the Python loop over the same compiled periods
(every logged column: the state, the torques, e and ė, e_true, x, x_d, ẋ_d, pose_d and the
angle) on panda and kinova (nq != nv), on full axes and a subset, for pid+oc and pid+g+oc (the
PID's Python step is numpy, the compiled run's the C++ image: within rounding), with
saturation, an encoder, and across a guard trip handed back to the Python loop; against the
Python backend within the tolerance of tests/test_compiled_run.py; the fallbacks' notes.

Tests that need the extension skip when it is absent, and fail under CI (which builds it).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import robot
from test_compiled_run import BOUND, RTOL

from ocr.control.controller_type import BuildContext
from ocr.control.registry import build_controller
from ocr.kinematics.tasks import OrientationTask, PoseTask, make_task
from ocr.sim.plant import Encoder, Plant
from ocr.sim.simulate import simulate
from ocr.sim.task_paths import make_task_trajectory

FIELDS = ("t", "q", "v", "x", "x_d", "xd_d", "e", "edot", "tau", "tau_task", "tau_o", "cost",
          "e_true", "pose_d", "angle", "saturated")
CASES = {  # (arm, kind, axes)
    "panda pose": ("panda", "pose", "x y z rx ry rz"),
    "panda orientation": ("panda", "orientation", "rx ry rz"),
    "panda subset": ("panda", "pose", "xz ry rz"),
    "kinova pose": ("kinova", "pose", "x y z rx ry rz"),
    "kinova orientation": ("kinova", "orientation", "rx ry"),
}
PID_RTOL = 1e-8
"""The PID's Python step against its C++ image on rotations: the log map near the identity
amplifies the last-bit difference of R_d Rᵀ (numpy's BLAS product against Eigen's): at 1e-4 rad
the errors differ by 1e-14 (1e-10 relative), the torques by 2e-12 relative and, holding an
orientation with gravity compensated, the small velocities that result by 3e-9 relative
(kinova, 17 ms)."""
FLOOR = 1e-3
"""Below this scale [m, rad, N m, rad/s] a sample's entries compare absolutely, at rtol * FLOOR:
holding an orientation the arm barely moves (v ~ 1e-5 rad/s) and the error is rounding (1e-33
from the Python PID's pin.Jlog3 and numpy, 1e-19 from the C++ log map), where a relative measure
means nothing."""
ORIENTATION = {"type": "keys", "turns": [[0, 0, 0], [0.15, -0.1, 0.25]], "duration": 0.4}


@pytest.fixture(autouse=True)
def _no_forced_backend(monkeypatch):
    """These tests choose the backend themselves, also in CI's OCR_BACKEND=python pass."""
    monkeypatch.delenv("OCR_BACKEND", raising=False)


class _Logged(PoseTask):
    """A pose task of the user's own for the log: the compiled run leaves it to the Python
    loop (the reference run over the same compiled periods)."""


class _LoggedOrientation(OrientationTask):
    """As _Logged, for an orientation task."""


def _run(case: str, kind_type: str, backend: str, duration: float = 0.6, python_log=False,
         bound: float = BOUND, orientation: dict | None = None, wrap: bool = False, **kwargs):
    name, kind, axes = CASES[case]
    arm = robot(name)
    task = make_task(kind, arm, axes)
    table = {"type": kind_type, **({"update": "gradient"} if kind_type == "pid+oc" else {})}
    limit = (bound * np.asarray(arm.effort_limit)).tolist()
    ctrl = build_controller(arm, table, BuildContext(torque_limit=limit, backend=backend,
                                                     task=task))
    plant = Plant(arm.model, substeps=2, backend=backend)
    cls = {"pose": _Logged, "orientation": _LoggedOrientation}[kind] if python_log else \
        {"pose": PoseTask, "orientation": OrientationTask}[kind]
    logged = cls(arm, axes, model=plant.model)
    data = plant.model.createData()
    pin.forwardKinematics(plant.model, data, arm.q_home)
    start = pin.updateFramePlacement(plant.model, data, logged.frame_id).copy()
    spec = {"orientation": ORIENTATION if orientation is None else orientation}
    if getattr(logged, "linear", None) is not None:
        spec.update({"type": "circle", "radius": 0.04, "omega": 4.0})
    trajectory = make_task_trajectory(spec, logged, start)
    if wrap:
        trajectory = (lambda t, path=trajectory: path(t))  # noqa: E731
    res = simulate(plant, ctrl, trajectory, duration, arm.q_home, task=logged,
                   on_divergence="stop", **kwargs)
    return res, ctrl


def _bitwise(loop, cc) -> None:
    assert (loop.status, loop.message, len(loop.t)) == (cc.status, cc.message, len(cc.t))
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(loop, f), getattr(cc, f), err_msg=f)


def _agree(a: np.ndarray, b: np.ndarray, what: str, rtol: float) -> None:
    """Each sample's entries agree within rtol relative to the sample's largest (or FLOOR)."""
    a2, b2 = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a2.shape == b2.shape, f"{what}: shapes {a2.shape} != {b2.shape}"
    a2, b2 = a2.reshape(len(a2), -1), b2.reshape(len(b2), -1)
    scale = np.maximum(np.max(np.abs(a2), axis=1), FLOOR)
    rel = np.max(np.abs(a2 - b2), axis=1) / scale
    k = int(np.argmax(rel))
    assert rel[k] <= rtol, f"{what}: relative difference {rel[k]:.3g} > {rtol:g} at sample {k}"


def _close(py, cc, what: str, rtol: float = RTOL) -> None:
    assert (py.status, py.message, len(py.t)) == (cc.status, cc.message, len(cc.t)), what
    for f in FIELDS[:-1]:
        _agree(getattr(py, f), getattr(cc, f), f"{what} {f}", rtol)
    np.testing.assert_array_equal(py.saturated, cc.saturated, err_msg=what)


@pytest.mark.parametrize("kind_type", ["pid", "pid+g", "pid+oc", "pid+g+oc"])
@pytest.mark.parametrize("case", list(CASES))
def test_a_rotation_task_runs_compiled_as_the_python_loop_does(compiled, case, kind_type):
    """The compiled run against the Python loop over the same compiled periods: to the bit for
    the optimal controllers; the PID within rounding (its Python step is numpy), under a
    looser bound (at 12 % of the effort limits the PID loses the pose and flails, and the
    rounding differences grow to 1e-4 by 0.6 s)."""
    optimal = kind_type.endswith("oc")
    bound = BOUND if optimal else 0.3
    loop, a = _run(case, kind_type, "compiled", python_log=True, bound=bound)
    cc, b = _run(case, kind_type, "compiled", bound=bound)
    assert loop.meta["loop"] == "python" and loop.meta["loop_note"].startswith("a _Logged")
    trip = getattr(a, "guard_time", None)
    assert getattr(b, "guard_time", None) == trip
    handed = "" if trip is None else \
        f"the Python loop from sample {round(trip / 1e-3)} (handed back by the period)"
    assert cc.meta == {"loop": "compiled", "loop_note": handed}, cc.meta
    if optimal:
        _bitwise(loop, cc)
    else:
        _close(loop, cc, f"{case} {kind_type}", PID_RTOL)
    assert cc.status == "completed" and len(cc.t) == 601
    if optimal or case in ("panda pose", "panda subset"):
        assert cc.saturated.any(axis=1).sum() >= 10, "saturation should act"
    assert np.ptp(cc.x_d[:, -1]) > 0.01, "the target should turn"


@pytest.mark.parametrize("case", ["panda pose", "kinova orientation"])
def test_a_compiled_rotation_run_equals_the_python_backend(compiled, case):
    """The whole compiled backend (period, plant, loop) against the whole Python backend: within
    the tolerance of tests/test_compiled_run.py (the periods agree to 1e-12, not to the bit)."""
    py, a = _run(case, "pid+g+oc", "python")
    cc, b = _run(case, "pid+g+oc", "compiled")
    assert py.meta["loop"] == "python" and cc.meta["loop"] == "compiled"
    assert getattr(a, "guard_time", None) == getattr(b, "guard_time", None)
    # kinova's run saturates and its guard's fast windows hand it back at 0.31 s; from there its
    # rounding difference (1e-12 per period) grows to 1.1e-9 of τ by 0.6 s, so 5e-9 here
    _close(py, cc, case, rtol=5 * RTOL)


@pytest.mark.parametrize("case", ["kinova pose", "panda subset"])
def test_an_encoder_and_a_guard_trip_on_a_rotation_task(compiled, case, monkeypatch):
    """Quantised, noisy, differenced measurements and a guard made to trip at the end of its
    first window (GUARD_RISES = 0): the compiled loop hands the rest to the Python loop, which
    resumes the noise and the last measurement; equal to the bit to the Python loop."""
    from ocr.control import updates

    monkeypatch.setattr(updates, "GUARD_RISES", 0)
    enc = Encoder(counts_per_rev=2000, position_noise=1e-5, velocity_noise=1e-3,
                  velocity_from_positions=True)
    loop, a = _run(case, "pid+g+oc", "compiled", python_log=True, encoder=enc, seed=3,
                   bound=0.3)
    cc, b = _run(case, "pid+g+oc", "compiled", encoder=enc, seed=3, bound=0.3)
    assert a.guard_time is not None and a.guard_time == b.guard_time
    assert cc.meta["loop"] == "compiled"
    assert cc.meta["loop_note"] == \
        f"the Python loop from sample {round(a.guard_time / 1e-3)} (handed back by the period)"
    _bitwise(loop, cc)


def test_the_rotation_log_falls_back_to_the_python_loop(compiled, monkeypatch):
    """A replaced function the compiled log mirrors, or a controller on another task than the
    logged one, runs the Python loop and says why."""
    from ocr.sim import task_paths

    original = task_paths.TaskLog.angle
    monkeypatch.setattr(task_paths.TaskLog, "angle", staticmethod(
        lambda target, placement: original(target, placement)))
    res, _ = _run("panda orientation", "pid+oc", "compiled", duration=0.05)
    assert res.meta == {"loop": "python", "loop_note": "a replaced TaskLog.angle"}
    monkeypatch.setattr(task_paths.TaskLog, "angle", staticmethod(original))
    res, _ = _run("panda orientation", "pid+oc", "compiled", duration=0.05)
    assert res.meta == {"loop": "compiled", "loop_note": ""}


def test_a_pose_run_from_the_command_line_is_compiled(compiled, tmp_path, monkeypatch):
    """`ocr run panda --task pose --controller pid+g+oc` plans the compiled loop (no note)."""
    from ocr.cli import main
    from ocr.sim import compiled_run

    notes, plan = [], compiled_run.plan

    def spy(*args, **kwargs):
        out = plan(*args, **kwargs)
        notes.append(out[1])
        return out

    monkeypatch.setattr(compiled_run, "plan", spy)
    assert main(["run", "panda", "--task", "pose", "--controller", "pid+g+oc", "--duration",
                 "0.05", "--out", str(tmp_path / "out"), "--quiet", "--no-plots"]) == 0
    assert notes == [""], notes


def test_the_extension_log_map_is_pinocchios_to_the_bit(compiled):
    """``log3_rows`` (the compiled log's rotational columns) against pin.log3, one call per
    rotation: the identity, angles from 1e-9 rad to pi, to the bit."""
    from ocr.backend import compiled_module

    rng = np.random.default_rng(0)
    scales = (1e-9, 1e-6, 1e-3, 0.1, 1.0, 3.0, np.pi - 1e-7)
    axes = rng.normal(size=(len(scales) * 200, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    rotations = np.array([np.eye(3), pin.exp3(np.array([np.pi, 0.0, 0.0]))]
                         + [pin.exp3(a * scales[i // 200]) for i, a in enumerate(axes)])
    out = np.empty((len(rotations), 3))
    compiled_module().log3_rows(rotations.reshape(-1), out.reshape(-1))
    np.testing.assert_array_equal(out, np.array([pin.log3(r) for r in rotations]))


def test_an_older_extension_runs_the_python_loop(compiled, monkeypatch):
    """An extension without the compiled pose log runs the Python loop and says so."""
    from ocr.backend import compiled_module
    from ocr.sim import compiled_run

    module = compiled_module()

    class Old:
        def __getattr__(self, name):
            if name == "ClosedLoop":
                return type("ClosedLoop", (), {"set_encoder": None})
            return getattr(module, name)

    monkeypatch.setattr(compiled_run, "compiled_module", lambda: Old())
    res, _ = _run("panda orientation", "pid+oc", "compiled", duration=0.05)
    assert res.meta == {"loop": "python",
                        "loop_note": "an extension built before the compiled pose log (rebuild it)"}


@pytest.mark.parametrize("case", ["panda pose", "kinova orientation", "panda subset"])
def test_a_held_orientation_and_a_plain_callable_log_as_the_python_loop(compiled, case):
    """The default pose path (hold the start orientation: the targets packed vectorised) and
    the same path behind a plain function (packed per sample) log as the Python loop does, to
    the bit."""
    hold = {"type": "hold"}
    loop, _ = _run(case, "pid+g+oc", "compiled", duration=0.3, python_log=True, orientation=hold)
    fast, _ = _run(case, "pid+g+oc", "compiled", duration=0.3, orientation=hold)
    plain, _ = _run(case, "pid+g+oc", "compiled", duration=0.3, orientation=hold, wrap=True)
    assert fast.meta == plain.meta == {"loop": "compiled", "loop_note": ""}
    _bitwise(loop, fast)
    _bitwise(loop, plain)
