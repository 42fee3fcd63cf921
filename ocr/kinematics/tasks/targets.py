"""Targets of the tasks that need more than a position.

A position task reads today's ``ocr.control.Target(x, xd, xdd)`` on its m axes (any object
with those three attributes, :class:`PositionTargetLike`) and makes :class:`PositionTarget`,
the same three fields in this layer (kinematics sits below control and cannot import
``Target``; ``ocr.control.base.Target`` can become an alias of it). Orientation and pose
targets carry a rotation and its world-frame rates; a pose target carries the full 3-D
position (the task picks its axes).
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

__all__ = ["OrientationTarget", "PoseTarget", "PositionTarget", "PositionTargetLike"]


class PositionTargetLike(Protocol):
    """What a position task reads from a target (``ocr.control.Target`` satisfies it)."""

    x: np.ndarray
    """Desired position on the task axes [m] (m,)."""
    xd: np.ndarray
    """Desired velocity [m/s] (m,)."""
    xdd: np.ndarray | None
    """Desired acceleration [m/s²] (m,), None for zero."""


class PositionTarget(NamedTuple):
    """Desired motion on the task axes at one instant (the fields of ``ocr.control.Target``)."""

    x: np.ndarray
    """Desired position [m], of shape (m,)."""
    xd: np.ndarray
    """Desired velocity [m/s], of shape (m,)."""
    xdd: np.ndarray | None = None
    """Desired acceleration [m/s²], of shape (m,), None for zero."""


class OrientationTarget(NamedTuple):
    """Desired orientation of the frame at one instant (world frame)."""

    rotation: np.ndarray
    """Desired rotation ``R_d`` (world from frame), of shape (3, 3)."""
    angular_velocity: np.ndarray
    """Desired angular velocity ``ω_d`` in world axes [rad/s] (3,): ``Ṙ_d = [ω_d]× R_d``."""
    angular_acceleration: np.ndarray | None = None
    """``ω̇_d`` in world axes [rad/s²] (3,), None for zero."""

    @classmethod
    def fixed(cls, rotation: np.ndarray) -> OrientationTarget:
        """A fixed orientation: zero rates."""
        return cls(np.array(rotation, dtype=float), np.zeros(3), np.zeros(3))


class PoseTarget(NamedTuple):
    """Desired pose of the frame at one instant (world frame)."""

    x: np.ndarray
    """Desired frame origin [m] (3,), all three world axes."""
    xd: np.ndarray
    """Its velocity [m/s] (3,)."""
    xdd: np.ndarray | None
    """Its acceleration [m/s²] (3,), None for zero."""
    rotation: np.ndarray
    """Desired rotation (3, 3)."""
    angular_velocity: np.ndarray
    """Desired world angular velocity [rad/s] (3,)."""
    angular_acceleration: np.ndarray | None = None
    """Desired world angular acceleration [rad/s²] (3,), None for zero."""

    @classmethod
    def fixed(cls, position: np.ndarray, rotation: np.ndarray) -> PoseTarget:
        """A fixed pose: zero rates."""
        return cls(np.array(position, dtype=float), np.zeros(3), np.zeros(3),
                   np.array(rotation, dtype=float), np.zeros(3), np.zeros(3))

    @property
    def orientation(self) -> OrientationTarget:
        """The rotational part."""
        return OrientationTarget(self.rotation, self.angular_velocity, self.angular_acceleration)
