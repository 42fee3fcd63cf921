"""The route a posture-holding controller takes along a path: the redundancy resolution an
offline check follows to predict it.

A bounded IK that follows a path can resolve a redundant arm's self-motion any way it likes;
the fit of a default path (:func:`~ocr.experiments.presets.fit_path`) showed only that *some*
route keeps the joints clear of their limits, and the controllers took another. ocr's optimal
controllers hold a rest posture in the null space, with a barrier in a band of each joint's
range (:mod:`ocr.control.nullspace`): at the slow rates a path is followed, the arm stays near
the minimiser of their potential

    φ(q) = ½ Σ_i w_i (q_rest ⊖ q)_i² + Σ_i ratio · w_i · b(s_i),   subject to x(q) = x_d,

where w_i is the posture stiffness K_n,i relative to the largest, b the barrier's potential
(its negative gradient is ``(δ²/s − δ)`` in the band δ = ``band`` · range, s the margin to the
nearer limit; held for s < δ/100) and ``ratio`` the barrier's stiffness over the posture's at
the band's edge. That stationary point does not depend on the projector's metric (P u = 0 iff
u = Jᵀλ for any W), so a kinematic IK whose null-space step is −∇φ follows the same route.
:func:`posture_step` is that step; the controllers themselves use no IK.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ocr.control.constants import LIMIT_BAND, LIMIT_RATIO
from ocr.robots.model import RobotModel

__all__ = ["ROUTE_MARGIN", "Route", "conditioning", "posture_step", "route_shortfall"]

ROUTE_MARGIN = 0.25 * LIMIT_BAND
"""Share of each joint's range the predicted route of a fitted default path keeps from either
limit (a quarter of the barrier's band, where its stiffness is 16 times its value at the band's
edge), or the start's share when the start is closer. Set on the family's development seeds
(0-99, their straight variants and the bundled arms): the routes of the paths on which pid+g+oc
lost came to 0-1.4 % of a range, those of paths it tracked to 0.02-0.2 mm to 1.9-2.9 %; half
the band (5 %) also moved random-93's circle, which it then lost (docs/comparison.md)."""


class Route(NamedTuple):
    """A posture-holding controller's redundancy resolution.

    Attributes:
        rest: Rest posture, of shape (nq,).
        weights: Posture stiffness of each joint relative to the largest, of shape (nv,), in
            [0, 1] (ocr's default K_n, :func:`~ocr.control.defaults.default_nullspace_gains`).
        band: Share of each joint's range where the barrier acts.
        ratio: Barrier stiffness over the posture stiffness at the band's edge.
    """

    rest: np.ndarray
    weights: np.ndarray
    band: float = LIMIT_BAND
    ratio: float = LIMIT_RATIO


def posture_step(model: pin.Model, route: Route, q: np.ndarray, iq: np.ndarray, iv: np.ndarray,
                 lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """−∇φ at q (the module's φ), of shape (nv,): the posture pull plus the barrier push.

    Args:
        model: The arm's model.
        route: The redundancy resolution.
        q: Configuration, of shape (nq,).
        iq, iv: Bounded joints' indices in q and in v, of shape (nb,).
        lo, hi: Their limits [rad or m], of shape (nb,).
    """
    step = route.weights * pin.difference(model, q, route.rest)
    if iq.size:
        qi, band = q[iq], route.band * (hi - lo)
        for s, sign in ((qi - lo, 1.0), (hi - qi, -1.0)):
            held = np.maximum(s, 0.01 * band)
            push = route.ratio * route.weights[iv] * (band**2 / held - band)
            step[iv] += np.where(s < band, sign * push, 0.0)
    return step


def route_shortfall(q: np.ndarray, q0: np.ndarray, iq: np.ndarray, lo: np.ndarray,
                    hi: np.ndarray, names: list[str], margin: float = ROUTE_MARGIN
                    ) -> tuple[str, float] | None:
    """The joint whose predicted route comes closer to a limit than ``margin`` of its range (or
    than its start, if that is closer), with its smallest share; None when every joint keeps
    clear.

    Args:
        q: The route, of shape (K, nq).
        q0: The start posture, of shape (nq,).
        iq: Bounded joints' indices in q, of shape (nb,).
        lo, hi: Their limits, of shape (nb,).
        names: Their names, nb of them.
        margin: Share of the range to keep.
    """
    if not iq.size:
        return None
    span = hi - lo
    share = np.minimum(q[:, iq] - lo, hi - q[:, iq]) / span  # (K, nb)
    start = np.minimum(q0[iq] - lo, hi - q0[iq]) / span
    need = np.minimum(margin, 0.9 * np.maximum(start, 0.0))
    worst = share.min(axis=0)
    short = worst < need
    if not short.any():
        return None
    j = int(np.argmax(np.where(short, need - worst, -np.inf)))
    return names[j], float(worst[j])


def conditioning(robot: RobotModel, data: pin.Data, q: np.ndarray, reach: float) -> float:
    """σ_min of the task-position Jacobian at q (nq,) [m/rad] over the arm's reach [m]: the
    singularity measure of :mod:`ocr.sim.posture`, per rad."""
    jac = pin.computeFrameJacobian(robot.model, data, q, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
    jac = np.reshape(jac, (6, robot.nv))[:3][robot.axis_index]
    return float(np.linalg.svd(jac, compute_uv=False)[-1]) / reach
