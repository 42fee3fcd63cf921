"""What kind each joint is, the units of its quantities, and its position limits.

ocr's arms have 1-dof joints (:mod:`ocr.robots.model` refuses others): revolute and continuous
joints move in rad, rad/s and take N m; prismatic joints move in m, m/s and take N. Every label
of a joint quantity (``ocr inspect``, the tables, the figures, ``summary.json``) comes from here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["JOINT_UNITS", "JointInfo", "JointLimit", "joint_kinds", "unit_label"]

JOINT_UNITS: dict[str, dict[str, str]] = {
    "revolute": {"position": "rad", "velocity": "rad/s", "torque": "N m"},
    "prismatic": {"position": "m", "velocity": "m/s", "torque": "N"},
}
"""Unit of each joint quantity by joint kind (``"torque"`` is the generalised force)."""


def joint_kinds(model: Any) -> list[str]:
    """``"revolute"`` or ``"prismatic"`` per velocity coordinate of a Pinocchio model
    (continuous joints are revolute)."""
    kinds: list[str] = []
    for i in range(1, model.njoints):
        joint = model.joints[i]
        short = joint.shortname()
        prismatic = short.startswith(("JointModelP", "JointModelTranslation")) and \
            not short.startswith("JointModelPlanar")
        kinds += ["prismatic" if prismatic else "revolute"] * joint.nv
    return kinds


def unit_label(units: Sequence[str]) -> str:
    """One label for a column mixing joints: the unit when they agree (``"N m"``), else each
    unit once, in order (``"N m or N"``); ``"-"`` for no joints."""
    seen = list(dict.fromkeys(units))
    return " or ".join(seen) if seen else "-"


@dataclass(frozen=True)
class JointLimit:
    """A joint with a finite position range."""

    name: str
    index: int
    """Its index in the configuration vector q."""
    lower: float
    upper: float
    kind: str
    """``"revolute"`` or ``"prismatic"``."""

    @property
    def unit(self) -> str:
        """Unit of its position: rad or m."""
        return JOINT_UNITS[self.kind]["position"]


@dataclass(frozen=True)
class JointInfo:
    """The joints of an arm as reports need them: names, kinds (hence units), limits.

    Attributes:
        names: Joint names, in velocity order (one per torque entry).
        kinds: ``"revolute"`` or ``"prismatic"`` per joint.
        limits: The joints with a finite, positive position range (continuous joints have
            none).
    """

    names: tuple[str, ...]
    kinds: tuple[str, ...]
    limits: tuple[JointLimit, ...] = ()

    @classmethod
    def of(cls, robot: Any) -> JointInfo:
        """From a :class:`~ocr.robots.RobotModel` (or anything with a Pinocchio ``model``)."""
        model = robot.model
        names = tuple(model.names[i] for i in range(1, model.njoints))
        kinds = joint_kinds(model)
        by_v = {model.joints[i].idx_v: i for i in range(1, model.njoints)}
        limits = []
        for v, i in sorted(by_v.items()):
            joint = model.joints[i]
            if joint.nq != 1:  # continuous joints (cos, sin) have no position limit
                continue
            lo = float(model.lowerPositionLimit[joint.idx_q])
            hi = float(model.upperPositionLimit[joint.idx_q])
            with np.errstate(over="ignore", invalid="ignore"):
                span = hi - lo
            if np.isfinite(span) and span > 0:
                limits.append(JointLimit(model.names[i], joint.idx_q, lo, hi, kinds[v]))
        return cls(names, tuple(kinds), tuple(limits))

    @classmethod
    def revolute(cls, names: Sequence[str]) -> JointInfo:
        """Joints known by name only, taken as revolute, without limits."""
        return cls(tuple(names), ("revolute",) * len(names))

    def units(self, quantity: str) -> list[str]:
        """The unit of ``quantity`` (``"position"``, ``"velocity"``, ``"torque"``) per joint."""
        return [JOINT_UNITS[k][quantity] for k in self.kinds]

    def unit(self, quantity: str) -> str:
        """One label of ``quantity`` for all the joints (:func:`unit_label`)."""
        return unit_label(self.units(quantity))

    def to_dict(self) -> dict[str, dict[str, str]]:
        """Joint name → its units, for ``summary.json``."""
        return {name: dict(JOINT_UNITS[kind]) for name, kind in zip(self.names, self.kinds,
                                                                     strict=True)}
