"""Friction and end stops in the compiled plant (issue 21): the C++ RK4 stages add
``-viscous v - coulomb tanh(v / v_eps)`` and the stops' spring-damper as the Python plant does
(ocr.sim.plant.Friction.torque, JointLimits.torque_function), so a realistic plant runs compiled,
and so does the whole run on it (tests/test_compiled_run.py holds the nominal plant's).

The per-step agreement is to rounding, not to the bit: C++'s ``std::tanh`` and numpy's ``tanh``
may differ in the last place. The compiled whole run equals the Python loop over the same
compiled plant to the bit (the same C++ code on both sides).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from conftest import robot

from ocr.control.controller_type import BuildContext
from ocr.control.registry import build_controller
from ocr.kinematics import TaskKinematics
from ocr.sim import plant as plant_module
from ocr.sim.plant import Encoder, Friction, JointLimits, Plant
from ocr.sim.simulate import simulate
from ocr.sim.trajectory_spec import make_trajectory

ARMS = ["paper-arm", "planar-3dof", "panda", "kinova"]
RTOL = 1e-12
"""Per step, relative to the state's largest entry (at least 1): the stages' tanh may round
differently, and 300 steps of RK4 carry that difference along."""
OPTIONS = {
    "friction": {"friction": Friction(viscous=0.3, coulomb=0.5, v_eps=0.05)},
    "stops": {"joint_limits": JointLimits(stiffness=100.0, damping=1.0)},
    "both": {"friction": Friction(viscous=(0.1,), coulomb=0.4, v_eps=0.02),
             "joint_limits": JointLimits(stiffness=100.0, damping=1.0)},
}


@pytest.fixture(autouse=True)
def _no_forced_backend(monkeypatch):
    monkeypatch.delenv("OCR_BACKEND", raising=False)


def _options(name: str, nv: int) -> dict:
    kwargs = dict(OPTIONS[name])
    f = kwargs.get("friction")
    if f is not None and isinstance(f.viscous, tuple):  # one coefficient per joint
        kwargs["friction"] = Friction(tuple(0.05 + 0.1 * np.arange(nv)), f.coulomb, f.v_eps)
    return kwargs


def _start_past_the_limits(arm) -> np.ndarray:
    """The home posture with every bounded joint 0.05 past its upper limit (the stops act)."""
    model, q = arm.model, arm.q_home.copy()
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq == joint.nv:
            i = joint.idx_q
            q[i] = model.upperPositionLimit[i] + 0.05
    return q


@pytest.mark.parametrize("option", list(OPTIONS))
@pytest.mark.parametrize("name", ARMS)
def test_friction_and_stops_step_as_the_python_plant(compiled, name, option):
    arm = robot(name)
    kwargs = _options(option, arm.nv)
    py = Plant(arm.model, substeps=2, backend="python", **kwargs)
    cc = Plant(arm.model, substeps=2, backend="compiled", **kwargs)
    bare = Plant(arm.model, substeps=2, backend="compiled")
    assert (py.backend, cc.backend, cc.backend_note) == ("python", "compiled", "")
    rng = np.random.default_rng(7)
    q = _start_past_the_limits(arm) if option != "friction" else arm.q_home.copy()
    v = rng.normal(scale=1.0, size=arm.nv)
    qa, va, qb, vb, qn, vn = q, v, q, v, q, v
    effort = np.asarray(arm.effort_limit, dtype=float)
    for k in range(300):
        tau = 0.2 * effort * np.sin(0.05 * k + np.arange(arm.nv))
        qa, va = py.step(qa, va, tau, 1e-3)
        qb, vb = cc.step(qb, vb, tau, 1e-3)
        qn, vn = bare.step(qn, vn, tau, 1e-3)
        for a, b, what in ((qa, qb, "q"), (va, vb, "v")):
            scale = max(1.0, float(np.max(np.abs(a))))
            worst = float(np.max(np.abs(a - b))) / scale
            assert worst <= RTOL, f"{name} {option} {what} at step {k}: {worst:.3g} > {RTOL:g}"
    assert np.all(np.isfinite(qb)) and np.all(np.isfinite(vb))
    assert np.max(np.abs(vb - vn)) > 1e-3, "the friction or the stops should act"


def test_a_plant_with_friction_and_stops_runs_compiled_and_pickles(compiled):
    import pickle

    model = robot("kinova").model
    plant = Plant(model, backend="compiled", **_options("both", model.nv))
    assert plant.backend == "compiled" and plant.backend_note == ""
    assert plant._native.has_friction and plant._native.has_stops
    again = pickle.loads(pickle.dumps(plant))
    q, v, tau = robot("kinova").q_home, np.full(model.nv, 0.5), np.ones(model.nv)
    np.testing.assert_array_equal(plant.step(q, v, tau, 1e-3)[1], again.step(q, v, tau, 1e-3)[1])
    python = Plant(model, backend="python", **_options("both", model.nv))  # (its stops are a
    np.testing.assert_array_equal(python.step(q, v, tau, 1e-3)[1],  # closure: rebuilt)
                                  pickle.loads(pickle.dumps(python)).step(q, v, tau, 1e-3)[1])
    continuous = Plant(model, backend="compiled", joint_limits=JointLimits())
    bounded = [j for j in range(1, model.njoints) if model.joints[j].nq == model.joints[j].nv]
    assert continuous._native.has_stops == bool(bounded)


def test_an_extension_without_compiled_friction_runs_that_plant_in_python(compiled, monkeypatch):
    """An extension built before friction was compiled: the plant runs in Python, with a note;
    the nominal plant stays compiled."""
    real = plant_module.loaded_module()

    class OldPlant:  # the old binding: no set_friction
        def __init__(self, model, substeps):
            self._inner = real.PlantRK4(model, substeps)

        def step(self, *args):
            return self._inner.step(*args)

    monkeypatch.setattr(plant_module, "loaded_module", lambda: SimpleNamespace(PlantRK4=OldPlant))
    model = robot("paper-arm").model
    plant = Plant(model, backend="compiled", friction=Friction(viscous=0.1))
    assert plant.backend == "python" and "rebuild" in plant.backend_note
    assert Plant(model, backend="compiled").backend == "compiled"


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_friction_of_the_wrong_size_is_a_config_error(compiled, backend):
    """One value or one per joint; anything else is refused at construction, in one line
    (it was a numpy broadcast traceback: at the first step in Python, at construction
    compiled)."""
    from ocr.exceptions import ConfigError

    model = robot("paper-arm").model
    with pytest.raises(ConfigError, match="friction viscous has 3 values for 2 joints"):
        Plant(model, friction=Friction(viscous=(0.1, 0.2, 0.3)), backend=backend)
    Plant(model, friction=Friction(viscous=(0.1, 0.2), coulomb=0.1), backend=backend)


def test_bad_stop_indices_are_refused(compiled):
    native = plant_module.loaded_module().PlantRK4(robot("paper-arm").model, 1)
    ok = np.zeros(1)
    with pytest.raises(ValueError, match="outside the model"):
        native.set_stops(np.array([5], dtype=np.int64), np.array([0], dtype=np.int64), ok, ok,
                         1.0, 1.0)
    with pytest.raises(ValueError, match="one entry per joint"):
        native.set_stops(np.array([0], dtype=np.int64), np.array([0, 1], dtype=np.int64), ok, ok,
                         1.0, 1.0)
    with pytest.raises(ValueError, match="v_eps"):
        native.set_friction(np.zeros(2), np.zeros(2), 0.0)


@pytest.mark.parametrize("kind", ["pid+g", "pid+g+oc"])
def test_the_realistic_plant_runs_the_compiled_loop_to_the_bit(compiled, kind):
    """Friction, end stops and the paper's encoders with differenced velocities on kinova (nq !=
    nv): the whole run compiled equals the Python loop over the same compiled plant and period
    (a task_position of the user's own runs the Python loop) to the bit (pid+g: within
    rounding, its Python step is numpy)."""
    runs = []
    for wrap in (True, False):
        arm = robot("kinova")
        limit = (0.3 * np.asarray(arm.effort_limit)).tolist()
        ctrl = build_controller(arm, {"type": kind},
                                BuildContext(torque_limit=limit, backend="compiled"))
        plant = Plant(arm.model, substeps=2, backend="compiled", **_options("both", arm.nv))
        kin = TaskKinematics(arm, plant.model)
        trajectory = make_trajectory({"type": "circle", "radius": 0.04, "omega": 4.0}, arm.m,
                                     kin.position(arm.q_home))
        position = (lambda q, kin=kin: kin.position(q)) if wrap else kin.position
        res = simulate(plant, ctrl, trajectory, 0.5, arm.q_home, task_position=position,
                       encoder=Encoder(counts_per_rev=318000, velocity_from_positions=True),
                       seed=2, on_divergence="stop")
        runs.append(res)
    loop, cc = runs
    assert loop.meta["loop"] == "python" and cc.meta == {"loop": "compiled", "loop_note": ""}
    for f in ("t", "q", "v", "x", "e", "tau", "tau_task", "tau_o", "cost", "saturated"):
        a, b = np.asarray(getattr(loop, f), float), np.asarray(getattr(cc, f), float)
        if kind.endswith("oc"):
            np.testing.assert_array_equal(a, b, err_msg=f)
        else:  # the PID's Python step is numpy, the compiled one C++: within rounding
            assert np.max(np.abs(a - b)) <= 1e-9 * max(1.0, float(np.max(np.abs(a)))), f
    assert cc.status == "completed"
