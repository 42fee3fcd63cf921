"""Baselines behind the :class:`~ocr.control.base.Controller` interface: what users would pick
instead of the paper's PID + on-line optimal control. Their types, descriptions and defaults are
registered in :mod:`ocr.control.registry`."""

from ocr.control.baselines.ik_pd import DifferentialIKPD, IKPDGains
from ocr.control.baselines.osc import OperationalSpaceController, OSCGains

__all__ = ["DifferentialIKPD", "IKPDGains", "OSCGains", "OperationalSpaceController"]
