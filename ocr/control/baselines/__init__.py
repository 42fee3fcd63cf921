"""Baselines behind the :class:`~ocr.control.base.Controller` interface: what users would pick
instead of the paper's PID + on-line optimal control.

``CONTROLLERS`` names every controller of the project (the paper's and the baselines) with a
one-line description, for command-line help and study tables.
"""

from ocr.control.baselines.ik_pd import DifferentialIKPD, IKPDGains
from ocr.control.baselines.osc import OperationalSpaceController, OSCGains

__all__ = ["CONTROLLERS", "DifferentialIKPD", "IKPDGains", "OSCGains",
           "OperationalSpaceController"]

CONTROLLERS: dict[str, str] = {
    "pid": "Cartesian PID through J^T, no model (the paper's stabilising part alone)",
    "pid+g": "Cartesian PID through J^T plus the model's gravity compensation g(q)",
    "pid+oc": "the paper's Cartesian PID plus on-line optimal control (gradient flow)",
    "ik+pd": "closed-loop differential IK (damped least squares) then joint PD + g(q)",
    "osc": "operational-space control (Khatib): task-space computed torque, null-space posture",
}
"""Controller names (as in :attr:`Controller.name`) and one-line descriptions."""
