"""Random serial arms, reproducible by seed: ``random-17`` from the command line.

:func:`random_arm` draws an arm from ``numpy.random.default_rng(seed)``
(:mod:`ocr.robots.random_draw`), builds it with Pinocchio, sizes the efforts from gravity and
chooses a home posture:

* **Efforts.** For each joint, the posture inside the limits where gravity loads it most (the
  arm stretched horizontally beyond it) is found from seeded random postures and a projected
  gradient ascent on ``|g_j(q)|`` (``computeGeneralizedGravity`` and its derivatives). A joint
  that gravity loads takes ``effort = g_j / U(effort_ratio)``, so the worst gravity load needs
  50-70 % of its limit. A joint that gravity barely loads (worst load under 10 % of the distal
  weight times the distal length, a yaw or a roll) takes 60-100 % of the next loaded joint's
  effort, or else 30-60 % of the previous one's (the wrists stay weak), but at least what
  gives its largest inertia ``M_jj`` (over those postures) ``min_acceleration``.
* **Home.** Among seeded postures inside the limits with a margin, above the base, the one
  where the smallest singular value of the ``tool`` frame's position Jacobian is largest. An
  arm whose best home is worse than 2 % of its reach is drawn again (same generator).

The registry names the arms ``random-SEED`` (home: this posture) and ``random-SEED-zero``
(home: q = 0, stretched and singular on a straight arm), for ``0 <= SEED < 10**6``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin

from ocr.exceptions import RobotError
from ocr.robots.random_draw import ArmGeometry, draw_geometry, draw_shape
from ocr.robots.random_params import RandomArmFamily, rnd
from ocr.robots.random_urdf import geometry_urdf

__all__ = ["DEFAULT_FAMILY", "MAX_SEED", "RandomArm", "RandomArmFamily", "random_arm",
           "random_arm_urdf", "random_family"]

MAX_SEED = 10**6
"""Seeds of the registry's random arms: ``0 <= seed < MAX_SEED``."""

DEFAULT_FAMILY = RandomArmFamily()
"""The family the registry's ``random-SEED`` names draw from."""

_G = 9.81  # [m/s^2], Pinocchio's default gravity magnitude
_LOADED = 0.1  # worst gravity load over (distal weight x distal length) below this: unloaded
_MIN_SIGMA = 0.02  # smallest singular value at home over the reach, or the arm is redrawn
_CODE = {"revolute": "R", "continuous": "C", "prismatic": "P"}


@dataclass(frozen=True)
class RandomArm:
    """A random arm of the family, with its sized efforts and home.

    Attributes:
        seed: The seed it was drawn from.
        name: Registry name, ``random-SEED``.
        urdf: The URDF text (the same bytes for the same seed on every machine).
        kinds: Joint types from the base out (``revolute``, ``continuous``, ``prismatic``).
        straight: All offsets along the world z axis at q = 0 (stretched up).
        singular_at_zero: The tool's position Jacobian is singular at q = 0.
        home: The bent home posture in the tangent space [rad or m], one per joint.
        sigma_home: Smallest singular value of the tool's position Jacobian at home [m].
        sigma_zero: The same at q = 0 [m].
        reach: Sum of the offsets from the first joint to the tool [m].
        effort: Effort limits [N m or N].
        gravity_postures: Per joint, the posture (tangent space) where gravity loads it most.
        gravity_load: Per joint, the gravity torque or force there [N m or N], unsigned.
        gravity_sized: Per joint, whether its effort was sized from that load (see the module).
    """

    seed: int
    name: str
    urdf: str
    kinds: tuple[str, ...]
    straight: bool
    singular_at_zero: bool
    home: tuple[float, ...]
    sigma_home: float
    sigma_zero: float
    reach: float
    effort: tuple[float, ...]
    gravity_postures: tuple[tuple[float, ...], ...]
    gravity_load: tuple[float, ...]
    gravity_sized: tuple[bool, ...]

    @property
    def dof(self) -> int:
        """Number of joints."""
        return len(self.kinds)

    @property
    def code(self) -> str:
        """Joint types as letters, e.g. ``RCRPR`` (R revolute, C continuous, P prismatic)."""
        return "".join(_CODE[k] for k in self.kinds)

    @property
    def description(self) -> str:
        """One line for ``ocr robots``."""
        shape = "straight, singular at q = 0" if self.singular_at_zero else "bent at q = 0"
        return (f"random arm, seed {self.seed}: {self.dof} joints {self.code}, reach "
                f"{self.reach:.2f} m, {shape}")


def _config(model: pin.Model, v: np.ndarray) -> np.ndarray:
    return pin.integrate(model, pin.neutral(model), v)


def _bounds(arm: ArmGeometry, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Tangent-space box: the limits less ``margin`` of each range; continuous: +-pi."""
    lo, hi = [], []
    for j in arm.joints:
        a, b = ((-math.pi, math.pi) if j.lower is None or j.upper is None
                else (j.lower, j.upper))
        lo.append(a + margin * (b - a))
        hi.append(b - margin * (b - a))
    return np.array(lo), np.array(hi)


def _ascend(model: pin.Model, data: pin.Data, j: int, v: np.ndarray, sign: float,
            lo: np.ndarray, hi: np.ndarray, steps: int = 20) -> np.ndarray:
    """Projected gradient ascent on ``sign * g_j`` from ``v`` inside ``[lo, hi]``, through
    postures rounded to six digits."""
    value = sign * pin.computeGeneralizedGravity(model, data, _config(model, v))[j]
    step = 0.3
    for _ in range(steps):
        grad = sign * pin.computeGeneralizedGravityDerivatives(model, data, _config(model, v))[j]
        norm = float(np.linalg.norm(grad))
        if norm == 0.0:
            break
        while step > 1e-4:
            trial = np.array([rnd(x) for x in np.clip(v + step * grad / norm, lo, hi)])
            got = sign * pin.computeGeneralizedGravity(model, data, _config(model, trial))[j]
            if got > value + 1e-9 * abs(value):  # a clear gain: the same steps everywhere
                v, value, step = trial, got, 1.5 * step
                break
            step *= 0.5
        else:
            break
    return v


def _worst_gravity(model: pin.Model, arm: ArmGeometry, rng: np.random.Generator,
                   samples: int = 96, starts: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Per joint, the posture inside the limits where gravity loads it most, and the load:
    gradient ascent from the ``starts`` most loading of ``samples`` random postures."""
    data = model.createData()
    lo, hi = _bounds(arm, 0.0)
    start = rng.uniform(lo, hi, size=(samples, model.nv))
    start[0] = 0.0
    loads = np.array([pin.computeGeneralizedGravity(model, data, _config(model, v))
                      for v in start])
    postures, worst = [], []
    for j in range(model.nv):
        best_v, best = start[0], -1.0
        for i in np.argsort(-np.abs(loads[:, j]), kind="stable")[:starts]:
            sign = 1.0 if loads[i, j] >= 0 else -1.0
            v = np.array([rnd(x) for x in _ascend(model, data, j, start[i].copy(), sign, lo,
                                                  hi)])
            load = abs(pin.computeGeneralizedGravity(model, data, _config(model, v))[j])
            if load > best:
                best_v, best = v, load
        postures.append(best_v)
        worst.append(best)
    return np.array(postures), np.array(worst)


def _gravity_scale(model: pin.Model, arm: ArmGeometry) -> np.ndarray:
    """Per joint: distal weight [N], times the distal length [m] for a revolute joint."""
    offsets = [float(np.linalg.norm(j.xyz)) for j in arm.joints[1:]]
    offsets.append(float(np.linalg.norm(arm.tool_xyz)))
    masses = [model.inertias[k].mass for k in range(1, model.njoints)]
    scale = []
    for j, joint in enumerate(arm.joints):
        weight = _G * sum(masses[j:])
        scale.append(weight if joint.kind == "prismatic" else weight * sum(offsets[j:]))
    return np.array(scale)


def _efforts(model: pin.Model, arm: ArmGeometry, postures: np.ndarray, worst: np.ndarray,
             rng: np.random.Generator, family: RandomArmFamily) -> tuple[np.ndarray, np.ndarray]:
    n = model.nv
    ratio = rng.uniform(*family.effort_ratio, size=n)
    share_next, share_prev = rng.uniform(0.6, 1.0, size=n), rng.uniform(0.3, 0.6, size=n)
    loaded = worst >= _LOADED * _gravity_scale(model, arm)
    effort = np.where(loaded, worst / ratio, 0.0)
    data = model.createData()
    inertia = np.max([np.diag(pin.crba(model, data, _config(model, v))) for v in postures],
                     axis=0)  # the largest M_jj, over the stretched postures
    for j in np.flatnonzero(~loaded):
        after = [k for k in range(j + 1, n) if loaded[k]]
        before = [k for k in range(j) if loaded[k]]
        if after:
            effort[j] = share_next[j] * effort[after[0]]
        elif before:
            effort[j] = share_prev[j] * effort[before[-1]]
        effort[j] = max(effort[j], worst[j] / family.effort_ratio[1],
                        family.min_acceleration * inertia[j])
    # Four digits: a last-bit difference in Pinocchio's sums cannot change the text.
    return np.array([rnd(e, 4) for e in effort]), loaded


def _sigma(model: pin.Model, data: pin.Data, tool: int, q: np.ndarray) -> tuple[float, float]:
    """(smallest singular value of the tool's position Jacobian [m], tool height [m])."""
    jac = pin.computeFrameJacobian(model, data, q, tool, pin.LOCAL_WORLD_ALIGNED)[:3]
    pin.updateFramePlacement(model, data, tool)
    return float(np.linalg.svd(jac, compute_uv=False)[-1]), float(data.oMf[tool].translation[2])


def _home(model: pin.Model, arm: ArmGeometry, rng: np.random.Generator,
          family: RandomArmFamily) -> tuple[np.ndarray, float]:
    data, tool = model.createData(), model.getFrameId("tool")
    lo, hi = _bounds(arm, family.home_margin)
    candidates = rng.uniform(lo, hi, size=(family.home_candidates, model.nv))
    scored = [_sigma(model, data, tool, _config(model, v)) for v in candidates]
    above = [s[1] > 0.05 for s in scored]
    best = max(range(len(scored)), key=lambda i: (above[i], scored[i][0]))
    home = np.array([rnd(x) for x in candidates[best]])
    return home, _sigma(model, data, tool, _config(model, home))[0]


@lru_cache(maxsize=1024)
def _cached(seed: int, family: RandomArmFamily) -> RandomArm:
    rng = np.random.default_rng(seed)
    name = f"random-{seed}"
    n, straight = draw_shape(rng, family)
    for _ in range(100):
        arm = draw_geometry(rng, family, n, straight)
        model = pin.buildModelFromXML(geometry_urdf(arm, [1.0] * n, name, visuals=False))
        postures, worst = _worst_gravity(model, arm, rng)
        effort, loaded = _efforts(model, arm, postures, worst, rng, family)
        home, sigma_home = _home(model, arm, rng, family)
        if sigma_home >= _MIN_SIGMA * arm.reach:
            break
    else:
        raise RobotError(f"{name}: no well-conditioned arm in 100 draws; change the family")
    comment = (f"Random arm {name} (ocr.robots.random_arm, seed {seed}): {n} joints, "
               f"{'straight' if arm.straight else 'bent'} at q = 0. Generated, do not edit.")
    sigma_zero = _sigma(model, model.createData(), model.getFrameId("tool"),
                        pin.neutral(model))[0]
    return RandomArm(
        seed=seed, name=name, urdf=geometry_urdf(arm, effort.tolist(), name, comment),
        kinds=tuple(j.kind for j in arm.joints), straight=arm.straight,
        singular_at_zero=sigma_zero < 1e-9 * max(arm.reach, 1.0), home=tuple(home.tolist()),
        sigma_home=sigma_home, sigma_zero=sigma_zero, reach=arm.reach,
        effort=tuple(effort.tolist()),
        gravity_postures=tuple(tuple(p.tolist()) for p in postures),
        gravity_load=tuple(worst.tolist()), gravity_sized=tuple(bool(b) for b in loaded))


def _check_seed(seed: int) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) \
            or not 0 <= seed < MAX_SEED:
        raise RobotError(f"random arm seed {seed!r}: give an integer 0 <= seed < {MAX_SEED}")
    return int(seed)


def random_arm(seed: int, family: RandomArmFamily | None = None) -> RandomArm:
    """The random arm of a seed: geometry, URDF text, efforts, home (cached per seed).

    Args:
        seed: Integer ``0 <= seed < MAX_SEED``.
        family: Distributions to draw from; default :data:`DEFAULT_FAMILY`, the registry's.

    Raises:
        RobotError: the seed is out of range or not an integer.
    """
    return _cached(_check_seed(seed), DEFAULT_FAMILY if family is None else family)


def random_arm_urdf(seed: int, family: RandomArmFamily | None = None) -> str:
    """The URDF text of ``random-SEED`` (e.g. to write it to a file)."""
    return random_arm(seed, family).urdf


def random_family(count: int = 100, start: int = 0, *, zero: bool = False) -> list[str]:
    """Registry names of a slice of the family, e.g. for a study's ``robot.name`` axis.

    Args:
        count: Number of arms.
        start: First seed.
        zero: Name the ``-zero`` variants (home q = 0) instead.

    Returns:
        ``["random-START", ..., "random-(START+COUNT-1)"]`` (with ``-zero`` if asked).

    Raises:
        RobotError: the slice leaves ``0 <= seed < MAX_SEED``.
    """
    if count < 0 or start < 0 or start + count > MAX_SEED:
        raise RobotError(f"random arms {start}..{start + count - 1}: seeds are 0 to "
                         f"{MAX_SEED - 1}")
    suffix = "-zero" if zero else ""
    return [f"random-{s}{suffix}" for s in range(start, start + count)]
