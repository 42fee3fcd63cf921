"""Controller gains, validated at construction.

Gains are stored as vectors: per task axis (m,) for the Cartesian ones, per joint (n,) for the
optimiser's step γ. The Cartesian PID's K_p, K_d, K_i may also be full (m, m) matrices (a PD
shaped by the task inertia, :func:`ocr.control.defaults.default_pid_gains`); :func:`gain_times`
and :func:`gain_rows` apply either form.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from ocr.exceptions import GainError

__all__ = ["GAMMA_UNITS", "OptimalGains", "PIDGains", "as_gain", "as_matrix", "as_vector",
           "gain_rows", "gain_times"]

GAMMA_UNITS = ("flow", "per-sample")


def as_vector(value: ArrayLike, size: int, name: str, *, sign: str | None = None
              ) -> np.ndarray:
    """A scalar or a sequence as a float vector of ``size`` entries.

    Args:
        value: Scalar (broadcast) or sequence of ``size`` numbers.
        size: Expected length.
        name: Gain name, for messages.
        sign: ``"positive"``, ``"nonnegative"`` or None.

    Raises:
        GainError: wrong size, non-finite entries, or the wrong sign.
    """
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise GainError(f"gain {name} = {value!r} is not a number or a list of numbers") from None
    if arr.size == 1:
        arr = np.full(size, arr[0])
    if arr.shape != (size,):
        raise GainError(f"gain {name} has {arr.size} entries but needs 1 or {size}")
    if not np.all(np.isfinite(arr)):
        raise GainError(f"gain {name} has a non-finite entry: {arr.tolist()}")
    if sign == "positive" and np.any(arr <= 0):
        raise GainError(f"gain {name} must be positive, got {arr.tolist()}")
    if sign == "nonnegative" and np.any(arr < 0):
        raise GainError(f"gain {name} must be >= 0 (a negative value ascends the cost), "
                        f"got {arr.tolist()}")
    return arr


SYMMETRY_TOLERANCE = 1e-9
"""Largest |K − Kᵀ| of a gain matrix, relative to its largest entry."""


def as_gain(value: ArrayLike, size: int, name: str, *, sign: str | None = None) -> np.ndarray:
    """A per-axis gain: :func:`as_vector`'s scalar or sequence, or a full matrix.

    A matrix (a list of ``size`` rows of ``size`` numbers) is kept as one; with ``sign`` it must
    be symmetric and positive definite (``"positive"``) or semi-definite (``"nonnegative"``),
    the matrix form of a positive diagonal.

    Raises:
        GainError: a wrong shape, a non-finite entry, an asymmetric or indefinite matrix.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise GainError(f"gain {name} = {value!r} is not a number, a list of numbers or a "
                        f"matrix (a list of rows)") from None
    if arr.ndim < 2:
        return as_vector(arr, size, name, sign=sign)
    if arr.shape != (size, size):
        raise GainError(f"gain {name} is a {'x'.join(map(str, arr.shape))} matrix but needs "
                        f"{size}x{size} (or 1 or {size} numbers)")
    if not np.all(np.isfinite(arr)):
        raise GainError(f"gain {name} has a non-finite entry: {arr.tolist()}")
    if sign is not None:
        scale = max(float(np.max(np.abs(arr))), 1e-300)
        if np.max(np.abs(arr - arr.T)) > SYMMETRY_TOLERANCE * scale:
            raise GainError(f"gain {name} must be a symmetric matrix (K = Kᵀ), got "
                            f"{arr.tolist()}")
        arr = 0.5 * (arr + arr.T)
        low = float(np.linalg.eigvalsh(arr)[0])
        if sign == "positive" and not low > 0:
            raise GainError(f"gain {name} must be positive definite, but has the eigenvalue "
                            f"{low:.3g}")
        if sign == "nonnegative" and low < -SYMMETRY_TOLERANCE * scale:
            raise GainError(f"gain {name} must be positive semi-definite, but has the "
                            f"eigenvalue {low:.3g}")
    return arr


def as_matrix(gain: ArrayLike, size: int) -> np.ndarray:
    """A per-axis gain (a scalar, ``size`` numbers or a matrix) as a (size, size) matrix: a
    scalar or a vector as its diagonal."""
    arr = np.asarray(gain, dtype=float)
    if arr.ndim == 2:
        return arr
    return np.diag(np.broadcast_to(arr.reshape(-1), (size,)))


def gain_times(gain: np.ndarray, x: np.ndarray) -> np.ndarray:
    """K x for a gain of either form, of shape (m,): ``gain * x`` or ``gain @ x``."""
    return gain * x if gain.ndim == 1 else gain.dot(x)


def gain_rows(gain: np.ndarray, a: np.ndarray) -> np.ndarray:
    """K A for a gain of either form and A of shape (m, k): rows scaled, or a product."""
    return gain[:, None] * a if gain.ndim == 1 else gain.dot(a)


@dataclass(frozen=True)
class PIDGains:
    """Cartesian PID gains, (6): diagonal (the paper's) or full matrices.

    Attributes:
        kp: Proportional gain [N/m], of shape (m,), positive, or (m, m), symmetric positive
            definite.
        kd: Derivative gain [N s/m], of shape (m,), non-negative, or (m, m), symmetric
            positive semi-definite.
        ki: Integral gain [N/(m s)], of shape (m,) or (m, m); any sign (the paper's Table 3
            is negative).
        integral_limit: Anti-windup clamp on each integral state ``|z_i| <= limit`` [m s],
            of shape (m,), or None (off, as in the paper).
    """

    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray
    integral_limit: np.ndarray | None = None

    @classmethod
    def create(cls, m: int, kp: ArrayLike, kd: ArrayLike, ki: ArrayLike = 0.0,
               integral_limit: ArrayLike | None = None) -> PIDGains:
        """Validated gains for an m-axis task (scalars broadcast to every axis; lists of m rows
        are matrices)."""
        limit = None
        if integral_limit is not None:
            limit = as_vector(integral_limit, m, "integral_limit", sign="positive")
        return cls(as_gain(kp, m, "kp", sign="positive"),
                   as_gain(kd, m, "kd", sign="nonnegative"), as_gain(ki, m, "ki"), limit)

    @cached_property
    def full(self) -> bool:
        """Whether any of K_p, K_d, K_i is a full matrix (computed once: every period asks)."""
        return any(k.ndim == 2 for k in (self.kp, self.kd, self.ki))

    @property
    def m(self) -> int:
        """Number of task axes."""
        return self.kp.shape[0]


@dataclass(frozen=True)
class OptimalGains:
    """Gains of the on-line optimal part, (9)-(11).

    Attributes:
        k_o: Cost weight K_o per task axis, of shape (m,), non-negative. The paper calls K_o a
            scalar in (9) but lists one value per row in Table 4; a scalar broadcasts.
        alpha: Weight α of the position error in ``w = α e + ė`` [1/s], of shape (m,).
        gamma: Gradient step γ per joint, of shape (n,), non-negative; its unit depends on
            ``gamma_units``.
        gamma_units: ``"flow"``: τ̇_o = -γ ∂I/∂τ_o with γ in 1/s (per unit cost), integrated
            over each sample period (τ_o += T_s γ g); ``"per-sample"``: τ_o += γ g each sample,
            an effective flow gain of γ/T_s.
    """

    k_o: np.ndarray
    alpha: np.ndarray
    gamma: np.ndarray
    gamma_units: str = "flow"

    @classmethod
    def create(cls, m: int, n: int, k_o: ArrayLike, alpha: ArrayLike, gamma: ArrayLike,
               gamma_units: str = "flow") -> OptimalGains:
        """Validated gains for an m-axis task on an n-joint arm."""
        if gamma_units not in GAMMA_UNITS:
            raise GainError(f"gamma_units {gamma_units!r} is not one of {', '.join(GAMMA_UNITS)}")
        return cls(as_vector(k_o, m, "k_o", sign="nonnegative"),
                   as_vector(alpha, m, "alpha", sign="nonnegative"),
                   as_vector(gamma, n, "gamma", sign="nonnegative"), gamma_units)

    def step_scale(self, sample_time: float) -> np.ndarray:
        """Per-sample multiplier of the descent direction, of shape (n,)."""
        return self.gamma * sample_time if self.gamma_units == "flow" else self.gamma
