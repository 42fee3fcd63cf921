"""The geometry of a random serial arm, drawn from a seeded generator (no Pinocchio here).

:func:`draw_geometry` draws joint types, rotated joint origins, axes, offsets, limits and solid
link bodies from a :class:`RandomArmFamily`. Every number is rounded to six significant digits
as it is drawn (Python's correctly rounded formatting), so that the URDF written from it is the
same text on every machine. Offsets are drawn in world coordinates at q = 0 and expressed in the
parent link's frame; a *straight* arm has all of them on the world z axis (joint origins rotated
about z only, so the line is exact), stretched up and singular at q = 0.

Sizing the efforts and choosing a home needs the model: see :mod:`ocr.robots.random_arm`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ocr.exceptions import RobotError

__all__ = ["ArmGeometry", "Body", "JointDraw", "RandomArmFamily", "draw_geometry", "draw_shape",
           "frame_with_z", "rnd", "rotation_rpy", "rpy_of"]

KINDS = ("revolute", "continuous", "prismatic")


def rnd(x: float) -> float:
    """``x`` rounded to six significant digits (``-0.0`` becomes ``0.0``)."""
    return float(f"{float(x):.6g}") + 0.0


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


@dataclass(frozen=True)
class Body:
    """A solid link body in its link's frame (its joint's frame).

    Attributes:
        shape: ``"box"`` or ``"cylinder"``; the long side (or the cylinder's axis) is the body
            frame's z.
        size: Box sides (x, y, z) or cylinder (radius, length, 0) [m].
        mass: Mass [kg].
        com: Centre of mass, the body's centre [m].
        rpy: Orientation of the body frame [rad].
        inertia: ``(ixx, ixy, ixz, iyy, iyz, izz)`` about the centre of mass, in link axes
            [kg m^2]: R diag(I) R^T of the solid.
    """

    shape: str
    size: tuple[float, float, float]
    mass: float
    com: tuple[float, float, float]
    rpy: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class JointDraw:
    """One movable joint and the body it carries.

    Attributes:
        kind: ``"revolute"``, ``"continuous"`` or ``"prismatic"``.
        xyz: Origin in the parent link's frame [m].
        rpy: Rotation of the origin [rad].
        axis: Unit axis in the joint's frame.
        lower: Lower limit [rad or m], None for continuous joints.
        upper: Upper limit [rad or m], None for continuous joints.
        velocity: Velocity limit [rad/s or m/s].
        body: The child link's body.
    """

    kind: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float | None
    upper: float | None
    velocity: float
    body: Body


@dataclass(frozen=True)
class ArmGeometry:
    """The drawn arm before its efforts are sized.

    Attributes:
        joints: Movable joints from the base outward.
        tool_xyz: Origin of the fixed ``tool`` frame in the last link's frame [m].
        tool_rpy: Its rotation [rad].
        straight: All offsets on the world z axis (stretched up and singular at q = 0).
        reach: Sum of the offsets from the first joint to the tool [m].
        base_radius: Radius of the drawn base [m] (visual only).
    """

    joints: tuple[JointDraw, ...]
    tool_xyz: tuple[float, float, float]
    tool_rpy: tuple[float, float, float]
    straight: bool
    reach: float
    base_radius: float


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


def _unit(v: np.ndarray) -> np.ndarray:
    """Rounded, then normalised (IEEE sqrt and division: the same bits everywhere)."""
    r = np.array([rnd(c) for c in v])
    return r / math.sqrt(float(r @ r))


def _vec(v: np.ndarray) -> tuple[float, float, float]:
    return rnd(v[0]), rnd(v[1]), rnd(v[2])


def _u(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return rnd(rng.uniform(bounds[0], bounds[1]))


def _origin_rpy(rng: np.random.Generator, straight: bool) -> tuple[float, float, float]:
    """Unrotated, a quarter-turn combination, or random; about z only on a straight arm."""
    pick = rng.random()
    if pick < 0.3:
        return 0.0, 0.0, 0.0
    if straight:
        return 0.0, 0.0, rnd(rng.uniform(-math.pi, math.pi))
    if pick < 0.6:
        return _vec(rng.integers(-1, 3, size=3) * (math.pi / 2))
    return _vec(rng.uniform(-math.pi, math.pi, 3))


def _body(rng: np.random.Generator, family: RandomArmFamily, offset: np.ndarray,
          axis: np.ndarray, radius: float) -> Body:
    """A solid box or cylinder along the offset (a hub: along the joint axis) from the joint."""
    length = float(np.linalg.norm(offset))
    long_axis = offset / length if length > 1e-9 else axis
    along = 0.5 if length > 1e-9 else 0.0
    size_z = rnd(max(length, 2.5 * radius))
    shape = "cylinder" if rng.random() < 0.5 else "box"
    rot = frame_with_z(long_axis, rng.uniform(-math.pi, math.pi))
    lateral = rot[:, :2] @ rng.uniform(-0.3 * radius, 0.3 * radius, 2)
    com = _vec(along * offset + lateral)
    rpy = _vec(np.array(rpy_of(rot)))
    rot = rotation_rpy(rpy)  # the rotation that is written
    density = rng.uniform(*family.density)
    if shape == "cylinder":
        size = (rnd(radius), size_z, 0.0)
        mass = rnd(density * math.pi * radius**2 * size_z)
        principal = (mass * (3 * radius**2 + size_z**2) / 12,) * 2 + (mass * radius**2 / 2,)
    else:
        a, b = (rnd(2 * radius * rng.uniform(0.8, 1.2)) for _ in range(2))
        size = (a, b, size_z)
        mass = rnd(density * a * b * size_z)
        principal = (mass * (b**2 + size_z**2) / 12, mass * (a**2 + size_z**2) / 12,
                     mass * (a**2 + b**2) / 12)
    tensor = rot @ np.diag(principal) @ rot.T
    inertia = (rnd(tensor[0, 0]), rnd(tensor[0, 1]), rnd(tensor[0, 2]), rnd(tensor[1, 1]),
               rnd(tensor[1, 2]), rnd(tensor[2, 2]))
    return Body(shape, size, mass, com, rpy, inertia)


def _direction(rng: np.random.Generator, up: float) -> np.ndarray:
    v = rng.normal(size=3) + np.array([0.0, 0.0, up])
    return v / np.linalg.norm(v)


def _draw_once(rng: np.random.Generator, family: RandomArmFamily, n: int,
               straight: bool) -> ArmGeometry:
    kinds = []
    for _ in range(n):
        pick = rng.random()
        kinds.append("prismatic" if pick < family.prismatic_share else
                     "continuous" if pick < family.prismatic_share + family.continuous_share
                     else "revolute")
    # Offsets in world coordinates at q = 0: to joint k+1 from joint k, the last to the tool.
    lengths = [_u(rng, family.hub_length if k > 0 and rng.random() < family.hub_share
                    else family.link_length) for k in range(n - 1)]
    lengths.append(_u(rng, family.tool_length))
    if straight:
        dirs = [np.array([0.0, 0.0, 1.0])] * n
    else:
        dirs = [_direction(rng, 2.0 if k == 0 else 0.5) for k in range(n)]
    world_offsets = [lengths[k] * dirs[k] for k in range(n)]
    radius = rng.uniform(*family.radius)
    taper = rng.uniform(*family.taper)

    joints = []
    rot = np.eye(3)  # the parent link's orientation at q = 0
    parent_offset = np.array([0.0, 0.0, _u(rng, family.base_height)])  # in the parent frame
    for k, kind in enumerate(kinds):
        rpy = _origin_rpy(rng, straight)
        rot = rot @ rotation_rpy(rpy)
        if k == 0 and kind != "prismatic" and rng.random() < family.yaw_share:
            axis = _unit(rot.T @ np.array([0.0, 0.0, 1.0]))
        elif straight and kind == "prismatic":  # across the line, or q = 0 is not singular
            across = rng.normal(size=3)
            across[2] = 0.0
            axis = _unit(rot.T @ across)
        elif rng.random() < family.oblique_share:
            axis = _unit(rng.normal(size=3))
        else:
            axis = np.eye(3)[rng.integers(3)] * rng.choice([-1.0, 1.0])
        if kind == "revolute":
            lower = rnd(-math.pi * rng.uniform(*family.revolute_range))
            upper = rnd(math.pi * rng.uniform(*family.revolute_range))
        elif kind == "prismatic":
            lower, upper = -_u(rng, family.prismatic_lower), _u(rng, family.prismatic_upper)
        else:
            lower = upper = None
        speed = family.prismatic_speed if kind == "prismatic" else family.revolute_speed
        velocity = rnd(rng.uniform(*speed) * (1.0 if kind == "prismatic"
                                              else 1.0 + 0.5 * k / max(n - 1, 1)))
        local_offset = np.array(_vec(rot.T @ world_offsets[k]))
        r = max(radius * taper**k, family.min_radius)
        body = _body(rng, family, local_offset, axis, r)
        unit = (float(axis[0]), float(axis[1]), float(axis[2]))  # unit as it is written
        joints.append(JointDraw(kind, _vec(parent_offset), rpy, unit, lower, upper, velocity,
                                body))
        parent_offset = local_offset
    tool_rpy = _origin_rpy(rng, straight)
    return ArmGeometry(tuple(joints), _vec(parent_offset), tool_rpy, straight,
                       rnd(sum(lengths)), rnd(1.5 * radius))


def draw_shape(rng: np.random.Generator, family: RandomArmFamily) -> tuple[int, bool]:
    """The number of joints (uniform) and whether the arm is straight, drawn once per seed
    (so that redrawing a rejected arm keeps the family's shares)."""
    n = int(rng.integers(family.joints[0], family.joints[1] + 1))
    return n, bool(rng.random() < family.straight_share)


def draw_geometry(rng: np.random.Generator, family: RandomArmFamily, n: int,
                  straight: bool) -> ArmGeometry:
    """Draw arms of ``n`` joints until one's reach is in ``family.reach``; deterministic
    given ``rng``.

    Args:
        rng: The seeded generator.
        family: The distributions.
        n: Number of joints.
        straight: All offsets along the world z axis.

    Raises:
        RobotError: no arm within 1000 draws (the family's ranges cannot meet its reach).
    """
    for _ in range(1000):
        arm = _draw_once(rng, family, n, straight)
        if family.reach[0] <= arm.reach <= family.reach[1]:
            return arm
    raise RobotError(f"random arms: no arm with a reach in {family.reach} m in 1000 draws; "
                     "widen the reach or change the link lengths")
