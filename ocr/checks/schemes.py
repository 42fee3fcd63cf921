"""The cheaper sensitivity schemes (:mod:`ocr.control.schemes`) against their own definitions,
and what they approximate.

- ``"heun"`` and ``"euler"`` are the derivatives of the Heun / Euler step map of the state: one
  period of the scheme from a random state, S and D equals the central difference of that map
  (q perturbed on the manifold with ``pinocchio.integrate``, v and τ directly).
- ``"rk4-frozen"`` is the flow of the variational equation with A_q, A_v and M⁻¹ held at the
  sample: one period equals the exponential of that block system (a Taylor series summed to
  convergence), with the coefficients from central differences of ABA.
- ``"rk4"`` is the derivative of the RK4 step map (the closed-loop check of
  :func:`~ocr.checks.closed_loop.verify_closed_loop` is exact for it). A cheaper scheme
  approximates it: its closed-loop sensitivities against the finite differences of the simulated
  loop (the RK4 plant) are reported as approximation rows, with a looser tolerance.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ocr.checks.kinematics import Check
from ocr.control.schemes import LOW_ORDER, euler_state_step, heun_state_step
from ocr.control.sensitivity import SensitivityPropagator
from ocr.robots.model import RobotModel

__all__ = ["APPROXIMATION_TOLERANCE", "frozen_flow", "step_map_sensitivity", "verify_scheme"]

APPROXIMATION_TOLERANCE = 1e-2
"""Relative difference of a cheaper scheme's closed-loop sensitivities to the finite
differences of the RK4 loop that ``ocr verify`` accepts (measured: at most 3.3e-4 for heun and
rk4-frozen, 3.6e-3 for euler, on seven arms; docs/performance.md)."""

_STATE_STEPS = {"heun": heun_state_step, "euler": euler_state_step}


def step_map_sensitivity(model: pin.Model, scheme: str, q: np.ndarray, v: np.ndarray,
                         tau: np.ndarray, s_q: np.ndarray, s_v: np.ndarray, d: np.ndarray,
                         dt: float, substeps: int = 1, h: float = 1e-6
                         ) -> tuple[np.ndarray, np.ndarray]:
    """(S_q, S_v) after one period by central differences of the scheme's state step map
    (``"heun"`` or ``"euler"``): ∂(q₁, v₁)/∂(q, v, τ) applied to (S_q, S_v, D), each (n, c)."""
    step, data, n = _STATE_STEPS[scheme], model.createData(), model.nv
    q_ref, _ = step(model, data, q, v, tau, dt, substeps)
    phi = np.zeros((2 * n, 3 * n))
    for k in range(3 * n):
        delta = np.zeros(n)
        delta[k % n] = h
        out = []
        for sign in (1.0, -1.0):
            args = [q, v, tau]
            if k < n:
                args[0] = pin.integrate(model, q, sign * delta)
            else:
                j = 1 if k < 2 * n else 2
                args[j] = args[j] + sign * delta
            q1, v1 = step(model, data, args[0], args[1], args[2], dt, substeps)
            out.append(np.concatenate([pin.difference(model, q_ref, q1), v1]))
        phi[:, k] = (out[0] - out[1]) / (2 * h)
    s = phi[:, :n] @ s_q + phi[:, n:2 * n] @ s_v + phi[:, 2 * n:] @ d
    return s[:n], s[n:]


def frozen_flow(model: pin.Model, q: np.ndarray, v: np.ndarray, tau: np.ndarray,
                s_q: np.ndarray, s_v: np.ndarray, d: np.ndarray, dt: float, h: float = 1e-6
                ) -> tuple[np.ndarray, np.ndarray]:
    """(S_q, S_v) after ``dt`` along the variational equation frozen at (q, v, τ): the
    exponential of ``[[0, I, 0], [A_q, A_v, M⁻¹], [0, 0, 0]] dt`` applied to (S_q, S_v, D), with
    A_q, A_v, M⁻¹ the central differences of ABA (step ``h``)."""
    data, n = model.createData(), model.nv
    block = np.zeros((3 * n, 3 * n))
    block[:n, n:2 * n] = np.eye(n)
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        block[n:2 * n, k] = (pin.aba(model, data, pin.integrate(model, q, e), v, tau)
                             - pin.aba(model, data, pin.integrate(model, q, -e), v, tau)) / (2 * h)
        block[n:2 * n, n + k] = (pin.aba(model, data, q, v + e, tau)
                                 - pin.aba(model, data, q, v - e, tau)) / (2 * h)
        block[n:2 * n, 2 * n + k] = (pin.aba(model, data, q, v, tau + e)
                                     - pin.aba(model, data, q, v, tau - e)) / (2 * h)
    y = np.vstack([s_q, s_v, d])
    term, total = y.copy(), y.copy()
    for k in range(1, 60):  # the Taylor series of exp(block dt) y, to convergence
        term = block @ term * (dt / k)
        total += term
        if np.max(np.abs(term)) <= 1e-18 * np.max(np.abs(total)):
            break
    return total[:n], total[n:2 * n]


def _random_period(robot: RobotModel, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    n = robot.nv
    q = robot.integrate(robot.q_home, 0.4 * rng.standard_normal(n))
    v = rng.standard_normal(n)
    tau = 0.3 * pin.rnea(robot.model, robot.model.createData(), q, v, np.zeros(n))
    s_q, s_v = 1e-3 * rng.standard_normal((n, n)), 1e-2 * rng.standard_normal((n, n))
    return q, v, tau, s_q, s_v, np.eye(n) + 0.2 * rng.standard_normal((n, n))


def verify_scheme(robot: RobotModel, scheme: str, samples: int = 5, seed: int = 0,
                  dt: float = 1e-3, tolerance: float = 1e-6, q0: np.ndarray | None = None,
                  closed_loop: bool = True) -> list[Check]:
    """``ocr verify`` rows of a cheaper scheme: one period against its definition at
    ``samples`` random states (relative ``tolerance``), and its closed-loop sensitivities
    against the finite differences of the RK4 loop (Gauss-Newton with gravity and the null
    space, as the closed-loop check; :data:`APPROXIMATION_TOLERANCE`).

    Args:
        robot: The arm.
        scheme: One of :data:`ocr.control.schemes.LOW_ORDER`.
        samples, seed: Random states of the one-period check.
        dt: Period [s].
        tolerance: Of the one-period check, relative.
        q0: Start of the closed-loop run, of shape (nq,); default home.
        closed_loop: Also the approximation rows (the slow part).
    """
    from ocr.checks.closed_loop import compare_sensitivities
    from ocr.control.defaults import default_nullspace_gains

    if scheme not in LOW_ORDER:
        raise ValueError(f"{scheme!r} is not a cheaper scheme ({', '.join(LOW_ORDER)})")
    rng = np.random.default_rng(seed)
    prop = SensitivityPropagator(robot.model, scheme)
    worst = np.zeros(2)
    for _ in range(samples):
        q, v, tau, s_q, s_v, d = _random_period(robot, rng)
        mine = prop.step(q, v, tau, s_q, s_v, d, dt)
        ref = (frozen_flow(robot.model, q, v, tau, s_q, s_v, d, dt) if scheme == "rk4-frozen"
               else step_map_sensitivity(robot.model, scheme, q, v, tau, s_q, s_v, d, dt))
        scale = max(float(np.max(np.abs(np.vstack(ref)))), 1e-300)
        err = max(float(np.max(np.abs(a - b))) for a, b in zip(mine, ref, strict=True))
        worst = np.maximum(worst, (err, err / scale))
    what = ("the exact flow of the frozen equation" if scheme == "rk4-frozen"
            else f"d({scheme} step map)")
    rows = [Check(f"scheme {scheme}: one period = {what}", float(worst[0]), float(worst[1]),
                  tolerance)]
    if closed_loop:
        q0 = robot.q_home if q0 is None else q0
        cmp = compare_sensitivities(robot, q0=q0, scheme=scheme, update="gauss-newton",
                                    gravity_feedforward=True,
                                    nullspace=default_nullspace_gains(robot, q=q0))
        for label, got, fd in (("S_q", cmp.s_q, cmp.fd_s_q), ("S_v", cmp.s_v, cmp.fd_s_v),
                               ("gradient", cmp.gradient, cmp.fd_gradient)):
            err = float(np.max(np.abs(got - fd)))
            rel = err / max(float(np.max(np.abs(fd))), 1e-12)
            rows.append(Check(f"scheme {scheme} approximates the RK4 loop: {label}", err, rel,
                              APPROXIMATION_TOLERANCE))
    return rows
