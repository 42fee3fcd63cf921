"""Controllers behind one interface: the Cartesian PID, the paper's PID + on-line optimal
control, and (in :mod:`ocr.control.baselines`) what users would pick instead."""

from ocr.control import compiled_pid as _compiled_pid  # noqa: F401  (records the originals)
from ocr.control.base import Controller, ControlSignals, Target
from ocr.control.gains import OptimalGains, PIDGains
from ocr.control.loop_modes import LoopModes, SampledLoopWarning, loop_modes, sampled_radius
from ocr.control.optimal import OnlineOptimalController
from ocr.control.pid import CartesianPID

__all__ = [
    "CartesianPID",
    "ControlSignals",
    "Controller",
    "LoopModes",
    "OnlineOptimalController",
    "OptimalGains",
    "PIDGains",
    "SampledLoopWarning",
    "Target",
    "loop_modes",
    "sampled_radius",
]
