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
from dataclasses import dataclass

import numpy as np

from ocr.exceptions import RobotError
from ocr.robots.random_params import RandomArmFamily, frame_with_z, rnd, rotation_rpy, rpy_of

__all__ = ["KINDS", "ArmGeometry", "Body", "JointDraw", "draw_geometry", "draw_shape"]

KINDS = ("revolute", "continuous", "prismatic")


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
        lower: float | None
        upper: float | None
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
