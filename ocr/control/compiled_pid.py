"""The compiled PID period: :meth:`ocr.control.pid.CartesianPID.step` in C++, for the closed loop.

``ocr._native.PidPeriod`` (src/native/pid.cpp) is the C++ image of the Cartesian PID (``pid``
and ``pid+g``: the task's e, ė and J, F = K_p e + K_d ė + K_i z, τ = sat(Jᵀ F − B q̇ [+ g(q)]),
z ← z + T_s e with its clamp) for the configurations :func:`unsupported` accepts: a
:class:`~ocr.kinematics.tasks.PositionTask`, ``OrientationTask`` or ``PoseTask`` on the
controller's model, the library's own functions (a replaced one means Python). The whole-run
loop of :mod:`ocr.sim.compiled_run` calls it; :meth:`~ocr.control.pid.CartesianPID.step` itself
stays Python (one sample's call costs more in the wrapper than the PID does).
"""

from __future__ import annotations

import dataclasses
from types import ModuleType
from typing import Any

import numpy as np

from ocr.control import base, pid
from ocr.control.gains import PIDGains
from ocr.kinematics.tasks import OrientationTask, PoseTask
from ocr.kinematics.tasks.base import Task
from ocr.kinematics.tasks.orientation import AngularPart
from ocr.kinematics.tasks.position import LinearPart, PositionTask

__all__ = ["native_pid", "unsupported"]

_ATTRIBUTES = {"robot", "sample_time", "model", "task", "n", "m", "tau_max", "name", "gains",
               "gravity_compensation", "joint_damping", "_damped", "_zero", "z", "_signals",
               "backend", "backend_note", "_backend_arg"}
"""The instance attributes of a CartesianPID the C++ period knows."""

_PID_FIELDS = {"kp", "kd", "ki", "integral_limit"}
_KINDS = {PositionTask: 0, OrientationTask: 1, PoseTask: 2}
"""The compiled task types (exactly these) and their kind codes (src/native/task_kinematics.hpp)."""


def _code() -> dict[str, object]:
    return {"CartesianPID.step": pid.CartesianPID.step, "pid.pid_force": pid.pid_force,
            "pid.advance_integral": pid.advance_integral, "base.saturate": base.saturate,
            "Controller._saturate": base.Controller._saturate,
            "PositionTask.first_order": PositionTask.first_order,
            "PositionTask._kinematics": PositionTask._kinematics,
            "Task._kinematics": Task._kinematics,
            "OrientationTask.first_order": OrientationTask.first_order,
            "PoseTask.first_order": PoseTask.first_order,
            "AngularPart.first_order": AngularPart.first_order,
            "LinearPart.first_order": LinearPart.first_order}


_ORIGINAL = _code()


def unsupported(ctrl: Any) -> str | None:
    """Why the compiled PID period cannot run this controller, or None when it can."""
    if type(ctrl) is not pid.CartesianPID:
        return f"a {type(ctrl).__name__}"
    patched = [name for name, fn in _code().items() if fn is not _ORIGINAL[name]]
    if patched:
        return f"a replaced {', '.join(patched)}"
    extra = sorted(set(vars(ctrl)) - _ATTRIBUTES)
    if extra:
        return f"CartesianPID attribute(s) {', '.join(extra)}"
    if (type(ctrl.gains) is not PIDGains
            or {f.name for f in dataclasses.fields(ctrl.gains)} - _PID_FIELDS):
        return "PID gains of another type"
    task = ctrl.task
    if type(task) not in _KINDS:
        return f"a {type(task).__name__} (the position, orientation and pose tasks are compiled)"
    if task.model is not ctrl.model:
        return "a task on another model"
    return None


def _vector(x: np.ndarray | None) -> list[float]:
    return [] if x is None else [float(v) for v in np.asarray(x, dtype=float).reshape(-1)]


def native_pid(module: ModuleType, ctrl: pid.CartesianPID) -> Any:
    """The C++ period of a controller :func:`unsupported` accepts."""
    from ocr.control.compiled import _axis_codes

    g, task = ctrl.gains, ctrl.task
    vectors = [_vector(g.kp), _vector(g.kd), _vector(g.ki), _vector(g.integral_limit),
               _vector(ctrl.tau_max), _vector(ctrl.joint_damping)]
    kind = _KINDS[type(task)]
    if kind == 0:  # (an extension built before the other kinds takes no kind)
        return module.PidPeriod(task.model, int(task.frame_id), _axis_codes(task), vectors,
                                float(ctrl.sample_time), bool(ctrl.gravity_compensation))
    return module.PidPeriod(task.model, int(task.frame_id), _axis_codes(task), vectors,
                            float(ctrl.sample_time), bool(ctrl.gravity_compensation), kind)
