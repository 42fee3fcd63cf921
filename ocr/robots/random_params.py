"""Parameters of the random-arm family, and the rounding and rotation helpers of its drawer.

:class:`RandomArmFamily` holds the distributions (:mod:`ocr.robots.random_draw` draws from them);
:func:`rnd` rounds a drawn number to six significant digits with Python's correctly rounded
formatting, so that the text written from it is the same on every machine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ocr.exceptions import RobotError

__all__ = ["RandomArmFamily", "frame_with_z", "rnd", "rotation_rpy", "rpy_of"]


def rnd(x: float, digits: int = 6) -> float:
    """``x`` rounded to ``digits`` significant digits (``-0.0`` becomes ``0.0``)."""
    return float(f"{float(x):.{digits}g}") + 0.0


@dataclass(frozen=True)
class RandomArmFamily:
    """Parameters of the random-arm family; ranges are ``(low, high)``, drawn uniformly.

    Attributes:
        joints: Fewest and most joints (uniform integer).
        prismatic_share: Probability that a joint is prismatic.
        continuous_share: Probability that a joint is continuous (an unbounded revolute).
        straight_share: Probability that the arm is straight (all offsets along world z).
        oblique_share: Probability that a joint axis is a random unit vector in its frame
            (otherwise one of ±x, ±y, ±z of that frame).
        yaw_share: Probability that the first joint turns about the world vertical.
        hub_share: Probability that a joint follows the previous one at a short hub offset
            (``hub_length``, a wrist) rather than at a link (``link_length``).
        link_length: Length of a link [m].
        hub_length: Length of a hub [m].
        tool_length: Offset of the ``tool`` frame from the last joint [m].
        base_height: Height of the first joint above the base [m].
        reach: Allowed sum of the offsets from the first joint to the tool [m]; arms outside
            are drawn again.
        radius: Radius of the first link [m]; the others taper by ``taper`` per joint.
        taper: Radius ratio of consecutive links.
        min_radius: Smallest link radius [m].
        density: Effective density of the solid links [kg/m^3] (hollow tube plus motors).
        revolute_range: Magnitudes of the lower and of the upper limit of a revolute joint, as
            fractions of pi, drawn independently (asymmetric limits).
        prismatic_lower: Magnitude of a prismatic joint's lower limit [m].
        prismatic_upper: A prismatic joint's upper limit [m].
        revolute_speed: Velocity limit of the first revolute joint [rad/s]; distal joints up
            to 1.5 times faster.
        prismatic_speed: Velocity limit of a prismatic joint [m/s].
        effort_ratio: Share of its effort limit that the worst gravity load takes at a joint
            that gravity loads (effort = worst gravity / ratio).
        min_acceleration: Acceleration that the effort of a joint gravity barely loads gives
            its largest joint-space inertia M_jj [rad/s^2 or m/s^2], at least.
        home_margin: Margin of the home posture from each limit, as a share of the range.
        home_candidates: Seeded candidate postures for the home.
    """

    joints: tuple[int, int] = (3, 8)
    prismatic_share: float = 0.15
    continuous_share: float = 0.15
    straight_share: float = 0.2
    oblique_share: float = 0.5
    yaw_share: float = 0.5
    hub_share: float = 0.3
    link_length: tuple[float, float] = (0.1, 0.5)
    hub_length: tuple[float, float] = (0.0, 0.06)
    tool_length: tuple[float, float] = (0.03, 0.15)
    base_height: tuple[float, float] = (0.05, 0.3)
    reach: tuple[float, float] = (0.4, 1.5)
    radius: tuple[float, float] = (0.03, 0.05)
    taper: tuple[float, float] = (0.8, 0.95)
    min_radius: float = 0.012
    density: tuple[float, float] = (600.0, 1500.0)
    revolute_range: tuple[float, float] = (0.25, 1.0)
    prismatic_lower: tuple[float, float] = (0.02, 0.15)
    prismatic_upper: tuple[float, float] = (0.1, 0.4)
    revolute_speed: tuple[float, float] = (1.5, 3.0)
    prismatic_speed: tuple[float, float] = (0.3, 0.8)
    effort_ratio: tuple[float, float] = (0.5, 0.7)
    min_acceleration: float = 20.0
    home_margin: float = 0.1
    home_candidates: int = 48

    def __post_init__(self) -> None:
        lo, hi = self.joints
        if not (isinstance(lo, int) and isinstance(hi, int) and 3 <= lo <= hi <= 32):
            raise RobotError(f"random arms: joints {self.joints!r} must be integers with "
                             "3 <= fewest <= most <= 32")
        shares = ("prismatic_share", "continuous_share", "straight_share", "oblique_share",
                  "yaw_share", "hub_share")
        for name in shares:
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise RobotError(f"random arms: {name} = {getattr(self, name)!r} is not in "
                                 "[0, 1]")
        if self.prismatic_share + self.continuous_share > 1.0:
            raise RobotError("random arms: prismatic_share + continuous_share exceeds 1")
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "joints" or not isinstance(value, tuple):
                continue
            if not (len(value) == 2 and all(math.isfinite(v) and v >= 0 for v in value)
                    and value[0] <= value[1]):
                raise RobotError(f"random arms: {f.name} = {value!r} is not a range "
                                 "0 <= low <= high")
        positive = ("link_length", "tool_length", "reach", "radius", "taper", "density",
                    "revolute_range", "prismatic_lower", "prismatic_upper", "revolute_speed",
                    "prismatic_speed", "effort_ratio")
        for name in positive:
            if getattr(self, name)[0] <= 0:
                raise RobotError(f"random arms: {name} must be positive, got "
                                 f"{getattr(self, name)!r}")
        if self.revolute_range[1] > 1.0 or self.effort_ratio[1] > 1.0 or self.taper[1] > 1.0:
            raise RobotError("random arms: revolute_range, effort_ratio and taper are at most 1")
        if not (math.isfinite(self.min_acceleration) and self.min_acceleration >= 0):
            raise RobotError("random arms: min_acceleration must be finite and >= 0")
        if not 0 < self.min_radius <= self.radius[0]:
            raise RobotError("random arms: need 0 < min_radius <= the smallest radius")
        if not 0.0 <= self.home_margin < 0.5 or self.home_candidates < 1:
            raise RobotError("random arms: need 0 <= home_margin < 0.5 and home_candidates >= 1")


def rotation_rpy(rpy: tuple[float, float, float]) -> np.ndarray:
    """URDF rotation Rz(yaw) Ry(pitch) Rx(roll) of ``rpy`` [rad], of shape (3, 3)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def rpy_of(rot: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] of a rotation matrix (the inverse of :func:`rotation_rpy`)."""
    pitch = math.atan2(-rot[2, 0], math.hypot(rot[0, 0], rot[1, 0]))
    return math.atan2(rot[2, 1], rot[2, 2]), pitch, math.atan2(rot[1, 0], rot[0, 0])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def frame_with_z(z: np.ndarray, spin: float = 0.0) -> np.ndarray:
    """A rotation whose third column is the unit vector ``z``, turned by ``spin`` [rad]."""
    helper = np.eye(3)[int(np.argmin(np.abs(z)))]
    e1 = _cross(z, helper)
    e1 /= math.sqrt(float(e1 @ e1))
    e2 = _cross(z, e1)
    x = math.cos(spin) * e1 + math.sin(spin) * e2
    return np.column_stack([x, _cross(z, x), z])
