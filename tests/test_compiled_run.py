"""The whole run in compiled chunks (issue 21, ocr.sim.compiled_run): simulate()'s compiled loop
against the Python loop on the paper arm, planar-3dof, panda and kinova (nq != nv) for pid,
pid+g, pid+oc (the gradient rule) and pid+g+oc (Gauss-Newton, the guard on, the null space on
redundant arms), with saturation; to the bit against the Python loop over the same compiled
periods, every encoder included; the guard's trip handed to the Python loop; the controller's
state after a run. The edges (progress, Ctrl-C, divergence, fallbacks, the experiment key) are in
tests/test_compiled_run_edges.py, the compiled PID period in tests/test_compiled_pid.py.

Tests that need the extension skip when it is absent, and fail under CI (which builds it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import robot

from ocr.control.controller_type import BuildContext
from ocr.control.registry import build_controller
from ocr.kinematics import TaskKinematics
from ocr.sim.plant import Encoder, Plant
from ocr.sim.simulate import simulate
from ocr.sim.trajectory_spec import make_trajectory

ARMS = ["paper-arm", "planar-3dof", "panda", "kinova"]
TYPES = ["pid", "pid+g", "pid+oc", "pid+g+oc"]
RTOL = 1e-9
"""Per sample, relative to the sample's largest entry. The two backends' periods agree per sample to
1e-12 (tests/test_compiled_period.py, tests/test_compiled_pid.py) but not to the bit (Eigen's
products round differently from BLAS's); a closed loop feeds those last-bit differences back for
1000 samples, and they grow: to 7e-11 at worst measured (the paper arm's tau_o, pid+g+oc), 2e-12
on the torques. The loop itself is held to the bit against the Python loop over the same
compiled periods (test_the_compiled_run_is_the_compiled_period_called_from_python_to_the_bit)."""
# The applied torque τ is compared relative to the sample's largest entry of the torque asked
# for, τ_task, whose rounding it carries: in these saturated runs the projector mixes a torque far
# above the bound into the unsaturated joints (kinova's pid+g+oc asks 670 N m of a 4.8 N m joint,
# its barrier's damper on a joint moving at 7 rad/s deep in the band), and the last bits of that
# sum are 3.7e-8 of the applied torque's own scale on the joint next to it.
REPO = Path(__file__).resolve().parents[1]
FIELDS = ("t", "q", "v", "x", "x_d", "xd_d", "e", "edot", "tau", "tau_task", "tau_o", "cost")
BOUND = 0.12
"""Torque bound as a share of the effort limits: every case saturates on some samples."""


@pytest.fixture(autouse=True)
def _no_forced_backend(monkeypatch):
    """These tests choose the backend themselves, also in CI's OCR_BACKEND=python pass."""
    monkeypatch.delenv("OCR_BACKEND", raising=False)


def _setup(name: str, kind: str, backend: str, bound: float | None = BOUND, **keys):
    arm = robot(name)
    table = {"type": kind, **({"update": "gradient"} if kind == "pid+oc" else {}), **keys}
    limit = None if bound is None else (bound * np.asarray(arm.effort_limit)).tolist()
    ctrl = build_controller(arm, table, BuildContext(torque_limit=limit, backend=backend))
    plant = Plant(arm.model, substeps=2, backend=backend)
    kin = TaskKinematics(arm, plant.model)
    x0 = kin.position(arm.q_home)
    trajectory = make_trajectory({"type": "circle", "radius": 0.04, "omega": 4.0}, arm.m, x0)
    return arm, ctrl, plant, kin, trajectory


def _run(name: str, kind: str, backend: str, duration: float = 1.0, wrap: bool = False,
         **kwargs):
    arm, ctrl, plant, kin, trajectory = _setup(name, kind, backend, **kwargs)
    position = (lambda q: kin.position(q)) if wrap else kin.position  # noqa: E731
    res = simulate(plant, ctrl, trajectory, duration, arm.q_home, task_position=position,
                   on_divergence="stop")
    return res, ctrl


def _agree(a: np.ndarray, b: np.ndarray, what: str, rtol: float = RTOL,
           of: np.ndarray | None = None) -> None:
    """Each sample's arrays agree within rtol relative to the sample's largest entry (of
    ``of``, when given)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} != {b.shape}"
    a2, b2 = a.reshape(len(a), -1), b.reshape(len(b), -1)
    ref = a2 if of is None else np.asarray(of, dtype=float).reshape(len(a), -1)
    scale = np.max(np.abs(ref), axis=1)
    diff = np.max(np.abs(a2 - b2), axis=1)
    rel = np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), diff)
    k = int(np.argmax(rel)) if rel.size else 0
    assert not rel.size or rel[k] <= rtol, \
        f"{what}: relative difference {rel[k]:.3g} > {rtol:g} at sample {k}"


def _same(py, cc, what: str, rtol: float = RTOL) -> None:
    assert (py.status, py.message) == (cc.status, cc.message), what
    assert len(py.t) == len(cc.t), what
    for f in FIELDS:  # τ relative to τ_task's scale (the comment under RTOL)
        of = py.tau_task if f == "tau" else None
        _agree(getattr(py, f), getattr(cc, f), f"{what} {f}", rtol, of)
    np.testing.assert_array_equal(py.saturated, cc.saturated, err_msg=what)


@pytest.mark.parametrize("kind", TYPES)
@pytest.mark.parametrize("name", ARMS)
def test_the_compiled_run_equals_the_python_loop(compiled, name, kind):
    """(Under this bound the guard trips on panda's and kinova's pid+g+oc at 0.399 s: the Python
    loop runs from that sample on, as it must.)"""
    py, ref = _run(name, kind, "python")
    cc, ctrl = _run(name, kind, "compiled")
    assert py.meta["loop"] == "python" and cc.meta["loop"] == "compiled", cc.meta
    trip = getattr(ref, "guard_time", None)
    assert getattr(ctrl, "guard_time", None) == trip
    handed = "" if trip is None else \
        f"the Python loop from sample {round(trip / 1e-3)} (handed back by the period)"
    assert cc.meta["loop_note"] == handed, cc.meta
    _same(py, cc, f"{name} {kind}")
    assert py.status == "completed" and len(py.t) == 1001
    assert py.saturated.any(axis=1).sum() >= 10, "saturation should act"


@pytest.mark.parametrize("kind", TYPES)
def test_the_compiled_run_is_the_compiled_period_called_from_python_to_the_bit(compiled, kind):
    """The loop in C++ against the Python loop over the same compiled period and plant (a
    task_position of the user's own runs the Python loop): equal to the last bit (the PID's
    Python step is numpy, not the C++: within rounding)."""
    loop, _ = _run("kinova", kind, "compiled", wrap=True)
    cc, ctrl = _run("kinova", kind, "compiled")
    assert loop.meta == {"loop": "python",
                         "loop_note": "a task_position other than the library's"}
    if kind.endswith("oc"):
        for f in FIELDS + ("saturated",):
            np.testing.assert_array_equal(getattr(loop, f), getattr(cc, f), err_msg=f)
    else:
        _same(loop, cc, kind)


ENCODERS = {"counts": Encoder(counts_per_rev=2000),
            "noise": Encoder(position_noise=1e-4, velocity_noise=1e-3),
            "differenced": Encoder(counts_per_rev=4096, velocity_from_positions=True),
            "all": Encoder(counts_per_rev=2000, position_noise=1e-5, velocity_noise=1e-3,
                           velocity_from_positions=True)}


@pytest.mark.parametrize("guard", [False, True])
@pytest.mark.parametrize("encoder", list(ENCODERS))
def test_an_encoder_measures_as_in_the_python_loop_to_the_bit(compiled, encoder, guard,
                                                              monkeypatch):
    """Quantisation, noise (drawn in Python per chunk, in the Python loop's order) and
    differenced velocities: the compiled loop's measurements are the Python loop's, so the run
    equals the Python loop over the same compiled periods to the bit; also when the guard trips
    mid-run and the Python loop takes over (the noise stream and the last measurement resume
    where the compiled loop stopped). kinova: continuous joints (nq != nv)."""
    if guard:  # (no rise needed: the guard trips at the end of its first window, 0.099 s)
        from ocr.control import updates

        monkeypatch.setattr(updates, "GUARD_RISES", 0)
    runs = []
    for wrap in (True, False):
        arm, ctrl, plant, kin, trajectory = _setup("kinova", "pid+g+oc", "compiled", bound=0.3)
        position = (lambda q, kin=kin: kin.position(q)) if wrap else kin.position
        res = simulate(plant, ctrl, trajectory, 0.7, arm.q_home, task_position=position,
                       encoder=ENCODERS[encoder], seed=3, on_divergence="stop")
        runs.append((res, ctrl))
    (loop, a), (cc, b) = runs
    assert loop.meta["loop"] == "python" and cc.meta["loop"] == "compiled"
    assert (a.guard_time is not None) == guard and a.guard_time == b.guard_time
    assert cc.meta["loop_note"].startswith("the Python loop from") == guard
    for f in FIELDS + ("saturated",):
        np.testing.assert_array_equal(getattr(loop, f), getattr(cc, f), err_msg=f)
    exact, _ = _run("kinova", "pid+g+oc", "compiled", duration=0.7, bound=0.3)
    assert not np.array_equal(exact.e, cc.e)  # (the encoder acts)


def test_the_controller_is_left_as_its_own_steps_leave_it(compiled):
    """After a compiled run the controller's state, signals and sensitivities are those of the
    same run stepped from Python: it can be inspected, or stepped on."""
    for kind in ("pid+g", "pid+g+oc"):
        ref, a = _run("panda", kind, "compiled", duration=0.3, wrap=True)
        res, b = _run("panda", kind, "compiled", duration=0.3)
        np.testing.assert_array_equal(a.signals.saturated, b.signals.saturated)
        if kind == "pid+g":  # (the Python PID's numpy against the C++: within rounding)
            for x, y in ((a.signals.tau, b.signals.tau), (a.z, b.z), (a.signals.e, b.signals.e)):
                _agree(x[None], y[None], "pid+g")
            continue
        np.testing.assert_array_equal(a.signals.tau, b.signals.tau)
        for x, y in zip(a.state[:5], b.state[:5], strict=True):
            np.testing.assert_array_equal(x, y)
        assert a.state.samples == b.state.samples == 301 and a.state.guard == b.state.guard
        np.testing.assert_array_equal(a.gradient, b.gradient)
        for x, y in zip(a.sample_sensitivities, b.sample_sensitivities, strict=True):
            np.testing.assert_array_equal(x, y)
        q, v = res.q[-1], res.v[-1]
        target = make_trajectory({"type": "circle", "radius": 0.04, "omega": 4.0}, 3,
                                 TaskKinematics(a.robot).position(a.robot.q_home))(0.301)
        np.testing.assert_array_equal(a.step(0.301, q, v, target), b.step(0.301, q, v, target))


def test_a_guard_trip_hands_the_rest_of_the_run_to_the_python_loop(compiled, monkeypatch):
    """The guard made to trip on the first rise of the cost (GUARD_RISES = 1, any growth): the
    compiled loop stops before the sample it trips on, the Python loop runs it (the hand-back)
    and the rest; the run equals the Python backend's."""
    from ocr.control import updates

    monkeypatch.setattr(updates, "GUARD_RISES", 1)
    monkeypatch.setattr(updates, "GUARD_GROWTH", 1.0)
    py, a = _run("panda", "pid+g+oc", "python")
    cc, b = _run("panda", "pid+g+oc", "compiled")
    assert a.guard_time is not None and 0.05 < a.guard_time < 0.95, a.guard_time
    assert a.guard_time == b.guard_time and b.guard_tripped
    k = round(a.guard_time / 1e-3)
    assert cc.meta["loop"] == "compiled"
    assert cc.meta["loop_note"].startswith(f"the Python loop from sample {k} ")
    _same(py, cc, "guard trip")
