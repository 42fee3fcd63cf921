"""Plant-model mismatch: a seeded, reproducible perturbation of a model's inertial parameters.

The controller keeps the nominal model while the simulated plant gets a perturbed copy. For each
body (Pinocchio merges the links fixed to one joint into one body), with fractions f in [0, 1):

- mass ``m' = m (1 + u_m)``;
- rotational inertia about the centre of mass ``I' = I (1 + u_I)``: a positive scaling, so a
  positive definite inertia that satisfies the triangle inequality still does;
- centre of mass ``c' = c + s |c| d``: a random unit direction d, displaced by at most the
  fraction ``f_com`` of its distance to the joint.

``u`` is uniform in ``[-f, f]`` (``distribution="uniform"``) or Gaussian of standard deviation
f/2 clipped to ``[-f, f]`` (``"normal"``); ``s`` likewise in ``[0, f_com]``. The draws per body
do not depend on the fractions, so a seed picks the same direction of error at every size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ocr.exceptions import ConfigError

__all__ = ["DISTRIBUTIONS", "Mismatch", "perturb_model", "scale_masses"]

DISTRIBUTIONS = ("uniform", "normal")
"""Distributions of the relative errors."""


def _fraction(value: float, name: str) -> float:
    try:
        frac = float(value)
    except (TypeError, ValueError):
        frac = float("nan")
    if not 0.0 <= frac < 1.0:
        raise ConfigError(f"{name} mismatch {value!r} must be a fraction in [0, 1), "
                          "e.g. 0.1 for ±10 %")
    return frac


def _check(mass: float, inertia: float, com: float, seed: int, distribution: str
           ) -> tuple[float, float, float]:
    fractions = (_fraction(mass, "mass"), _fraction(inertia, "inertia"), _fraction(com, "com"))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"mismatch seed {seed!r} must be an integer >= 0")
    if distribution not in DISTRIBUTIONS:
        raise ConfigError(f"mismatch distribution {distribution!r} is unknown; "
                          f"choose {' or '.join(DISTRIBUTIONS)}")
    return fractions


def perturb_model(model: pin.Model, *, mass: float = 0.0, inertia: float = 0.0,
                  com: float = 0.0, seed: int = 0, distribution: str = "uniform") -> pin.Model:
    """A copy of ``model`` with perturbed body masses, inertias and centres of mass.

    Args:
        model: Nominal model (left untouched).
        mass: Relative mass error bound f_m in [0, 1).
        inertia: Relative error bound f_I of the rotational inertia about the com, in [0, 1).
        com: Com displacement bound, relative to the com's distance to the joint, in [0, 1).
        seed: Seed of the draws (the same seed gives the same model).
        distribution: ``"uniform"`` or ``"normal"`` (see the module docstring).

    Returns:
        The perturbed copy (``pin.Model(model)``); all zero fractions give identical dynamics.

    Raises:
        ConfigError: a fraction outside [0, 1), a bad seed or an unknown distribution.
    """
    f_mass, f_inertia, f_com = _check(mass, inertia, com, seed, distribution)
    rng = np.random.default_rng(int(seed))
    uniform = distribution == "uniform"
    out = pin.Model(model)
    for j in range(1, model.njoints):
        body = model.inertias[j]
        raw = rng.uniform(-1.0, 1.0, 2) if uniform else 0.5 * rng.standard_normal(2)
        direction = rng.standard_normal(3)
        radial = rng.uniform() if uniform else 0.5 * abs(rng.standard_normal())
        u_mass, u_inertia = np.clip(raw, -1.0, 1.0) * (f_mass, f_inertia)
        lever = np.array(body.lever, dtype=float)
        shift = min(radial, 1.0) * f_com * np.linalg.norm(lever)
        lever = lever + shift * direction / max(np.linalg.norm(direction), 1e-12)
        out.inertias[j] = pin.Inertia(body.mass * (1.0 + u_mass), lever,
                                      np.array(body.inertia) * (1.0 + u_inertia))
    return out


def scale_masses(model: pin.Model, factor: float, *, inertia: bool = True) -> pin.Model:
    """A copy of ``model`` with every body mass multiplied by ``factor``.

    Args:
        model: Nominal model (left untouched).
        factor: Scale, > 0.
        inertia: Scale the rotational inertias too (uniformly denser bodies), so that M(q),
            the Coriolis terms and g(q) all scale by ``factor``; if False only the masses do.

    Raises:
        ConfigError: the factor is not a positive number.
    """
    try:
        scale = float(factor)
    except (TypeError, ValueError):
        scale = float("nan")
    if not (np.isfinite(scale) and scale > 0):
        raise ConfigError(f"mass scale {factor!r} must be a positive number, e.g. 1.2")
    out = pin.Model(model)
    for j in range(1, model.njoints):
        body = model.inertias[j]
        rot = np.array(body.inertia) * (scale if inertia else 1.0)
        out.inertias[j] = pin.Inertia(body.mass * scale, np.array(body.lever), rot)
    return out


@dataclass(frozen=True)
class Mismatch:
    """A plant-model mismatch, validated at construction.

    Attributes:
        mass: Relative mass error bound in [0, 1).
        inertia: Relative rotational-inertia error bound in [0, 1).
        com: Relative com displacement bound in [0, 1).
        seed: Seed of the draws.
        distribution: ``"uniform"`` or ``"normal"``.
    """

    mass: float = 0.0
    inertia: float = 0.0
    com: float = 0.0
    seed: int = 0
    distribution: str = "uniform"

    def __post_init__(self) -> None:
        _check(self.mass, self.inertia, self.com, self.seed, self.distribution)

    @property
    def active(self) -> bool:
        """Whether any fraction is non-zero."""
        return bool(self.mass or self.inertia or self.com)

    def apply(self, model: pin.Model) -> pin.Model:
        """The perturbed copy of ``model`` (see :func:`perturb_model`)."""
        return perturb_model(model, mass=self.mass, inertia=self.inertia, com=self.com,
                             seed=self.seed, distribution=self.distribution)
