"""Classical RK4 for second-order systems on the configuration manifold: the one integrator.

Both the plant (q, v) and the controller's sensitivity propagation (q, S_q, v, S_v) are
second-order systems ``ẍ = f(x, ẋ)`` with the torque held over the step; :class:`RK4` integrates
any of them from a rates callback and the sizes of its blocks.

Layout: each of the four stages is one preallocated vector ``[x | ẋ | ẍ]`` of three blocks of
``s`` entries (``s = nv + extra``): the configuration (as ``q`` itself when ``nq == nv``, or as
its tangent offset from the step's start when the model has continuous joints) with the extra
position-like entries, then the velocities, then the accelerations. Its first two blocks are the
stage value y and its last two the stage derivative k, both contiguous, so every RK4 update is
one operation on the whole stage, with the arithmetic, in the order, of the textbook formulas.
The configuration of a stage is ``q_0 ⊕ δ`` (``pinocchio.integrate``) on a Lie group, which
handles continuous joints (nq ≠ nv); for the 1-dof joints ocr supports the tangent space is flat
and ``q̇ = v`` holds in tangent coordinates.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

__all__ = ["RK4", "Rates", "rk4_step"]

Rates = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]
"""``rates(q, v, x_extra, v_extra, a_out, extra_out)``: write the stage's accelerations ``q̈``
(n,) into ``a_out`` and those of the extra block into ``extra_out``; every array is a view."""


class RK4:
    """Preallocated RK4 stages for a second-order system on a Pinocchio model's configuration.

    Load a state with :meth:`load`, advance it with :meth:`step`, read it back from
    :attr:`q`, :attr:`v`, :attr:`x_extra` and :attr:`v_extra`.

    Args:
        model: The model whose configuration space the first block lives on.
        extra: Size of the extra position-like block (e.g. n² for S_q), default 0.
    """

    def __init__(self, model: pin.Model, extra: int = 0) -> None:
        n, e = model.nv, int(extra)
        s = n + e
        self.model, self.n, self.extra = model, n, e
        self.flat = model.nq == model.nv
        buffer = np.zeros((4, 3 * s))
        self._buffer = buffer
        self._y = [b[:2 * s] for b in buffer]
        self._k = [b[s:] for b in buffer]
        self._x = [b[:n] for b in buffer]  # q itself (flat) or the tangent offset δ
        self._xe = [b[n:s] for b in buffer]
        self._v = [b[s:s + n] for b in buffer]
        self._ve = [b[s + n:2 * s] for b in buffer]
        self._a = [b[2 * s:2 * s + n] for b in buffer]
        self._ae = [b[2 * s + n:] for b in buffer]
        self._q0 = np.zeros(model.nq)  # start of the substep (Lie-group case)
        self._t1, self._t2 = np.zeros(2 * s), np.zeros(2 * s)
        self._two = np.array(2.0)
        self._key: tuple[float, int] | None = None
        self._scales: tuple[np.ndarray, ...] = ()

    def __getstate__(self) -> dict:
        # The stages are views of one buffer: pickle the buffer, rebuild the views (pickled
        # views would come back as copies, and the stages would no longer share memory).
        return {"model": self.model, "extra": self.extra, "buffer": self._buffer,
                "q0": self._q0}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["model"], state["extra"])  # type: ignore[misc]
        self._buffer[...] = state["buffer"]
        self._q0[...] = state["q0"]

    def load(self, q: np.ndarray, v: np.ndarray, x_extra: np.ndarray | None = None,
             v_extra: np.ndarray | None = None) -> None:
        """Set the state: configuration (nq,), velocity (nv,), and the extra blocks (any shape
        with ``extra`` entries)."""
        if self.flat:
            self._x[0][:] = q
        else:
            self._q0[:] = q
        self._v[0][:] = v
        if self.extra:
            assert x_extra is not None and v_extra is not None, "the extra blocks are needed"
            self._xe[0][:] = np.reshape(x_extra, -1)
            self._ve[0][:] = np.reshape(v_extra, -1)

    @property
    def q(self) -> np.ndarray:
        """Configuration of the loaded or advanced state, of shape (nq,) (a copy)."""
        return self._x[0].copy() if self.flat else self._q0.copy()

    @property
    def v(self) -> np.ndarray:
        """Velocity, of shape (nv,) (a copy)."""
        return self._v[0].copy()

    @property
    def x_extra(self) -> np.ndarray:
        """Extra position-like block, flat (a copy)."""
        return self._xe[0].copy()

    @property
    def v_extra(self) -> np.ndarray:
        """Extra velocity-like block, flat (a copy)."""
        return self._ve[0].copy()

    def _stage_q(self, i: int) -> np.ndarray:
        if self.flat:
            return self._x[i]
        # The first stage is the start itself (q0 ⊕ 0 may renormalise a continuous joint).
        return self._q0 if i == 0 else pin.integrate(self.model, self._q0, self._x[i])

    def step(self, rates: Rates, dt: float, substeps: int = 1) -> None:
        """Advance the loaded state by ``dt`` in ``substeps`` RK4 steps (the rates' inputs,
        such as a torque, are held)."""
        if self._key != (dt, substeps):  # scales as 0-d arrays: cheaper to broadcast
            h = dt / substeps
            self._key, self._scales = (dt, substeps), (np.array(0.5 * h), np.array(h),
                                                       np.array(h / 6.0))
        half, full, sixth = self._scales
        add, multiply = np.add, np.multiply
        y, k, t1, t2, two = self._y, self._k, self._t1, self._t2, self._two
        x, v, xe, ve, a, ae = self._x, self._v, self._xe, self._ve, self._a, self._ae
        for _ in range(substeps):
            if not self.flat:
                x[0][:] = 0.0  # the offset from this substep's start
            rates(self._stage_q(0), v[0], xe[0], ve[0], a[0], ae[0])
            add(y[0], multiply(half, k[0], out=t1), out=y[1])
            rates(self._stage_q(1), v[1], xe[1], ve[1], a[1], ae[1])
            add(y[0], multiply(half, k[1], out=t1), out=y[2])
            rates(self._stage_q(2), v[2], xe[2], ve[2], a[2], ae[2])
            add(y[0], multiply(full, k[2], out=t1), out=y[3])
            rates(self._stage_q(3), v[3], xe[3], ve[3], a[3], ae[3])
            # y + h/6 (k1 + 2 k2 + 2 k3 + k4), summed left to right as in the direct formula.
            add(k[0], multiply(two, k[1], out=t1), out=t1)
            add(t1, multiply(two, k[2], out=t2), out=t1)
            add(t1, k[3], out=t1)
            add(y[0], multiply(sixth, t1, out=t1), out=y[0])
            if not self.flat:
                self._q0[:] = pin.integrate(self.model, self._q0, x[0])


def rk4_step(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    dt: float,
    substeps: int = 1,
    extra_torque: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Advance ``M q̈ + C q̇ + g = τ (+ extra_torque(q, v))`` by ``dt`` with τ held (one-off
    calls; the plant keeps an :class:`RK4` of its own).

    Args:
        model: Pinocchio model.
        data: Its data (overwritten).
        q: Configuration, of shape (nq,).
        v: Velocity [rad/s], of shape (nv,).
        tau: Joint torque [N m] held over the step, of shape (nv,).
        dt: Step [s].
        substeps: Number of RK4 steps of ``dt / substeps``.
        extra_torque: Optional state-dependent torque (e.g. friction) added to τ.

    Returns:
        ``(q, v)`` at ``t + dt``.
    """
    rk4 = RK4(model)
    rk4.load(q, v)
    rk4.step(forward_dynamics(model, data, tau, extra_torque), dt, substeps)
    return rk4.q, rk4.v


def forward_dynamics(model: pin.Model, data: pin.Data, tau: np.ndarray,
                     extra_torque: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None
                     ) -> Rates:
    """The rates of ``M q̈ + C q̇ + g = τ (+ extra_torque(q, v))`` (Pinocchio's ABA), τ held."""
    aba = pin.aba
    if extra_torque is None:
        def rates(q, v, _xe, _ve, a, _ae):
            a[:] = aba(model, data, q, v, tau)
    else:
        def rates(q, v, _xe, _ve, a, _ae):
            a[:] = aba(model, data, q, v, tau + extra_torque(q, v))
    return rates
